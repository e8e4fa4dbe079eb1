"""
Input plausibility: the limits on irregularity samples and the verdict on one sample.

What a sample must satisfy before the engine takes it (finite, plausible, in order), apart
from how the engine then steps: the node counts the verdicts, and the bag readers reuse them.
"""

from dataclasses import dataclass
import math

from vt_dynamics.checks import require_positive
from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.engine.force_model import EngineError

#: Kinds of rejected samples, as counted and reported.
REJECTION_KINDS = (
    'non_finite',
    'implausible_irregularity',
    'stamp_backwards',
    'chainage_backwards',
    'chainage_repeated',
    'speed_out_of_range',
)
#: Accepted samples that start a new synchronised segment.
RESYNC_KINDS = ('gap',)


@dataclass(frozen=True)
class InputLimits:
    """Plausibility limits for incoming irregularity samples (each positive and finite)."""

    #: Largest accepted |z| [m].
    max_irregularity_m: float = 0.1
    #: Largest accepted implied speed between consecutive samples [m/s].
    max_speed_mps: float = 120.0
    #: A chainage step above this starts a re-synchronisation [m].
    max_gap_m: float = 5.0
    #: A time step above this starts a re-synchronisation [s].
    max_gap_s: float = 2.0

    def __post_init__(self):
        """Check every limit is positive and finite (:func:`vt_dynamics.checks`)."""
        for name, unit in (('max_irregularity_m', 'm'), ('max_speed_mps', 'm/s'),
                           ('max_gap_m', 'm'), ('max_gap_s', 's')):
            try:
                require_positive(name, getattr(self, name), unit)
            except ValueError as exc:
                raise EngineError(str(exc)) from None


def classify_sample(limits, stamp, x, z, has_prev, prev_t, prev_x):
    """Judge one sample against the last accepted one: None if good, else (kind, message)."""
    if not (math.isfinite(x) and math.isfinite(z)):
        return 'non_finite', f'non-finite sample (chainage {x!r} m, z {z!r} m)'
    if abs(z) > limits.max_irregularity_m:
        return 'implausible_irregularity', (
            f'irregularity {z!r} m beyond the plausibility limit '
            f'{limits.max_irregularity_m!r} m')
    if not has_prev:
        return None
    dt_s = (int(stamp) - int(prev_t)) / NANOSECONDS_PER_SECOND
    dx = float(x) - float(prev_x)
    if dt_s < 0:
        return 'stamp_backwards', f'stamp goes backwards by {-dt_s!r} s'
    if dx < 0:
        return 'chainage_backwards', f'chainage goes backwards by {-dx!r} m (to {x!r} m)'
    if dx == 0:
        return 'chainage_repeated', f'chainage {x!r} m repeated'
    if dt_s > limits.max_gap_s or dx > limits.max_gap_m:
        return 'gap', (f'gap of {dx!r} m / {dt_s!r} s (limits {limits.max_gap_m!r} m, '
                       f'{limits.max_gap_s!r} s): re-synchronising')
    speed = dx / dt_s if dt_s > 0 else math.inf
    if speed <= limits.max_speed_mps:
        return None
    return 'speed_out_of_range', (
        f'implied speed {speed!r} m/s outside (0, {limits.max_speed_mps!r}] m/s')
