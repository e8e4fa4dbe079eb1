"""
Soak: a long real-time HIL run (default 30 minutes, ``VT_SOAK_S`` seconds): zero loss, flat memory.

And the flow-controlled chain source -> node -> monitor -> record at 10x real time
(``VT_SOAK_CHAIN_S`` seconds, default 180; the 30-minute run is ``benchmarks/bench_soak.py``).

Marked ``soak`` (excluded from ``make test``; ``make test-all`` or ``pytest -m soak`` runs it).
The RSS of each node is sampled every few seconds; after the warm-up its least-squares slope
must be small enough that the growth over the whole run stays under a few MiB.
"""

import os

import numpy as np
import pytest

from vt_dynamics.testing.hil import HilRun, HilTiming, ore_profile, reference_run, rss_slope
from vt_dynamics.testing.soak import run_soak, SoakConfig

pytestmark = pytest.mark.soak

SOAK_S = float(os.environ.get('VT_SOAK_S', '1800'))
#: RSS samples before this are the warm-up (imports, allocator pools, DDS histories) [s].
WARM_UP_S = min(120.0, 0.2 * SOAK_S)
#: Growth allowed over the measured part of the run, extrapolated from the slope [bytes].
MAX_GROWTH_BYTES = 4 * 2**20


def test_soak_real_time_zero_loss_flat_memory(tmp_path):
    profile = ore_profile(duration_s=SOAK_S, seed=9)
    reference = reference_run(profile)
    with HilRun(monitor=True, log_dir=tmp_path, timing=HilTiming(meter_period_s=5.0)) as run:
        run.feed(profile, pace=1.0)
        try:
            run.wait_for_outputs(reference.count, timeout_s=60.0)
        except TimeoutError:
            pass  # the report says what was lost
        report = run.report(reference)
        series = {name: np.array([(row[0], row[3]) for row in rows])
                  for name, rows in run.meter.series.items()}
    print('\n' + report.format_table())
    growth = {}
    for name in ('dynamics_node', 'force_monitor'):
        times, rss = series[name][:, 0], series[name][:, 1]
        np.savetxt(tmp_path / f'rss_{name}.csv', np.column_stack((times - times[0], rss)),
                   fmt='%.3f', delimiter=',', header='time_s,rss_bytes')
        slope = rss_slope(times, rss, WARM_UP_S)
        measured_s = times[-1] - times[0] - WARM_UP_S
        print(f'{name}: RSS {rss[-1] / 2**20:.1f} MiB, slope after {WARM_UP_S:g} s warm-up '
              f'{slope:.1f} B/s over {measured_s:.0f} s')
        # The trajectory shows whether growth is a warm-up that levels off or steady.
        marks_s = [t for t in (0, 30, 60, 120, 300, 600, 900, 1200, 1500, 1800)
                   if t <= times[-1] - times[0]]
        at = np.interp(marks_s, times - times[0], rss) / 2**20
        print(f'{name}: RSS [MiB] at ' + ', '.join(
            f'{t} s {value:.2f}' for t, value in zip(marks_s, at)))
        growth[name] = abs(slope) * measured_s
    print(f'RSS series: {tmp_path}/rss_*.csv')
    assert report.lost == 0, report.format_table()
    assert all(value < MAX_GROWTH_BYTES for value in growth.values()), growth


#: Wall time of the flow-controlled chain soak [s] (issue 22: 1800 s at 10x in the benchmark).
CHAIN_SOAK_S = float(os.environ.get('VT_SOAK_CHAIN_S', '180'))


def test_soak_flow_controlled_chain_at_ten_times_real_time(ros_env, tmp_path):
    """Source -> node -> monitor -> record, keep-all: no loss, RMS at sigma_Q, flat RSS."""
    config = SoakConfig(wall_s=CHAIN_SOAK_S, time_scale=10.0, log_dir=tmp_path,
                        out_bag=tmp_path / 'bag', meter_period_s=2.0,
                        warm_up_s=min(60.0, CHAIN_SOAK_S / 3))  # issue 22: the first minute
    result = run_soak(ros_env, config)
    growth = result.rss_growth(config.warm_up_s)
    print(f'\n{result.simulated_s:.0f} s simulated in {result.wall_s:.0f} s '
          f'({result.reached_rate:.2f}x); losses {result.losses()}; RMS / sigma_Q '
          f'{result.rms_ratios()}; RSS growth {growth}')
    assert all(value == 0 for value in result.losses().values()), result.losses()
    assert all(abs(ratio - 1.0) < 0.01 for ratio in result.rms_ratios()), result.rms_ratios()
    assert all(value < 0.05 for value in growth.values()), growth
