"""
Soak: the flow-controlled chain source -> dynamics_node -> force_monitor -> record, for long.

Requested pace ``--time-scale`` (default 10x real time) for ``--wall-s`` (default 1800 s, i.e.
5 h of simulated running if the chain sustains the pace; flow control makes the source wait for
the slowest reader, so the rate reached is measured, not assumed). Reports the simulated time
covered, every loss count, the run RMS of dQ over the monitor's prediction sigma_Q per axle,
and per process the RSS after the warm-up (first minute) and at the end, its growth and its
CPU. Writes its section of ``benchmarks/RESULTS.md`` with ``--write``.

Usage::

    nice -n 5 python benchmarks/bench_soak.py [--wall-s 1800] [--time-scale 10] [--write]
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile

from vt_dynamics.ros.domain import allocate_domain_id, isolated_ros_env
from vt_dynamics.testing.soak import run_soak, SoakConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
import results  # noqa: E402, I100 (benchmarks/results.py: where the figures are written)

#: Growth allowed after the first minute (issue 22) [1].
MAX_GROWTH = 0.05
#: Allowed |RMS / sigma_Q - 1| over the run (issue 22) [1].
MAX_RMS_ERROR = 0.01


def format_result(result, warm_up_s):
    """Return the markdown body of a soak: the figures and whether each target is met."""
    growth = result.rss_growth(warm_up_s)
    ratios = result.rms_ratios()
    losses = result.losses()
    lines = [f'- wall time {result.wall_s:.0f} s, simulated {result.simulated_s:.0f} s '
             f'({result.simulated_s / 3600:.2f} h): {result.reached_rate:.2f}x real time '
             'reached (flow-controlled, every hop keep-all)',
             '- losses: ' + ', '.join(f'{name} {value}' for name, value in losses.items()),
             '- run RMS / predicted sigma_Q per axle: ' + ', '.join(
                 f'{ratio:.4f}' for ratio in ratios),
             '', '| process | RSS after warm-up [MiB] | RSS max after it [MiB] | growth | '
             'CPU [s] | CPU [% of a core] |', '| --- | --- | --- | --- | --- | --- |']
    for name, rows in result.rss.items():
        start = rows[0][0]
        after = [rss for t_s, rss in rows if t_s - start >= warm_up_s] or [float('nan')]
        cpu_s = result.cpu_s.get(name, float('nan'))
        lines.append(f'| {name} | {after[0] / 2**20:.1f} | {max(after) / 2**20:.1f} | '
                     f'{100 * growth.get(name, float("nan")):.2f} % | {cpu_s:.0f} | '
                     f'{100 * cpu_s / result.wall_s:.0f} |')
    verdicts = {
        f'rate >= {10:g}x': result.reached_rate >= 10.0,
        'no loss': all(value == 0 for value in losses.values()),
        f'RSS growth < {100 * MAX_GROWTH:g} %': all(value < MAX_GROWTH
                                                    for value in growth.values()),
        f'RMS within {100 * MAX_RMS_ERROR:g} % of sigma_Q': all(
            abs(ratio - 1.0) < MAX_RMS_ERROR for ratio in ratios),
    }
    lines += ['', '- targets: ' + ', '.join(f'{name}: {"met" if ok else "NOT met"}'
                                            for name, ok in verdicts.items())]
    return '\n'.join(lines)


def main():
    """Run the soak and print (and with --write record) its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--wall-s', type=float, default=1800.0)
    parser.add_argument('--time-scale', type=float, default=10.0)
    parser.add_argument('--warm-up-s', type=float, default=60.0)
    parser.add_argument('--domain', type=int, default=None)
    parser.add_argument('--keep', default=None, help='folder for the logs and the bag')
    parser.add_argument('--write', action='store_true', help='write RESULTS.md')
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    folder = Path(args.keep or tempfile.mkdtemp(prefix='vt_soak_'))
    folder.mkdir(parents=True, exist_ok=True)
    env = isolated_ros_env(args.domain if args.domain is not None else allocate_domain_id())
    config = SoakConfig(wall_s=args.wall_s, time_scale=args.time_scale, log_dir=folder,
                        out_bag=folder / 'bag', meter_period_s=10.0, warm_up_s=args.warm_up_s)
    result = run_soak(env, config)
    body = format_result(result, args.warm_up_s)
    print(body)
    print(f'logs and bag: {folder}')
    if args.write:
        results.record('bench_soak', 'Soak: flow-controlled source -> node -> monitor -> record',
                       f'nice -n 5 python benchmarks/bench_soak.py --wall-s {args.wall_s:g} '
                       f'--time-scale {args.time_scale:g} --write', load_before, body)
    return 0


if __name__ == '__main__':
    sys.exit(main())
