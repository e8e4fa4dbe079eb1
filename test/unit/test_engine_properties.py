"""
Property-based tests of the streaming engine's input checks, through its public API only.

Samples come from outside (a topic, a bag): any stamps (backwards, repeated, jumps, near the
int64 limits), chainages and heights (NaN, inf, huge, backwards, repeated). ``push`` and
``push_sample`` either return a valid :class:`EngineOutput` or raise the documented error;
the engine never outputs a non-finite force or acceleration, its output stamps are int64 on
the output grid and increasing, the batch and the live path agree, and ``mark_input_lost``
restarts cleanly. Only ``push``, ``push_sample``, ``mark_input_lost`` and ``EngineOutput``
are used (the engine's internals are being rewritten).
"""

import copy

from hypothesis import given, strategies as st
import numpy as np
import pytest

from vt_dynamics.engine import EngineOutput, StreamingEngine
from vt_dynamics.model.parameters import VehicleTrackParameters

INT64 = np.iinfo(np.int64)
#: A clean run: 250 km/h, a sample every 0.5 m (7.2 ms); the rear axle (21.56 m behind) has
#: profile after ~45 samples, so a few hundred samples give outputs.
SPEED_MPS = 250.0 / 3.6
SPACING_M = 0.5


@pytest.fixture(scope='module')
def pristine():
    """Build one engine to copy (building costs about a second, a deep copy microseconds)."""
    return StreamingEngine(VehicleTrackParameters())


def fresh(pristine):
    return copy.deepcopy(pristine)


BAD_FLOATS = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.5, -0.5, 5e-324])
#: What can happen to one sample of a clean run.
DAMAGE = st.one_of(
    st.tuples(st.just('z'), BAD_FLOATS),
    st.tuples(st.just('x'), BAD_FLOATS),
    st.tuples(st.just('dx'), st.floats(-10.0, 10.0)),        # chainage step changed [m]
    st.tuples(st.just('dt'), st.integers(-10 ** 10, 10 ** 10)),  # stamp moved [ns]
    st.tuples(st.just('jump'), st.integers(-10 ** 10, 10 ** 10)),  # every later stamp moved
    st.tuples(st.just('repeat'), st.just(0)),                 # the previous sample again
)


class Run:
    """A damaged clean run, built from its recipe (the repr hypothesis prints)."""

    def __init__(self, n, origin, start_m, damages):
        self.recipe = (n, origin, start_m, damages)
        chainage = start_m + SPACING_M * np.arange(n)
        z = 1e-3 * np.sin(0.7 * np.arange(n))
        offsets = [round(SPACING_M * k / SPEED_MPS * 1e9) for k in range(n)]
        for index, (kind, value) in damages:
            if kind == 'z':
                z[index] = value
            elif kind == 'x':
                chainage[index] = value
            elif kind == 'dx':
                chainage[index:] += value
            elif kind == 'dt':
                offsets[index] += value
            elif kind == 'jump':
                offsets[index:] = [offset + value for offset in offsets[index:]]
            elif index > 0:
                chainage[index], z[index], offsets[index] = (chainage[index - 1], z[index - 1],
                                                             offsets[index - 1])
        stamps = [min(max(origin + offset, INT64.min), INT64.max) for offset in offsets]
        self.arrays = np.array(stamps, dtype=np.int64), chainage, z

    def __repr__(self):
        return 'Run(n=%r, origin=%r, start_m=%r, damages=%r)' % self.recipe


@st.composite
def damaged_runs(draw, max_samples=240):
    """(stamps int64, chainage, z) of a clean run with damaged samples, near any origin."""
    n = draw(st.integers(1, max_samples) | st.integers(100, max_samples))  # 100: outputs
    origin = draw(st.one_of(st.integers(0, 2 ** 62), st.sampled_from(
        [0, 1_700_000_000 * 10 ** 9, INT64.max - 10 ** 12, INT64.max - 10 ** 9, INT64.min])))
    start_m = draw(st.floats(-1e6, 1e6))
    damages = draw(st.lists(st.tuples(st.integers(0, n - 1), DAMAGE), max_size=6))
    return Run(n, origin, start_m, damages)


def check_output(engine, output):
    """Assert ``output`` is a valid EngineOutput."""
    assert isinstance(output, EngineOutput)
    n = output.stamps_ns.shape[0]
    assert output.stamps_ns.dtype == np.int64 and output.stamps_ns.shape == (n,)
    assert output.forces_n.shape == (n, 4)
    assert output.accelerations_up_mps2.shape == (n, 3)
    assert np.all(np.isfinite(output.forces_n)), output.forces_n
    assert np.all(np.isfinite(output.accelerations_up_mps2))
    stamps = [int(stamp) for stamp in output.stamps_ns]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), 'output stamps not increasing'
    if not any(kind in ('gap', 'input_lost') for kind, _, _ in output.events):
        # One segment: on its grid t_origin + k dt (a re-synchronisation starts a new one).
        assert all((b - a) % engine.period_ns == 0 for a, b in zip(stamps, stamps[1:])), \
            'output off the grid'
    for kind, index, message in output.events:
        assert isinstance(kind, str) and isinstance(message, str) and index >= 0


@given(run=damaged_runs())
def test_push_takes_any_samples_and_outputs_finite_forces(pristine, run):
    engine = fresh(pristine)
    check_output(engine, engine.push(*run.arrays))


@given(run=damaged_runs(max_samples=160))
def test_push_sample_takes_any_samples_and_equals_push(pristine, run):
    stamps, chainage, z = run.arrays
    batch_engine, live_engine = fresh(pristine), fresh(pristine)
    batch = batch_engine.push(stamps, chainage, z)
    check_output(batch_engine, batch)
    live = [live_engine.push_sample(t, x, h)
            for t, x, h in zip(stamps.tolist(), chainage.tolist(), z.tolist())]
    for output in live:
        check_output(live_engine, output)
    live_stamps = np.concatenate([output.stamps_ns for output in live])
    live_forces = np.concatenate([output.forces_n for output in live])
    assert [kind for o in live for kind, _, _ in o.events] == [
        kind for kind, _, _ in batch.events]
    assert np.array_equal(live_stamps, batch.stamps_ns)
    if live_forces.size:  # the tolerance of test_engine's live-equals-batch check
        assert np.max(np.abs(live_forces - batch.forces_n)) <= 1e-9 * max(
            np.max(np.abs(live_forces)), 1e-300)


@given(run=damaged_runs(max_samples=200), cut=st.floats(0.0, 1.0), lost=st.integers(1, 10 ** 6))
def test_input_lost_restarts_like_a_fresh_engine(pristine, run, cut, lost):
    stamps, chainage, z = run.arrays
    index = int(cut * stamps.size)
    engine = fresh(pristine)
    check_output(engine, engine.push(stamps[:index], chainage[:index], z[:index]))
    check_output(engine, engine.mark_input_lost(lost))
    after = engine.push(stamps[index:], chainage[index:], z[index:])
    check_output(engine, after)
    restarted = fresh(pristine).push(stamps[index:], chainage[index:], z[index:])
    assert np.array_equal(after.stamps_ns, restarted.stamps_ns)
    assert np.array_equal(after.forces_n, restarted.forces_n)


@given(lost=st.integers(-10 ** 6, 0))
def test_input_lost_of_nothing_is_refused(pristine, lost):
    with pytest.raises(ValueError, match='lost_samples'):
        fresh(pristine).mark_input_lost(lost)


@given(stamp=st.integers(INT64.min, INT64.max) | st.just(np.nan), x=st.floats(),
       z=st.floats())
def test_push_sample_takes_any_single_sample(pristine, stamp, x, z):
    engine = fresh(pristine)
    try:
        output = engine.push_sample(stamp, x, z)
    except ValueError:  # a NaN stamp is no integer
        assert np.isnan(stamp)
        return
    check_output(engine, output)
    if not (np.isfinite(x) and np.isfinite(z)):
        assert [kind for kind, _, _ in output.events] == ['non_finite']


# Found by the properties above (issue 21): stamps that are no int64 raised OverflowError
# (push_sample) or were cast to int64 min and accepted (push); both now raise ValueError.
@pytest.mark.parametrize('stamp', [np.inf, -np.inf, np.nan, 2 ** 63, -2 ** 63 - 1, 1.5])
def test_push_sample_refuses_a_stamp_that_is_no_int64_with_value_error(pristine, stamp):
    with pytest.raises(ValueError, match='stamp_ns'):
        fresh(pristine).push_sample(stamp, 0.0, 0.0)


def test_push_refuses_a_nan_stamp_and_keeps_its_state(pristine):
    engine = fresh(pristine)
    with pytest.raises(ValueError, match=r'stamps_ns\[0\]'):
        engine.push(np.array([np.nan, 1.0072e9]), [0.0, 0.5], [0.0, 0.0])
    assert engine.accepted_count == 0
    # Whole float stamps are stamps: accepted.
    engine.push(np.array([1.0e9, 1.0072e9]), [0.0, 0.5], [0.0, 0.0])
    assert engine.accepted_count == 2


@given(n=st.tuples(st.integers(0, 5), st.integers(0, 5), st.integers(0, 5)).filter(
    lambda shape: len(set(shape)) > 1))
def test_push_refuses_arrays_of_different_lengths(pristine, n):
    with pytest.raises(ValueError, match='1-D of equal length'):
        fresh(pristine).push(np.zeros(n[0], dtype=np.int64), np.zeros(n[1]), np.zeros(n[2]))
