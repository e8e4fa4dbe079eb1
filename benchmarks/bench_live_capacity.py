"""
How many vehicles one machine runs live: K complete chains at real time, K = 1, 2, 3, ...

Each chain is ``irregularity_source`` -> ``dynamics_node`` -> ``force_monitor`` in its own
namespace (``/vehicle_<i>``, started from :func:`vt_dynamics.ros.launch_plan.chain_plan` with the
package's config files, as ``test_namespaces`` does), every node a process of its own, all on
one fresh ROS domain per run. The sources run at real time (``time_scale`` 1, 250 km/h, ORE
low). The sources start once every monitor has its first prediction (sigma_Q and the best
damping, at the speed given to it), so that start-up work is behind the window whatever K;
after ``--warmup`` seconds more the run is measured for ``--duration`` seconds. It is done
twice: at the default output (``publish_decimation`` 1: every 1 kHz step published) and with
``publish_decimation`` 10.

A run *passes* when, from the nodes' and monitors' own counters on ``/diagnostics``:

- nothing is lost: the node's ``input_lost`` and ``malformed_inputs``, each monitor's stream
  ``input_lost``, ``lost_samples`` and ``gaps`` are 0, and once the sources have ended every
  node has accepted every sample its source published and every monitor has received
  4 x its node's ``published_steps`` (within ``--settle`` seconds);
- it keeps real time: over the measured window, each node's accepted samples times the
  sample period (spacing / speed) and each monitor's received steps times the output period
  are at least ``--min-rtf`` (0.98) of the wall time that passed (real-time factor, RTF).

K grows until a run fails or ``--max-chains`` is reached; the largest passing K is reported
per mode, with the CPU of each process (% of one core, mean over the chains) and in total.
Every process the benchmark starts is stopped on exit, Ctrl-C and SIGTERM included (and
dies with it if it is killed: the processes' parent-death signal).

Writes its section of ``benchmarks/RESULTS.md``, the block ``bench_live_capacity`` of
``doc/performance.md`` (the table) and the README's (:func:`readme_summary`: its verdicts).

Usage::

    python benchmarks/bench_live_capacity.py [--max-chains 8] [--duration 20] [--warmup 8]
"""

import argparse
import math
import os
from pathlib import Path
import signal
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
import psutil
from vt_dynamics import contract
from vt_dynamics.ros.domain import isolated_ros_env, MATCH_SETTLE_S, use_localhost_discovery
from vt_dynamics.ros.launch_plan import chain_plan
from vt_dynamics.ros.processes import kill_all, NodeProcess
from vt_dynamics.testing.probe import RosProbe
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import results  # noqa: E402, I100 (benchmarks/results.py: where the figures are written)

REPOSITORY = Path(__file__).resolve().parents[1]
CONFIG = REPOSITORY / 'config'
SPEED_MPS = 250.0 / 3.6
SPACING_M = 0.25
#: The dynamics node's step rate [Hz] (its config default).
STEP_RATE_HZ = 1000.0


def _statuses(collector, since_ns=None, until_ns=None):
    """Return {status name: [(receive ns, {key: value})]} from a /diagnostics collector."""
    series = {}
    for sample in collector.samples():
        if since_ns is not None and sample.receive_ns < since_ns:
            continue
        if until_ns is not None and sample.receive_ns > until_ns:
            continue
        for status in sample.message.status:
            series.setdefault(status.name, []).append(
                (sample.receive_ns, {pair.key: pair.value for pair in status.values}))
    return series


def _latest(collector):
    return {name: entries[-1][1] for name, entries in _statuses(collector).items()}


def _int(values, key):
    try:
        return int(float(values.get(key, 'nan')))
    except ValueError:
        return 0


def _terminate(signum, frame):
    raise KeyboardInterrupt


def catch_signals():
    """Turn SIGINT and SIGTERM into KeyboardInterrupt, so every started process is stopped."""
    signal.signal(signal.SIGINT, _terminate)
    signal.signal(signal.SIGTERM, _terminate)


class Chains:
    """K chains on one domain: start, measure, stop (every process, whatever happens)."""

    def __init__(self, count, decimation, length_m, folder):
        self.count, self.decimation, self.folder = count, decimation, Path(folder)
        self.env = isolated_ros_env()
        self.probe = RosProbe(domain_id=int(self.env['ROS_DOMAIN_ID']))
        # rclpy's init takes SIGINT over (it shuts its contexts down instead of raising):
        # Ctrl-C must reach this script's clean-up.
        catch_signals()
        self.diagnostics = self.probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray,
                                              1000)
        self.namespaces = [f'/vehicle_{index + 1}' for index in range(count)]
        self.plans, self.processes = {}, {}
        for index, namespace in enumerate(self.namespaces):
            vehicle_file = self.folder / f'{namespace[1:]}.yaml'
            vehicle_file.write_text(yaml.safe_dump({
                '/**/irregularity_source': {'ros__parameters': {
                    'speed_mps': SPEED_MPS, 'length_m': float(length_m), 'seed': index,
                    'spacing_m': SPACING_M, 'time_scale': 1.0, 'wait_for_subscribers': 1}},
                '/**/dynamics_node': {'ros__parameters': {
                    'publish_decimation': int(decimation)}},
                # The speed given, so the monitor predicts before the source starts.
                '/**/force_monitor': {'ros__parameters': {'speed_mps': SPEED_MPS}}}),
                encoding='utf-8')
            self.plans[namespace] = chain_plan(namespace, params_files=[vehicle_file],
                                               config_dir=CONFIG)

    def _start(self, namespace, node):
        process = NodeProcess(node.executable, node.ros_arguments(), env=self.env,
                              log_path=self.folder / f'{namespace[1:]}_{node.executable}.log')
        self.processes[(namespace, node.executable)] = process.start()
        return process

    def start(self, timeout_s):
        """Start monitors and nodes, then (all monitors matched) the sources."""
        for namespace, plan in self.plans.items():
            for node in plan[:0:-1]:
                self._start(namespace, node)

        def matched():
            latest = _latest(self.diagnostics)
            return all(latest.get(f'{namespace[1:]}/force_monitor: stream', {}).get(
                contract.MATCHED_TOPICS) not in (None, '0') for namespace in self.namespaces)
        if not self.probe.wait_until(matched, timeout_s=timeout_s):
            raise TimeoutError(f'the monitors did not match their nodes within {timeout_s} s')
        # The monitors' first predictions (sigma_Q, then the best damping: scipy, seconds of
        # CPU each) before any data flows, however many chains share the cores.
        if not self.probe.wait_until(self.predictions_ready, timeout_s=timeout_s):
            raise TimeoutError(f'the monitors had no prediction within {timeout_s} s')
        time.sleep(MATCH_SETTLE_S)
        for namespace, plan in self.plans.items():
            self._start(namespace, plan[0])

    def cpu_seconds(self):
        """Return {(namespace, executable): user + system CPU time [s]} of every process."""
        times = {}
        for key, process in self.processes.items():
            try:
                cpu = psutil.Process(process.pid).cpu_times()
                times[key] = cpu.user + cpu.system
            except psutil.Error:
                times[key] = math.nan
        return times

    def predictions_ready(self):
        """Return whether every monitor reports its predicted sigma_Q and best damping."""
        latest = _latest(self.diagnostics)
        for namespace in self.namespaces:
            axle = latest.get(f'{namespace[1:]}/force_monitor: axle 4', {})
            try:
                ready = all(math.isfinite(float(axle[key])) for key in (
                    contract.PREDICTED_SIGMA, 'best_primary_damping_ratio'))
            except (KeyError, ValueError):
                ready = False
            if not ready:
                return False
        return True

    def sources_done(self):
        """Return whether every source logged the end of its profile."""
        return all('end of profile' in self.processes[(namespace, 'irregularity_source')]
                   .log_text() for namespace in self.namespaces)

    def published(self, namespace):
        """Return how many samples the source says it sent (None before it ended)."""
        text = self.processes[(namespace, 'irregularity_source')].log_text()
        marker = text.rfind('end of profile: published ')
        if marker < 0:
            return None
        return int(text[marker:].split()[4])

    def close(self):
        """Stop every process, then the probe."""
        for process in self.processes.values():
            process.stop(timeout_s=3.0)
        self.probe.close()


def _rtf(entries, key, period_s, divisor=1):
    """Real-time factor over a window: counter increase x period / wall time passed."""
    if len(entries) < 2:
        return math.nan
    (t0, first), (t1, last) = entries[0], entries[-1]
    wall_s = (t1 - t0) * 1e-9
    return (_int(last, key) - _int(first, key)) / divisor * period_s / wall_s if wall_s else \
        math.nan


def measure(chains, args):
    """Run the chains, measure the window, wait for the end; return the run's figures."""
    chains.start(args.start_timeout)
    time.sleep(args.warmup)
    begin_ns, cpu_before = time.monotonic_ns(), chains.cpu_seconds()
    time.sleep(args.duration)
    end_ns, cpu_after = time.monotonic_ns(), chains.cpu_seconds()
    wall_s = (end_ns - begin_ns) * 1e-9
    window = _statuses(chains.diagnostics, begin_ns, end_ns)
    sample_period_s = SPACING_M / SPEED_MPS
    output_period_s = chains.decimation / STEP_RATE_HZ
    rtf = []
    for namespace in chains.namespaces:
        node = window.get(f'{namespace[1:]}/dynamics_node{contract.NODE_STATUS_SUFFIX}', [])
        stream = window.get(f'{namespace[1:]}/force_monitor: stream', [])
        rtf.append((_rtf(node, contract.ACCEPTED, sample_period_s),
                    f'{namespace[1:]}/dynamics_node'))
        rtf.append((_rtf(stream, contract.RECEIVED, output_period_s, divisor=4),
                    f'{namespace[1:]}/force_monitor'))

    # The end: every sample through, counted by the chain itself.
    deadline = time.monotonic() + args.settle + args.warmup + args.duration
    while not chains.sources_done() and time.monotonic() < deadline:
        time.sleep(0.5)
    ended = chains.sources_done()

    def settled():
        latest = _latest(chains.diagnostics)
        for namespace in chains.namespaces:
            node = latest.get(f'{namespace[1:]}/dynamics_node{contract.NODE_STATUS_SUFFIX}', {})
            stream = latest.get(f'{namespace[1:]}/force_monitor: stream', {})
            if _int(node, contract.ACCEPTED) != chains.published(namespace) or \
                    _int(stream, contract.RECEIVED) != 4 * _int(node, contract.PUBLISHED_STEPS):
                return False
        return True
    complete = ended and chains.probe.wait_until(settled, timeout_s=args.settle)
    latest = _latest(chains.diagnostics)
    lost = 0
    for namespace in chains.namespaces:
        node = latest.get(f'{namespace[1:]}/dynamics_node{contract.NODE_STATUS_SUFFIX}', {})
        stream = latest.get(f'{namespace[1:]}/force_monitor: stream', {})
        lost += _int(node, contract.INPUT_LOST) + _int(node, contract.MALFORMED_INPUTS)
        lost += sum(_int(stream, key) for key in (contract.INPUT_LOST, 'lost_samples', 'gaps'))
    cpu = {}
    for (namespace, executable), after in cpu_after.items():
        cpu.setdefault(executable, []).append(
            100.0 * (after - cpu_before.get((namespace, executable), math.nan)) / wall_s)
    values = [value for value, _ in rtf]
    min_rtf = min(values) if values and not any(math.isnan(v) for v in values) else math.nan
    slowest = min(rtf)[1] if not math.isnan(min_rtf) else 'no rate measured'
    passed = lost == 0 and complete and min_rtf >= args.min_rtf
    return {'chains': chains.count, 'decimation': chains.decimation, 'lost': lost,
            'complete': complete, 'min_rtf': min_rtf, 'slowest': slowest,
            'cpu': {name: sum(values) / len(values) for name, values in cpu.items()},
            'cpu_total': sum(sum(values) for values in cpu.values()), 'passed': passed}


def run_once(count, decimation, args, folder):
    """Start ``count`` chains at ``decimation``, measure, stop them; return the figures."""
    length_m = SPEED_MPS * (args.warmup + args.duration + 3.0)
    run_folder = Path(folder) / f'k{count}_d{decimation}'
    run_folder.mkdir(parents=True)
    chains = Chains(count, decimation, length_m, run_folder)
    try:
        return measure(chains, args)
    except TimeoutError as exc:
        return {'chains': count, 'decimation': decimation, 'lost': math.nan,
                'complete': False, 'min_rtf': math.nan, 'cpu': {}, 'cpu_total': math.nan,
                'passed': False, 'error': str(exc)}
    finally:
        chains.close()


def _row(result):
    cpu = result['cpu']
    per = ' / '.join(f'{cpu.get(name, math.nan):.1f}' for name in
                     ('irregularity_source', 'dynamics_node', 'force_monitor'))
    notes = [] if result['complete'] else ['not all data through']
    if 'slowest' in result:
        notes.append(f"slowest: {result['slowest']}")
    note = result.get('error') or '; '.join(notes)
    return (f"| {result['chains']} | {result['decimation']} | {result['lost']} | "
            f"{result['min_rtf']:.3f} | {per} | {result['cpu_total']:.0f} | "
            f"{'yes' if result['passed'] else 'no'} | {note} |")


def table(rows, args):
    """Return the Markdown table of every run and the largest passing K per mode."""
    lines = ['| chains K | publish_decimation | lost (node + monitor counters) | '
             'min real-time factor | CPU source / node / monitor [% of a core, per process] '
             '| CPU total [%] | pass | note |', '|---|---|---|---|---|---|---|---|']
    lines += [_row(result) for result in rows]
    lines.append('')
    for decimation in sorted({result['decimation'] for result in rows}):
        runs = [result for result in rows if result['decimation'] == decimation]
        passing = [result['chains'] for result in runs if result['passed']]
        stopped = runs and runs[-1]['passed'] and runs[-1]['chains'] == args.max_chains
        best = max(passing) if passing else 0
        lines.append(f'- publish_decimation {decimation}: largest K at real time with zero '
                     f'loss = **{best}**' + (f' (the limit --max-chains {args.max_chains} was '
                                             'reached: at least that)' if stopped else ''))
    lines.append(f'- {os.cpu_count()} cores; 250 km/h, ORE low, {args.duration:g} s measured '
                 f'after {args.warmup:g} s; pass: zero loss and real-time factor >= '
                 f'{args.min_rtf:g}')
    command = ' '.join(['python', 'benchmarks/bench_live_capacity.py'] + list(args.argv))
    lines.append(f'- written by `{command}` on {results.utc_stamp()}, load average before '
                 f'{args.load_before:.2f} (every run: `benchmarks/RESULTS.md`)')
    return '\n'.join(lines)


def main(argv=None):
    """Grow K in each mode until a run fails; print and record the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--max-chains', type=int, default=8, help='largest K tried (8)')
    parser.add_argument('--duration', type=float, default=20.0, help='measured window [s]')
    parser.add_argument('--warmup', type=float, default=8.0, help='before the window [s]')
    parser.add_argument('--settle', type=float, default=20.0,
                        help='wait for the last data after the sources end [s]')
    parser.add_argument('--start-timeout', type=float, default=120.0,
                        help='for the nodes to start and match [s]')
    parser.add_argument('--min-rtf', type=float, default=0.98,
                        help='real-time factor a run must keep (0.98)')
    parser.add_argument('--decimations', default='1,10',
                        help='publish_decimation of each mode, comma-separated (1,10)')
    args = parser.parse_args(argv)
    try:
        decimations = [int(text) for text in args.decimations.split(',')]
    except ValueError:
        decimations = []
    if args.max_chains < 1 or args.duration <= 0.0 or args.warmup < 0.0 or not decimations \
            or min(decimations) < 1:
        print('error: --max-chains must be >= 1, --duration > 0, --warmup >= 0 and '
              '--decimations integers >= 1', file=sys.stderr)
        return 1
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.load_before = os.getloadavg()[0]
    use_localhost_discovery()
    rows = []
    with tempfile.TemporaryDirectory(prefix='vt_live_capacity_') as folder:
        for decimation in decimations:
            for count in range(1, args.max_chains + 1):
                result = run_once(count, decimation, args, folder)
                rows.append(result)
                print(_row(result), flush=True)
                if not result['passed']:
                    break
    text = table(rows, args)
    print(text)
    return text


def readme_summary(block):
    """Return the README's lines of a capacity table: the verdict per decimation, the run."""
    verdicts = [line for line in block.splitlines()
                if line.startswith(('- publish_decimation', '- written by'))]
    page = 'doc/performance.md#how-many-vehicles-one-machine-runs-live'
    return '\n'.join(verdicts + [f'- the table of every run: [performance]({page})'])


if __name__ == '__main__':
    catch_signals()
    try:
        outcome = {}

        def _main():
            outcome['table'] = main()
            return 1 if isinstance(outcome['table'], int) else 0

        def _body(lines):
            block = outcome['table']
            results.write_block(results.PERFORMANCE_PAGE, 'bench_live_capacity', block)
            results.write_block(results.README, 'bench_live_capacity', readme_summary(block))
            return block
        code = results.run_and_record(
            'bench_live_capacity', 'How many vehicles one machine runs live', _main, body=_body)
    except KeyboardInterrupt:
        print('interrupted: every process started was stopped', file=sys.stderr)
        code = 130
    finally:
        kill_all()
    sys.exit(code)
