"""
Input rate and stamp delay statuses, with the conventions of ROS's ``diagnostic_updater``.

Two statuses per node, next to its own, on ``/diagnostics`` (as an ``Updater`` publishes one
status per task):

- ``<node>: input rate``: ``FrequencyStatus`` (keys "Events in window", "Events since
  startup", "Duration of window (s)", "Actual frequency (Hz)", "Target frequency (Hz)";
  ERROR "No events recorded.", WARN "Frequency too low." / "Frequency too high.", OK "Desired
  frequency met"). The expected rate is ``expected_input_rate_hz``; 0 (the default) takes the
  real-time rate of the input stamps (samples per second of stamp time: a stream replayed
  faster than real time warns "too high"), a negative value sets no band.
- ``<node>: input stamp delay``: ``TimeStampStatus`` (keys "Earliest timestamp delay:",
  "Latest timestamp delay:", ...; ERROR for delays outside ``min_stamp_delay_s`` ..
  ``max_stamp_delay_s``, WARN "No data since last update."). The delay is the node's ROS
  clock at reception minus the stamp: bags replayed without ``--clock`` and ``use_sim_time``
  show as "too far in past".

The semantics are :mod:`vt_dynamics.analysis.rate_status`; time is the node's ROS clock, so
both follow sim time.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from vt_dynamics.analysis.rate_status import FrequencyStatus, TimeStampStatus
from vt_dynamics.contract import NANOSECONDS_PER_SECOND
from vt_dynamics.nodes.options import Option

#: The options every node with an input stream declares (nodes/options.py).
RATE_OPTIONS = {
    'expected_input_rate_hz': Option(
        0.0, 'expected input rate [Hz] of the input rate status; 0: the real-time rate of '
        'the input stamps; < 0: no band', unit='Hz'),
    'input_rate_tolerance': Option(
        0.1, 'the rate band is expected * (1 -/+ tolerance) [-]'),
    'input_rate_window': Option(
        5, 'diagnostics periods spanned by the rate window', unit='periods'),
    'min_stamp_delay_s': Option(
        -1.0, 'earliest acceptable stamp delay [s] (negative: in the future)', unit='s'),
    'max_stamp_delay_s': Option(5.0, 'latest acceptable stamp delay [s]', unit='s'),
}
RATE_STATUS_SUFFIX = ': input rate'
STAMP_STATUS_SUFFIX = ': input stamp delay'


class InputRateDiagnostics:
    """
    Count a node's input samples and stamps; build its rate and stamp delay statuses.

    Parameters
    ----------
    node : rclpy.node.Node
        Has declared :data:`RATE_OPTIONS`; its clock is the time base.
    prefix : str
        Start of the status names (``contract.status_prefix``).

    """

    def __init__(self, node, prefix):
        value = node.get_parameter
        # The rcl clock's own call (sim time included): rclpy's Clock.now() also builds a
        # Time object, a few us per input wake-up.
        self._clock_now = node.get_clock().handle.get_now
        self._prefix = prefix
        self._expected_hz = float(value('expected_input_rate_hz').value)
        tolerance = float(value('input_rate_tolerance').value)
        window = value('input_rate_window').value
        if not (math.isfinite(self._expected_hz) and math.isfinite(tolerance)
                and 0.0 <= tolerance < 1.0):
            raise ValueError(f'expected_input_rate_hz = {self._expected_hz!r} must be finite '
                             f'and input_rate_tolerance = {tolerance!r} in [0, 1)')
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f'input_rate_window = {window!r} must be an integer >= 1')
        self.frequency = FrequencyStatus(0.0, math.inf, tolerance, window, start_s=self.now_s())
        self.stamps = TimeStampStatus(value('min_stamp_delay_s').value,
                                      value('max_stamp_delay_s').value)
        self._samples = 0
        self._stamp_last_ns = None
        # (samples, last stamp) at the previous statuses() call: the stamp rate's baseline.
        self._previous = (0, None)
        #: Samples per second of stamp time over the last diagnostics period (NaN: unknown).
        self.stamp_rate_hz = math.nan

    def now_s(self):
        """Return the node's ROS clock [s] (sim time under ``use_sim_time``)."""
        return self._clock_now().nanoseconds / NANOSECONDS_PER_SECOND

    def tick(self, count, first_stamp_ns, last_stamp_ns):
        """
        Signal ``count`` samples taken now, stamped ``first_stamp_ns`` .. ``last_stamp_ns``.

        The samples of one take arrive together, so the extreme delays are those of the first
        and the last stamp.
        """
        if count <= 0:
            return
        self.frequency.tick(count)
        # Two scalar ticks, not tick_many: numpy's per-call cost on two stamps was 5 % of the
        # dynamics node's CPU at real time (py-spy), for the same result.
        now_s = self.now_s()
        self.stamps.tick(first_stamp_ns / NANOSECONDS_PER_SECOND, now_s)
        if last_stamp_ns != first_stamp_ns:
            self.stamps.tick(last_stamp_ns / NANOSECONDS_PER_SECOND, now_s)
        self._samples += count
        self._stamp_last_ns = last_stamp_ns

    def statuses(self, hardware_id):
        """Return the (input rate, input stamp delay) statuses, advancing their windows."""
        samples, last_ns = self._previous
        if last_ns is not None and self._stamp_last_ns is not None \
                and self._stamp_last_ns > last_ns and self._samples > samples:
            self.stamp_rate_hz = (self._samples - samples) * NANOSECONDS_PER_SECOND / (
                self._stamp_last_ns - last_ns)
        self._previous = (self._samples, self._stamp_last_ns)
        expected = self._expected_hz
        if expected == 0.0:
            expected = self.stamp_rate_hz if math.isfinite(self.stamp_rate_hz) else -1.0
        if expected > 0.0:
            self.frequency.min_hz = self.frequency.max_hz = expected
        else:
            self.frequency.min_hz, self.frequency.max_hz = 0.0, math.inf
        rate = self.frequency.run(self.now_s())
        return (self._status(RATE_STATUS_SUFFIX, hardware_id, *rate),
                self._status(STAMP_STATUS_SUFFIX, hardware_id, *self.stamps.run()))

    def _status(self, suffix, hardware_id, level, message, values):
        return DiagnosticStatus(level=bytes([level]), name=self._prefix + suffix,
                                hardware_id=hardware_id, message=message,
                                values=[KeyValue(key=key, value=text) for key, text in values])
