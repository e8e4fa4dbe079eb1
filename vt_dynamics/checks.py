"""
The one validator family: positive and finite numbers, integers, with a one-line message.

Every layer checks its numeric inputs with these (the physics, the analysis, the command
line), so a bad value is refused the same way everywhere: a ``ValueError`` naming the value,
what it must be and its unit, e.g. ``window_s = -1.0 must be a positive finite number [s]``.
``separator`` is what goes between the name and the value: ``' = '`` for a parameter, ``' '``
for a command-line option (``--points 'x' must be an integer >= 16``).
"""

import math


def require_positive(name, value, unit, separator=' = '):
    """
    Return ``value`` as a float if it is a positive finite number, else raise ValueError.

    Strings and bools are refused, as they are not numbers a caller means.
    """
    number = _number(value)
    if number is None or not math.isfinite(number) or number <= 0.0:
        raise ValueError(f'{name}{separator}{value!r} must be a positive finite number'
                         + _unit_text(unit))
    return number


def require_finite(name, value, unit, separator=' = '):
    """Return ``value`` as a float if it is a finite number, else raise ValueError."""
    number = _number(value)
    if number is None or not math.isfinite(number):
        raise ValueError(f'{name}{separator}{value!r} must be finite' + _unit_text(unit))
    return number


def _number(value):
    """Return ``value`` as a float, or None for what is not a number (strings, bools)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if hasattr(value, '__float__') and not isinstance(value, (str, bytes, bool)):
        return float(value)  # numpy scalars
    return None


def _unit_text(unit):
    """Return `` [unit]`` for an error message; nothing for a pure number (``''``)."""
    return f' [{unit}]' if unit else ''


def require_int(name, value, minimum=1, separator=' = '):
    """
    Return ``value`` as an int if it is a whole number (or its text) >= ``minimum``.

    Raises
    ------
    ValueError
        ``<name><separator><value> must be an integer >= <minimum>``.

    """
    try:
        number = int(value)
        whole = not isinstance(value, bool) and (isinstance(value, str) or number == value)
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not whole or number < minimum:
        raise ValueError(f'{name}{separator}{value!r} must be an integer >= {minimum}')
    return number


def parse_positive(name, text, upper=math.inf):
    """
    Return the number a command-line text gives if it is in (0, ``upper``].

    Raises
    ------
    ValueError
        ``<name> = <text> is not a number`` or ``... must be > 0`` (``and <= upper``).

    """
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f'{name} = {text!r} is not a number') from None
    if not (math.isfinite(value) and 0.0 < value <= upper):
        bound = '' if math.isinf(upper) else f' and <= {upper:g}'
        raise ValueError(f'{name} = {text!r} must be > 0{bound}')
    return value
