"""
HIL timing table: a real-time run through the nodes, and what rclpy/DDS alone cost.

Run 1 feeds an ORE profile at real time from the probe into the dynamics node (and the force
monitor) and records the four force topics. Run 2 replaces the dynamics node by a trivial
Python relay that publishes the same 4 x 1 kHz stream (zero forces on the same kind of grid,
no model), so the figures of run 2 are the floor set by rclpy and DDS on this machine.

Usage: ``python benchmarks/bench_hil.py [--duration-s 30] [--json out.json]``.
"""

import argparse
import json
import sys
import textwrap

import numpy as np

from vt_dynamics.testing.hil import HilRun, ore_profile, reference_run, ReferenceRun

RELAY_CODE = textwrap.dedent("""
    import math, sys
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from geometry_msgs.msg import PointStamped, WrenchStamped
    rclpy.init()
    node = rclpy.create_node('relay')
    publishers = [node.create_publisher(WrenchStamped, f'wheel_force/axle_{a}', 1000)
                  for a in range(1, 5)]
    messages = [WrenchStamped() for _ in range(4)]
    state = {'origin': None, 'next': 0, 'warned': False}
    def on_sample(message):
        stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
        if not math.isfinite(message.point.x):
            if not state['warned']:
                state['warned'] = True
                node.get_logger().warning('rejected sample(s) of kind non_finite')
            return
        if state['origin'] is None:
            state['origin'] = stamp
        last = (stamp - state['origin']) // 1_000_000
        for k in range(state['next'], last + 1):
            sec, nanosec = divmod(state['origin'] + k * 1_000_000, 10**9)
            for publisher, out in zip(publishers, messages):
                out.header.stamp.sec, out.header.stamp.nanosec = sec, nanosec
                publisher.publish(out)
        state['next'] = max(state['next'], last + 1)
    node.create_subscription(PointStamped, 'track/irregularity', on_sample, 1000)
    node.get_logger().info('ready: relay')
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
""")


def relay_reference(profile):
    """Return the relay's outputs: every 1 ms step from the first sample up to each stamp."""
    stamps_in = np.asarray(profile.stamps_ns)
    origin = int(stamps_in[0])
    steps = np.arange(0, (int(stamps_in[-1]) - origin) // 1_000_000 + 1, dtype=np.int64)
    stamps = origin + steps * 1_000_000
    source = np.searchsorted(stamps_in, stamps, side='left')
    outputs_after = np.searchsorted(stamps, stamps_in, side='right')
    return ReferenceRun(stamps, np.zeros((stamps.size, 4)), source, {}, outputs_after)


def measure(profile, reference, **kwargs):
    with HilRun(**kwargs) as run:
        run.feed(profile, pace=1.0)
        try:
            run.wait_for_outputs(reference.count, timeout_s=30.0)
        except TimeoutError:
            pass
        return run.report(reference)


def as_dict(report):
    lat, jit = report.latency, report.jitter
    return {
        'expected': report.expected, 'lost': report.lost,
        'latency_p50_ms': lat.p50_s * 1e3, 'latency_p99_ms': lat.p99_s * 1e3,
        'latency_max_ms': lat.max_s * 1e3,
        'period_std_ms': jit.std_s * 1e3, 'period_max_deviation_ms': jit.max_deviation_s * 1e3,
        'rtf': report.rtf,
        'processes': {name: {'cpu_percent': usage.cpu_percent,
                             'rss_mib': usage.rss_bytes / 2**20}
                      for name, usage in report.usage.items()},
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration-s', type=float, default=30.0,
                        help='simulated (= wall) time of each run [s]')
    parser.add_argument('--json', help='also write the figures to this JSON file')
    args = parser.parse_args(argv)
    profile = ore_profile(duration_s=args.duration_s, seed=1)
    results = {}
    print(f'HIL run: {args.duration_s:g} s at real time, 250 km/h, 0.25 m samples '
          f'({profile.stamps_ns.size} inputs), 4 x 1 kHz out', flush=True)
    nodes = measure(profile, reference_run(profile), monitor=True)
    print(nodes.format_table(), flush=True)
    results['nodes'] = as_dict(nodes)
    print('\nrclpy/DDS floor: trivial Python relay, same 4 x 1 kHz output, no model',
          flush=True)
    relay = measure(profile, relay_reference(profile), dynamics_code=RELAY_CODE)
    print(relay.format_table().replace('dynamics_node', 'relay (rclpy only)'), flush=True)
    results['relay'] = as_dict(relay)
    if args.json:
        with open(args.json, 'w') as handle:
            json.dump(results, handle, indent=2)
    return 0


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_hil',
        'HIL timing: a real-time run through the nodes, and the rclpy/DDS floor', main))
