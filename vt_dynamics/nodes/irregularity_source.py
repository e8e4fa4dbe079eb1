"""
The irregularity source: publishes a track profile as the leading wheelset passes it.

Publishes ``track/irregularity`` (relative name), ``geometry_msgs/PointStamped``, one message
per profile sample: ``header.stamp`` = when the leading wheelset passes the sample,
``point.x`` = chainage [m] (increasing), ``point.z`` = vertical irregularity [m], positive up
(REP 103; a dip is negative), ``header.frame_id`` = ``'track'``.

Profile: a synthetic ORE profile (``track`` 'low' / 'high', ``wavelength_min_m``,
``wavelength_max_m``, ``seed``, ``spacing_m``, ``length_m``; exactly
``synthesise_ore_profile(length_m, track, (wavelength_min_m, wavelength_max_m), seed)
.sample_uniform(spacing_m, length_m)``), or the rows of a ``chainage_m,z_m`` CSV file
(``csv_path``), plus an optional isolated cosine dip (``defect_chainage_m``,
``defect_length_m``, ``defect_depth_m``; depth 0 = none).

Stamps: t_i = origin + round(time_at(x_i) * 1e9) ns, where time_at is the passing time of a
:class:`SpeedSchedule` that starts (t = 0) at the first sample: ``speed_mps`` constant, or
``speed_profile`` = [x0, v0, x1, v1, ...] (chainage [m], speed [m/s]; piecewise linear in
chainage). origin = ``stamp_origin_s`` when >= 0, else the node's ROS clock when publishing
starts (the wall clock, or bag time with ``use_sim_time`` and ``replay --clock``), so the same
parameters always give the same relative stamps.

Pacing: sample i is published once ``(t_i - t_0) / time_scale`` has elapsed since the start
on a monotonic clock, or on the ROS clock with ``use_sim_time`` (which waits for the first
``/clock`` message) (1.0 = real time); a timer at ``PACING_RATE_HZ`` publishes every due
sample in one batch, so the pace never drifts. ``wait_for_subscribers`` N > 0 waits for N
matched subscriptions (and then ``SUBSCRIBER_SETTLE_S`` for discovery to settle on their
side) before starting. At the end of the profile the node logs and stops
publishing, or exits (code 0) with ``exit_when_done``. Bad parameters exit 1 with one line
``error: ...``.
"""

import sys
import time

from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from vt_dynamics.contract import IRREGULARITY_TOPIC, NANOSECONDS_PER_SECOND, TRACK_FRAME
# The profile and its stamps live in the model layer, shared with `vt-dynamics make-profile`.
from vt_dynamics.model.profile_source import build_profile, build_schedule, relative_stamps_ns
from vt_dynamics.nodes.options import declare_options, Option, OptionReader
from vt_dynamics.nodes.parameter_guard import GUARD_OPTIONS, ParameterGuard
from vt_dynamics.nodes.runner import run_node
from vt_dynamics.ros.streams import (is_keep_all, publish_until_sent, qos_overriding_options,
                                     stream_qos)

OUTPUT_TOPIC = IRREGULARITY_TOPIC
#: Rate of the pacing timer [Hz]; each tick publishes all due samples.
PACING_RATE_HZ = 500.0
#: After the subscribers matched on our side, time for discovery to finish on theirs [s]:
#: reliable samples sent before that arrive only later, in a burst, by retransmission.
SUBSCRIBER_SETTLE_S = 0.5
#: How long to wait at the end for reliable subscribers to acknowledge everything [s]: with
#: flow control a reader on a loaded machine may be many seconds behind, and what it has not
#: acknowledged when the writer goes is lost (seen: 852 samples, more than 5 s behind, with
#: three test workers on 2 cores). The wait ends earlier once no reader is left matched.
ACK_TIMEOUT_S = 120.0

#: Node options (nodes/options.py); speed_profile has no default and is declared by type.
OPTIONS = {
    'track': Option('low', "ORE track level of the synthetic profile: 'low' or 'high'"),
    'wavelength_min_m': Option(3.0, 'shortest wavelength of the synthetic profile [m]', unit='m'),
    'wavelength_max_m': Option(100.0, 'longest wavelength of the synthetic profile [m]', unit='m'),
    'seed': Option(0, 'seed of the random phases (same seed, same profile)'),
    'spacing_m': Option(0.25, 'sample spacing of the synthetic profile [m]', unit='m'),
    'length_m': Option(20000.0, 'length of the synthetic profile [m]', unit='m'),
    'csv_path': Option('', 'chainage_m,z_m profile file to publish instead of a synthetic one'),
    'defect_chainage_m': Option(
        0.0, 'chainage of the deepest point of an isolated cosine dip [m]', unit='m'),
    'defect_length_m': Option(1.0, 'length of the cosine dip [m]', unit='m'),
    'defect_depth_m': Option(0.0, 'depth of the cosine dip [m] (>= 0; 0 = no defect)', unit='m'),
    'speed_mps': Option(
        250.0 / 3.6, 'constant vehicle speed [m/s] (default 250 km/h)', unit='m/s'),
    'speed_profile': Option(
        Parameter.Type.DOUBLE_ARRAY,
        'speed schedule [x0, v0, x1, v1, ...]: chainage [m], speed [m/s], '
        'piecewise linear; overrides speed_mps when given'),
    'stamp_origin_s': Option(
        -1.0, 'stamp of the first sample [s]; < 0: the ROS clock at start (sim time with '
        'use_sim_time)', unit='s', check='finite'),
    'time_scale': Option(
        1.0, 'publishing pace against the clock (wall, or sim with use_sim_time; 1 = real '
        'time, 2 = twice as fast)', check='positive'),
    'wait_for_subscribers': Option(0, 'wait for this many matched subscribers before starting',
                                   check='count'),
    'exit_when_done': Option(False, 'exit (code 0) at the end of the profile instead of idling'),
    'output_reliability': Option('reliable', "QoS reliability: 'reliable' or 'best_effort'"),
    'output_depth': Option(1000, 'QoS keep-last depth [messages]', unit='messages'),
    'output_history': Option(
        'keep_last', "QoS history: 'keep_last' or 'keep_all' (lossless: "
        'publishing waits for the slowest keep_all reader; the pace then '
        'falls behind time_scale, never a sample is skipped)'),
    **GUARD_OPTIONS,
}


class IrregularitySource(OptionReader, Node):
    """
    Publish an irregularity profile on ``track/irregularity``, paced against its clock.

    Parameters
    ----------
    node_name : str
        Node name (default ``irregularity_source``).
    **kwargs
        Passed to :class:`rclpy.node.Node`.

    Raises
    ------
    ValueError
        Invalid parameters, naming the parameter; OSError for an unreadable CSV file.

    """

    def __init__(self, node_name='irregularity_source', **kwargs):
        super().__init__(node_name, **kwargs)
        declare_options(self, OPTIONS)
        self.check_options()
        value = self.option
        chainage, z_up = build_profile(
            track=value('track'), wavelength_min_m=value('wavelength_min_m'),
            wavelength_max_m=value('wavelength_max_m'), seed=value('seed'),
            spacing_m=value('spacing_m'), length_m=value('length_m'),
            csv_path=value('csv_path'), defect_chainage_m=value('defect_chainage_m'),
            defect_length_m=value('defect_length_m'), defect_depth_m=value('defect_depth_m'))
        schedule = build_schedule(value('speed_mps'), value('speed_profile'),
                                  float(chainage[0]))
        time_scale = value('time_scale')
        self.wait_for_subscribers = value('wait_for_subscribers')
        origin_s = value('stamp_origin_s')
        # < 0: the ROS clock when publishing starts (wall time, or bag time with use_sim_time).
        self._origin_ns = (int(round(origin_s * NANOSECONDS_PER_SECOND)) if origin_s >= 0.0
                           else None)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        relative_ns = relative_stamps_ns(schedule, chainage)
        self._relative_ns = relative_ns
        self.exit_when_done = value('exit_when_done')
        self.done = False
        self._stamps = None
        self._chainage = chainage.tolist()
        self._z_up = z_up.tolist()
        self._due_ns = (relative_ns / time_scale).astype(np.int64)
        self._next = 0
        self._start_ns = None
        self._matched_ns = None
        self._message = PointStamped()
        self._message.header.frame_id = TRACK_FRAME
        self._publisher = self.create_publisher(
            PointStamped, OUTPUT_TOPIC,
            stream_qos(value('output_reliability'), value('output_depth'),
                       value('output_history'), 'output'),
            qos_overriding_options=qos_overriding_options())
        # Lossless when it keeps all (the option, or a qos_overrides parameter).
        self._lossless = is_keep_all(self._publisher.qos_profile)
        #: Publishes retried because a keep_all reader held us back.
        self.output_retries = 0
        self._timer = self.create_timer(1.0 / PACING_RATE_HZ, self._on_tick)
        self.parameter_guard = ParameterGuard(self)  # after every declaration
        self.get_logger().info(
            f'profile of {len(self._chainage)} samples, chainage {chainage[0]:.2f} .. '
            f'{chainage[-1]:.2f} m, {relative_ns[-1] / NANOSECONDS_PER_SECOND:.3f} s of travel '
            'from stamp ' + (f'{self._origin_ns} ns' if self._origin_ns is not None else
                             'the ROS clock at the start' + (' (sim time)' if self._sim_time
                                                             else ''))
            + f', time_scale {time_scale:g}')
        if self.wait_for_subscribers:
            self.get_logger().info(
                f'waiting for {self.wait_for_subscribers} subscriber(s) on {OUTPUT_TOPIC}')

    @property
    def published_count(self):
        """Return how many samples were published."""
        return self._next

    def _now_ns(self):
        # The pace follows the ROS clock under sim time (bag time from replay --clock), else
        # a monotonic clock (immune to wall-clock steps).
        if self._sim_time:
            return self.get_clock().now().nanoseconds
        return time.monotonic_ns()

    def _on_tick(self):
        now_ns = self._now_ns()
        if self._start_ns is None:
            if self._sim_time and now_ns == 0:
                return  # no /clock message yet: sim time has not started
            matched = self._publisher.get_subscription_count()
            if matched < self.wait_for_subscribers:
                return
            if self.wait_for_subscribers:
                if self._matched_ns is None:
                    self._matched_ns = now_ns
                if now_ns - self._matched_ns < SUBSCRIBER_SETTLE_S * NANOSECONDS_PER_SECOND:
                    return
            self._start_ns = now_ns
            origin_ns = self._origin_ns
            if origin_ns is None:
                origin_ns = self.get_clock().now().nanoseconds
            self._stamps = [divmod(int(t), NANOSECONDS_PER_SECOND)
                            for t in (origin_ns + self._relative_ns).tolist()]
            self.get_logger().info(f'publishing ({matched} subscriber(s) matched) from stamp '
                                   f'{origin_ns} ns')
        due = int(np.searchsorted(self._due_ns, now_ns - self._start_ns, side='right'))
        message = self._message
        stamp, point = message.header.stamp, message.point
        publish = self._publisher.publish
        chainage, z_up, stamps = self._chainage, self._z_up, self._stamps
        for index in range(self._next, due):
            stamp.sec, stamp.nanosec = stamps[index]
            point.x = chainage[index]
            point.z = z_up[index]
            if self._lossless:
                retries = publish_until_sent(self._publisher, message, self.context.ok)
                if retries < 0:
                    return
                self.output_retries += retries
            else:
                publish(message)
            # Counted per sample: a shutdown while held back resumes nowhere, loses nothing.
            self._next = index + 1
        self._next = max(self._next, due)
        if self._next >= len(chainage):
            self._finish()

    def _finish(self):
        self._timer.cancel()
        self.get_logger().info(
            f'end of profile: published {self._next} samples up to chainage '
            f'{self._chainage[-1]:.2f} m')
        if self.exit_when_done:
            self._wait_for_readers()
        self.done = True

    def _wait_for_readers(self):
        """Wait until every matched reader acknowledged every sample (or none is left)."""
        deadline = time.monotonic() + ACK_TIMEOUT_S
        while not self._publisher.wait_for_all_acked(Duration(seconds=1.0)):
            if self._publisher.get_subscription_count() == 0:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f'exiting with samples not acknowledged by a reader after '
                    f'{ACK_TIMEOUT_S:g} s: they are lost to it')
                return

    @property
    def finished(self):
        """Tell the runner to stop: the profile ended and ``exit_when_done`` is set."""
        return self.done and self.exit_when_done


def main(args=None):
    """Run the source until the profile ends (with exit_when_done) or Ctrl-C."""
    return run_node(IrregularitySource, args,
                    user_errors=(ValueError, OSError, ParameterException))


if __name__ == '__main__':
    sys.exit(main())
