"""Tests of the streaming engine: the one code path from irregularity samples to wheel forces."""

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from vt_dynamics.engine import (ACCELERATION_POINTS, DiscreteForceModel, EngineError, InputLimits,
                                ProfileWindow, rate_to_period_ns, REJECTION_KINDS, StreamingEngine)
from vt_dynamics.model.carbody_response import (carbody_acceleration_rms,
                                                simulate_carbody_acceleration)
from vt_dynamics.model.frequency import sigma_q
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters

PARAMS = VehicleTrackParameters()
SPEED_MPS = 250.0 / 3.6


def uniform_run(length_m=2000.0, spacing_m=0.25, speed_mps=SPEED_MPS, seed=3, origin_ns=0):
    profile = synthesise_ore_profile(length_m + 50.0, seed=seed)
    chainage, z = profile.sample_uniform(spacing_m, length_m)
    stamps = origin_ns + np.round(chainage / speed_mps * 1e9).astype(np.int64)
    return stamps, chainage, z


def push_one_by_one(engine, stamps, chainage, z):
    outputs = [engine.push(stamps[i:i + 1], chainage[i:i + 1], z[i:i + 1])
               for i in range(stamps.size)]
    return (np.concatenate([o.stamps_ns for o in outputs]),
            np.concatenate([o.forces_n for o in outputs]),
            [e for o in outputs for e in o.events])


def reference_loop(discrete, x0, u):
    """Straightforward state-space loop, the reference of the fast stepping."""
    x = x0.copy()
    y = np.empty((u.shape[0], discrete.c.shape[0]))
    for k in range(u.shape[0]):
        y[k] = discrete.c @ x + discrete.d @ u[k]
        x = discrete.a @ x + discrete.b @ u[k]
    return y, x


def test_lifted_stepping_equals_straightforward_loop():
    model = DiscreteForceModel(PARAMS, 1e-3, block_length=64)
    rng = np.random.default_rng(0)
    u = rng.standard_normal((5000, 4)) * 1e-3
    x0 = rng.standard_normal(model.n_states) * 1e-4
    model.start_from_state(x0)
    expected, x_end = reference_loop(model.discrete, x0, u)
    got = np.concatenate([model.run(u[:1234]), model.run(u[1234:1235]), model.run(u[1235:])])
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))
    assert np.allclose(model.state, x_end, rtol=0, atol=1e-9 * np.max(np.abs(x_end)))


def test_run_rejects_wrong_shape():
    model = DiscreteForceModel(PARAMS, 1e-3)
    with pytest.raises(ValueError, match='shape'):
        model.run(np.zeros((10, 3)))
    assert model.run(np.zeros((0, 4))).shape == (0, 7) == (0, model.n_outputs)


def test_equilibrium_start_gives_static_forces():
    model = DiscreteForceModel(PARAMS, 1e-3)
    model.start_at_equilibrium(np.full(4, 2e-3))
    forces = model.run(np.full((200, 4), 2e-3))
    # A uniform lift of the track leaves every wheel load unchanged at equilibrium.
    assert np.max(np.abs(forces)) < 1e-6


def test_rate_must_give_whole_nanoseconds():
    assert rate_to_period_ns(1000.0) == 1_000_000
    assert rate_to_period_ns(2000) == 500_000
    for bad in (3000.0, 0.0, -5.0, math.nan, 'fast', True):
        with pytest.raises(EngineError):
            rate_to_period_ns(bad)


def test_input_limits_validated():
    with pytest.raises(EngineError, match='max_speed_mps'):
        InputLimits(max_speed_mps=0.0)
    with pytest.raises(EngineError, match='max_gap_s'):
        InputLimits(max_gap_s=math.inf)


def test_streaming_spline_matches_global_cubic_spline():
    stamps, chainage, z = uniform_run(length_m=200.0)
    window = ProfileWindow(capacity=8)  # small capacity exercises the growth path
    for i in range(chainage.size):
        window.append(stamps[i], chainage[i], z[i])
    usable = window.usable_count
    assert usable == chainage.size - 3  # look-ahead of SPLINE_LAG_SAMPLES + 1 samples
    query = np.linspace(chainage[20], chainage[usable - 1], 5000)
    spline = CubicSpline(chainage, z)
    error = np.max(np.abs(window.interpolate(query) - spline(query)))
    assert error < 2e-3 * np.max(np.abs(z))
    # Through every sample, and a value is the same asked alone or in a long array.
    assert np.allclose(window.interpolate(chainage[:usable]), z[:usable], rtol=0, atol=1e-15)
    few = query[:40].reshape(10, 4)
    assert np.array_equal(window.interpolate(few),
                          window.interpolate(np.tile(query, 1))[:40].reshape(10, 4))
    assert np.array_equal(window.interpolate(query[7:8]), window.interpolate(query)[7:8])


def test_profile_window_is_the_same_however_samples_arrive():
    """Moments, cubics and speeds: bulk, one by one and random chunks give the same bits."""
    stamps, chainage, z = uniform_run(length_m=250.0, seed=4)
    rng = np.random.default_rng(0)
    chainage = chainage + rng.uniform(-0.05, 0.05, chainage.size)  # uneven spacing
    bulk, single, chunks = ProfileWindow(), ProfileWindow(), ProfileWindow()
    bulk.extend(stamps, chainage, z)
    for index in range(stamps.size):
        single.append(stamps[index], chainage[index], z[index])
    start = 0
    while start < stamps.size:
        stop = start + int(rng.integers(1, 6))
        chunks.extend(stamps[start:stop], chainage[start:stop], z[start:stop])
        start = stop
    for window in (single, chunks):
        assert np.array_equal(window.moments, bulk.moments)
        positions = np.linspace(chainage[0], chainage[bulk.usable_count - 1], 5000)
        assert np.array_equal(window.interpolate(positions), bulk.interpolate(positions))
        times = np.arange(0, int(stamps[-1] - stamps[0]), 777_777, dtype=np.int64)
        assert np.array_equal(window.front_chainage(times, int(stamps[0])),
                              bulk.front_chainage(times, int(stamps[0])))


def test_batch_and_one_by_one_give_the_same_forces_and_stamps():
    stamps, chainage, z = uniform_run()
    batch = StreamingEngine(PARAMS).push(stamps, chainage, z)
    one_stamps, one_forces, _ = push_one_by_one(StreamingEngine(PARAMS), stamps, chainage, z)
    assert np.array_equal(batch.stamps_ns, one_stamps)
    assert np.array_equal(batch.forces_n, one_forces)  # one path: the same bits


@pytest.mark.parametrize('substeps', [1, 5])
def test_any_grouping_of_the_input_gives_the_same_bits(substeps):
    """Random chunk sizes, one by one and all at once: identical outputs, with a gap inside."""
    stamps, chainage, z = uniform_run(length_m=1500.0, seed=11)
    stamps = stamps.copy()
    stamps[2500:] += 3_000_000_000  # a pause: re-synchronisation mid-run
    whole = StreamingEngine(PARAMS, substeps=substeps).push(stamps, chainage, z)
    engine = StreamingEngine(PARAMS, substeps=substeps)
    rng = np.random.default_rng(substeps)
    parts, start = [], 0
    while start < stamps.size:
        stop = min(stamps.size, start + int(rng.choice([1, 2, 3, 7, 40, 333, 2000])))
        parts.append(engine.push(stamps[start:stop], chainage[start:stop], z[start:stop]))
        start = stop
    assert np.array_equal(np.concatenate([p.stamps_ns for p in parts]), whole.stamps_ns)
    assert np.array_equal(np.concatenate([p.forces_n for p in parts]), whole.forces_n)
    assert np.array_equal(np.concatenate([p.accelerations_up_mps2 for p in parts]),
                          whole.accelerations_up_mps2)


def test_a_parameter_change_gives_the_same_bits_live_and_in_bulk():
    stamps, chainage, z = uniform_run(length_m=800.0, seed=5)
    split = 1500
    softer = PARAMS.with_damping_ratios(primary=0.08)
    bulk = StreamingEngine(PARAMS)
    first = bulk.push(stamps[:split], chainage[:split], z[:split])
    bulk.set_parameters(softer)
    second = bulk.push(stamps[split:], chainage[split:], z[split:])
    live = StreamingEngine(PARAMS)
    live_first = push_samples_live(live, stamps[:split], chainage[:split], z[:split])
    live.set_parameters(softer)
    live_second = push_samples_live(live, stamps[split:], chainage[split:], z[split:])
    assert np.array_equal(np.concatenate([first.forces_n, second.forces_n]),
                          np.concatenate([live_first[1], live_second[1]]))


def push_samples_live(engine, stamps, chainage, z):
    outputs = [engine.push_sample(t, x, h) for t, x, h in zip(stamps.tolist(), chainage.tolist(),
                                                              z.tolist())]
    return (np.concatenate([o.stamps_ns for o in outputs]),
            np.concatenate([o.forces_n for o in outputs]),
            [e for o in outputs for e in o.events])


def test_live_push_sample_equals_batch_push_including_bad_samples_and_gaps():
    stamps, chainage, z = uniform_run(length_m=1200.0)
    stamps, chainage, z = stamps.copy(), chainage.copy(), z.copy()
    z[1500] = np.nan
    z[1600] = 0.3
    stamps[1700:] += 3_000_000_000  # a pause: re-synchronisation
    chainage[3000] = chainage[2999]
    batch = StreamingEngine(PARAMS).push(stamps, chainage, z)
    live = StreamingEngine(PARAMS)
    live_stamps, live_forces, live_events = push_samples_live(live, stamps, chainage, z)
    assert [kind for kind, _, _ in live_events] == [kind for kind, _, _ in batch.events] == [
        'non_finite', 'implausible_irregularity', 'gap', 'chainage_repeated']
    assert np.array_equal(live_stamps, batch.stamps_ns)
    assert np.array_equal(live_forces, batch.forces_n)
    assert live.accepted_count == stamps.size - 3


def push_samples_live_accelerations(engine, stamps, chainage, z):
    outputs = [engine.push_sample(t, x, h) for t, x, h in zip(stamps.tolist(), chainage.tolist(),
                                                              z.tolist())]
    return np.concatenate([o.accelerations_up_mps2 for o in outputs])


def test_live_and_batch_accelerations_are_equal_including_a_gap():
    stamps, chainage, z = uniform_run(length_m=1200.0)
    stamps = stamps.copy()
    stamps[1700:] += 3_000_000_000  # a pause: re-synchronisation
    batch = StreamingEngine(PARAMS).push(stamps, chainage, z)
    live = push_samples_live_accelerations(StreamingEngine(PARAMS), stamps, chainage, z)
    assert batch.accelerations_up_mps2.shape == (batch.stamps_ns.size, 3) == live.shape
    assert np.max(np.abs(live)) > 0.05  # m/s^2: a real signal, not zeros
    assert np.array_equal(live, batch.accelerations_up_mps2)
    # The events-only outputs carry empty (0, 3) arrays.
    assert StreamingEngine(PARAMS).push_sample(0, 0.0, 0.0).accelerations_up_mps2.shape == (0, 3)


def test_accelerations_are_positive_up_and_follow_the_carbody_model():
    """Against carbody_response's own run (positive down, the profile evaluated exactly)."""
    profile = synthesise_ore_profile(1300.0, seed=5)
    chainage, z = profile.sample_uniform(0.25, 1250.0)
    stamps = np.round(chainage / SPEED_MPS * 1e9).astype(np.int64)
    output = StreamingEngine(PARAMS).push(stamps, chainage, z)
    start_front_m = chainage[0] + output.stamps_ns[0] / 1e9 * SPEED_MPS
    _, down = simulate_carbody_acceleration(PARAMS, profile, SPEED_MPS, 12.0,
                                            start_chainage_m=start_front_m)
    up = output.accelerations_up_mps2[:down.shape[0]]
    assert ACCELERATION_POINTS == ('front_pivot', 'centre', 'rear_pivot')
    # Same physics, opposite sign; the engine's spline input differs from the exact profile
    # (measured: 0.03 % of the peak after 3 s; the wrong sign would leave 200 %).
    settled = slice(3000, None)
    assert np.max(np.abs(up[settled] + down[settled])) < 2e-3 * np.max(np.abs(down[settled]))
    model = DiscreteForceModel(PARAMS, 1e-3)
    model.start_at_equilibrium(np.full(4, 2e-3))
    # A uniform lift at rest moves nothing: no acceleration.
    assert np.max(np.abs(model.run(np.full((200, 4), 2e-3))[:, 4:])) < 1e-9


def test_output_stamps_are_on_the_grid_and_start_after_coverage():
    origin = 1_700_000_000_123_456_789
    stamps, chainage, z = uniform_run(origin_ns=origin)
    engine = StreamingEngine(PARAMS)
    out = engine.push(stamps, chainage, z)
    assert np.all((out.stamps_ns - origin) % 1_000_000 == 0)
    assert np.all(np.diff(out.stamps_ns) == 1_000_000)
    first_front = chainage[0] + (out.stamps_ns[0] - origin) / 1e9 * SPEED_MPS
    rear_offset = PARAMS.axle_distances_behind_front_m[-1]
    assert first_front - rear_offset >= chainage[4] - 1e-9
    assert first_front - rear_offset < chainage[4] + 0.1
    # Latency: the front axle runs three samples (plus less than one step) behind the newest.
    newest_front = chainage[0] + (out.stamps_ns[-1] - origin) / 1e9 * SPEED_MPS
    assert 0.75 - 1e-9 <= chainage[-1] - newest_front < 0.75 + SPEED_MPS * 1e-3


def test_determinism_bit_identical():
    stamps, chainage, z = uniform_run(length_m=500.0)  # 2000 pushes a run (was 2 km)
    first = push_one_by_one(StreamingEngine(PARAMS), stamps, chainage, z)
    second = push_one_by_one(StreamingEngine(PARAMS), stamps, chainage, z)
    assert np.array_equal(first[0], second[0])
    assert np.array_equal(first[1], second[1])


def test_window_stays_bounded():
    stamps, chainage, z = uniform_run(length_m=3000.0)
    engine = StreamingEngine(PARAMS)
    longest = 0
    for i in range(0, stamps.size, 7):
        engine.push(stamps[i:i + 7], chainage[i:i + 7], z[i:i + 7])
        longest = max(longest, len(engine.window))
    vehicle = PARAMS.axle_distances_behind_front_m[-1]
    assert longest < vehicle / 0.25 + 20


@pytest.mark.slow  # 20 km runs at three speeds: make test runs it, make test-fast skips it
@pytest.mark.parametrize('speed_kmh', [150.0, 250.0, 300.0])
def test_twenty_km_time_domain_reproduces_frequency_domain_sigma(speed_kmh):
    """The strongest end-to-end check: a 20 km ORE run against sigma_Q of (43)."""
    speed = speed_kmh / 3.6
    stamps, chainage, z = uniform_run(length_m=20000.0, speed_mps=speed, seed=1)
    engine = StreamingEngine(PARAMS)
    output = engine.push(stamps, chainage, z)
    settled = output.forces_n[int(5 * engine.rate_hz):]  # the carbody start transient is over
    rms = np.sqrt(np.mean(settled ** 2, axis=0))
    expected = sigma_q(PARAMS, speed)
    # Measured with the default 5 substeps: within 0.1 % at 150-300 km/h (with 1 substep,
    # Tustin at 1 kHz: 0.1-0.2 % at 150/250 km/h, 0.3 % at 300 km/h).
    assert np.all(np.abs(rms / expected - 1.0) < 0.005), (rms, expected)
    # The carbody accelerations of the same run against their ORE integral (issue: 2 %).
    # Measured (front, centre, rear): +0.3/+0.2/+0.3 % at 150 km/h, +0.2/+0.4/+0.3 % at 250,
    # +0.4/+0.2/+0.5 % at 300.
    settled = output.accelerations_up_mps2[int(5 * engine.rate_hz):]
    rms = np.sqrt(np.mean(settled ** 2, axis=0))
    expected = carbody_acceleration_rms(PARAMS, speed)
    assert np.all(np.abs(rms / expected - 1.0) < 0.02), (rms, expected)


def test_linear_interpolation_would_fail_the_sigma_check():
    """The check above can fail: a kinked interpolant inflates the force RMS by several %."""
    stamps, chainage, z = uniform_run(length_m=6000.0, seed=1)
    engine = StreamingEngine(PARAMS)
    original = ProfileWindow.interpolate
    try:
        ProfileWindow.interpolate = lambda self, q: np.interp(q, self.chainage_m, self.z_m)
        forces = engine.push(stamps, chainage, z).forces_n
    finally:
        ProfileWindow.interpolate = original
    rms = np.sqrt(np.mean(forces[5000:] ** 2, axis=0))
    assert np.all(rms / sigma_q(PARAMS, SPEED_MPS) - 1.0 > 0.02)


def test_speed_ramp_has_no_jump():
    chainage = np.arange(0.0, 2500.0, 0.25)
    z = synthesise_ore_profile(2600.0, seed=5).evaluate(chainage)
    speed = np.interp(chainage, [0.0, 200.0, 2200.0], [150 / 3.6, 150 / 3.6, 250 / 3.6])
    times = np.concatenate([[0.0], np.cumsum(np.diff(chainage) / speed[1:])])
    stamps = np.round(times * 1e9).astype(np.int64)
    forces = StreamingEngine(PARAMS).push(stamps, chainage, z).forces_n
    steady = StreamingEngine(PARAMS).push(*uniform_run(2500.0, speed_mps=250 / 3.6, seed=5))
    largest_step = np.max(np.abs(np.diff(forces, axis=0)))
    steady_step = np.max(np.abs(np.diff(steady.forces_n, axis=0)))
    assert largest_step < 1.5 * steady_step


def test_each_bad_input_kind_is_rejected_counted_and_harmless():
    stamps, chainage, z = uniform_run(length_m=400.0)
    limits = InputLimits()
    good = list(zip(stamps.tolist(), chainage.tolist(), z.tolist()))
    cut = 1000
    t, x, _ = good[cut - 1]
    bad = [
        ('non_finite', (t + 3_000_000, math.nan, 0.0)),
        ('non_finite', (t + 3_000_000, x + 0.2, math.inf)),
        ('implausible_irregularity', (t + 3_000_000, x + 0.2, 0.5)),
        ('stamp_backwards', (t - 5_000_000, x + 0.2, 0.0)),
        ('chainage_backwards', (t + 3_000_000, x - 1.0, 0.0)),
        ('chainage_repeated', (t + 3_000_000, x, 0.0)),
        ('speed_out_of_range', (t, x + 0.2, 0.0)),  # same stamp: infinite speed
        ('speed_out_of_range', (t + 1_000_000, x + 0.2, 0.0)),  # 200 m/s
    ]
    sequence = good[:cut] + [sample for _, sample in bad] + good[cut:]
    arrays = [np.array(column) for column in zip(*sequence)]
    engine = StreamingEngine(PARAMS, limits=limits)
    got_stamps, got_forces, events = push_one_by_one(engine, *arrays)
    assert [kind for kind, _, _ in events] == [kind for kind, _ in bad]
    for kind in REJECTION_KINDS:
        assert engine.counts[kind] == sum(1 for k, _ in bad if k == kind)
    assert all(message for _, _, message in events)
    clean = StreamingEngine(PARAMS, limits=limits).push(stamps, chainage, z)
    assert np.array_equal(got_stamps, clean.stamps_ns)
    assert np.max(np.abs(got_forces - clean.forces_n)) <= 1e-9 * np.max(np.abs(clean.forces_n))
    # The vectorised batch screen reaches the same verdicts.
    batch_engine = StreamingEngine(PARAMS, limits=limits)
    batch = batch_engine.push(*arrays)
    assert [kind for kind, _, _ in batch.events] == [kind for kind, _ in bad]
    assert np.array_equal(batch.stamps_ns, clean.stamps_ns)


def test_gap_starts_a_clean_resynchronisation():
    stamps, chainage, z = uniform_run(length_m=600.0)
    shift = 8.0  # metres skipped: beyond max_gap_m = 5 m
    keep = (chainage < 300.0) | (chainage >= 300.0 + shift)
    engine = StreamingEngine(PARAMS)
    out = engine.push(stamps[keep], chainage[keep], z[keep])
    assert [kind for kind, _, _ in out.events] == ['gap']
    assert engine.counts['gap'] == 1
    assert np.all(np.isfinite(out.forces_n))
    resumed = stamps[keep][np.argmax(chainage[keep] >= 300.0 + shift)]
    after = out.stamps_ns[out.stamps_ns >= resumed]
    assert np.all((after - resumed) % 1_000_000 == 0)  # a new grid from the new origin
    # After the re-sync the engine equals a fresh one started at the gap.
    tail = chainage >= 300.0 + shift
    fresh = StreamingEngine(PARAMS).push(stamps[tail], chainage[tail], z[tail])
    assert np.array_equal(after, fresh.stamps_ns)
    assert np.allclose(out.forces_n[-fresh.forces_n.shape[0]:], fresh.forces_n, rtol=1e-9,
                       atol=1e-9 * np.max(np.abs(fresh.forces_n)))


def test_time_gap_also_resynchronises():
    stamps, chainage, z = uniform_run(length_m=400.0)
    stamps = stamps.copy()
    stamps[800:] += 3_000_000_000  # a 3 s pause of the source, beyond max_gap_s = 2 s
    out = StreamingEngine(PARAMS).push(stamps, chainage, z)
    assert [kind for kind, _, _ in out.events] == ['gap']


def test_live_damping_change_is_continuous_and_matches_a_rebuilt_engine():
    stamps, chainage, z = uniform_run(length_m=1500.0)
    split = 4000
    engine = StreamingEngine(PARAMS)
    before = engine.push(stamps[:split], chainage[:split], z[:split])
    softer = PARAMS.with_damping_ratios(primary=0.08)
    engine.set_parameters(softer)
    after = engine.push(stamps[split:], chainage[split:], z[split:])
    forces = np.concatenate([before.forces_n, after.forces_n])
    jump = np.abs(after.forces_n[0] - before.forces_n[-1])
    typical = np.median(np.abs(np.diff(forces, axis=0)), axis=0)
    assert np.all(jump < 10 * typical + 1.0)
    assert engine.params_in_use.primary_damping_ratio == pytest.approx(0.08)
    # The new model really runs: it differs from continuing with the old one.
    unchanged = StreamingEngine(PARAMS)
    unchanged.push(stamps[:split], chainage[:split], z[:split])
    old_after = unchanged.push(stamps[split:], chainage[split:], z[split:])
    assert np.max(np.abs(old_after.forces_n[2000:] - after.forces_n[2000:])) > 10.0


def test_reset_forgets_profile_and_state():
    stamps, chainage, z = uniform_run(length_m=600.0)
    engine = StreamingEngine(PARAMS)
    engine.push(stamps[:1200], chainage[:1200], z[:1200])
    assert engine.synchronised
    engine.reset()
    assert not engine.synchronised and len(engine.window) == 0
    out = engine.push(stamps[1200:], chainage[1200:], z[1200:])
    fresh = StreamingEngine(PARAMS).push(stamps[1200:], chainage[1200:], z[1200:])
    assert np.array_equal(out.stamps_ns, fresh.stamps_ns)
    assert np.array_equal(out.forces_n, fresh.forces_n)


def test_push_rejects_mismatched_arrays():
    with pytest.raises(ValueError, match='equal length'):
        StreamingEngine(PARAMS).push([0, 1], [0.0], [0.0, 0.0])
