"""
Benchmark of the lossless chain against the previous release's path, in the same run.

The baseline is the package as of ``--baseline`` (a git commit, default the last one before
the flow-control work), extracted with ``git archive`` into a temporary folder and run from
there; the current build is the installed one. Both run the same bag and the same chains:

1. ``replay --rate 4`` -> ``dynamics_node`` -> ``record`` (the default force topics): forces
   recorded per axle, the loss each reports, and the largest difference from
   ``vt-dynamics process`` of the bag. The current build runs flow-controlled (keep-all on
   every hop); the baseline as it was (timed, keep-last: it had no other mode).
2. The current build flow-controlled at 16x requested, with record: the rate reached.
3. ``dynamics_node`` alone, replay at 12x: samples accepted of those sent (current:
   flow-controlled; baseline: timed).
4. Real time, source -> node -> monitor, 20 s: CPU of the node and of the monitor (% of one
   core), and the node's input-to-output latency (``bench_dynamics_node``) for each build, and
   for ``rclpy_relay.py`` in the node's place: a bare rclpy relay of the same messages with no
   model, the floor that rclpy and DDS set under the node's CPU and latency.

Writes its section of ``benchmarks/RESULTS.md`` (dated, machine described) and the summary
table of the README and of ``doc/performance.md`` (between the ``bench_lossless`` markers),
and prints both.

Usage::

    python benchmarks/bench_lossless.py [--length-km 10] [--baseline 4a8d2db]
"""

import argparse
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np
import psutil
from vt_dynamics.io.bags import read_forces, read_irregularity
from vt_dynamics.ros.domain import isolated_ros_env, use_localhost_discovery
from vt_dynamics.ros.processes import NodeProcess
from vt_dynamics.testing.bag_chain import ChainSpec, run_chain
from vt_dynamics.testing.probe import RosProbe

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_dynamics_node  # noqa: E402, I100, I202 (the latency probe, reused)
import results  # noqa: E402, I100 (benchmarks/results.py: where the figures are written)

REPOSITORY = Path(__file__).resolve().parents[1]
#: The bare rclpy relay: the rclpy/DDS floor under the node's traffic.
RELAY = Path(__file__).resolve().parent / 'rclpy_relay.py'
VT_DYNAMICS = str(Path(sys.executable).parent / 'vt-dynamics')
#: The last commit before loss accounting and flow control.
DEFAULT_BASELINE = '4a8d2db'
EXECUTABLE_MODULES = {
    'dynamics_node': 'vt_dynamics.nodes.dynamics_node',
    'force_monitor': 'vt_dynamics.nodes.force_monitor',
    'irregularity_source': 'vt_dynamics.nodes.irregularity_source',
    'vt-dynamics': 'vt_dynamics.cli.main',
}
# Runs a module of another source tree: the editable install's import hook is removed so the
# tree given first on sys.path is the one imported.
_BASELINE_CODE = (
    'import sys, runpy; '
    "sys.meta_path[:] = [f for f in sys.meta_path if '__editable__' not in repr(f)]; "
    'sys.path.insert(0, {tree!r}); sys.argv[0] = {module!r}; '
    'runpy.run_module({module!r}, run_name="__main__")')


def baseline_launcher(tree):
    """Return a chain ``launch`` that runs the executables of the source ``tree``."""
    def launch(executable, args, params, env, log_path):
        code = _BASELINE_CODE.format(tree=str(tree), module=EXECUTABLE_MODULES[executable])
        return NodeProcess(code=code, args=args, params=params, env=env,
                           log_path=log_path).start()
    return launch


def extract_baseline(commit, folder):
    """Extract ``commit`` of this repository into ``folder``; return the tree path."""
    folder.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(['git', '-C', str(REPOSITORY), 'archive', commit],
                             check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(folder)], input=archive, check=True)
    return folder


def forces_report(out_bag, reference):
    """(fewest forces recorded over the axles, max |difference| [N] on common stamps, exact?)."""
    ref_stamps, ref_forces = reference
    counts, differences, exact = [], [], True
    for axle in range(4):
        topic = f'/wheel_force/axle_{axle + 1}'
        stamps, forces = read_forces(out_bag, topics=(topic,))
        common, in_ref, in_run = np.intersect1d(ref_stamps, stamps, return_indices=True)
        counts.append(int(stamps.size))
        if common.size:
            differences.append(float(np.max(np.abs(ref_forces[in_ref, axle]
                                                   - forces[in_run, 0]))))
        exact = exact and np.array_equal(stamps, ref_stamps) and np.array_equal(
            forces[:, 0], ref_forces[:, axle])
    return min(counts), max(differences, default=float('nan')), bool(exact)


def cpu_percent(pids, duration_s):
    """CPU of each process over the next ``duration_s`` of wall time [% of one core]."""
    processes = [psutil.Process(pid) for pid in pids]
    before = [process.cpu_times() for process in processes]
    started = time.monotonic()
    time.sleep(duration_s)
    after = [process.cpu_times() for process in processes]
    wall_s = time.monotonic() - started
    return [100.0 * ((a.user - b.user) + (a.system - b.system)) / wall_s
            for a, b in zip(after, before)]


def cpu_at_real_time(env, launch, duration_s, history_options, log_dir):
    """Source (1x) -> node -> monitor for ``duration_s``; CPU % of node and monitor."""
    def start(executable, params, name):
        if launch is not None:
            return launch(executable, [], params, env, log_dir / f'{name}.log')
        return NodeProcess(executable, params=params, env=env,
                           log_path=log_dir / f'{name}.log').start()

    history = {'input_history': 'keep_all', 'output_history': 'keep_all'} \
        if history_options else {}
    node = start('dynamics_node', dict(history), 'cpu-node')
    monitor = start('force_monitor', {'speed_mps': 250.0 / 3.6}, 'cpu-monitor')
    try:
        node.wait_for_log('ready: ', timeout_s=60.0)
        monitor.wait_for_log('ready: ', timeout_s=60.0)
        source_params = {'length_m': 250.0 / 3.6 * (duration_s + 15.0), 'time_scale': 1.0,
                         'wait_for_subscribers': 1}
        if history_options:
            source_params['output_history'] = 'keep_all'
        source = start('irregularity_source', source_params, 'cpu-source')
        # Past the start (coverage, the monitor's first prediction), then measure.
        time.sleep(8.0)
        cpu = cpu_percent([node.pid, monitor.pid], duration_s)
        source.stop()
        return cpu
    finally:
        node.stop()
        monitor.stop()


def main(argv=None):
    """Run every scenario for both builds; print and write the results table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--length-km', type=float, default=10.0)
    parser.add_argument('--baseline', default=DEFAULT_BASELINE)
    parser.add_argument('--cpu-duration', type=float, default=20.0)
    args = parser.parse_args(argv)
    use_localhost_discovery()
    load_before = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory(prefix='vt_bench_lossless_') as folder:
        folder = Path(folder)
        tree = extract_baseline(args.baseline, (folder / 'baseline'))
        in_bag, ref_bag = folder / 'in', folder / 'reference'
        subprocess.run([VT_DYNAMICS, 'make-profile', str(in_bag), '--length-km',
                        repr(args.length_km), '--stamp-origin-s', '1000'], check=True,
                       capture_output=True)
        subprocess.run([VT_DYNAMICS, 'process', str(in_bag), str(ref_bag)], check=True,
                       capture_output=True)
        reference = read_forces(ref_bag)
        input_stamps = read_irregularity(in_bag)[0]
        n_samples = input_stamps.size
        bag_span_s = (int(input_stamps[-1]) - int(input_stamps[0])) * 1e-9
        builds = [('baseline ' + args.baseline, baseline_launcher(tree), False),
                  ('current', None, True)]
        scenarios = [('replay 4x + record', 4.0, True), ('replay 16x + record', 16.0, True),
                     ('node alone, replay 12x', 12.0, False)]
        run_index = 0
        for label, launch, current in builds:
            for scenario, rate, record in scenarios:
                if not current and rate == 16.0:
                    continue
                run_index += 1
                env = isolated_ros_env()
                probe = RosProbe(domain_id=int(env['ROS_DOMAIN_ID']))
                out_bag = folder / f'out{run_index}'
                log_dir = folder / f'logs{run_index}'
                log_dir.mkdir()
                try:
                    run = run_chain(probe, env, ChainSpec(
                        in_bag, out_bag, log_dir, rate, flow_control=current, record=record,
                        launch=launch, history_options=current))
                finally:
                    probe.close()
                accepted = int(run.node_values.get('accepted', 0))
                if record:
                    recorded, difference, exact = forces_report(out_bag, reference)
                    lost = (sum(run.record_lost.values()) if current
                            else 'not reported')
                else:
                    recorded, difference, exact, lost = '-', float('nan'), '-', '-'
                rows.append({
                    'build': label, 'scenario': scenario + (' (flow-controlled)'
                                                            if current else ' (timed)'),
                    'reached': run.reached_rate if current else rate,
                    'sustained': bag_span_s / run.chain_wall_s,
                    'accepted': f'{accepted} / {n_samples}',
                    'node_input_lost': run.node_values.get('input_lost', 'not reported'),
                    'recorded': f'{recorded} / {reference[0].size}' if record else '-',
                    'record_lost': lost, 'max_diff_n': difference, 'bit_exact': exact})
                print(rows[-1], flush=True)
        cpu_rows = []
        floor = ('floor: bare rclpy relay, no model (rclpy_relay.py)', relay_launcher(), True)
        for label, launch, current in builds + [floor]:
            env = isolated_ros_env()
            node_cpu, monitor_cpu = cpu_at_real_time(env, launch, args.cpu_duration, current,
                                                     folder)
            latency = run_latency(launch, folder, (
                bench_dynamics_node.relay_first_appearance if label.startswith('floor')
                else None))
            if label.startswith('floor'):
                monitor_cpu = float('nan')  # the same monitor, fed zeros: not a figure
            cpu_rows.append((label, node_cpu, monitor_cpu, latency))
            print(cpu_rows[-1], flush=True)
    text = results.record('bench_lossless',
                          'Lossless chain and real-time cost, against the pre-flow-control build',
                          ' '.join(['python', 'benchmarks/bench_lossless.py']
                                   + list(argv or sys.argv[1:])),
                          load_before, results_markdown(rows, cpu_rows, args))
    summary = readme_summary(rows, cpu_rows)
    results.write_block(results.README, 'bench_lossless', summary)
    results.write_block(results.PERFORMANCE_PAGE, 'bench_lossless', summary)
    print(summary)
    print(text)
    return 0


def run_latency(launch, folder, reference=None):
    """Node CPU and latency at real time from ``bench_dynamics_node`` for one build."""
    domain_id = int(isolated_ros_env()['ROS_DOMAIN_ID'])
    if launch is None:
        return bench_dynamics_node.run(15.0, domain_id)

    def start_node(env):
        return launch('dynamics_node', [], None, env, folder / 'latency-node.log')
    return bench_dynamics_node.run(
        15.0, domain_id, start_node=start_node,
        reference=reference or bench_dynamics_node.reference_first_appearance)


def relay_launcher():
    """Return a chain ``launch`` that runs ``rclpy_relay.py`` in place of the dynamics node."""
    def launch(executable, args, params, env, log_path):
        if executable == 'dynamics_node':
            return NodeProcess(str(Path(sys.executable)), [str(RELAY)], env=env,
                               log_path=log_path).start()
        return NodeProcess(executable, args, params=params, env=env, log_path=log_path).start()
    return launch


def results_markdown(rows, cpu_rows, args):
    """Return the results section: the chain table and the real-time table."""
    lines = [
        f'- bag: ORE low, {args.length_km:g} km, 0.25 m spacing, 250 km/h; baseline = commit '
        f'`{args.baseline}` run from `git archive` in the same run',
        '',
        "Sustained = bag span / (the replay's first publish to the last force recorded, or to "
        'the last sample accepted by the node alone), seen through 0.5 s diagnostics and bag '
        "flushes: a lower bound. Replay's rate = its own publishing pace (with flow control "
        'the DDS buffers let it run ahead of the consumers). Timed runs that lose data never '
        'settle: nan.',
        '',
        "| build | scenario | replay's rate [x real time] | sustained [x real time] | "
        'node accepted '
        '| node input_lost | forces recorded per axle | record lost | max diff to process '
        '[N] | bit-exact |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    for row in rows:
        lines.append(
            f"| {row['build']} | {row['scenario']} | {row['reached']:.2f} | "
            f"{row['sustained']:.2f} | {row['accepted']} | {row['node_input_lost']} | "
            f"{row['recorded']} | {row['record_lost']} | {row['max_diff_n']:.3g} | "
            f"{row['bit_exact']} |")
    lines += ['', 'Real time (source -> node -> monitor; latency: bench_dynamics_node, 15 s):',
              '', '| build | node CPU [% of a core] | monitor CPU [% of a core] | node CPU '
              '(latency run) | latency p50 / p99 / max [ms] | lost per axle |',
              '|---|---|---|---|---|---|']
    for label, node_cpu, monitor_cpu, latency in cpu_rows:
        lines.append(
            f'| {label} | {node_cpu:.1f} | {monitor_cpu:.1f} | '
            f"{latency['node_cpu_percent']:.1f} | {latency['latency_p50_ms']:.2f} / "
            f"{latency['latency_p99_ms']:.2f} / {latency['latency_max_ms']:.2f} | "
            f"{latency['missing_per_axle']} |")
    return '\n'.join(lines) + '\n'


def sustained(rate):
    """
    Return a sustained replay rate as the summary says it.

    A run whose last message never arrives has no sustained rate (NaN): a timed run that lost
    data, or a flow-controlled one the benchmark stopped waiting for.

    >>> sustained(3.961)
    '3.96x sustained'
    >>> sustained(float('nan'))
    'not settled'
    """
    return f'{rate:.2f}x sustained' if math.isfinite(rate) else 'not settled'


def readme_summary(rows, cpu_rows):
    """Return the README's summary table: baseline, current and the rclpy floor side by side."""
    def row(build_prefix, scenario_prefix):
        return next((r for r in rows if r['build'].startswith(build_prefix)
                     and r['scenario'].startswith(scenario_prefix)), None)

    def cpu(prefix):
        return next(c for c in cpu_rows if c[0].startswith(prefix))

    base4, cur4 = row('baseline', 'replay 4x'), row('current', 'replay 4x')
    cur16 = row('current', 'replay 16x')
    base12, cur12 = row('baseline', 'node alone'), row('current', 'node alone')
    base, cur, floor = cpu('baseline'), cpu('current'), cpu('floor')

    def latency(entry):
        values = entry[3]
        return (f"{values['latency_p50_ms']:.2f} / {values['latency_p99_ms']:.2f} / "
                f"{values['latency_max_ms']:.1f} ms")

    exact = 'equal to `process` bit for bit' if cur4['bit_exact'] else 'NOT equal to `process`'
    lines = [
        '| figure | baseline (timed, keep-last) | current (flow-controlled) | '
        'rclpy floor (relay, no model) | target |',
        '|---|---|---|---|---|',
        f"| replay 4x + record: forces recorded per axle | {base4['recorded']}, loss not "
        f"reported | {cur4['recorded']}, {cur4['record_lost']} lost, {exact} | | lossless at "
        '>= 4x |',
        f"| replay 4x + record: rate sustained end to end | - | {cur4['sustained']:.2f}x "
        f"(replay paced {cur4['reached']:.2f}x) | | >= 4x |",
        f"| replay 16x requested + record | - | {sustained(cur16['sustained'])} (replay "
        f"{cur16['reached']:.2f}x), {cur16['record_lost']} lost | | no loss at any rate, "
        'rate said |',
        f"| dynamics node alone, replay 12x | {base12['accepted']} accepted, "
        f"{sustained(base12['sustained'])} | {cur12['accepted']}, "
        f"{sustained(cur12['sustained'])} | | >= 12x |",
        f'| real time: dynamics node CPU (monitor on the batch topic) | {base[1]:.1f} % of a '
        f'core | {cur[1]:.1f} % | {floor[1]:.1f} % | < 15 % |',
        f'| real time: force monitor CPU | {base[2]:.1f} % | {cur[2]:.1f} % | | < 20 % |',
        '| real time: node CPU with a reader on all four per-axle topics | '
        f"{base[3]['node_cpu_percent']:.1f} % | {cur[3]['node_cpu_percent']:.1f} % | "
        f"{floor[3]['node_cpu_percent']:.1f} % | |",
        f'| real time: latency input -> output p50 / p99 / max | {latency(base)} | '
        f'{latency(cur)} | {latency(floor)} | p99 < 2 ms |',
        '',
        f'Written by `python benchmarks/bench_lossless.py` on {results.utc_stamp()}'
        ' (every row and the machine: `benchmarks/RESULTS.md`).',
    ]
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
