"""The one validator family (:mod:`vt_dynamics.checks`): what it accepts, what it says."""

import math

import numpy as np
import pytest

from vt_dynamics.checks import parse_positive, require_int, require_positive


@pytest.mark.parametrize('value', [1, 2.5, np.float64(0.1), np.int64(3), 1e300])
def test_require_positive_accepts_positive_numbers(value):
    assert require_positive('x', value, 'm') == float(value)


@pytest.mark.parametrize('value', [0, -1.0, math.nan, math.inf, '3', None, True])
def test_require_positive_refuses_in_one_line(value):
    with pytest.raises(ValueError, match=r'^window_s = .* must be a positive finite number '
                                         r'\[s\]$'):
        require_positive('window_s', value, 's')


@pytest.mark.parametrize('value,expected', [(1, 1), (7.0, 7), ('12', 12), (np.int64(4), 4)])
def test_require_int_accepts_whole_numbers(value, expected):
    assert require_int('n', value) == expected


@pytest.mark.parametrize('value', [0, 2.5, '1.5', 'x', None, True, math.nan])
def test_require_int_refuses_in_one_line(value):
    with pytest.raises(ValueError, match=r'^n = .* must be an integer >= 1$'):
        require_int('n', value)


def test_the_command_line_form_has_no_equals_sign():
    with pytest.raises(ValueError, match=r"^--points '8' must be an integer >= 16$"):
        require_int('--points', '8', 16, ' ')
    assert parse_positive('--speed-kmh', '250', 432.0) == 250.0
    with pytest.raises(ValueError, match=r"^--speed-kmh = '500' must be > 0 and <= 432$"):
        parse_positive('--speed-kmh', '500', 432.0)
    with pytest.raises(ValueError, match=r"^--duration = 'x' is not a number$"):
        parse_positive('--duration', 'x')
    with pytest.raises(ValueError, match=r"^--duration = '-1' must be > 0$"):
        parse_positive('--duration', '-1')
