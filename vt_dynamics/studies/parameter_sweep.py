"""
Parameter sweeps: a grid of model parameters, speeds and track levels, one result row per case.

A sweep is one or more *blocks*, each the Cartesian product of its parameter axes (any field of
:class:`~vt_dynamics.model.parameters.VehicleTrackParameters`, the damping ratios (35), or the
paper's full wheelbases), its speeds [km/h] and its ORE track levels. A *case* is one point of
a block; it gives sigma_Q1..4 (43). The cases that differ only in the primary damping ratio
form a *curve* sigma_Q(zeta_b), as in Figs. 2-6, evaluated in one
:func:`~vt_dynamics.model.frequency.sigma_q_sweep` call; the best primary damping of the
curve's axles (:func:`~vt_dynamics.model.frequency.best_primary_damping`) goes on each of its
rows. A curve is the unit of work: it depends on nothing else, so any grouping of curves into
tasks (in one process or on a cluster, :mod:`vt_dynamics.fleet.sweep_grid`) gives the same numbers
bit for bit. ``vt-dynamics study`` (Figs. 2-6) is one such sweep
(:func:`vt_dynamics.studies.paper_study.paper_sweep_spec`, ``config/sweeps/paper_figures.yaml``).
"""

from dataclasses import dataclass
import itertools
import math
import os

import numpy as np
from vt_dynamics.model.frequency import (best_primary_damping, DampingSearch,
                                         DEFAULT_DAMPING_BOUNDS, DEFAULT_FREQUENCY_POINTS,
                                         sigma_q_sweep)
from vt_dynamics.model.ore import track_level
from vt_dynamics.model.parameters import (DAMPING_RATIO_KEYS, field_metadata, field_names,
                                          ParameterError, read_yaml, VehicleTrackParameters)

#: Axes that are not fields: the paper's full wheelbases [m] (twice the semi-wheelbase field).
WHEELBASE_AXES = {'bogie_wheelbase_m': 'bogie_semi_wheelbase_m',
                  'carbody_wheelbase_m': 'carbody_semi_wheelbase_m'}
#: The axis that spans a curve.
PRIMARY_RATIO_AXIS = 'primary_damping_ratio'
#: Axes that name the same quantity (only one of each pair may be swept).
_SAME_QUANTITY = dict(DAMPING_RATIO_KEYS, **WHEELBASE_AXES)
#: Cost of one best-damping search in sigma_Q evaluations (bounded Brent, measured: 0.28 s
#: against 3.4 ms per case at 3000 points), for sizing tasks.
BEST_SEARCH_CASES = 80
AXLES = (1, 2, 3, 4)


class SweepError(ValueError):
    """A grid that cannot be swept; the message names the axis and the problem."""


def axis_names():
    """Return every name a parameter axis may have."""
    return field_names() + sorted(DAMPING_RATIO_KEYS) + sorted(WHEELBASE_AXES)


def _number(axis, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        try:
            value = float(str(value).strip())
        except ValueError:
            raise SweepError(f'{axis}: {value!r} is not a number') from None
    value = float(value)
    if not math.isfinite(value):
        raise SweepError(f'{axis}: {value!r} is not a finite number')
    return value


def parse_values(axis, spec):
    """
    Return the values of an axis: a list, ``'a,b,c'``, or ``'start:stop:count'`` (inclusive).

    A range's values are rounded to 12 significant digits, so ``0.03:0.40:38`` gives the
    decimals 0.03, 0.04, ... exactly as a typed list would (not linspace's 0.15000000000000002).

    Raises
    ------
    SweepError
        For an empty axis, a value that is not a finite number, or a malformed range.

    """
    if isinstance(spec, (list, tuple, np.ndarray)):
        values = [_number(axis, value) for value in spec]
    elif isinstance(spec, str) and ':' in spec:
        parts = spec.split(':')
        if len(parts) != 3:
            raise SweepError(f'{axis}: range {spec!r} must be start:stop:count')
        start, stop = _number(axis, parts[0]), _number(axis, parts[1])
        try:
            count = int(parts[2])
        except ValueError:
            raise SweepError(f'{axis}: count {parts[2]!r} of {spec!r} is not an integer') from None
        if count < 1:
            raise SweepError(f'{axis}: range {spec!r} is empty (count must be >= 1)')
        if count == 1 and start != stop:
            raise SweepError(f'{axis}: range {spec!r} has one value but start != stop')
        values = [float(f'{value:.12g}') for value in np.linspace(start, stop, count)]
    elif isinstance(spec, str):
        values = [_number(axis, part) for part in spec.split(',') if part.strip()]
    else:
        values = [_number(axis, spec)]
    if not values:
        raise SweepError(f'{axis}: no values given')
    return tuple(values)


def parse_tracks(spec):
    """Return ORE track levels: 'low', 'high' or a positive A [m rad], from a list or 'a,b'."""
    items = spec if isinstance(spec, (list, tuple)) else str(spec).split(',')
    tracks = []
    for item in items:
        text = str(item).strip()
        if text in ('low', 'high'):
            tracks.append(text)
            continue
        try:
            value = float(text)
        except ValueError:
            raise SweepError(f'track_level: {text!r} is not low, high or a number A [m rad]'
                             ) from None
        if not (math.isfinite(value) and value > 0.0):
            raise SweepError(f'track_level: {text!r} must be a positive finite A [m rad]')
        tracks.append(value)
    if not tracks:
        raise SweepError('track_level: no values given')
    return tuple(tracks)


def parse_axles(spec):
    """Return the axles whose best damping is searched: a list, '1,4', or 'none'."""
    if spec is None or (isinstance(spec, str) and spec.strip().lower() in ('', 'none')):
        return ()
    items = spec if isinstance(spec, (list, tuple)) else str(spec).split(',')
    axles = []
    for item in items:
        try:
            axle = int(str(item).strip())
        except ValueError:
            axle = None
        if axle not in AXLES:
            raise SweepError(f'best_damping_axles: {item!r} is not an axle 1-4')
        axles.append(axle)
    return tuple(sorted(set(axles)))


@dataclass(frozen=True)
class Block:
    """
    One Cartesian grid of a sweep.

    Attributes
    ----------
    name : str
        Label of the block's rows (``'fig2'``, ``'sweep'``).
    axes : tuple
        ``((axis, (value, ...)), ...)``: parameter axes in the unit their name states.
    speeds_kmh : tuple of float
        Speeds [km/h].
    tracks : tuple
        ORE track levels: ``'low'``, ``'high'`` or A [m rad].
    best_axles : tuple of int
        Axles whose best primary damping is searched on each curve (may be empty).

    """

    name: str
    axes: tuple
    speeds_kmh: tuple
    tracks: tuple = ('low',)
    best_axles: tuple = (4,)

    def __post_init__(self):
        """Check the axis names, values, speeds and axles (errors name the axis)."""
        names = [axis for axis, _ in self.axes]
        for axis in names:
            if axis not in axis_names():
                raise SweepError(f'unknown parameter {axis!r}; known: {", ".join(axis_names())}')
        duplicates = sorted({axis for axis in names if names.count(axis) > 1})
        if duplicates:
            raise SweepError(f'parameter(s) {duplicates} given twice')
        for axis, twin in _SAME_QUANTITY.items():
            if axis in names and twin in names:
                raise SweepError(f'{axis} and {twin} are the same quantity: sweep one of them')
        for axis, values in self.axes:
            if not values:
                raise SweepError(f'{axis}: no values given')
            if axis in field_names() and field_metadata(axis)['integer']:
                fractional = [value for value in values if value != int(value)]
                if fractional:
                    raise SweepError(f'{axis}: {fractional[0]!r} is not an integer')
        if not self.speeds_kmh:
            raise SweepError('speed_kmh: no values given')
        for speed in self.speeds_kmh:
            if not speed > 0.0:
                raise SweepError(f'speed_kmh: {speed!r} must be a positive speed [km/h]')
        if not self.tracks:
            raise SweepError('track_level: no values given')
        parse_axles(list(self.best_axles))

    @property
    def case_count(self):
        """Return the number of cases (rows) of the block."""
        count = len(self.speeds_kmh) * len(self.tracks)
        for _, values in self.axes:
            count *= len(values)
        return count


@dataclass(frozen=True)
class Curve:
    """
    The cases of one parameter set, speed and track that differ only in zeta_b.

    ``inputs`` are the block's axis values of the curve (``((axis, value), ...)``), ``first``
    the number of its first case in the sweep.
    """

    block: str
    first: int
    inputs: tuple
    params: object
    speed_kmh: float
    track: object
    damping_ratios: tuple
    best_axles: tuple
    n_points: int
    tolerance: float

    @property
    def cost(self):
        """Return the work of the curve in sigma_Q evaluations (for sizing tasks)."""
        return len(self.damping_ratios) + BEST_SEARCH_CASES * len(self.best_axles)


def apply_axes(params, inputs):
    """
    Return ``params`` with the axis values ``inputs`` (``((axis, value), ...)``) applied.

    Fields (and the full wheelbases) first, the damping ratios last: a ratio holds when a mass
    or stiffness of the same case changes (its coefficient follows them), as in the paper.
    """
    fields, ratios = {}, {}
    for axis, value in inputs:
        if axis in DAMPING_RATIO_KEYS:
            ratios[axis.split('_')[0]] = value
        elif axis in WHEELBASE_AXES:
            fields[WHEELBASE_AXES[axis]] = value / 2.0
        else:
            fields[axis] = int(value) if field_metadata(axis)['integer'] else value
    varied = params.replace(**fields) if fields else params
    return varied.with_damping_ratios(**ratios) if ratios else varied


def axis_value(params, axis):
    """Return the value the axis ``axis`` has in ``params`` (for the columns of other blocks)."""
    if axis in DAMPING_RATIO_KEYS:
        return float(getattr(params, axis))
    if axis in WHEELBASE_AXES:
        return 2.0 * getattr(params, WHEELBASE_AXES[axis])
    return getattr(params, axis)


@dataclass(frozen=True)
class SweepSpec:
    """
    A parameter sweep: blocks on a base parameter set, with the integration settings.

    Attributes
    ----------
    blocks : tuple of Block
        The grids, in row order.
    params : VehicleTrackParameters
        The base parameter set the axes vary.
    n_points : int
        Integration points of each sigma_Q.
    tolerance : float
        Absolute tolerance of the best-damping minimiser in zeta_b.

    """

    blocks: tuple
    params: object
    n_points: int = DEFAULT_FREQUENCY_POINTS
    tolerance: float = 1e-4

    def __post_init__(self):
        """Check the settings and that every case is a valid parameter set."""
        if not self.blocks:
            raise SweepError('the sweep has no blocks')
        names = [block.name for block in self.blocks]
        if len(set(names)) != len(names):
            raise SweepError(f'block names {names} repeat')
        if isinstance(self.n_points, bool) or not isinstance(self.n_points, int) \
                or self.n_points < 16:
            raise SweepError(f'n_points = {self.n_points!r} must be an integer >= 16')
        if not (math.isfinite(self.tolerance) and self.tolerance > 0.0):
            raise SweepError(f'tolerance = {self.tolerance!r} must be a positive number')

    @property
    def case_count(self):
        """Return the number of cases (rows) of the sweep."""
        return sum(block.case_count for block in self.blocks)

    @property
    def columns(self):
        """Return the input axis columns of every block, in order of appearance."""
        columns = []
        for block in self.blocks:
            for axis, _ in block.axes:
                if axis != PRIMARY_RATIO_AXIS and axis not in columns:
                    columns.append(axis)
        return columns

    @property
    def best_axles(self):
        """Return the axles any block searches the best damping of."""
        return tuple(sorted({axle for block in self.blocks for axle in block.best_axles}))

    def curves(self):
        """
        Return every curve of the sweep, in row order.

        Raises
        ------
        SweepError
            When a case is not a valid parameter set (names the block, axis values, reason).

        """
        curves, first = [], 0
        for block in self.blocks:
            axes = [(axis, values) for axis, values in block.axes if axis != PRIMARY_RATIO_AXIS]
            ratios = dict(block.axes).get(PRIMARY_RATIO_AXIS)
            for point in itertools.product(*(values for _, values in axes)):
                inputs = tuple((axis, value) for (axis, _), value in zip(axes, point))
                try:
                    params = apply_axes(self.params, inputs)
                    damping = (tuple(ratios) if ratios is not None
                               else (params.primary_damping_ratio,))
                    for ratio in damping:
                        params.with_damping_ratios(primary=ratio)
                except ParameterError as exc:
                    case = ', '.join(f'{axis} = {value!r}' for axis, value in inputs)
                    raise SweepError(f'block {block.name} ({case or "base"}): {exc}') from None
                for track in block.tracks:
                    for speed_kmh in block.speeds_kmh:
                        curves.append(Curve(block.name, first, inputs, params, float(speed_kmh),
                                            track, damping, block.best_axles, self.n_points,
                                            self.tolerance))
                        first += len(damping)
        return curves


@dataclass(frozen=True)
class CurveResult:
    """sigma_Q1..4 [N] of a curve, shape (n_ratios, 4), and its best dampings by axle."""

    sigma_n: np.ndarray
    best: dict


def evaluate_curve(curve):
    """Compute one curve: sigma_Q over its damping ratios and the best damping per axle."""
    speed_mps = curve.speed_kmh / 3.6
    sigma = sigma_q_sweep(curve.params, [speed_mps], curve.damping_ratios, curve.track,
                          n_points=curve.n_points)[0]
    search = DampingSearch(tolerance=curve.tolerance)
    best = {axle: best_primary_damping(curve.params, speed_mps, axle, curve.track,
                                       n_points=curve.n_points, search=search)
            for axle in curve.best_axles}
    return CurveResult(sigma, best)


def evaluate_curves(curves):
    """Compute a task's curves (the function a worker runs); returns their results in order."""
    return [evaluate_curve(curve) for curve in curves]


def at_search_bound(ratio, bounds=DEFAULT_DAMPING_BOUNDS):
    """Tell whether a best damping ratio sits at a bound of its search (no interior minimum)."""
    return ratio < bounds[0] + 1e-3 or ratio > bounds[1] - 1e-3


def track_name(track):
    """Return a track level as the table writes it: 'low', 'high' or A [m rad] as text."""
    return track if isinstance(track, str) else repr(float(track))


def curve_rows(spec, curve, result):
    """
    Return the table rows of one computed curve.

    Columns: ``case``, ``block``, the input axes of every block (this block's values, or the
    value the parameter has in this case), ``primary_damping_ratio``, ``speed_kmh``,
    ``track_level``, ``track_a_m_rad``, ``sigma_q_axle_<i>_n`` [N] and, for each axle any block
    searches, ``best_primary_damping_ratio_axle_<i>``, ``sigma_q_axle_<i>_min_n`` [N] and
    ``best_at_search_bound_axle_<i>`` (yes/no; empty where this block does not search it).
    """
    inputs = dict(curve.inputs)
    common = {'block': curve.block}
    for axis in spec.columns:
        common[axis] = inputs[axis] if axis in inputs else axis_value(curve.params, axis)
    best_columns = {}
    for axle in spec.best_axles:
        best = result.best.get(axle)
        best_columns[f'best_primary_damping_ratio_axle_{axle}'] = (
            None if best is None else best.primary_damping_ratio)
        best_columns[f'sigma_q_axle_{axle}_min_n'] = None if best is None else best.sigma_n
        best_columns[f'best_at_search_bound_axle_{axle}'] = (
            None if best is None else ('yes' if at_search_bound(best.primary_damping_ratio)
                                       else 'no'))
    rows = []
    for offset, (ratio, sigmas) in enumerate(zip(curve.damping_ratios, result.sigma_n)):
        row = {'case': curve.first + offset}
        row.update(common)
        row.update({PRIMARY_RATIO_AXIS: float(ratio), 'speed_kmh': curve.speed_kmh,
                    'track_level': track_name(curve.track),
                    'track_a_m_rad': float(track_level(curve.track))})
        row.update({f'sigma_q_axle_{axle}_n': float(sigmas[axle - 1]) for axle in AXLES})
        row.update(best_columns)
        rows.append(row)
    return rows


#: Keys of a block in a sweep file, and of the file itself.
BLOCK_KEYS = ('name', 'grid', 'speed_kmh', 'track_level', 'best_damping_axles')
FILE_KEYS = ('params', 'n_points', 'tolerance', 'blocks') + BLOCK_KEYS[1:]


def block_from_dict(values, name='sweep', source='sweep'):
    """Build a :class:`Block` from a mapping of :data:`BLOCK_KEYS` (a sweep file's block)."""
    if not isinstance(values, dict):
        raise SweepError(f'{source}: a block must be a mapping, got {type(values).__name__}')
    unknown = sorted(set(values) - set(BLOCK_KEYS))
    if unknown:
        raise SweepError(f'{source}: unknown key(s) {unknown}; known: {list(BLOCK_KEYS)}')
    grid = values.get('grid') or {}
    if not isinstance(grid, dict):
        raise SweepError(f'{source}: grid must map parameter names to values')
    try:
        return Block(str(values.get('name', name)),
                     tuple((str(axis), parse_values(axis, spec)) for axis, spec in grid.items()),
                     parse_values('speed_kmh', values.get('speed_kmh', 250.0)),
                     parse_tracks(values.get('track_level', 'low')),
                     parse_axles(values.get('best_damping_axles', [4])))
    except SweepError as exc:
        raise SweepError(f'{source}: {exc}') from None


def load_sweep_spec(path, params=None, n_points=None):
    """
    Read a sweep file (YAML): ``blocks`` (a list of blocks) or one block's keys at the top.

    ``params`` (a parameter file, relative to the sweep file) sets the base parameter set; the
    argument ``params`` replaces it, ``n_points`` the file's ``n_points``.
    """
    document = read_yaml(path, SweepError, 'sweep file')
    if not isinstance(document, dict):
        raise SweepError(f'{path}: a sweep file must be a mapping (see config/sweeps/)')
    unknown = sorted(set(document) - set(FILE_KEYS))
    if unknown:
        raise SweepError(f'{path}: unknown key(s) {unknown}; known: {list(FILE_KEYS)}')
    if 'blocks' in document:
        if any(key in document for key in BLOCK_KEYS[1:]):
            raise SweepError(f'{path}: give blocks, or the keys of one block at the top, not both')
        if not isinstance(document['blocks'], list) or not document['blocks']:
            raise SweepError(f'{path}: blocks must be a non-empty list')
        blocks = tuple(block_from_dict(block, f'block{number}', f'{path}: block {number}')
                       for number, block in enumerate(document['blocks'], start=1))
    else:
        blocks = (block_from_dict({key: document[key] for key in BLOCK_KEYS[1:]
                                   if key in document}, source=str(path)),)
    if params is None:
        params_file = document.get('params')
        params = VehicleTrackParameters() if params_file is None else (
            VehicleTrackParameters.from_yaml(os.path.join(os.path.dirname(str(path)),
                                                          str(params_file))))
    points = document.get('n_points', DEFAULT_FREQUENCY_POINTS) if n_points is None \
        else n_points
    tolerance = _number('tolerance', document.get('tolerance', 1e-4))
    try:
        return SweepSpec(blocks, params, points, tolerance)
    except SweepError as exc:
        raise SweepError(f'{path}: {exc}') from None
