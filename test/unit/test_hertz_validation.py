"""
The Hertz contact law against a stiff solver with events on the contact, next to the linear law.

Each case runs the engine as the node does (one sample per call, 1 kHz output, the default
substeps) under both laws, and an LSODA integration of the same continuous Hertz model with the
engine's own inputs (:mod:`vt_dynamics.studies.hertz_validation`). Figures are the leading wheel's
at the output instants: the contact-loss duration (samples with no contact force times 1 ms)
and the largest total force after the first of them (the landing impact).

- ORE low at 250 km/h (120 m here, 300 m on the validation page): no lift-off; the two laws
  within 1 % in force RMS, Hertz within 1 % of the reference (the linear law is right here, so both
  pass).
- A dipped joint (2 alpha = 20 mrad, 200 km/h) and a 50 mm wheel flat at 100 km/h: the Hertz
  law within 5 % in the loss duration and 3 % in the landing peak; the linear law, whose spring
  pulls the wheel down, misses (the check fails on it).
- The reference itself: LSODA and Radau give the same forces and contact losses on the wheel
  flat (the study uses LSODA for its speed).
"""

import numpy as np
import pytest

from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.hertz_validation import (compare_case, DURATION_TOLERANCE, PEAK_TOLERANCE,
                                                  REFERENCE_METHODS, RMS_TOLERANCE)

PARAMS = VehicleTrackParameters()
#: Every case integrates a stiff reference through a lift-off or a long track: 2-15 s each.
pytestmark = pytest.mark.slow


def error(value, reference):
    return value / reference - 1.0


@pytest.fixture(scope='module')
def joint():
    """Run the dipped joint through both laws and the reference (a few seconds)."""
    return compare_case(PARAMS, 'joint')


@pytest.fixture(scope='module')
def flat():
    """Run the wheel flat through both laws and the reference (a few seconds)."""
    return compare_case(PARAMS, 'flat')


def test_ore_track_both_laws_agree_and_hertz_matches_the_reference():
    # 120 m (1.7 s) here, 300 m on the validation page: the reference restarts every 0.2 ms.
    case = compare_case(PARAMS, 'ore', length_m=120.0)
    hertz, linear, reference = case['hertz_n'], case['linear_n'], case['reference_n']
    rms = [np.sqrt(np.mean(forces ** 2, axis=0)) for forces in (hertz, linear, reference)]
    assert np.all(rms[2] > 1000.0)
    assert np.all(np.abs(rms[0] / rms[1] - 1.0) < RMS_TOLERANCE), rms
    assert np.all(np.abs(rms[0] / rms[2] - 1.0) < RMS_TOLERANCE), rms
    # No wheel leaves the rail on this track.
    assert np.all(PARAMS.static_wheel_load_n + reference > 0.0)
    assert case['reference_intervals_s'] == []


@pytest.mark.parametrize('name', ['joint', 'flat'])
def test_severe_defect_hertz_matches_the_reference(name, request):
    case = request.getfixturevalue(name)
    hertz, reference = case['hertz'], case['reference']
    assert reference.loss_duration_s >= 0.005  # the wheel really leaves the rail
    assert case['reference_intervals_s'], 'the reference located no contact loss'
    assert abs(error(hertz.loss_duration_s, reference.loss_duration_s)) <= DURATION_TOLERANCE, (
        hertz, reference)
    assert abs(error(hertz.landing_peak_n, reference.landing_peak_n)) <= PEAK_TOLERANCE, (
        hertz, reference)


def test_dipped_joint_linear_law_misses_the_lift_off_and_the_impact(joint):
    linear, reference = joint['linear'], joint['reference']
    assert abs(error(linear.loss_duration_s, reference.loss_duration_s)) > DURATION_TOLERANCE
    assert abs(error(linear.landing_peak_n, reference.landing_peak_n)) > PEAK_TOLERANCE


def test_wheel_flat_linear_law_misses_the_impact(flat):
    linear, reference = flat['linear'], flat['reference']
    assert abs(error(linear.landing_peak_n, reference.landing_peak_n)) > PEAK_TOLERANCE


def test_the_reference_is_the_same_with_radau(flat):
    """LSODA (the study's reference) and Radau IIA agree on the wheel flat's lift-off."""
    assert REFERENCE_METHODS == ('LSODA', 'Radau')
    radau = compare_case(PARAMS, 'flat', method='Radau')
    assert np.array_equal(radau['stamps_ns'], flat['stamps_ns'])
    difference = np.max(np.abs(radau['reference_n'] - flat['reference_n']))
    scale = np.max(np.abs(radau['reference_n']))
    print(f'LSODA against Radau: {difference:.3g} N at most, of {scale:.4g} N')
    assert difference <= 1e-6 * scale, (difference, scale)
    located = np.array(flat['reference_intervals_s'])
    assert located.shape == np.array(radau['reference_intervals_s']).shape
    assert np.allclose(located, radau['reference_intervals_s'], rtol=0.0, atol=1e-7)
