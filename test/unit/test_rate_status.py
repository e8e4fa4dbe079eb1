"""FrequencyStatus and TimeStampStatus: diagnostic_updater's semantics (update_functions.hpp)."""

import math

import numpy as np
import pytest

from vt_dynamics.analysis.rate_status import ERROR, FrequencyStatus, OK, TimeStampStatus, WARN

FREQUENCY_KEYS = ['Events in window', 'Events since startup', 'Duration of window (s)',
                  'Actual frequency (Hz)']
TIMESTAMP_KEYS = ['Earliest timestamp delay:', 'Latest timestamp delay:',
                  'Earliest acceptable timestamp delay:', 'Latest acceptable timestamp delay:',
                  'Late diagnostic update count:', 'Early diagnostic update count:',
                  'Zero seen diagnostic update count:']


def test_frequency_status_reports_the_keys_and_levels_of_diagnostic_updater():
    status = FrequencyStatus(9.0, 11.0, start_s=100.0)
    status.tick(10)
    level, message, values = status.run(101.0)
    assert (level, message) == (OK, 'Desired frequency met')
    assert values == [('Events in window', '10'), ('Events since startup', '10'),
                      ('Duration of window (s)', '1.000000'),
                      ('Actual frequency (Hz)', '10.000000'),
                      ('Minimum acceptable frequency (Hz)', '8.100000'),
                      ('Maximum acceptable frequency (Hz)', '12.100000')]


def test_frequency_status_levels_and_tolerance():
    # Bounds 10 Hz +- 10 %: 9 .. 11 Hz acceptable over a 1 s window.
    for events, expected in ((0, (ERROR, 'No events recorded.')),
                             (8, (WARN, 'Frequency too low.')),
                             (9, (OK, 'Desired frequency met')),
                             (11, (OK, 'Desired frequency met')),
                             (12, (WARN, 'Frequency too high.'))):
        status = FrequencyStatus(10.0, 10.0, start_s=0.0)
        status.tick(events)
        level, message, values = status.run(1.0)
        assert (level, message) == expected, events
        # min == max: the Target key, between the actual and the acceptable ones.
        assert [key for key, _ in values] == FREQUENCY_KEYS + [
            'Target frequency (Hz)', 'Minimum acceptable frequency (Hz)',
            'Maximum acceptable frequency (Hz)']
        assert dict(values)['Target frequency (Hz)'] == '10.000000'
    # Tolerance zero: the bounds are exact.
    status = FrequencyStatus(10.0, 10.0, tolerance=0.0, start_s=0.0)
    status.tick(9)
    assert status.run(1.0)[:2] == (WARN, 'Frequency too low.')


def test_frequency_status_without_a_maximum_or_a_minimum():
    status = FrequencyStatus(5.0, math.inf, start_s=0.0)
    status.tick(1000)
    level, message, values = status.run(1.0)
    assert (level, message) == (OK, 'Desired frequency met')
    assert [key for key, _ in values] == FREQUENCY_KEYS + ['Minimum acceptable frequency (Hz)']
    status = FrequencyStatus(0.0, 20.0, start_s=0.0)
    status.tick(1)
    level, message, values = status.run(10.0)
    assert (level, message) == (OK, 'Desired frequency met')
    assert [key for key, _ in values] == FREQUENCY_KEYS + ['Maximum acceptable frequency (Hz)']
    # No bounds at all: only the four measured keys.
    status = FrequencyStatus(0.0, math.inf, start_s=0.0)
    status.tick()
    assert [key for key, _ in status.run(1.0)[2]] == FREQUENCY_KEYS


def test_frequency_window_rolls_over_after_window_size_runs():
    status = FrequencyStatus(10.0, 10.0, window_size=3, start_s=0.0)
    counts = [10, 10, 10, 0, 0, 0, 30]
    reported = []
    for run, ticks in enumerate(counts, start=1):
        status.tick(ticks)
        values = dict(status.run(float(run))[2])
        reported.append((int(values['Events in window']), float(values['Duration of window (s)']),
                         int(values['Events since startup'])))
    # Runs 1..3 compare with the start (the window grows), run 4 with run 1, and so on.
    assert reported == [(10, 1.0, 10), (20, 2.0, 20), (30, 3.0, 30), (20, 3.0, 30),
                        (10, 3.0, 30), (0, 3.0, 30), (30, 3.0, 60)]
    # The sixth run saw no events in its window (runs 4, 5, 6 brought none).
    status = FrequencyStatus(10.0, 10.0, window_size=3, start_s=0.0)
    levels = []
    for run, ticks in enumerate(counts, start=1):
        status.tick(ticks)
        levels.append(status.run(float(run))[0])
    assert levels == [OK, OK, OK, WARN, WARN, ERROR, OK]


def test_frequency_window_of_one_is_the_last_period():
    status = FrequencyStatus(1.0, 100.0, window_size=1, start_s=0.0)
    status.tick(5)
    assert dict(status.run(0.5)[2])['Actual frequency (Hz)'] == '10.000000'
    status.tick(2)
    values = dict(status.run(1.5)[2])
    assert values['Events in window'] == '2' and values['Actual frequency (Hz)'] == '2.000000'


def test_frequency_status_bulk_ticks_equal_single_ticks():
    single = FrequencyStatus(10.0, 20.0, start_s=0.0)
    bulk = FrequencyStatus(10.0, 20.0, start_s=0.0)
    for run in range(1, 8):
        for _ in range(run * 3):
            single.tick()
        bulk.tick(run * 3)
        bulk.tick(0)
        assert single.run(run * 0.7) == bulk.run(run * 0.7)
    assert bulk.count == single.count == 84


def test_frequency_status_clear_and_a_late_start():
    status = FrequencyStatus(10.0, 10.0, start_s=0.0)
    status.tick(50)
    status.clear(10.0)
    assert status.count == 0
    status.tick(10)
    assert dict(status.run(11.0)[2])['Events in window'] == '10'
    # Without a start time the first run starts the window: a zero-length window, C's x / 0.
    late = FrequencyStatus(10.0, 10.0)
    late.tick(3)
    level, message, values = late.run(5.0)
    assert (level, message) == (WARN, 'Frequency too high.')
    assert dict(values)['Actual frequency (Hz)'] == 'inf'
    assert dict(values)['Events since startup'] == '3'
    late.tick(10)
    assert dict(late.run(6.0)[2])['Events in window'] == '13'
    unbounded = FrequencyStatus(0.0, math.inf)
    assert unbounded.run(1.0)[:2] == (ERROR, 'No events recorded.')
    assert dict(unbounded.run(1.0)[2])['Actual frequency (Hz)'] == 'nan'
    # Bounds may change between runs (the C++ task holds pointers to them).
    status = FrequencyStatus(10.0, 10.0, start_s=0.0)
    status.max_hz = math.inf
    status.tick(100)
    assert status.run(1.0)[:2] == (OK, 'Desired frequency met')


@pytest.mark.parametrize('kwargs', [{'window_size': 0}, {'window_size': 2.5},
                                    {'window_size': True}, {'tolerance': math.nan},
                                    {'min_hz': math.nan}])
def test_frequency_status_refuses_bad_parameters(kwargs):
    arguments = {'min_hz': 1.0, 'max_hz': 2.0}
    arguments.update(kwargs)
    with pytest.raises(ValueError):
        FrequencyStatus(**arguments)


def test_frequency_status_refuses_bad_ticks_and_times():
    status = FrequencyStatus(1.0, 2.0, start_s=0.0)
    for count in (-1, 1.5, True):
        with pytest.raises(ValueError, match='count'):
            status.tick(count)
    with pytest.raises(ValueError, match='now_s'):
        status.run(math.nan)


def test_timestamp_status_reasonable_and_the_keys():
    status = TimeStampStatus()
    status.tick(99.5, 100.0)
    status.tick(97.0, 100.0)
    level, message, values = status.run()
    assert (level, message) == (OK, 'Timestamps are reasonable.')
    assert values == [('Earliest timestamp delay:', '0.500000'),
                      ('Latest timestamp delay:', '3.000000'),
                      ('Earliest acceptable timestamp delay:', '-1.000000'),
                      ('Latest acceptable timestamp delay:', '5.000000'),
                      ('Late diagnostic update count:', '0'),
                      ('Early diagnostic update count:', '0'),
                      ('Zero seen diagnostic update count:', '0')]
    # Each run starts a new interval: nothing ticked since, a warning and zero delays.
    level, message, values = status.run()
    assert (level, message) == (WARN, 'No data since last update.')
    assert dict(values)['Earliest timestamp delay:'] == '0.000000'
    assert dict(values)['Latest timestamp delay:'] == '0.000000'


def test_timestamp_status_errors_and_tallies():
    status = TimeStampStatus(min_acceptable_s=-1.0, max_acceptable_s=5.0)
    status.tick(102.0, 100.0)
    assert status.run()[:2] == (ERROR, 'Timestamps too far in future seen.')
    status.tick(90.0, 100.0)
    assert status.run()[:2] == (ERROR, 'Timestamps too far in past seen.')
    # Both: the later summary wins, both tallies grow.
    status.tick(102.0, 100.0)
    status.tick(90.0, 100.0)
    level, message, values = status.run()
    assert (level, message) == (ERROR, 'Timestamps too far in past seen.')
    assert dict(values)['Early diagnostic update count:'] == '2'
    assert dict(values)['Late diagnostic update count:'] == '2'
    # A zero stamp with a valid one: the zero message wins.
    status.tick(0.0, 100.0)
    status.tick(99.0, 100.0)
    level, message, values = status.run()
    assert (level, message) == (ERROR, 'Zero timestamp seen.')
    assert dict(values)['Zero seen diagnostic update count:'] == '1'
    # Only zero stamps: no valid delay, so a warning and the zero tally unchanged (C++ order).
    status.tick(0.0, 100.0)
    level, message, values = status.run()
    assert (level, message) == (WARN, 'No data since last update.')
    assert dict(values)['Zero seen diagnostic update count:'] == '1'
    # Boundaries are acceptable (strict comparisons).
    status.tick(101.0, 100.0)
    status.tick(95.0, 100.0)
    assert status.run()[:2] == (OK, 'Timestamps are reasonable.')
    assert [key for key, _ in status.run()[2]] == TIMESTAMP_KEYS


def test_timestamp_tick_many_equals_ticks_in_turn():
    rng = np.random.default_rng(2)
    one, many = TimeStampStatus(-0.5, 2.0), TimeStampStatus(-0.5, 2.0)
    for _ in range(20):
        now = float(rng.uniform(10.0, 20.0))
        stamps = now - rng.uniform(-1.0, 3.0, rng.integers(0, 6))
        if rng.random() < 0.3 and stamps.size:
            stamps[0] = 0.0
        for stamp in stamps:
            one.tick(stamp, now)
        many.tick_many(stamps, now)
        assert one.run() == many.run()
    # One reception time per stamp, too.
    stamps, nows = np.array([1.0, 2.0, 3.0]), np.array([1.5, 2.1, 6.0])
    for stamp, now in zip(stamps, nows):
        one.tick(stamp, now)
    many.tick_many(stamps, nows)
    assert one.run() == many.run()
    with pytest.raises(ValueError, match='finite'):
        many.tick_many([1.0, math.nan], 2.0)
    with pytest.raises(ValueError, match='stamp_s'):
        one.tick(math.inf, 2.0)
