"""
Benchmark of the live dynamics node at its default output (acceptance 6; not a test).

Runs ``dynamics_node`` as a separate process at 4 topics x 1 kHz, feeds it an ORE low profile
(0.25 m spacing, 250 km/h) at real-time pace from this process, and takes all four force
topics with raw subscriptions on an EventsExecutor spun in this thread. Reports:

- the node's CPU use (psutil, % of one core; target < 30 %);
- loss per topic against the outputs the same engine produces in-process;
- end-to-end latency from sending an input sample to receiving the first output that depends
  on it: the in-process engine, fed sample by sample, tells after which push each output
  stamp first appears (p50 / p99 / max).

Usage::

    python benchmarks/bench_dynamics_node.py [--duration 25] [--domain 68] [--json PATH]
"""

import argparse
import json
import os
import struct
import sys
import time

from geometry_msgs.msg import PointStamped, WrenchStamped
import numpy as np
import psutil
from rclpy.qos import QoSProfile, ReliabilityPolicy

from vt_dynamics.analysis.measure import count_loss, latency_stats
from vt_dynamics.engine import StreamingEngine
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.ros.background import InProcessNode
from vt_dynamics.ros.domain import isolated_ros_env, use_localhost_discovery
from vt_dynamics.ros.processes import NodeProcess

SPEED_MPS = 250.0 / 3.6
SPACING_M = 0.25
ORIGIN_NS = 1_000_000_000_000
#: CDR of a WrenchStamped: 4-byte encapsulation header, then stamp sec (int32), nanosec.
_STAMP = struct.Struct('<iI')


def reference_first_appearance(stamps, chainage, z_up):
    """
    For each input sample, the output stamps that first appear after its push.

    Returns
    -------
    dict
        input index -> first new output stamp [ns] (samples that complete no output omitted).

    """
    engine = StreamingEngine(VehicleTrackParameters.from_dict(
        {'primary_damping_ratio': 0.22, 'secondary_damping_ratio': 0.12}))
    first = {}
    all_stamps = []
    for i in range(len(stamps)):
        out = engine.push([stamps[i]], [chainage[i]], [z_up[i]])
        if out.stamps_ns.size:
            first[i] = int(out.stamps_ns[0])
            all_stamps.extend(out.stamps_ns.tolist())
    return first, np.array(all_stamps, dtype=np.int64)


def relay_first_appearance(stamps, chainage, z_up):
    """
    Map inputs to outputs for ``rclpy_relay.py``: input i completes the 1 ms steps (s[i-1], s[i]].

    Returns
    -------
    dict, numpy.ndarray
        As :func:`reference_first_appearance`.

    """
    del chainage, z_up  # the relay runs no model
    period_ns = 1_000_000
    first, all_stamps = {}, []
    for i in range(1, len(stamps)):
        steps = range((int(stamps[i - 1]) // period_ns + 1) * period_ns, int(stamps[i]) + 1,
                      period_ns)
        if len(steps):
            first[i] = steps[0]
            all_stamps.extend(steps)
    return first, np.array(all_stamps, dtype=np.int64)


def run(duration_s, domain_id, start_node=None, reference=reference_first_appearance):
    """
    Run the benchmark for ``duration_s`` on ``domain_id``; return the figures as a dict.

    ``start_node(env)`` starts the process under test (default: this tree's dynamics node) and
    returns it started; ``reference`` maps input samples to the output stamps they complete.
    """
    use_localhost_discovery()
    n_samples = int(duration_s * SPEED_MPS / SPACING_M)
    length_m = n_samples * SPACING_M
    chainage, z_up = synthesise_ore_profile(length_m, seed=11).sample_uniform(
        SPACING_M, length_m)
    stamps = ORIGIN_NS + np.round(chainage / SPEED_MPS * 1e9).astype(np.int64)
    first_output, expected_stamps = reference(stamps, chainage, z_up)

    env = isolated_ros_env(domain_id=domain_id)
    node = (start_node(env) if start_node is not None
            else NodeProcess('dynamics_node', env=env).start())
    received = [{} for _ in range(4)]

    class Bench(InProcessNode):
        """Input publisher and raw force subscriptions, spun in this thread's pacing loop."""

        def create_entities(self, node):
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            self.publisher = node.create_publisher(PointStamped, '/track/irregularity', qos)
            self.subscriptions = [node.create_subscription(
                WrenchStamped, f'/wheel_force/axle_{axle + 1}', on_raw(axle), qos, raw=True)
                for axle in range(4)]

    def on_raw(axle):
        store = received[axle]
        unpack = _STAMP.unpack_from

        def callback(data):
            sec, nanosec = unpack(data, 4)
            store.setdefault(sec * 1_000_000_000 + nanosec, time.monotonic_ns())
        return callback

    bench = None
    try:
        node.wait_for_log('ready: ', timeout_s=30.0)
        bench = Bench(domain_id, 'vt_bench', executor='events', spin_thread=False)
        publisher, executor = bench.publisher, bench.executor
        if not bench.wait_until(lambda: publisher.get_subscription_count() >= 1 and all(
                s.get_publisher_count() >= 1 for s in bench.subscriptions), timeout_s=30.0):
            raise RuntimeError('the node did not match the benchmark')
        bench.spin_for(0.5)

        message = PointStamped()
        message.header.frame_id = 'track'
        process = psutil.Process(node.pid)
        cpu_before = process.cpu_times()
        send_ns = np.zeros(n_samples, dtype=np.int64)
        due_ns = stamps - stamps[0]
        start_ns = time.monotonic_ns()
        wall_before = time.monotonic()
        next_index = 0
        while next_index < n_samples:
            now = time.monotonic_ns() - start_ns
            while next_index < n_samples and due_ns[next_index] <= now:
                message.header.stamp.sec, message.header.stamp.nanosec = divmod(
                    int(stamps[next_index]), 1_000_000_000)
                message.point.x = float(chainage[next_index])
                message.point.z = float(z_up[next_index])
                send_ns[next_index] = time.monotonic_ns()
                publisher.publish(message)
                next_index += 1
            executor.spin_once(timeout_sec=0.0002)
        cpu_after = process.cpu_times()
        wall_s = time.monotonic() - wall_before
        bench.spin_for(3.0)  # drain
    finally:
        if bench is not None:
            bench.close()
        node.stop()

    cpu_s = (cpu_after.user - cpu_before.user) + (cpu_after.system - cpu_before.system)
    losses = [count_loss(list(axle), int(expected_stamps[0]), 1_000_000,
                         n_expected=expected_stamps.size) for axle in received]
    sends = {int(first_output[i]): int(send_ns[i]) for i in first_output}
    receives = {stamp: min(axle.get(stamp, 1 << 62) for axle in received)
                for stamp in sends}
    receives = {stamp: t for stamp, t in receives.items() if t < 1 << 62}
    latency = latency_stats(sends, receives)
    return {
        'duration_s': wall_s, 'samples': n_samples, 'outputs_expected': int(expected_stamps.size),
        'node_cpu_percent': 100.0 * cpu_s / wall_s,
        'received_per_axle': [len(axle) for axle in received],
        'missing_per_axle': [loss.missing for loss in losses],
        'latency_p50_ms': 1e3 * latency.p50_s, 'latency_p99_ms': 1e3 * latency.p99_s,
        'latency_max_ms': 1e3 * latency.max_s, 'latency_count': latency.count,
        'host_cpus': os.cpu_count(), 'load_average_1min': os.getloadavg()[0],
    }


def main(argv=None):
    """Parse the arguments, run, print the table (and the JSON file)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=25.0, help='run time [s]')
    parser.add_argument('--domain', type=int, default=68, help='ROS_DOMAIN_ID to use')
    parser.add_argument('--json', help='also write the results to this JSON file')
    args = parser.parse_args(argv)
    result = run(args.duration, args.domain)
    width = max(len(key) for key in result)
    for key, value in result.items():
        shown = f'{value:.3f}' if isinstance(value, float) else str(value)
        print(f'{key:<{width}}  {shown}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(result, stream, indent=2)
    return 0


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_dynamics_node',
        'The live dynamics node at its default output (CPU, loss, latency)', main))
