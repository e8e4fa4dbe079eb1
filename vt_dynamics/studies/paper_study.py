"""
The parameter study of Section 4: damping sweeps, best dampings and curve crossings.

Each figure of the paper is a family of curves sigma_Q(zeta_b) at a speed, one per value of a
varied parameter (speed in Fig. 2; secondary damping ratio, axle mass, bogie wheelbase and
carbody wheelbase at 250 km/h in Figs. 3-6). This module computes them (numpy/scipy only);
the command line renders CSV, figures and the comparison with the paper.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from vt_dynamics.model.frequency import DEFAULT_DAMPING_BOUNDS, DEFAULT_FREQUENCY_POINTS, sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.hertz_report import hertz_cases
from vt_dynamics.studies.p2_report import p2_case
from vt_dynamics.studies.parameter_sweep import (Block, evaluate_curve, PRIMARY_RATIO_AXIS,
                                                 SweepSpec)

#: The paper's primary damping grid of Figs. 2-6: 0.03 to 0.40 in steps of 0.01 (38 values).
PAPER_DAMPING_GRID = np.round(np.arange(3, 41) * 0.01, 2)
#: Speeds of Fig. 2 [km/h].
FIG2_SPEEDS_KMH = (100.0, 150.0, 200.0, 250.0, 300.0)
#: Reference speed of Figs. 3-6 [km/h].
REFERENCE_SPEED_KMH = 250.0
#: The axle the paper studies in Figs. 3-6 (the rear axle, largest forces).
STUDIED_AXLE = 4


@dataclass(frozen=True)
class Variation:
    """
    One varied parameter of Figs. 3-6.

    ``values`` are in the unit the paper quotes (e.g. ``2a_b`` in m); ``apply`` maps a value
    onto a parameter set.
    """

    figure: str
    key: str
    title: str
    symbol: str
    unit: str
    values: tuple

    def apply(self, params, value):
        """Return ``params`` with this parameter set to ``value`` (paper unit)."""
        if self.key == 'secondary_damping_ratio':
            return params.with_damping_ratios(secondary=value)
        if self.key == 'wheelset_mass_kg':
            return params.replace(wheelset_mass_kg=value)
        if self.key == 'bogie_wheelbase_m':
            return params.replace(bogie_semi_wheelbase_m=value / 2.0)
        if self.key == 'carbody_wheelbase_m':
            return params.replace(carbody_semi_wheelbase_m=value / 2.0)
        raise ValueError(f'unknown variation key {self.key!r}')


#: Figs. 3-6 of the paper, in order.
PAPER_VARIATIONS = (
    Variation('fig3', 'secondary_damping_ratio', 'secondary suspension damping ratio',
              'zeta_c', '', (0.1, 0.2, 0.3)),
    Variation('fig4', 'wheelset_mass_kg', 'axle mass', 'm_w', 'kg', (1400.0, 1600.0, 1800.0)),
    Variation('fig5', 'bogie_wheelbase_m', 'bogie wheelbase', '2a_b', 'm', (2.3, 2.56, 2.8)),
    Variation('fig6', 'carbody_wheelbase_m', 'carbody wheelbase', '2a_c', 'm',
              (17.0, 19.0, 21.0)),
)


@dataclass(frozen=True)
class SweepCurve:
    """
    sigma_Q1..4 against the primary damping ratio for one parameter set and speed.

    Attributes
    ----------
    figure : str
        ``'fig2'`` ... ``'fig6'``.
    key : str
        The varied quantity (``'speed_kmh'`` for Fig. 2, else :attr:`Variation.key`).
    value : float
        Its value in the paper's unit.
    speed_kmh : float
        Vehicle speed [km/h].
    params : VehicleTrackParameters
        The parameter set (its own primary damping is irrelevant: it is swept).
    damping_ratios : numpy.ndarray
        zeta_b grid [1], shape (n_ratios,).
    sigma_n : numpy.ndarray
        sigma_Q1..4 [N], shape (n_ratios, 4).
    best : dict
        Axle (1..4) -> :class:`vt_dynamics.model.frequency.BestDamping` from the minimiser,
        for the axles the figure shows.

    """

    figure: str
    key: str
    value: float
    speed_kmh: float
    params: VehicleTrackParameters
    damping_ratios: np.ndarray
    sigma_n: np.ndarray
    best: dict


@dataclass(frozen=True)
class StudyResult:
    """All curves of Figs. 2-6, the reference forces, the Fig. 5 crossings, the P2 case."""

    params: VehicleTrackParameters
    track: object
    n_points: int
    reference_sigma_n: np.ndarray
    curves: tuple
    crossings: dict
    #: The dipped joint's P2 (:class:`.p2_report.P2Case`), or None when not computed.
    p2: object = None
    #: The Hertz contact cases (:func:`.hertz_report.hertz_cases`), or None when not computed.
    hertz: object = None

    def figure_curves(self, figure):
        """Return the curves of one figure, in the paper's order."""
        return [curve for curve in self.curves if curve.figure == figure]

    def curve(self, figure, value):
        """Return the curve of ``figure`` whose varied value equals ``value``."""
        for curve in self.figure_curves(figure):
            if np.isclose(curve.value, value):
                return curve
        raise KeyError(f'{figure} has no curve for {value!r}')


def kmh_to_mps(speed_kmh):
    """Convert km/h to m/s."""
    return float(speed_kmh) / 3.6


@dataclass(frozen=True)
class CrossingScan:
    """The scan of :func:`curve_crossings`: ``points`` values of zeta_b over ``bounds``."""

    bounds: tuple = DEFAULT_DAMPING_BOUNDS
    points: int = 30


def curve_crossings(params_a, params_b, speed_mps, axle=STUDIED_AXLE, track='low',
                    n_points=DEFAULT_FREQUENCY_POINTS, scan=CrossingScan()):
    """
    Primary damping ratios where the sigma_Q(zeta_b) curves of two parameter sets cross.

    Sign changes of the difference are bracketed on the ``scan`` (:class:`CrossingScan`) and
    refined with Brent's method to 1e-6.

    Returns
    -------
    tuple of float
        The crossing ratios zeta_b [1], ascending (empty if the curves do not cross).

    """
    axle_index = axle - 1

    def difference(ratio):
        return float(sigma_q(params_a.with_damping_ratios(primary=ratio), speed_mps, track,
                             n_points=n_points)[axle_index]
                     - sigma_q(params_b.with_damping_ratios(primary=ratio), speed_mps, track,
                               n_points=n_points)[axle_index])

    ratios = np.linspace(scan.bounds[0], scan.bounds[1], int(scan.points))
    values = [difference(ratio) for ratio in ratios]
    crossings = []
    for low, high, f_low, f_high in zip(ratios[:-1], ratios[1:], values[:-1], values[1:]):
        if f_low == 0.0:
            crossings.append(float(low))
        elif f_low * f_high < 0.0:
            crossings.append(float(brentq(difference, low, high, xtol=1e-6)))
    return tuple(crossings)


@dataclass(frozen=True)
class StudyPlan:
    """What :func:`run_study` computes (the defaults are the paper's Section 4)."""

    #: Reference parameter set (None: Table 1).
    params: VehicleTrackParameters = None
    #: ORE level preset or A [m rad].
    track: object = 'low'
    #: Integration points of each sigma_Q.
    n_points: int = DEFAULT_FREQUENCY_POINTS
    #: The zeta_b grid of the curves, shape (n_ratios,).
    damping_ratios: object = field(default_factory=lambda: PAPER_DAMPING_GRID)
    #: Speeds of Fig. 2 [km/h].
    speeds_kmh: tuple = FIG2_SPEEDS_KMH
    #: Figs. 3-6 (varied at :data:`REFERENCE_SPEED_KMH`).
    variations: tuple = PAPER_VARIATIONS
    #: Absolute tolerance of the best-damping minimiser in zeta_b.
    tolerance: float = 1e-4
    #: Axles whose best damping is searched on each Fig. 2 curve.
    fig2_best_axles: tuple = (1, 2, 3, 4)
    #: Scan points that bracket the Fig. 5 crossings before refinement.
    crossing_scan: int = 30
    #: Also run the P2 case (a dipped joint through the engine and a Radau reference, about 10 s;
    #: :mod:`.p2_report`).
    p2: bool = True
    #: Also run the Hertz contact cases (:func:`.hertz_report.hertz_cases`, about a minute).
    hertz: bool = False

    def reference_params(self):
        """Return the reference parameter set (Table 1 when none is given)."""
        return VehicleTrackParameters() if self.params is None else self.params


def paper_sweep_spec(plan=StudyPlan()):
    """
    Return Figs. 2-6 as a parameter sweep, one block per figure (``paper_figures.yaml``).

    Fig. 2 sweeps the speed, Figs. 3-6 their parameter at :data:`REFERENCE_SPEED_KMH`; every
    block sweeps the plan's ``damping_ratios`` (:class:`StudyPlan`, as for :func:`run_study`).
    """
    ratios = tuple(float(ratio) for ratio in np.asarray(plan.damping_ratios, dtype=float))
    damping = (PRIMARY_RATIO_AXIS, ratios)
    blocks = [Block('fig2', (damping,), tuple(float(v) for v in plan.speeds_kmh), (plan.track,),
                    tuple(plan.fig2_best_axles))]
    for variation in plan.variations:
        blocks.append(Block(variation.figure,
                            ((variation.key, tuple(float(v) for v in variation.values)), damping),
                            (REFERENCE_SPEED_KMH,), (plan.track,), (STUDIED_AXLE,)))
    return SweepSpec(tuple(blocks), plan.reference_params(), int(plan.n_points),
                     float(plan.tolerance))


def study_curves(spec, results):
    """Return the :class:`SweepCurve` objects of a computed paper sweep (results in order)."""
    curves = []
    for curve, result in zip(spec.curves(), results):
        key, value = curve.inputs[0] if curve.inputs else ('speed_kmh', curve.speed_kmh)
        curves.append(SweepCurve(curve.block, key, float(value), curve.speed_kmh, curve.params,
                                 np.asarray(curve.damping_ratios, dtype=float), result.sigma_n,
                                 result.best))
    return curves


def run_study(plan=StudyPlan(), progress=None):
    """
    Compute every curve of Figs. 2-6 with the best dampings and the Fig. 5 crossings.

    Parameters
    ----------
    plan : StudyPlan
        What to compute (default: the paper's Section 4 with Table 1).
    progress : callable, optional
        Called with a short status string before each step.

    Returns
    -------
    StudyResult

    """
    params, track, n_points = plan.reference_params(), plan.track, plan.n_points
    report = progress if progress is not None else (lambda message: None)
    reference_speed = kmh_to_mps(REFERENCE_SPEED_KMH)
    # The curves are the sweep's (the same functions, one curve per task).
    spec = paper_sweep_spec(plan)
    results = []
    for curve in spec.curves():
        value = f'{curve.inputs[0][0]} = {curve.inputs[0][1]:g}' if curve.inputs else (
            f'{curve.speed_kmh:g} km/h')
        report(f'{curve.block}: {value}, {len(curve.damping_ratios)} damping values')
        results.append(evaluate_curve(curve))
    curves = study_curves(spec, results)

    crossings = _bogie_crossings(plan, params, report)
    reference_sigma = sigma_q(params, reference_speed, track, n_points=n_points)
    p2_result = None
    if plan.p2:
        report('P2: a dipped joint through the engine and a Radau reference')
        p2_result = p2_case(params)
    hertz = None
    if plan.hertz:
        # The Hertz contact cases (issue 23): a stiff reference (LSODA) through lift-offs.
        hertz = hertz_cases(params, report)
    return StudyResult(params, track, int(n_points), reference_sigma, tuple(curves), crossings,
                       p2_result, hertz)


def _bogie_crossings(plan, params, report):
    """Return {2a_b [m]: crossings with the reference curve} of the Fig. 5 variation."""
    crossings = {}
    bogie = next((v for v in plan.variations if v.key == 'bogie_wheelbase_m'), None)
    reference_value = 2.0 * params.bogie_semi_wheelbase_m
    if bogie is None or not np.any(np.isclose(bogie.values, reference_value)):
        return crossings
    for value in bogie.values:
        if np.isclose(value, reference_value):
            continue
        report(f'fig5: crossing of 2a_b = {value:g} m with {reference_value:g} m')
        crossings[float(value)] = curve_crossings(
            bogie.apply(params, value), params, kmh_to_mps(REFERENCE_SPEED_KMH), STUDIED_AXLE,
            plan.track, n_points=plan.n_points, scan=CrossingScan(points=plan.crossing_scan))
    return crossings
