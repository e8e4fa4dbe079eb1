"""
The regression guard: this checkout against baseline commits, in the same run (not a test).

Every build (this checkout and each ``--base`` commit, extracted with ``git archive``) is run
from its own source tree on the same bag, in alternated rounds so that a shared machine's load
falls on all of them alike; the table gives medians and the ratio of each baseline to this
checkout (ratios, not absolute times: those drift on shared machines). Figures:

1. ``process``: ``vt-dynamics process BAG OUT`` end to end, wall time and CPU [s] (each build
   writes what it writes: older ones fewer topics; the topics column says how many); and the
   many-bag path's per-bag CPU with ``--summary-only`` (builds that have it), against which
   the baselines' whole ``process`` CPU is set in the printed ratios.
2. Engine: CPU per input sample of the default offline path [us], and of the live call
   (``push_sample``, one sample at a time) [us].
3. Bag writer: messages written per CPU second.
4. Node CPU at real time (250 km/h, 0.25 m samples): the build's ``dynamics_node`` between this
   checkout's ``irregularity_source`` and ``force_monitor`` (on its default batch topics), %
   of one core over ``--node-duration`` s; and ``rclpy_relay.py`` in the node's place, the floor
   rclpy and DDS set for the same traffic.

A figure of this checkout more than ``--worse`` (default 1.3) times worse than a baseline's is
flagged ``WORSE``: say so in the commit message and the README. ``--fail`` makes that exit 1.
Writes its section of ``benchmarks/RESULTS.md`` and the ``bench_compare`` block of the README and
of ``doc/performance.md``.

Usage::

    python benchmarks/bench_compare.py --base c9b4cb8 --base 4a8d2db [--rounds 3]
        [--length-km 20] [--speed-kmh 300] [--node-duration 15] [--no-node]
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_lossless  # noqa: E402, I100 (git archive extraction, launching another tree)
import results  # noqa: E402, I100 (benchmarks/results.py: where the figures are written)

from vt_dynamics.io.bags import BagWriter, write_irregularity  # noqa: E402, I100
from vt_dynamics.model.irregularity import synthesise_ore_profile  # noqa: E402
from vt_dynamics.ros.domain import isolated_ros_env, use_localhost_discovery  # noqa: E402
from vt_dynamics.ros.processes import NodeProcess  # noqa: E402

REPOSITORY = bench_lossless.REPOSITORY
DRIVER = Path(__file__).resolve().parent / 'compare_driver.py'
HEAD = 'this checkout'
#: The release before the one-engine-path work, and the one before lossless flow control and
#: substeps (the reference of issue 19's offline targets).
DEFAULT_BASES = ('c9b4cb8', '4a8d2db')
#: Real-time pace of the node figure.
NODE_SPEED_MPS = 250.0 / 3.6


def make_bag(folder, length_km, speed_kmh):
    """Write an ORE low profile at 0.25 m, stamped at constant speed, as an mcap bag."""
    profile = synthesise_ore_profile(length_km * 1000.0 + 50.0, seed=1)
    chainage, z_m = profile.sample_uniform(0.25, length_km * 1000.0)
    stamps = 1_000_000_000_000 + np.round(chainage / (speed_kmh / 3.6) * 1e9).astype(np.int64)
    bag = folder / 'input'
    with BagWriter(bag) as writer:
        write_irregularity(writer, stamps, chainage, z_m)
    return bag, int(stamps.size)


def run_driver(tree, measure, bag):
    """One ``compare_driver.py`` measurement of the build in ``tree``; its JSON result."""
    completed = subprocess.run([sys.executable, str(DRIVER), str(tree), measure, str(bag)],
                               capture_output=True, text=True, check=False)
    if completed.returncode:
        raise RuntimeError(f'{measure} of {tree} failed: {completed.stderr.strip()[-400:]}')
    return json.loads(completed.stdout.strip().splitlines()[-1])


def run_process(tree, bag, folder):
    """``vt-dynamics process BAG OUT`` of the build in ``tree``: (wall [s], CPU [s], bag bytes)."""
    out = folder / f'out-{time.monotonic_ns()}'
    code = bench_lossless._BASELINE_CODE.format(tree=str(tree), module='vt_dynamics.cli.main')
    started = time.perf_counter()
    child = subprocess.Popen([sys.executable, '-c', code, 'process', str(bag), str(out)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall_s = time.perf_counter() - started
    if os.waitstatus_to_exitcode(status):
        raise RuntimeError(f'process of {tree} failed: {child.stderr.read().decode()[-400:]}')
    size = sum(path.stat().st_size for path in out.rglob('*') if path.is_file())
    subprocess.run(['rm', '-rf', str(out)], check=True)
    return wall_s, usage.ru_utime + usage.ru_stime, size


def node_cpu(tree, duration_s, log_dir):
    """CPU % of one core of the build's node (or the relay: ``tree`` None) at real time."""
    env = isolated_ros_env()
    if tree is None:
        node = NodeProcess(sys.executable, [str(bench_lossless.RELAY)], env=env,
                           log_path=log_dir / 'relay.log').start()
    else:
        node = bench_lossless.baseline_launcher(tree)('dynamics_node', [], {}, env,
                                                      log_dir / 'node.log')
    monitor = NodeProcess('force_monitor', params={'speed_mps': NODE_SPEED_MPS}, env=env,
                          log_path=log_dir / 'monitor.log').start()
    source = None
    try:
        node.wait_for_log('ready: ', timeout_s=60.0)
        monitor.wait_for_log('ready: ', timeout_s=60.0)
        source = NodeProcess('irregularity_source', params={
            'length_m': NODE_SPEED_MPS * (duration_s + 15.0), 'time_scale': 1.0,
            'wait_for_subscribers': 1}, env=env, log_path=log_dir / 'source.log').start()
        time.sleep(8.0)  # past the start: coverage, the monitor's first prediction
        return bench_lossless.cpu_percent([node.pid, monitor.pid], duration_s)
    finally:
        for process in (source, node, monitor):
            if process is not None:
                process.stop()


def measure_round(builds, bag, folder, args):
    """One round over every build: its figures by name."""
    figures = {}
    for name, tree in builds.items():
        engine = run_driver(tree, 'engine', bag)
        writer = run_driver(tree, 'writer', bag)
        summary = run_driver(tree, 'summary', bag)
        wall_s, cpu_s, size = run_process(tree, bag, folder)
        entry = {'process_wall_s': wall_s, 'process_cpu_s': cpu_s,
                 'engine_us_per_sample': engine['engine_us_per_sample'],
                 'live_us_per_sample': engine['live_us_per_sample'],
                 'writer_messages_per_s': writer['messages_per_s'],
                 'topics': writer['topics'], 'bag_mb': size / 1e6, **summary}
        if args.node:
            entry['node_cpu_percent'], entry['monitor_cpu_percent'] = node_cpu(
                tree, args.node_duration, folder)
        figures[name] = entry
        print(f'  {name}: ' + ', '.join(f'{key} {value:.4g}' for key, value in entry.items()),
              flush=True)
    if args.node:
        figures['rclpy relay (floor)'] = dict(zip(
            ('node_cpu_percent', 'monitor_cpu_percent'),
            node_cpu(None, args.node_duration, folder)))
    return figures


#: (key, label, higher is better)
ROWS = (
    ('process_wall_s', 'process, wall [s]', False),
    ('process_cpu_s', 'process, CPU [s]', False),
    ('summary_cpu_s', 'summary-only per bag, CPU [s]', False),
    ('engine_us_per_sample', 'engine, offline [us/sample]', False),
    ('live_us_per_sample', 'engine, live call [us/sample]', False),
    ('writer_messages_per_s', 'bag writer [messages/CPU s]', True),
    ('topics', 'topics written', True),
    ('bag_mb', 'output bag [MB]', True),
    ('node_cpu_percent', 'node at real time [% core]', False),
    ('monitor_cpu_percent', 'monitor (batch topics) [% core]', False),
)


INFORMATIONAL = ('topics', 'bag_mb', 'monitor_cpu_percent')


def table(medians, names, worse):
    """Return the comparison as Markdown lines, and the figures flagged worse than ``worse``."""
    head = medians[HEAD]
    header = ['figure', HEAD] + [name for name in names if name != HEAD]
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    flagged = []
    for key, label, higher_better in ROWS:
        if key not in head:
            continue
        cells = [label, f'{head[key]:.4g}']
        for name in header[2:]:
            value = medians.get(name, {}).get(key)
            if value is None:
                cells.append('-')
                continue
            # "x faster/better": > 1 when this checkout is better than that build.
            gain = value / head[key] if not higher_better else head[key] / value
            # Informational rows: sizes, the floor, and the monitor (this checkout's monitor
            # in every run: it differs only by what each build's node publishes for it).
            if key in INFORMATIONAL or name.startswith('rclpy'):
                cells.append(f'{value:.4g}')
                continue
            cells.append(f'{value:.4g} ({gain:.2f}x)')
            if gain < 1.0 / worse:
                flagged.append(f'WORSE: {label}: {head[key]:.4g} here, {value:.4g} in {name} '
                               f'({1.0 / gain:.2f}x worse)')
        lines.append('| ' + ' | '.join(cells) + ' |')
    if 'summary_cpu_s' in head:
        lines.append('')
        for name in header[2:]:
            base_cpu = medians.get(name, {}).get('process_cpu_s')
            if base_cpu:
                lines.append(f'summary-only per bag here ({head["summary_cpu_s"]:.3g} s CPU) '
                             f"against {name}'s whole process ({base_cpu:.3g} s CPU): "
                             f'{base_cpu / head["summary_cpu_s"]:.2f}x faster')
    return lines, flagged


def main(argv=None):
    """Extract the baselines, alternate the rounds, print and record the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--base', action='append',
                        help='baseline commit (repeatable; default: ' + ' '.join(DEFAULT_BASES)
                        + ')')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--length-km', type=float, default=20.0)
    parser.add_argument('--speed-kmh', type=float, default=300.0)
    parser.add_argument('--node-duration', type=float, default=15.0)
    parser.add_argument('--no-node', dest='node', action='store_false',
                        help='skip the live node figure (offline figures only)')
    parser.add_argument('--worse', type=float, default=1.3)
    parser.add_argument('--fail', action='store_true', help='exit 1 if a figure is WORSE')
    args = parser.parse_args(argv)
    args.base = args.base or list(DEFAULT_BASES)
    load_before = os.getloadavg()[0]
    use_localhost_discovery()
    with tempfile.TemporaryDirectory(prefix='bench-compare-') as tmp:
        folder = Path(tmp)
        builds = {HEAD: REPOSITORY}
        for commit in args.base:
            revision = subprocess.run(['git', '-C', str(REPOSITORY), 'rev-parse', '--short',
                                       commit], check=True, capture_output=True,
                                      text=True).stdout.strip()
            builds[revision] = bench_lossless.extract_baseline(commit, folder / revision)
        bag, samples = make_bag(folder, args.length_km, args.speed_kmh)
        print(f'bag: {args.length_km:g} km of ORE low at {args.speed_kmh:g} km/h, {samples} '
              f'samples at 0.25 m; {args.rounds} alternated rounds; load average '
              f'{os.getloadavg()[0]:.2f}', flush=True)
        rounds = []
        for index in range(args.rounds):
            print(f'round {index + 1}:', flush=True)
            rounds.append(measure_round(builds, bag, folder, args))
    names = list(rounds[0])
    medians = {name: {key: statistics.median(r[name][key] for r in rounds)
                      for key in rounds[0][name]} for name in names}
    lines, flagged = table(medians, names, args.worse)
    print('\nmedians (in brackets: how many times better this checkout is)')
    print('\n'.join(lines))
    for line in flagged:
        print(line)
    print(f'load average after the run {os.getloadavg()[0]:.2f}')
    written = (f'Written by `python benchmarks/bench_compare.py {" ".join(sys.argv[1:])}`'.rstrip()
               + f' on {results.utc_stamp()}, {args.rounds} alternated rounds, load average '
               f'{load_before:.2f} before (every figure: `benchmarks/RESULTS.md`).')
    summary = '\n'.join(lines + [''] + flagged + ([''] if flagged else []) + [written])
    results.write_block(results.README, 'bench_compare', summary)
    results.write_block(results.PERFORMANCE_PAGE, 'bench_compare', summary)
    return 1 if flagged and args.fail else 0


if __name__ == '__main__':
    sys.exit(results.run_and_record(
        'bench_compare', 'Regression guard: this checkout against baseline commits, same run',
        main, body=lambda lines: '\n'.join(lines)))
