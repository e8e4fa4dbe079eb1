"""
What the streaming engine gives back: its outputs (forces and accelerations) and loss kind.

The engine's results as one value type, for the node, ``process`` and the tests alike; the
input limits and sample checks are :mod:`vt_dynamics.engine.input_checks`.
"""

from dataclasses import dataclass, field

import numpy as np

from vt_dynamics import contract

from vt_dynamics.engine.force_model import ACCELERATION_POINTS, N_FORCE_OUTPUTS

#: Counted in samples, not events: input that never reached the engine (a transport loss
#: reported by :meth:`StreamingEngine.mark_input_lost`); the next sample re-synchronises.
INPUT_LOST = contract.INPUT_LOST


_NO_STAMPS = np.empty(0, dtype=np.int64)
_NO_STAMPS.flags.writeable = False
_NO_OUTPUTS = np.empty((0, N_FORCE_OUTPUTS + len(ACCELERATION_POINTS)))
_NO_OUTPUTS.flags.writeable = False


@dataclass
class EngineOutput:
    """
    What one :meth:`StreamingEngine.push` produced.

    Attributes
    ----------
    stamps_ns : numpy.ndarray
        Output stamps t_origin + k dt [ns], int64, shape (n,).
    forces_n : numpy.ndarray
        Delta Q_1..4 per wheel [N], shape (n, 4).
    events : list of tuple
        ``(kind, sample_index_in_batch, message)`` for every rejected sample and every
        re-synchronisation, in order.
    accelerations_up_mps2 : numpy.ndarray
        Vertical carbody acceleration at :data:`.force_model.ACCELERATION_POINTS` (above the
        front pivot, centre, above the rear pivot) [m/s^2, positive up, REP 103], shape (n, 3),
        at the same stamps; NaN (not known) when the output was made without them.

    """

    stamps_ns: np.ndarray
    forces_n: np.ndarray
    events: list = field(default_factory=list)
    accelerations_up_mps2: np.ndarray = None

    def __post_init__(self):
        """Give an output made without accelerations NaN ones, shape (n, 3): not known."""
        if self.accelerations_up_mps2 is None:
            self.accelerations_up_mps2 = np.full((len(self.stamps_ns), len(ACCELERATION_POINTS)),
                                                 np.nan)


def engine_output(steps, events):
    """
    Return the :class:`EngineOutput` of ``steps`` (stamps, model outputs) or of none (None).

    The model's output columns are split into the forces and the accelerations (views).
    """
    if steps is None:
        return EngineOutput(_NO_STAMPS, _NO_OUTPUTS[:, :N_FORCE_OUTPUTS], events,
                            _NO_OUTPUTS[:, N_FORCE_OUTPUTS:])
    stamps, outputs = steps
    return EngineOutput(stamps, outputs[:, :N_FORCE_OUTPUTS], events,
                        outputs[:, N_FORCE_OUTPUTS:])
