"""
Many bags through the track estimator: ``estimate`` per bag, in this process or on Dask.

Each bag is one call of :func:`vt_dynamics.io.estimate_bags.estimate_bag` (the single-bag
command's function: the same bytes), its output bag ``OUT_DIR/NAME/``; a bag that fails is
reported in its row and does not stop the others. Not yet resumable like the forward fleet
(:mod:`.batch`): every bag is done again on a rerun.
"""

from pathlib import Path
import time

from vt_dynamics.io.estimate_bags import estimate_bag, sensors_in_bag


def estimate_one(in_bag, out_dir, params, config_for):
    """
    Estimate one bag into ``out_dir``; returns its row (never raises for a bad bag).

    ``config_for(sensors)`` returns the :class:`EstimatorConfig` for the sensors in the bag.
    """
    path = Path(in_bag)
    name = path.stem if path.is_file() else path.name
    started = time.process_time()
    row = {'bag': name, 'input': str(path), 'status': 'ok', 'error': ''}
    try:
        config = config_for(sensors_in_bag(path))
        samples, nodes, counts = estimate_bag(path, Path(out_dir) / name, params, config,
                                              overwrite=True)
        row.update(samples=samples, profile_nodes=nodes, **counts)
    except Exception as exc:  # noqa: B902 - one bad bag must not stop the others
        row.update(status='failed', error=' '.join(str(exc).split()) or type(exc).__name__)
    row['cpu_s'] = time.process_time() - started
    return row


def estimate_many(bags, out_dir, params, config_for, client=None):
    """Estimate every bag (on ``client``, a dask.distributed Client, if given); the rows."""
    names = [Path(bag).stem if Path(bag).is_file() else Path(bag).name for bag in bags]
    if len(set(names)) != len(names):
        raise ValueError('two input bags share a name: their outputs would collide in '
                         f'{str(out_dir)!r}')
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    if client is None:
        return [estimate_one(bag, out_dir, params, config_for) for bag in bags]
    futures = client.map(estimate_one, list(bags), out_dir=out_dir, params=params,
                         config_for=config_for, pure=False)
    return client.gather(futures)
