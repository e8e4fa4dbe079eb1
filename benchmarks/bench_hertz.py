"""
Benchmark the Hertz contact law against the linear one, in the same run (issue 23).

1. The engine in this process, ORE low at 250 km/h, 0.25 m, 1 kHz output with the default
   substeps: the live path (``push_sample``, one sample at a time, as the node) and the bulk
   call (``push``, as ``process``), per output step, linear and Hertz interleaved (best of
   three, CPU time of this process, so other load on the machine counts less).
2. The same through the severe dipped joint of the validation (2 alpha = 20 mrad, 200 km/h):
   there the Hertz model refines its steps around the lift-off and the landings; the cost per
   output step over the refined stretch is the live worst case.
3. The live node, a separate process at its default output, fed the ORE profile at real-time
   pace (``bench_dynamics_node.run``): CPU % of a core and lost outputs, with ``contact``
   linear and then hertz.

Usage: python benchmarks/bench_hertz.py [--duration 20] [--domain 69] [--json PATH]
"""

import argparse
import json
import os
import sys
import time

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # as the package sets it (bench_stepping)
import numpy as np  # noqa: E402

from vt_dynamics.engine import DEFAULT_SUBSTEPS, StreamingEngine  # noqa: E402
from vt_dynamics.model.irregularity import synthesise_ore_profile  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402
from vt_dynamics.studies.hertz_validation import hertz_case  # noqa: E402

LAWS = ('linear', 'hertz')


def _samples(profile, spacing_m, length_m, speed_mps):
    chainage = spacing_m * np.arange(int(round(length_m / spacing_m)) + 1)
    z_up = profile(chainage)
    stamps = np.round(chainage / speed_mps * 1e9).astype(np.int64)
    return stamps, chainage, z_up


def engine_costs(samples, repeats=3, skip=200):
    """
    Return {law: (live us per output step, bulk us per output step)}: CPU, best of repeats.

    The first ``skip`` samples (the start) are fed before the clock starts on the live path.
    """
    stamps, chainage, z_up = samples
    params = VehicleTrackParameters()
    rows = list(zip(stamps.tolist(), chainage.tolist(), z_up.tolist()))
    best = {}
    for _ in range(repeats):
        for law in LAWS:  # interleaved: the same load for both
            engine = StreamingEngine(params, contact=law)
            for row in rows[:skip]:
                engine.push_sample(*row)
            before = engine.output_count
            started = time.process_time()
            for row in rows[skip:]:
                engine.push_sample(*row)
            live = (time.process_time() - started) / (engine.output_count - before) * 1e6
            engine = StreamingEngine(params, contact=law)
            started = time.process_time()
            steps = engine.push(stamps, chainage, z_up).stamps_ns.size
            bulk = (time.process_time() - started) / steps * 1e6
            old = best.get(law, (np.inf, np.inf))
            best[law] = (min(old[0], live), min(old[1], bulk))
    return best


def defect_costs(repeats=3):
    """Live CPU per output step through the dipped joint: (whole run, the event) [us]."""
    case = hertz_case('joint')
    stamps, chainage, z_up = _samples(case.profile, case.spacing_m, case.length_m,
                                      case.speed_kmh / 3.6)
    params = VehicleTrackParameters()
    best = {}
    for _ in range(repeats):
        for law in LAWS:
            engine = StreamingEngine(params, contact=law)
            costs, counts = [], []
            for row in zip(stamps.tolist(), chainage.tolist(), z_up.tolist()):
                started = time.process_time()
                out = engine.push_sample(*row)
                costs.append(time.process_time() - started)
                counts.append(out.stamps_ns.size)
            costs, counts = np.array(costs), np.array(counts)
            total = costs.sum() / counts.sum() * 1e6
            # The event: from the joint reaching the leading axle to 150 ms after.
            t = stamps / 1e9
            start = (case.defect_m - 1.0) / (case.speed_kmh / 3.6)
            event = (t >= start) & (t <= start + 0.15)
            during = costs[event].sum() / max(1, counts[event].sum()) * 1e6
            old = best.get(law, (np.inf, np.inf))
            best[law] = (min(old[0], total), min(old[1], during))
    return best


def node_costs(duration_s, domain_id):
    """Run the live node once per law (bench_dynamics_node): {law: figures}."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_dynamics_node
    from vt_dynamics.ros.processes import NodeProcess
    figures = {}
    for law in LAWS:
        figures[law] = bench_dynamics_node.run(
            duration_s, domain_id,
            start_node=lambda env, law=law: NodeProcess(
                'dynamics_node', params={'contact': law}, env=env).start())
    return figures


def main():
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=20.0, help='live node run [s]')
    parser.add_argument('--domain', type=int, default=69, help='ROS_DOMAIN_ID of the node')
    parser.add_argument('--length-m', type=float, default=1000.0, help='ORE run [m]')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()
    speed = 250.0 / 3.6
    track = synthesise_ore_profile(args.length_m + 50.0, seed=1)
    ore = engine_costs(_samples(track.evaluate, 0.25, args.length_m, speed))
    joint = defect_costs()
    node = node_costs(args.duration, args.domain)
    print(f'engine per output step at 1 kHz, {DEFAULT_SUBSTEPS} substeps, CPU time, '
          'best of 3 (ORE low, 250 km/h, 0.25 m):')
    for law in LAWS:
        print(f'  {law:6s}  live push_sample {ore[law][0]:8.2f} us   bulk push '
              f'{ore[law][1]:8.2f} us')
    print(f'  hertz / linear: live {ore["hertz"][0] / ore["linear"][0]:.2f} x, bulk '
          f'{ore["hertz"][1] / ore["linear"][1]:.2f} x; live real-time share of a core '
          f'{ore["hertz"][0] / 10:.1f} % (hertz) vs {ore["linear"][0] / 10:.1f} % (linear)')
    print('dipped joint 20 mrad at 200 km/h, live, per output step (whole run / the 150 ms '
          'of the lift-off and landings, refined steps):')
    for law in LAWS:
        print(f'  {law:6s}  {joint[law][0]:8.2f} us / {joint[law][1]:8.2f} us')
    print(f'live node at its default output (1 kHz, {DEFAULT_SUBSTEPS} substeps), '
          f'{args.duration:g} s of ORE at real-time pace:')
    for law in LAWS:
        figures = node[law]
        print(f'  {law:6s}  node CPU {figures["node_cpu_percent"]:6.1f} % of a core, missing '
              f'outputs per axle {figures["missing_per_axle"]}, latency p99 '
              f'{figures["latency_p99_ms"]:.2f} ms (load {figures["load_average_1min"]:.2f})')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump({'ore': ore, 'joint': joint, 'node': node}, stream, indent=2)


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_hertz', 'Hertz contact against the linear law: cost per sample, live node', main))
