"""
One measurement of one build of the package, for ``bench_compare.py`` (not a test).

Run as ``python compare_driver.py TREE MEASURE BAG``: the package is imported from the source
``TREE`` (an extracted commit, or this checkout), never from the installed one, so the same
script measures any build; it prints one JSON line. Only APIs that every measured build has
are used, with a fallback where an older build named them differently.

Measures:

- ``engine``: the engine fed the bag's samples the way that build's ``process`` feeds it
  (``compute_outputs`` / ``compute_forces`` with their defaults), after a warm-up run on the
  first 2,000 samples: CPU [s] and us per input sample; and the live call, ``push_sample`` one
  sample at a time over the first 20,000.
- ``writer``: the output bag written from given outputs by that build's writer: CPU [s] and
  messages per CPU second (input copy plus every force and acceleration message it writes).
- ``summary``: the many-bag path's per-bag work with ``--summary-only`` (read, engine,
  summary, record; no force bag), CPU [s]; nothing for builds without it.
"""

import json
import sys
import tempfile
import time


def _import_from(tree):
    # The editable install's import hook would win over sys.path: drop it.
    sys.meta_path[:] = [finder for finder in sys.meta_path if '__editable__' not in repr(finder)]
    sys.path.insert(0, tree)
    import vt_dynamics
    assert vt_dynamics.__file__.startswith(tree), vt_dynamics.__file__


def _engine_outputs(processing, params, stamps, chainage, z_up):
    """Run the build's default offline path; (stamps, forces, accelerations or None)."""
    if hasattr(processing, 'compute_outputs'):
        out_stamps, forces, accelerations, _ = processing.compute_outputs(
            stamps, chainage, z_up, params)
        return out_stamps, forces, accelerations
    out_stamps, forces, _ = processing.compute_forces(stamps, chainage, z_up, params)
    return out_stamps, forces, None


def measure_engine(bag):
    """CPU of the default offline engine path and of the live call per sample."""
    from vt_dynamics.io import processing
    from vt_dynamics.io.bags import read_irregularity
    try:
        from vt_dynamics.engine import StreamingEngine
    except ImportError:  # a baseline from before the engine had its own folder
        from vt_dynamics.model.engine import StreamingEngine
    from vt_dynamics.model.parameters import VehicleTrackParameters
    params = VehicleTrackParameters()
    stamps, chainage, z_up = read_irregularity(bag)
    # Warm up first (imports, the model's modes, BLAS): the figure is the cost per sample.
    _engine_outputs(processing, params, stamps[:2000], chainage[:2000], z_up[:2000])
    started = time.process_time()
    out_stamps, _, _ = _engine_outputs(processing, params, stamps, chainage, z_up)
    offline_s = time.process_time() - started
    live_samples = min(20_000, stamps.size)
    engine = StreamingEngine(params)
    push_sample = engine.push_sample
    rows = zip(stamps[:live_samples].tolist(), chainage[:live_samples].tolist(),
               z_up[:live_samples].tolist())
    started = time.process_time()
    for stamp_ns, x_m, z_m in rows:
        push_sample(stamp_ns, x_m, z_m)
    live_s = time.process_time() - started
    return {'samples': int(stamps.size), 'outputs': int(out_stamps.size),
            'engine_cpu_s': offline_s, 'engine_us_per_sample': 1e6 * offline_s / stamps.size,
            'live_us_per_sample': 1e6 * live_s / live_samples}


def _write_old_layout(processing, bag, out_bag, stamps, forces):
    """Write as builds without ``write_force_bag`` did (their ``process_bag`` body)."""
    from vt_dynamics.io import bags
    with bags.BagWriter(out_bag) as writer:
        writer.add_topic(bags.IRREGULARITY_TOPIC, bags.IRREGULARITY_TYPE)
        for _, _, bag_time_ns, data in bags.iter_raw_messages(
                bag, topics=[bags.IRREGULARITY_TOPIC]):
            writer.write_raw(bags.IRREGULARITY_TOPIC, bag_time_ns, data)
        for topic in bags.FORCE_TOPICS:
            writer.add_topic(topic, bags.FORCE_TYPE)
        encoded = [processing.encode_wrench_stamped(stamps, forces[:, axle], f'axle_{axle + 1}')
                   for axle in range(4)]
        for row, stamp_ns in enumerate(stamps.tolist()):
            for axle, topic in enumerate(bags.FORCE_TOPICS):
                writer.write_raw(topic, stamp_ns, encoded[axle][row])
    return len(bags.FORCE_TOPICS)


def measure_writer(bag):
    """CPU of writing the output bag of the bag's outputs, and messages per CPU second."""
    from pathlib import Path

    from vt_dynamics.io import processing
    from vt_dynamics.io.bags import read_irregularity
    from vt_dynamics.model.parameters import VehicleTrackParameters
    stamps, chainage, z_up = read_irregularity(bag)
    out_stamps, forces, accelerations = _engine_outputs(
        processing, VehicleTrackParameters(), stamps, chainage, z_up)
    with tempfile.TemporaryDirectory() as folder:
        out_bag = Path(folder) / 'out'
        started = time.process_time()
        if hasattr(processing, 'write_force_bag'):
            processing.write_force_bag(bag, out_bag, out_stamps, forces, accelerations)
            topics = 4 + accelerations.shape[1]
        else:
            topics = _write_old_layout(processing, bag, out_bag, out_stamps, forces)
        cpu_s = time.process_time() - started
        size_bytes = sum(path.stat().st_size for path in out_bag.rglob('*') if path.is_file())
    messages = int(stamps.size + topics * out_stamps.size)
    return {'messages': messages, 'topics': topics, 'writer_cpu_s': cpu_s,
            'messages_per_s': messages / cpu_s, 'bag_bytes': size_bytes}


def measure_summary(bag):
    """CPU of the many-bag path's per-bag work with ``--summary-only`` (builds that have it)."""
    try:
        from vt_dynamics.fleet.batch import FleetSettings, make_tasks, process_one
        from vt_dynamics.model.parameters import VehicleTrackParameters
        settings = FleetSettings(params=VehicleTrackParameters(), summary_only=True)
    except (ImportError, TypeError):
        return {}
    with tempfile.TemporaryDirectory() as folder:
        task = make_tasks([bag], folder, settings)[0]
        started = time.process_time()
        record = process_one(task)
        cpu_s = time.process_time() - started
    if record.get('status') != 'ok':
        raise RuntimeError(f'summary-only failed: {record.get("error")}')
    return {'summary_cpu_s': cpu_s}


def main():
    """Run one measurement and print its JSON line."""
    tree, measure, bag = sys.argv[1:4]
    _import_from(tree)
    result = {'engine': measure_engine, 'writer': measure_writer,
              'summary': measure_summary}[measure](bag)
    print(json.dumps(result))


if __name__ == '__main__':
    main()
