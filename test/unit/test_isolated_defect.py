"""
Isolated defects at the default output rate: the P2 force against a stiff reference.

A dipped joint (a V of total angle 2 alpha) and the source's cosine dip go through the engine's
live path (``push_sample``, one sample at a time, as the node) at 1 kHz of output with the
default substeps. The P2 force (the leading wheel's peak after the 100 Hz zero-phase
Butterworth of :func:`p2_lowpass`) must match a Radau integration of the same continuous model
with the exact profile, at the same instants, within 1 %. With one step per output (no
substeps) the joint's P2 is 3.2 % off, which shows the check can fail.
"""

import numpy as np
import pytest

from vt_dynamics.cli.main import main
from vt_dynamics.engine import DEFAULT_SUBSTEPS, DiscreteForceModel, EngineError, StreamingEngine
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies import isolated_defect
from vt_dynamics.studies.isolated_defect import compare_p2, jenkins_p2_n, p2_lowpass

PARAMS = VehicleTrackParameters()
SPEED_MPS = 250.0 / 3.6


@pytest.fixture(scope='module')
def joint():
    """Run the dipped joint at the default substeps, with its Radau reference (about 4 s)."""
    return compare_p2(PARAMS, 'joint', SPEED_MPS)


def test_dipped_joint_p2_within_1_percent_at_the_default_output(joint):
    assert DEFAULT_SUBSTEPS > 1
    assert joint['model_p2_n'] > 50e3  # a real P2 (dynamic part), not noise
    assert abs(joint['error']) < 0.01, joint['error']
    # The margin the default was chosen for (measured -0.02 % at 250 km/h).
    assert abs(joint['error']) < 0.005, joint['error']


def test_dipped_joint_p2_without_substeps_is_off_by_more_than_1_percent(joint):
    single = compare_p2(PARAMS, 'joint', SPEED_MPS, substeps=1, reference=joint['reference_n'])
    np.testing.assert_array_equal(single['stamps_ns'], joint['stamps_ns'])
    assert single['error'] > 0.01, single['error']  # measured +3.2 %


def test_reference_agrees_with_the_engine_at_20_khz(joint):
    """The reference against an independent discretisation: Tustin at 20 kHz internal."""
    fine = compare_p2(PARAMS, 'joint', SPEED_MPS, substeps=20, reference=joint['reference_n'])
    assert abs(fine['error']) < 1e-3, fine['error']
    # The whole low-passed trace, not just its peak.
    deviation = np.max(np.abs(p2_lowpass(fine['model_n'], 1000.0)[:, 0]
                              - p2_lowpass(fine['reference_n'], 1000.0)[:, 0]))
    assert deviation < 2e-3 * fine['reference_p2_n']


def test_reference_is_converged_in_its_tolerance(joint):
    profile, kinks, _ = isolated_defect.defect_case('joint')
    loose = isolated_defect.reference_forces(PARAMS, joint['stamps_ns'] / 1e9, profile,
                                             SPEED_MPS, 0.0, kinks, rtol=1e-6)
    p2_loose = isolated_defect.p2_of(loose, 1000.0)
    assert abs(p2_loose / joint['reference_p2_n'] - 1.0) < 1e-5


def test_cosine_dip_p2_within_1_percent_at_the_default_output():
    cosine = compare_p2(PARAMS, 'cosine', SPEED_MPS, spacing_m=0.25)  # the source's spacing
    assert cosine['model_p2_n'] > 50e3
    assert abs(cosine['error']) < 0.01, cosine['error']


def test_substeps_are_the_fine_model_decimated():
    """S internal steps per output equal the model at dt / S, sampled every S-th step."""
    rng = np.random.default_rng(3)
    substeps, n = 5, 300  # long enough for the lifted path (block 64) and the direct tail
    eta = rng.standard_normal((n * substeps, 4)) * 1e-3
    coarse = DiscreteForceModel(PARAMS, 1e-3, substeps=substeps)
    fine = DiscreteForceModel(PARAMS, 1e-3 / substeps)
    expected = fine.run(eta)[substeps - 1::substeps]
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(coarse.run(eta), expected, rtol=0, atol=1e-9 * scale)
    # Short blocks (the live path) continue the same trajectory.
    short = DiscreteForceModel(PARAMS, 1e-3, substeps=substeps)
    pieces = [short.run(eta[k:k + 3 * substeps]) for k in range(0, n * substeps, 3 * substeps)]
    np.testing.assert_allclose(np.concatenate(pieces), expected, rtol=0, atol=1e-9 * scale)


def test_live_and_batch_paths_agree_with_substeps():
    x = 0.25 * np.arange(400)
    z = 1e-3 * np.sin(2 * np.pi * x / 7.0)
    stamps = np.round(x / SPEED_MPS * 1e9).astype(np.int64)
    live = StreamingEngine(PARAMS)
    outputs = [live.push_sample(*sample) for sample in zip(stamps.tolist(), x.tolist(),
                                                           z.tolist())]
    live_forces = np.concatenate([o.forces_n for o in outputs if o.stamps_ns.size])
    batch = StreamingEngine(PARAMS).push(stamps, x, z)
    assert batch.forces_n.shape == live_forces.shape
    np.testing.assert_allclose(live_forces, batch.forces_n, rtol=0, atol=1e-8)


@pytest.mark.parametrize('rate_hz,substeps', [
    (1000.0, 0), (1000.0, 65), (1000.0, 2.0), (1000.0, True), (1000.0, 3), (976.5625, 3)])
def test_bad_substeps_are_refused_with_a_clear_error(rate_hz, substeps):
    # 1 ms / 3 is not whole nanoseconds; neither is 1.024 ms / 3.
    with pytest.raises(EngineError, match='substeps'):
        StreamingEngine(PARAMS, rate_hz=rate_hz, substeps=substeps)


def test_process_refuses_bad_substeps_before_reading(tmp_path, capsys):
    out_bag = tmp_path / 'out'
    assert main(['process', str(tmp_path / 'missing'), str(out_bag), '--substeps', '3']) != 0
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and 'substeps = 3' in error[0], error
    assert not out_bag.exists()


def test_jenkins_p2_with_the_model_track():
    total, dynamic = jenkins_p2_n(PARAMS, 0.005, SPEED_MPS)
    assert total == pytest.approx(dynamic + PARAMS.static_wheel_load_n)
    # Linear in 2 alpha V, like the model.
    assert jenkins_p2_n(PARAMS, 0.01, SPEED_MPS)[1] == pytest.approx(2 * dynamic)
    track = isolated_defect.jenkins_track_per_wheel(PARAMS)
    assert track['unsprung_mass_kg'] == PARAMS.wheelset_mass_kg / 2
    assert track['track_stiffness_n_per_m'] == PARAMS.track_stiffness_axle_n_per_m / 2
