"""
The streaming engine: irregularity samples in, per-axle wheel forces and accelerations out.

One engine path serves the live node, ``vt-dynamics process`` and the tests, so live and
offline outputs are equal bit for bit. Its parts, by concept:

- :mod:`~vt_dynamics.engine.streaming`: :class:`StreamingEngine`, the push interface (stamps,
  gaps, resynchronisation, the output grid);
- :mod:`~vt_dynamics.engine.force_model`: the discretised vehicle-track state space, stepped
  in anchored blocks of precomputed lifted matrices;
- :mod:`~vt_dynamics.engine.hertz_contact`: the nonlinear, unilateral Hertz contact option;
- :mod:`~vt_dynamics.engine.profile_window`: the recent samples and their streaming C2 cubic;
- :mod:`~vt_dynamics.engine.input_checks`: the plausibility limits on an input sample;
- :mod:`~vt_dynamics.engine.outputs`: what the engine gives back.

The names below are the engine's public API; import them from ``vt_dynamics.engine``.
"""

from vt_dynamics.engine.force_model import (ACCELERATION_POINTS, check_substeps,
                                            DEFAULT_BLOCK_STEPS, DEFAULT_SUBSTEPS,
                                            DiscreteForceModel, EngineError, MAX_SUBSTEPS,
                                            N_FORCE_OUTPUTS, rate_to_period_ns)
from vt_dynamics.engine.hertz_contact import CONTACT_LAWS, HertzForceModel, HertzLaw
from vt_dynamics.engine.input_checks import (classify_sample, InputLimits, REJECTION_KINDS,
                                             RESYNC_KINDS)
from vt_dynamics.engine.outputs import engine_output, EngineOutput, INPUT_LOST
from vt_dynamics.engine.profile_window import (ProfileWindow, SPLINE_LAG_SAMPLES,
                                               SPLINE_START_SAMPLES)
from vt_dynamics.engine.streaming import StreamingEngine

__all__ = ['ACCELERATION_POINTS', 'check_substeps', 'classify_sample', 'CONTACT_LAWS',
           'DEFAULT_BLOCK_STEPS', 'DEFAULT_SUBSTEPS', 'DiscreteForceModel', 'engine_output',
           'EngineError', 'EngineOutput', 'HertzForceModel', 'HertzLaw', 'INPUT_LOST',
           'InputLimits', 'MAX_SUBSTEPS', 'N_FORCE_OUTPUTS', 'ProfileWindow', 'rate_to_period_ns',
           'REJECTION_KINDS', 'RESYNC_KINDS', 'SPLINE_LAG_SAMPLES', 'SPLINE_START_SAMPLES',
           'StreamingEngine']
