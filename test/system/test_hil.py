"""
Hardware-in-the-loop runs with the kit: real time, faults, a bad-input storm.

The nodes run as separate processes on an isolated domain (:class:`HilRun`); the probe feeds
the samples and records the forces; the in-process engine fed the same samples one by one is
the reference. Only the real-time run is long (60 s, as the issue requires); the other runs
stream a few seconds of simulated time, flow-controlled where the property does not depend on
pace.
"""

import math
import signal
import time

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest

from vt_dynamics.engine import REJECTION_KINDS
from vt_dynamics.testing.hil import (concatenate_profiles, HilRun, limits_from_node_params,
                                     ore_profile, Profile, reference_run)


PERIOD_NS = 1_000_000
#: Measured p99 latency of the 60 s real-time run (input sample sent -> last of the four
#: dependent force messages received) on the 2-core CI machine under a parallel test load:
#: 150-260 ms (p50 8-11 ms; the three processes use ~160 % of the 2 cores). Asserted
#: with a margin of ~4x against the worst seen.
LATENCY_P99_BOUND_S = 1.0


def statuses(collector, name_suffix):
    """Return [(receive_ns, DiagnosticStatus)] of statuses whose name ends in the suffix."""
    found = []
    for sample in collector.samples():
        for status in sample.message.status:
            if status.name.endswith(name_suffix):
                found.append((sample.receive_ns, status))
    return found


def values(status):
    return {item.key: item.value for item in status.values}


def assert_forces_equal(received, reference):
    np.testing.assert_allclose(received, reference, rtol=1e-9,
                               atol=1e-9 * np.abs(reference).max())


@pytest.mark.timing  # measures real-time factor and latency
def test_real_time_60_s_zero_loss_rtf_and_latency(tmp_path):
    profile = ore_profile(duration_s=60.0, seed=1)
    reference = reference_run(profile)
    with HilRun(monitor=True, log_dir=tmp_path) as run:
        run.feed(profile, pace=1.0)
        try:
            run.wait_for_outputs(reference.count, timeout_s=30.0)
        except TimeoutError:
            pass  # the report below says what was lost
        report = run.report(reference)
        stamps, forces = run.received_forces()
    print('\n' + report.format_table())
    assert report.lost == 0, report.format_table()
    assert report.expected > 59_000
    assert report.lost == 0 and report.duplicates == 0 and report.unexpected == 0
    assert abs(report.rtf - 1.0) <= 0.01, report.rtf
    assert report.latency.count == reference.count
    assert report.latency.p99_s <= LATENCY_P99_BOUND_S, report.latency
    np.testing.assert_array_equal(stamps, reference.stamps_ns)
    assert_forces_equal(forces, reference.forces_n)
    for name in ('dynamics_node', 'force_monitor'):
        assert 0.0 < report.usage[name].cpu_percent < 200.0, report.usage


def test_dynamics_node_killed_and_restarted(tmp_path):
    profile = ore_profile(duration_s=6.0, seed=2)
    before = Profile(*(a[:800] for a in profile))
    after = Profile(*(a[800:] for a in profile))
    reference_before = reference_run(before)
    # The restarted node synchronises from scratch on the samples after the restart.
    reference_after = reference_run(after)
    monitor_params = {'stale_timeout_s': 0.5, 'diagnostics_period_s': 0.2}
    with HilRun(monitor=monitor_params, diagnostics=True, log_dir=tmp_path) as run:
        run.feed(before, pace=1.0)
        n_before = reference_before.count
        run.wait_for_outputs(n_before)
        assert_forces_equal(run.received_forces()[1], reference_before.forces_n)
        monitor_statuses = statuses(run.diagnostics, 'force_monitor: stream')
        assert any(s.level == DiagnosticStatus.OK for _, s in monitor_statuses), [
            s.message for _, s in monitor_statuses]

        killed_ns = time.monotonic_ns()
        run.kill_dynamics_node(signal.SIGKILL)
        assert run.probe.wait_until(lambda: any(
            t > killed_ns and s.level == DiagnosticStatus.WARN and 'stale' in s.message
            for t, s in statuses(run.diagnostics, 'force_monitor: stream')), timeout_s=10.0)

        run.start_dynamics_node()
        run.handshake()
        restarted_ns = time.monotonic_ns()
        run.feed(after, pace=1.0)
        run.wait_for_outputs(n_before + reference_after.count, timeout_s=30.0)
        stamps, forces = run.received_forces()
        # The monitor recovers: OK again while the restarted node's forces stream in.
        recovered = [s for t, s in statuses(run.diagnostics, 'force_monitor: stream')
                     if t > restarted_ns and s.level == DiagnosticStatus.OK]
        assert recovered, [s.message for _, s in statuses(run.diagnostics, 'stream')][-10:]
        assert values(recovered[-1])['stale'] == 'false'
    np.testing.assert_array_equal(stamps[n_before:], reference_after.stamps_ns)
    assert_forces_equal(forces[n_before:], reference_after.forces_n)
    # A new grid from the first sample after the restart.
    assert (stamps[n_before] - after.stamps_ns[0]) % PERIOD_NS == 0
    assert np.all(np.diff(stamps[n_before:]) == PERIOD_NS)
    assert np.all(np.isfinite(forces))


def test_source_paused_past_gap_limit_resynchronises(tmp_path):
    node_params = {'max_gap_s': 0.5, 'diagnostics_period_s': 0.2}
    profile = ore_profile(duration_s=5.0, seed=4)
    pause_s = 1.0
    first = Profile(*(a[:500] for a in profile))
    # The vehicle moved on while the source was paused: the samples of the pause never come.
    resume = int(np.searchsorted(profile.stamps_ns, first.stamps_ns[-1] + pause_s * 1e9))
    second = Profile(*(a[resume:] for a in profile))
    reference = reference_run(concatenate_profiles(first, second),
                              limits=limits_from_node_params(node_params))
    assert reference.counts['gap'] == 1
    with HilRun(node_params=node_params, diagnostics=True, log_dir=tmp_path) as run:
        run.feed(first, pace=1.0)
        run.pause(pause_s)
        run.feed(second, pace=1.0)
        run.wait_for_outputs(reference.count, timeout_s=30.0)
        stamps, forces = run.received_forces()
        accepted = str(first.stamps_ns.size + second.stamps_ns.size)
        assert run.probe.wait_until(lambda: any(
            values(s)['accepted'] == accepted
            for _, s in statuses(run.diagnostics, 'dynamics_node: input stream')), 5.0)
        final = [s for _, s in statuses(run.diagnostics, 'dynamics_node: input stream')
                 if values(s)['accepted'] == accepted][-1]
    assert values(final)['gap'] == '1'
    assert values(final)['state_faults'] == '0'
    assert np.all(np.isfinite(forces))
    np.testing.assert_array_equal(stamps, reference.stamps_ns)
    assert_forces_equal(forces, reference.forces_n)
    # Two segments; the second on a new grid starting at the first sample after the pause.
    breaks = np.flatnonzero(np.diff(stamps) != PERIOD_NS)
    assert breaks.size == 1
    second_grid = stamps[breaks[0] + 1:]
    assert np.all((second_grid - second.stamps_ns[0]) % PERIOD_NS == 0)
    assert second_grid[0] > first.stamps_ns[-1] + pause_s * 1e9


def storm_sequence(n_valid, seed, bad_fraction=0.25):
    """
    Return a seeded random mixture of valid samples, every rejection kind, and gaps.

    Bad samples are built against the last valid sample (the engine judges against the last
    accepted one), so each is rejected with its kind. Returns (Profile, kinds injected list).
    """
    rng = np.random.default_rng(seed)
    base = ore_profile(duration_s=n_valid * 0.25 / (250 / 3.6) + 0.01, seed=seed)
    step_ns = int(base.stamps_ns[1] - base.stamps_ns[0])
    stamps, chainage, z_up, injected = [], [], [], []
    shift_ns, shift_m = 0, 0.0
    last_valid, n_valid_sent, last_gap = None, 0, 0
    kinds = ('nan', 'inf', 'backwards', 'repeated', 'stamp_back', 'too_fast', 'z_large',
             'gap_m', 'gap_s')
    for i in range(base.stamps_ns.size):
        t = int(base.stamps_ns[i]) + shift_ns
        x = float(base.chainage_m[i]) + shift_m
        z = float(base.z_up_m[i])
        if last_valid is not None and rng.random() < bad_fraction:
            kind = kinds[rng.integers(len(kinds))]
            last_t, last_x = last_valid
            bad = {
                'nan': (t, x, math.nan),
                'inf': (t, math.inf, z),
                'backwards': (t, last_x - rng.uniform(0.01, 2.0), z),
                'repeated': (t, last_x, z),
                'stamp_back': (last_t - step_ns, x, z),
                'too_fast': (last_t + 1_000_000, x, z),
                'z_large': (t, x, rng.choice([-1.0, 1.0]) * rng.uniform(0.11, 1.0)),
            }.get(kind)
            if bad is not None:
                stamps.append(int(bad[0]))
                chainage.append(bad[1])
                z_up.append(bad[2])
                injected.append(kind)
            elif kind == 'gap_m' and n_valid_sent > last_gap + 400:
                last_gap = n_valid_sent
                shift_m += 10.0
                shift_ns += int(10.0 / (250 / 3.6) * 1e9)
                injected.append(kind)
            elif kind == 'gap_s' and n_valid_sent > last_gap + 400:
                last_gap = n_valid_sent
                shift_ns += 3_000_000_000
                injected.append(kind)
            t = int(base.stamps_ns[i]) + shift_ns
            x = float(base.chainage_m[i]) + shift_m
        stamps.append(t)
        chainage.append(x)
        z_up.append(z)
        last_valid = (t, x)
        n_valid_sent += 1
    return Profile(np.array(stamps, dtype=np.int64), np.array(chainage),
                   np.array(z_up)), injected


def test_bad_input_storm_counted_and_forces_still_correct(tmp_path):
    profile, injected = storm_sequence(2500, seed=7)
    reference = reference_run(profile)
    counts = reference.counts
    assert all(counts[kind] >= 3 for kind in REJECTION_KINDS), counts
    n_bad = sum(kind not in ('gap_m', 'gap_s') for kind in injected)
    assert sum(counts[kind] for kind in REJECTION_KINDS) == n_bad
    assert counts['gap'] >= 2 and reference.count > 4000, (counts, reference.count)
    with HilRun(node_params={'diagnostics_period_s': 0.2}, diagnostics=True,
                log_dir=tmp_path) as run:
        # The handshake's NaN samples are counted too: take the count before the storm.
        time.sleep(0.5)
        baseline = values(statuses(run.diagnostics, 'dynamics_node: input stream')[-1][1])
        assert baseline['accepted'] == '0'
        run.feed(profile, pace=None, outputs_after=reference.outputs_after)
        stamps, forces = run.received_forces()

        def final():
            found = [s for _, s in statuses(run.diagnostics, 'dynamics_node: input stream')]
            for status in reversed(found):
                if sum(int(values(status)[k]) for k in REJECTION_KINDS) - int(
                        baseline['non_finite']) == n_bad:
                    return status
            return None
        assert run.probe.wait_until(lambda: final() is not None, timeout_s=5.0), str((
            baseline, values(statuses(run.diagnostics, 'input stream')[-1][1]), counts))
        node_values = values(final())
        assert run.nodes['dynamics_node'].is_running()
    for kind in REJECTION_KINDS:
        node_count = int(node_values[kind]) - (
            int(baseline['non_finite']) if kind == 'non_finite' else 0)
        assert node_count == counts[kind], (kind, node_values, counts)
    assert node_values['gap'] == str(counts['gap'])
    assert node_values['state_faults'] == '0'
    assert np.all(np.isfinite(forces))
    np.testing.assert_array_equal(stamps, reference.stamps_ns)
    assert_forces_equal(forces, reference.forces_n)
