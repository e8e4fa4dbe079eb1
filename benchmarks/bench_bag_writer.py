"""
The force-bag writer: numpy-built mcap chunks against the per-message rosbags path, same run.

``vt-dynamics process`` writes a copy of the input messages, then per output step four
WrenchStamped and three AccelStamped messages (``write_force_bag``). The case is a 20 km route
at 300 km/h: 80,000 input samples (0.25 m) and 240,000 output steps at 1 kHz, 1.76 M messages.
Timed, interleaved and best of ``--repeats``:

- batch: ``write_force_bag`` as it is (records and chunks built with numpy);
- per message: the same bag written one ``BagWriter.write_raw`` call per message, as
  ``write_force_bag`` did up to commit ``c9b4cb8`` (the code is repeated here);
- ``--baseline COMMIT``: that commit's own ``write_force_bag``, run from ``git archive`` in a
  subprocess on the same input and arrays (``none`` skips it).

All outputs must be the same files byte for byte (the benchmark fails otherwise). The batch
path is then taken apart stage by stage (reading the input, encoding, building the records,
cutting the chunks and writing, closing the bag) and set against what the bytes cost alone:
CRC-32 over them (rosbags writes CRC 0, "not computed", and so does the batch path), zstd of
its 1 MiB chunks (rosbags compresses only when asked, which the project's bags are not, and
neither does the batch path) and one ``write()`` of the finished file (page cache, no fsync).

Usage: python benchmarks/bench_bag_writer.py [--length-km 20] [--speed-kmh 300] [--repeats 3]
       [--baseline c9b4cb8|none] [--json PATH]
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
import zlib

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))

import numpy as np  # noqa: E402

if sys.version_info >= (3, 14):  # the zstd rosbags compresses with, when asked to
    from compression import zstd
else:
    from backports import zstd

from vt_dynamics import contract  # noqa: E402
from vt_dynamics.io import mcap_batch  # noqa: E402
from vt_dynamics.io.bags import BagWriter, iter_raw_messages, write_irregularity  # noqa: E402
from vt_dynamics.io.cdr import encode_wrench_stamped, encode_wrench_stamped_array  # noqa: E402
from vt_dynamics.io.processing import ENCODE_CHUNK_STEPS  # noqa: E402
from vt_dynamics.io.processing import run_bag, write_force_bag  # noqa: E402
from vt_dynamics.model.parameters import VehicleTrackParameters  # noqa: E402
from vt_dynamics.model.profile_source import (build_profile, build_schedule,  # noqa: E402
                                              relative_stamps_ns)

#: The last commit whose write_force_bag wrote one message per call.
DEFAULT_BASELINE = 'c9b4cb8'
OUTPUT_TOPICS = contract.BAG_FORCE_TOPICS + contract.BAG_ACCELERATION_TOPICS
OUTPUT_FRAMES = contract.AXLE_FRAMES + contract.CARBODY_FRAMES
# Runs the baseline tree's write_force_bag on saved arrays and prints its wall time [s]; the
# editable install's import hook is removed so that the tree given first on sys.path is used.
_BASELINE_CODE = """
import sys, time
sys.meta_path[:] = [f for f in sys.meta_path if '__editable__' not in repr(f)]
sys.path.insert(0, sys.argv[1])
import numpy as np
from vt_dynamics.io.processing import write_force_bag
arrays = np.load(sys.argv[3])
started = time.perf_counter()
write_force_bag(sys.argv[2], sys.argv[4], arrays['stamps'], arrays['forces'],
                arrays['accelerations'])
print(time.perf_counter() - started)
"""


def per_message_force_bag(in_bag, out_bag, stamps, forces, accelerations):
    """Write the force bag one ``write_raw`` per message: ``write_force_bag`` of c9b4cb8."""
    topic = contract.BAG_IRREGULARITY_TOPIC
    with BagWriter(out_bag) as bag:
        bag.add_topic(topic, contract.IRREGULARITY_TYPE)
        for _, _, bag_time_ns, data in iter_raw_messages(in_bag, topics=[topic]):
            bag.write_raw(topic, bag_time_ns, data)
        for output_topic in OUTPUT_TOPICS:
            bag.add_topic(output_topic, contract.FORCE_TYPE if output_topic
                          in contract.BAG_FORCE_TOPICS else contract.ACCELERATION_TYPE)
        values = np.column_stack([forces, accelerations])
        for start in range(0, len(stamps), ENCODE_CHUNK_STEPS):
            chunk = stamps[start:start + ENCODE_CHUNK_STEPS]
            encoded = [encode_wrench_stamped(chunk, values[start:start + chunk.size, j], frame)
                       for j, frame in enumerate(OUTPUT_FRAMES)]
            for row, stamp_ns in enumerate(chunk.tolist()):
                for column, output_topic in enumerate(OUTPUT_TOPICS):
                    bag.write_raw(output_topic, stamp_ns, encoded[column][row])


def staged_force_bag(in_bag, out_bag, stamps, forces, accelerations):
    """
    Write the batch path's bag with a clock on each stage; return {stage: seconds}.

    The steps of ``write_force_bag`` (the caller checks the bytes are the same), with the
    record building of :func:`mcap_batch.write_interleaved` timed apart from the rest.
    """
    topic = contract.BAG_IRREGULARITY_TOPIC
    times = dict.fromkeys(('read input', 'encode', 'records', 'chunks and write', 'close'),
                          0.0)
    values = np.column_stack([forces, accelerations])

    def lap(stage, started):
        now = time.perf_counter()
        times[stage] += now - started
        return now

    def write(topics, batch_stamps, columns, started):
        # The records built once more apart from the writer's own call: the difference is
        # the chunking and writing.
        mcap_batch._records([bag._connections[name] for name in topics],
                            np.asarray(batch_stamps, dtype=np.int64), columns)
        started = lap('records', started)
        bag.write_columns(topics, batch_stamps, columns)
        return lap('chunks and write', started)

    started = time.perf_counter()
    writer = BagWriter(out_bag)
    bag = writer.__enter__()
    bag.add_topic(topic, contract.IRREGULARITY_TYPE)
    started = lap('close', started)  # opening counted with closing: the bag's fixed cost
    raw = list(iter_raw_messages(in_bag, topics=[topic]))
    column = np.frombuffer(b''.join(item[3] for item in raw), dtype=np.uint8).reshape(
        len(raw), -1)
    started = write([topic], [item[2] for item in raw], [column], lap('read input', started))
    for output_topic in OUTPUT_TOPICS:
        bag.add_topic(output_topic, contract.FORCE_TYPE if output_topic
                      in contract.BAG_FORCE_TOPICS else contract.ACCELERATION_TYPE)
    started = lap('close', started)
    for start in range(0, len(stamps), ENCODE_CHUNK_STEPS):
        chunk = stamps[start:start + ENCODE_CHUNK_STEPS]
        columns = [encode_wrench_stamped_array(chunk, values[start:start + chunk.size, j], frame)
                   for j, frame in enumerate(OUTPUT_FRAMES)]
        started = write(OUTPUT_TOPICS, chunk, columns, lap('encode', started))
    times['chunks and write'] -= times['records']
    writer.__exit__(None, None, None)
    lap('close', started)
    return times


def byte_costs(mcap, floor):
    """Return {cost: seconds} of CRC-32, zstd (1 MiB chunks), write() and fsync of ``mcap``."""
    costs, started = {}, time.perf_counter()
    zlib.crc32(mcap)
    costs['crc'], started = time.perf_counter() - started, time.perf_counter()
    for at in range(0, len(mcap), mcap_batch.CHUNK_LIMIT_BYTES):
        zstd.compress(mcap[at:at + mcap_batch.CHUNK_LIMIT_BYTES])
    costs['zstd'], started = time.perf_counter() - started, time.perf_counter()
    with open(floor, 'wb') as stream:
        stream.write(mcap)
        costs['write'], started = time.perf_counter() - started, time.perf_counter()
        os.fsync(stream.fileno())
    costs['fsync'] = time.perf_counter() - started
    floor.unlink()
    return costs


def _files(bag):
    return {path.name: path.read_bytes() for path in sorted(Path(bag).iterdir())}


def make_input(folder, length_km, speed_kmh):
    """Write the irregularity bag (ORE low, seed 1); return its path."""
    chainage, z_up = build_profile(seed=1, length_m=1000.0 * length_km)
    schedule = build_schedule(speed_kmh / 3.6, None, float(chainage[0]))
    path = folder / 'in'
    with BagWriter(path) as bag:
        write_irregularity(bag, relative_stamps_ns(schedule, chainage), chainage, z_up)
    return path


def extract(commit, folder):
    """Extract ``commit`` of this repository into ``folder``; return it."""
    folder.mkdir(parents=True)
    archive = subprocess.run(['git', '-C', str(REPOSITORY), 'archive', commit],
                             check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(folder)], input=archive, check=True)
    return folder


def main():
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--length-km', type=float, default=20.0)
    parser.add_argument('--speed-kmh', type=float, default=300.0)
    parser.add_argument('--repeats', type=int, default=3, help='best of this many, each path')
    parser.add_argument('--baseline', default=DEFAULT_BASELINE,
                        help='commit whose write_force_bag to run too, or none')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix='bench_bag_writer-') as tmp:
        folder = Path(tmp)
        in_bag = make_input(folder, args.length_km, args.speed_kmh)
        result = run_bag(in_bag, None, VehicleTrackParameters())
        stamps, forces = result.force_stamps_ns, result.forces_n
        accelerations = result.accelerations_up_mps2
        inputs, steps = result.stamps_ns.size, stamps.size
        messages = inputs + steps * len(OUTPUT_TOPICS)
        arrays = folder / 'arrays.npz'
        np.savez(arrays, stamps=stamps, forces=forces, accelerations=accelerations)
        tree = None if args.baseline == 'none' else extract(args.baseline, folder / 'tree')
        paths = {'batch': lambda out: write_force_bag(in_bag, out, stamps, forces,
                                                      accelerations),
                 'per message': lambda out: per_message_force_bag(in_bag, out, stamps, forces,
                                                                  accelerations)}
        best, reference, stages, costs = {}, None, None, {}
        # Every path once per repeat, the staged run and the bytes' costs too: on a shared
        # machine the load changes within a minute, so each figure is the best of the same
        # stretches of time.
        for repeat in range(args.repeats):
            runs = list(paths.items())
            if tree is not None:
                runs.append((f'baseline {args.baseline}', None))
            for name, write in runs + [('staged', None)]:
                out = folder / f'{name.replace(" ", "_")}_{repeat}'
                out.mkdir()
                if name == 'staged':
                    times = staged_force_bag(in_bag, out / 'bag', stamps, forces,
                                             accelerations)
                    if stages is None or sum(times.values()) < sum(stages.values()):
                        stages = times
                elif write is None:
                    # Its own clock, inside the subprocess: the interpreter's start excluded.
                    best[name] = min(best.get(name, np.inf), float(subprocess.run(
                        [sys.executable, '-c', _BASELINE_CODE, str(tree), str(in_bag),
                         str(arrays), str(out / 'bag')], check=True, capture_output=True,
                        text=True).stdout.split()[-1]))
                else:
                    started = time.perf_counter()
                    write(out / 'bag')
                    best[name] = min(best.get(name, np.inf), time.perf_counter() - started)
                files = _files(out / 'bag')
                reference = reference or files
                if files != reference:
                    raise SystemExit(f'error: {name} wrote other bytes than the first path')
                for path in (out / 'bag').iterdir():
                    path.unlink()
            mcap = reference[next(name for name in reference if name.endswith('.mcap'))]
            for cost, seconds in byte_costs(mcap, folder / 'floor.bin').items():
                costs[cost] = min(costs.get(cost, np.inf), seconds)
        compressed = sum(len(zstd.compress(mcap[at:at + mcap_batch.CHUNK_LIMIT_BYTES]))
                         for at in range(0, len(mcap), mcap_batch.CHUNK_LIMIT_BYTES))

    rate = {name: messages / seconds for name, seconds in best.items()}
    fixed = steps * len(OUTPUT_TOPICS)
    fixed_s = stages['encode'] + stages['records'] + stages['chunks and write']
    print(f'{args.length_km:g} km at {args.speed_kmh:g} km/h: {inputs} input messages copied + '
          f'{steps} steps x {len(OUTPUT_TOPICS)} topics = {messages} messages, '
          f'{len(mcap) / 2**20:.0f} MiB of mcap')
    print('path                      wall [s]   messages/s    ratio')
    for name, seconds in best.items():
        print(f'{name:24s} {seconds:9.3f} {rate[name]:12,.0f} '
              f'{rate[name] / rate["per message"]:8.2f} x')
    print(f'the same bytes from every path and the staged run ({len(reference)} files); '
          f'best of {args.repeats}, the paths interleaved')
    print(f'batch path by stage (the best of {args.repeats} staged runs, '
          f'{sum(stages.values()):.3f} s in all):')
    for stage, seconds in stages.items():
        print(f'  {stage:22s} {seconds:7.3f} s  {100 * seconds / sum(stages.values()):5.1f} %')
    print(f'  fixed-layout topics alone (encode + records + chunks): {fixed:,} messages in '
          f'{fixed_s:.3f} s = {fixed / fixed_s:,.0f} messages/s (target >= 600,000)')
    print('what the bytes cost alone (best of the repeats):')
    size = len(mcap) / 2**30
    for label, cost, note in (
            ('CRC-32 of the file (not computed)', 'crc', f'{size / costs["crc"]:.2f} GiB/s'),
            ('zstd of its 1 MiB chunks (not done)', 'zstd',
             f'to {100 * compressed / len(mcap):.0f} % of the size'),
            ('one write() of the file', 'write', f'{size / costs["write"]:.2f} GiB/s, page cache'),
            ('fsync of it (not done)', 'fsync', 'the disk itself')):
        print(f'  {label:36s} {costs[cost]:7.3f} s  ({note})')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump({'messages': messages, 'best_s': best, 'messages_per_s': rate,
                       'stages_s': stages, 'byte_costs_s': costs, 'zstd_bytes': compressed,
                       'mcap_bytes': len(mcap)}, stream, indent=2)


def _readme(lines):
    """Write the bags page's block (the figures as printed); return RESULTS.md's section body."""
    import results
    command = ' '.join(['python', 'benchmarks/bench_bag_writer.py'] + sys.argv[1:])
    results.write_block(results.BAGS_PAGE, 'bench_bag_writer', results.text_block(lines) + (
        f'\n\nWritten by `{command}` on {results.utc_stamp()} (the machine and its load: '
        '`benchmarks/RESULTS.md`).'))
    return results.text_block(lines)


if __name__ == '__main__':
    import results  # noqa: I100 (benchmarks/results.py, next to this script)
    sys.exit(results.run_and_record(
        'bench_bag_writer',
        'Force-bag writer: numpy-built mcap chunks against the per-message rosbags path', main,
        body=_readme))
