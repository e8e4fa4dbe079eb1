"""Streaming analysis: sliding/run RMS, stamp checks, Welch spectra, packing, limits."""

import math

import numpy as np
import pytest

from vt_dynamics.analysis import limits
from vt_dynamics.analysis.running import RunRms
from vt_dynamics.analysis.running import SlidingRms
from vt_dynamics.analysis.running import StampedStream
from vt_dynamics.analysis.spectra import band_power
from vt_dynamics.analysis.spectra import pack_spectrum
from vt_dynamics.analysis.spectra import unpack_spectrum
from vt_dynamics.analysis.spectra import welch_psd
from vt_dynamics.analysis.spectra import WelchEstimator


def _batch_sliding_rms(values, window):
    squares = np.square(values)
    out = np.empty(values.size)
    for i in range(values.size):
        out[i] = math.sqrt(math.fsum(squares[max(0, i - window + 1):i + 1])
                           / min(i + 1, window))
    return out


def _test_signal(n, rng):
    signal = 5e3 + rng.normal(0.0, 1.0, n)
    signal[3000:3600] += rng.normal(0.0, 3e4, 600)
    return signal


@pytest.fixture(scope='module')
def burst_signal_and_reference():
    signal = _test_signal(20000, np.random.default_rng(1))
    return signal, _batch_sliding_rms(signal, 400)


@pytest.mark.parametrize('chunk', [1, 7, 500, 20000])
def test_sliding_rms_equals_batch(burst_signal_and_reference, chunk):
    # A large DC offset (5e3) with unit noise, and a burst 3e4 times the noise.
    signal, reference = burst_signal_and_reference
    rms = SlidingRms(400)
    out = np.concatenate([rms.update(signal[i:i + chunk])
                          for i in range(0, signal.size, chunk)])
    assert np.max(np.abs(out / reference - 1.0)) < 1e-9
    assert rms.value == pytest.approx(reference[-1], rel=1e-9)
    assert rms.filled and rms.count == signal.size


def test_sliding_rms_after_burst_with_zero_dc_offset():
    rng = np.random.default_rng(2)
    signal = rng.normal(0.0, 1.0, 8000)
    signal[2000:2100] *= 1e3
    reference = _batch_sliding_rms(signal, 250)
    out = SlidingRms(250, resum_every=100).update(signal)
    assert np.max(np.abs(out / reference - 1.0)) < 1e-9


def test_sliding_rms_partial_window_and_reset():
    rms = SlidingRms(4)
    assert math.isnan(rms.value)
    assert rms.update([3.0, 4.0]).tolist() == pytest.approx([3.0, math.sqrt(12.5)])
    rms.reset()
    assert math.isnan(rms.value) and rms.count == 0


@pytest.mark.parametrize('kwargs, field', [
    ({'window_samples': 0}, 'window_samples'),
    ({'window_samples': 2.5}, 'window_samples'),
    ({'window_samples': 10, 'resum_every': 11}, 'resum_every'),
])
def test_sliding_rms_rejects_bad_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SlidingRms(**kwargs)


def test_sliding_rms_rejects_non_finite_values():
    with pytest.raises(ValueError, match='values'):
        SlidingRms(3).update([1.0, math.nan])


def test_run_rms_is_compensated():
    rng = np.random.default_rng(3)
    signal = _test_signal(50000, rng)
    run = RunRms()
    for chunk in np.array_split(signal, 97):
        run.update(chunk)
    assert run.count == signal.size
    assert run.value == pytest.approx(math.sqrt(math.fsum(signal ** 2) / signal.size),
                                      rel=1e-15)
    assert run.peak_abs == np.max(np.abs(signal))
    # 1 + many tiny values: a naive float sum would drop every one of them.
    tiny = RunRms()
    tiny.update([1.0])
    for _ in range(1000):
        tiny.update([1e-9])
    assert tiny.sum_of_squares == pytest.approx(1.0 + 1000 * 1e-18, rel=0, abs=1e-30)


def test_stamped_stream_in_order_has_no_events():
    stream = StampedStream()
    stamps = 12.5 + 0.0005 * np.arange(1000)
    events, accepted = stream.update(stamps)
    assert events == [] and accepted.all()
    assert stream.period_s == pytest.approx(0.0005)
    assert stream.lost_samples == 0 and stream.accepted == 1000


def test_stamped_stream_detects_gap_repeat_backwards():
    dt = 0.001
    stream = StampedStream(period_s=dt)
    k = [0, 1, 2, 6, 7, 7, 5, 8, 9]
    events, accepted = stream.update(100.0 + dt * np.array(k, dtype=float))
    kinds = [(event.kind, event.index, event.lost_samples) for event in events]
    assert kinds == [('gap', 3, 3), ('repeat', 5, 0), ('backwards', 6, 0)]
    assert accepted.tolist() == [True] * 5 + [False, False] + [True] * 2
    assert stream.lost_samples == 3 and stream.repeats == 1 and stream.backwards == 1


def test_stamped_stream_gap_across_chunks():
    stream = StampedStream(period_s=0.01)
    stream.update([0.0, 0.01, 0.02])
    events, _ = stream.update([0.05, 0.06])
    assert [(e.kind, e.index, e.lost_samples) for e in events] == [('gap', 0, 2)]


def test_stamped_stream_detects_faster_and_slower_rates():
    stream = StampedStream()
    fast = list(0.001 * np.arange(10))
    faster = [fast[-1] + 0.0004 * (i + 1) for i in range(10)]
    events, _ = stream.update(fast + faster)
    assert [(e.kind, e.index) for e in events] == [('period_change', 10)]
    assert stream.period_s == pytest.approx(0.0004)
    # Halving the rate first looks like a 1-sample gap; the next equal step revises it.
    slower = [faster[-1] + 0.0008 * (i + 1) for i in range(5)]
    events, _ = stream.update(slower)
    assert [(e.kind, e.lost_samples) for e in events] == [('gap', 1), ('period_change', -1)]
    assert stream.lost_samples == 0
    assert stream.period_s == pytest.approx(0.0008)
    assert stream.period_changes == 2


def test_stamped_stream_rejects_bad_arguments():
    with pytest.raises(ValueError, match='period_s'):
        StampedStream(period_s=0.0)
    with pytest.raises(ValueError, match='tolerance'):
        StampedStream(tolerance=0.7)
    with pytest.raises(ValueError, match='stamps_s'):
        StampedStream().update([0.0, math.inf])


def test_welch_white_noise_level():
    rate_hz, sigma = 1000.0, 3.0
    rng = np.random.default_rng(4)
    noise = rng.normal(0.0, sigma, 400000)
    frequency, psd = welch_psd(noise, rate_hz, 1024)
    assert frequency[1] == pytest.approx(rate_hz / 1024)
    level = 2.0 * sigma ** 2 / rate_hz
    assert np.mean(psd[1:-1]) == pytest.approx(level, rel=0.02)
    assert band_power(frequency, psd) == pytest.approx(sigma ** 2, rel=0.02)


def test_welch_sinusoid_power():
    rate_hz, amplitude, f0 = 2000.0, 7.0, 37.3
    t = np.arange(200000) / rate_hz
    signal = 500.0 + amplitude * np.sin(2.0 * math.pi * f0 * t + 0.4)
    frequency, psd = welch_psd(signal, rate_hz, 2000)
    power = band_power(frequency, psd, (f0 - 4.0, f0 + 4.0))
    assert power == pytest.approx(amplitude ** 2 / 2.0, rel=0.02)
    assert frequency[np.argmax(psd)] == pytest.approx(f0, abs=1.0)


def test_welch_estimator_waits_for_contiguous_window_and_resets():
    rate_hz = 500.0
    estimator = WelchEstimator(rate_hz, window_s=4.0, segment_s=1.0)
    assert estimator.window_samples == 2000 and estimator.segment_samples == 500
    rng = np.random.default_rng(5)
    signal = rng.normal(0.0, 1.0, 5000)
    estimator.update(signal[:1500])
    assert estimator.estimate() is None
    for value in signal[1500:3000]:
        estimator.update([value])
    frequency, psd = estimator.estimate()
    reference_f, reference_psd = welch_psd(signal[1000:3000], rate_hz, 500)
    assert np.array_equal(frequency, reference_f)
    assert np.allclose(psd, reference_psd, rtol=1e-12)
    estimator.reset(sample_rate_hz=250.0)
    assert estimator.estimate() is None and estimator.window_samples == 1000
    estimator.update(signal[:999])
    assert not estimator.ready
    estimator.update(signal[999:1000])
    assert estimator.ready


@pytest.mark.parametrize('args, field', [
    ((0.0, 4.0, 1.0), 'sample_rate_hz'),
    ((100.0, 0.5, 1.0), 'window_s'),
    ((100.0, 4.0, 0.01), 'segment_s'),
])
def test_welch_estimator_rejects_bad_arguments(args, field):
    with pytest.raises(ValueError, match=field):
        WelchEstimator(*args)


def test_welch_psd_rejects_short_signal():
    with pytest.raises(ValueError, match='segment_samples'):
        welch_psd(np.zeros(10), 100.0, 64)


def test_spectrum_pack_round_trip_and_layout():
    frequency = np.linspace(0.0, 50.0, 11)
    psd = np.arange(11.0) ** 2
    dims, data = pack_spectrum(frequency, psd)
    assert dims == [('frequency_hz|psd_n2_per_hz', 2, 22), ('frequency_bin', 11, 11)]
    assert isinstance(data, list) and all(type(value) is float for value in data)
    assert all(type(value) is int for _, size, stride in dims for value in (size, stride))
    read_frequency, read_psd, label = unpack_spectrum(dims, data)
    assert np.array_equal(read_frequency, frequency) and np.array_equal(read_psd, psd)
    assert label == 'psd_n2_per_hz'

    class Dimension:
        def __init__(self, label, size, stride):
            self.label, self.size, self.stride = label, size, stride

    shifted = unpack_spectrum([Dimension(*dim) for dim in dims], [9.0] + data, data_offset=1)
    assert np.array_equal(shifted[0], frequency)


def test_unpack_spectrum_rejects_foreign_layouts():
    dims, data = pack_spectrum([1.0, 2.0], [3.0, 4.0])
    with pytest.raises(ValueError, match='dim\\[0\\]'):
        unpack_spectrum([('x', 2, 4), dims[1]], data)
    with pytest.raises(ValueError, match='dim\\[1\\]'):
        unpack_spectrum([dims[0], ('frequency_bin', 2, 3)], data)
    with pytest.raises(ValueError, match='data'):
        unpack_spectrum(dims, data[:3])


def test_static_wheel_load():
    q0 = limits.static_wheel_load_n(34000.0, 3200.0, 1400.0)
    assert q0 == pytest.approx(9.80665 * (34000 / 8 + 3200 / 4 + 1400 / 2))
    with pytest.raises(ValueError, match='bogie_mass_kg'):
        limits.static_wheel_load_n(34000.0, -1.0, 1400.0)


def test_gmtt0088_limit_levels_and_reasons():
    q0 = 60e3
    ok, = limits.check_wheel_forces(q0, [1e3, -5e3, 200e3])
    assert ok.level == limits.OK and ok.value == pytest.approx(260e3)
    warn, = limits.check_wheel_forces(q0, [240e3])
    assert warn.level == limits.WARN
    error, = limits.check_wheel_forces(q0, [0.0, 263e3])
    assert error.level == limits.ERROR
    for text in ('total vertical wheel force', '323000', '322000', 'GM/TT0088', 'exceeds'):
        assert text in error.message


def test_configured_dynamic_and_rms_limits():
    dynamic = limits.Limit('dynamic wheel force |dQ|', 100e3, 'N', 'configured (test)',
                           warn_fraction=0.8)
    rms = limits.Limit('RMS of dQ', 10e3, 'N', 'configured (test)')
    results = limits.check_wheel_forces(50e3, [85e3, -20e3, 0.0], dynamic_force_limit=dynamic,
                                        rms_limit=rms)
    assert [r.level for r in results] == [limits.OK, limits.WARN, limits.ERROR]
    level, message = limits.worst(results)
    assert level == limits.ERROR and 'RMS of dQ' in message and 'configured (test)' in message
    assert limits.worst([]) == (limits.OK, 'no checks')


@pytest.mark.parametrize('kwargs, field', [
    ({'quantity': 'q', 'value': 0.0}, 'limit value'),
    ({'quantity': 'q', 'value': 1.0, 'warn_fraction': 1.5}, 'warn_fraction'),
    ({'quantity': '', 'value': 1.0}, 'quantity'),
])
def test_limit_rejects_bad_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        limits.Limit(**kwargs)


def test_check_wheel_forces_rejects_bad_arguments():
    with pytest.raises(ValueError, match='static_wheel_load_n'):
        limits.check_wheel_forces(-1.0, [0.0])
    with pytest.raises(ValueError, match='dynamic_force_n'):
        limits.check_wheel_forces(1.0, [])
    with pytest.raises(ValueError, match='rms_limit'):
        limits.check_wheel_forces(1.0, [0.0], rms_limit=5.0)
    nan_result = limits.gmtt0088_wheel_force_limit().check(math.nan)
    assert nan_result.level == limits.ERROR and 'not finite' in nan_result.message
