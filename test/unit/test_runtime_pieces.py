"""The pieces the redesign moved out of the nodes and the CLI, tested without rclpy."""

import os
import stat

import numpy as np
import pytest

from vt_dynamics import contract
from vt_dynamics.files import atomic_output, atomic_write
from vt_dynamics.model.frequency import best_primary_damping, sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.nodes.monitor_prediction import PredictionCache

SPEED_MPS = 250.0 / 3.6
BAND_M = (3.0, 100.0)


def test_prediction_cache_computes_what_the_model_does():
    params = VehicleTrackParameters()
    cache = PredictionCache(params, speed_band_mps=1.0)
    try:
        assert np.all(np.isnan(cache.predicted_sigma_n()))
        assert np.isnan(cache.best_primary_damping_ratio(SPEED_MPS))
        cache.update(SPEED_MPS, 'low', BAND_M)
        cache.wait_idle(timeout_s=60.0)
        np.testing.assert_array_equal(cache.predicted_sigma_n(),
                                      sigma_q(params, SPEED_MPS, 'low', BAND_M))
        band_speed = round(SPEED_MPS) * 1.0
        expected = best_primary_damping(params, band_speed, 4, 'low', BAND_M)
        assert cache.best_primary_damping_ratio(SPEED_MPS) == expected.primary_damping_ratio
        assert cache.error == ''
    finally:
        cache.close()


def _predicted(cache, track='low'):
    cache.update(SPEED_MPS, track, BAND_M)
    cache.wait_idle(timeout_s=60.0)
    return cache.predicted_sigma_n().copy()


def test_prediction_cache_reset_forgets_the_old_model():
    cache = PredictionCache(VehicleTrackParameters(), speed_band_mps=1.0)
    try:
        before = _predicted(cache)
        stiffer = VehicleTrackParameters().with_damping_ratios(primary=0.35)
        cache.reset(stiffer)
        assert cache.params is stiffer
        assert np.all(np.isnan(cache.predicted_sigma_n()))
        after = _predicted(cache)
        np.testing.assert_array_equal(after, sigma_q(stiffer, SPEED_MPS, 'low', BAND_M))
        assert not np.array_equal(before, after)
    finally:
        cache.close()


def test_prediction_cache_reports_a_failed_job_in_words():
    cache = PredictionCache(VehicleTrackParameters(), speed_band_mps=1.0)
    try:
        assert np.all(np.isnan(_predicted(cache, 'no such level')))
        assert cache.error.startswith(('sigma_q failed: ', 'best_primary_damping failed: '))
        assert np.all(np.isnan(cache.predicted_sigma_n()))
    finally:
        cache.close()


def test_prediction_cache_refuses_a_bad_band():
    with pytest.raises(ValueError, match='speed_band_mps'):
        PredictionCache(VehicleTrackParameters(), speed_band_mps=0.0)


@pytest.mark.parametrize('umask', [0o022, 0o077, 0o002])
def test_atomic_write_respects_the_umask(tmp_path, umask):
    previous = os.umask(umask)
    try:
        atomic_write(tmp_path / 'out.csv', 'a,b\n')
        atomic_write(tmp_path / 'out.png', b'\x89PNG')
    finally:
        os.umask(previous)
    for name in ('out.csv', 'out.png'):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~umask
    assert (tmp_path / 'out.csv').read_text() == 'a,b\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.csv', 'out.png']


def test_atomic_output_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / 'table.csv'
    atomic_write(target, 'good\n')
    with pytest.raises(RuntimeError, match='disk on fire'):
        with atomic_output(target) as stream:
            stream.write('half a tab')
            raise RuntimeError('disk on fire')
    assert target.read_text() == 'good\n'
    assert [p.name for p in tmp_path.iterdir()] == ['table.csv']


def test_contract_names_resolve_in_namespaces():
    assert contract.absolute(contract.BATCH_TOPIC, '/train_a') == '/train_a/wheel_force/batch'
    assert contract.absolute(contract.DIAGNOSTICS_TOPIC, '/train_a') == '/diagnostics'
    assert contract.RECORDED_TOPICS[0] == '/track/irregularity'
    assert contract.ns_to_sec_nanosec(-1) == (-1, 999_999_999)
    assert len(contract.FORCE_TOPICS) == len(contract.AXLE_FRAMES) == 4
