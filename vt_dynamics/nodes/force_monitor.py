"""
The force monitor: running RMS, Welch spectra, predictions and limits of the wheel forces.

Topics, parameters, diagnostics keys and limits: ``doc/nodes/force_monitor.md`` (its reference
part generated from this module). This module is the ROS adapter only: the per-axle statistics
are :class:`vt_dynamics.analysis.axle_tracker.AxleTracker` (stamp checks, sliding and run RMS,
Welch, peaks), the predictions
:class:`vt_dynamics.nodes.monitor_prediction.PredictionCache` (sigma_Q
and the best primary damping on a worker thread), the limits
:mod:`vt_dynamics.analysis.limits`, the ride comfort of the carbody accelerations
:mod:`vt_dynamics.nodes.monitor_comfort`.

Input is taken in bulk as raw CDR (``ros/streams.py``) and handed to numpy every
``PROCESS_PERIOD_S``; everything is computed on the stamps, never on receive times, so a replay
at any rate gives the same statistics.
"""

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from vt_dynamics import contract
from vt_dynamics.analysis.axle_tracker import AxleTracker, require_positive  # noqa: F401
from vt_dynamics.analysis.limits import GMTT0088_WHEEL_FORCE_LIMIT_N
from vt_dynamics.analysis.measure import state_fields
from vt_dynamics.contract import AXLES, BATCH_TOPIC, DIAGNOSTICS_TOPIC, FORCE_TOPICS
from vt_dynamics.io.cdr import CdrError, decode_force_batch, decode_wrench_force_z
from vt_dynamics.nodes.model_follower import ModelFollower
from vt_dynamics.nodes.monitor_comfort import RideComfort
from vt_dynamics.nodes.monitor_outputs import MonitorOutputs
from vt_dynamics.nodes.monitor_prediction import PredictionCache
from vt_dynamics.nodes.monitor_status import MonitorStatus
from vt_dynamics.nodes.monitor_track import TrackQualityInput
from vt_dynamics.nodes.options import declare_options, Option, OptionReader
from vt_dynamics.nodes.parameter_guard import GUARD_OPTIONS, ParameterGuard
from vt_dynamics.nodes.rate_diagnostics import InputRateDiagnostics, RATE_OPTIONS
from vt_dynamics.nodes.ros_parameters import (declare_vehicle_parameters,
                                              touches_vehicle_parameters,
                                              vehicle_parameters_from_node)
from vt_dynamics.nodes.runner import run_node
from vt_dynamics.ros.state_topic import LATCHED_QOS, StatePublisher
from vt_dynamics.ros.streams import (AUTO_RELIABILITY, reliability_option, stream_qos,
                                     StreamReader)

#: Suffix of the dynamics node's status that carries implied_speed_mps.
#: Period of the timer that hands the accumulated messages to numpy [s].
PROCESS_PERIOD_S = 0.05
#: Period of the check that the subscriptions match the publishers' reliability [s].
QOS_CHECK_PERIOD_S = 0.5
#: Force messages taken per topic and wake-up at most.
TAKE_BATCH = 1024

#: Node options (nodes/options.py).
OPTIONS = {
    'window_s': Option(10.0, 'sliding RMS window [s] of stamps', unit='s'),
    'publish_hz': Option(1.0, f'rate of {contract.FORCE_TOPIC_FAMILY}/rms [Hz]', unit='Hz',
                         check='positive'),
    'spectrum_period_s': Option(5.0, 'wall time between Welch spectra [s]', unit='s',
                                check='positive'),
    'spectrum_window_s': Option(20.0, 'signal length analysed per spectrum [s]', unit='s'),
    'spectrum_segment_s': Option(2.0, 'Welch segment [s]; bin spacing 1/segment [Hz]', unit='s'),
    'speed_mps': Option(
        -1.0, 'speed for the prediction [m/s]; <= 0: implied_speed_mps of the '
        f'dynamics node from {contract.SPEED_TOPIC}', unit='m/s', read_only=False),
    'track': Option('low', "ORE track level of the prediction: 'low' or 'high'", read_only=False),
    'wavelength_min_m': Option(
        3.0, 'shortest irregularity wavelength of the prediction [m] '
        '(the irregularity source default)', unit='m', read_only=False),
    'wavelength_max_m': Option(
        100.0, 'longest irregularity wavelength of the prediction [m]', unit='m', read_only=False),
    'speed_band_mps': Option(
        1.0, 'width of the speed bands caching best_primary_damping [m/s]', unit='m/s',
        check='positive'),
    'total_force_limit_n': Option(
        GMTT0088_WHEEL_FORCE_LIMIT_N, 'limit on Q0 + dQ [N]; default GM/TT0088 322 kN', unit='N',
        read_only=False),
    'dynamic_force_limit_n': Option(
        0.0, 'limit on max |dQ| [N]; 0 = off', unit='N', read_only=False),
    'rms_limit_n': Option(
        0.0, 'limit on the sliding RMS of dQ [N]; 0 = off', unit='N', read_only=False),
    'warn_fraction': Option(
        0.9, 'fraction of a limit from which the status warns [-]', read_only=False),
    'stale_timeout_s': Option(
        2.0, 'no force message for this long -> WARN stale input [s]', unit='s', read_only=False),
    'max_gap_s': Option(
        2.0, 'a forward stamp jump above this is a restart, not a gap [s]', unit='s'),
    'diagnostics_period_s': Option(
        1.0, f'period of the {DIAGNOSTICS_TOPIC} statuses [s]', unit='s', check='positive'),
    'input_reliability': Option(
        AUTO_RELIABILITY, "QoS reliability of the force subscriptions: 'auto' (follow the "
        "publisher: best effort when it offers best effort), 'reliable' or 'best_effort'"),
    'input_depth': Option(
        10000, 'QoS keep-last depth of the force subscriptions [messages] '
        '(absorbs pauses of the processing)', unit='messages'),
    'input_history': Option(
        'keep_last', "QoS history of the force subscriptions: 'keep_last' "
        "(losses counted as input_lost) or 'keep_all' (lossless with a "
        'keep_all dynamics node: it is held back instead)'),
    'input_topics': Option(
        'batch', f"'batch': {BATCH_TOPIC} (one message per input sample, "
        f"about 14x fewer messages); 'per_axle': {FORCE_TOPICS[0]}..4"),
    'track_quality': Option(
        False, f'also take {contract.IRREGULARITY_TOPIC} and publish the D1 longitudinal-level '
        f'standard deviation per 200 m window on {contract.TRACK_QUALITY_TOPIC} (off by '
        'default: a second stream, and a second subscriber a source may wait for)'),
    'ride_comfort': Option(
        True, f'also take {contract.ACCELERATION_BATCH_TOPIC} and report the ride comfort per '
        'carbody point (Wb-weighted a_wz, Sperling Wz; live over spectrum_window_s and '
        f'predicted) on {contract.COMFORT_TOPIC} and in the diagnostics'),
    'comfort_segment_s': Option(
        4.0, 'Welch segment of the ride comfort [s] (bins of 1/segment Hz: finer than the '
        '0.5 Hz Sperling bands)', unit='s'),
    'follow_dynamics_node': Option(
        True, "predict for the dynamics node's model (its parameters at start and every "
        "change after); false: for this node's own vehicle parameters"),
    'dynamics_node_name': Option(
        'dynamics_node', "name of the followed dynamics node, in this node's namespace"),
    **GUARD_OPTIONS,
}


#: The dynamic parameters checked together (at build and on every change).
CHECKED_DYNAMIC = ('track', 'wavelength_min_m', 'wavelength_max_m', 'total_force_limit_n',
                   'dynamic_force_limit_n', 'rms_limit_n', 'warn_fraction', 'stale_timeout_s')


class ForceMonitor(OptionReader, Node):
    """
    Monitor the four wheel-force streams: RMS, spectra, prediction, limits, diagnostics.

    Parameters
    ----------
    node_name : str
        Node name (default ``force_monitor``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context=``, ``parameter_overrides=`` ...).

    Raises
    ------
    ValueError
        Invalid parameters, naming the parameter.

    """

    #: Build the streams and the topics at construction (the managed variant waits for its
    #: configure transition: nodes/managed.py).
    build_at_init = True

    def __init__(self, node_name='force_monitor', **kwargs):
        super().__init__(node_name, **kwargs)
        declare_vehicle_parameters(self, dynamic_ratios=True)
        declare_options(self, OPTIONS)
        declare_options(self, RATE_OPTIONS)
        #: Whether forces are taken and statistics published (always, unless managed).
        self.active = self.build_at_init
        if self.build_at_init:
            self.build()

    def build(self):
        """Build the trackers, the streams, the outputs and the timers from the parameters."""
        self.params = vehicle_parameters_from_node(self)
        self.rates = InputRateDiagnostics(
            self, contract.status_prefix(self.get_namespace(), self.get_name()))
        self.check_options()
        value = self.option
        self._check_dynamic({name: value(name) for name in CHECKED_DYNAMIC})
        reliability = reliability_option(value('input_reliability'), 'input_reliability')
        force_qos = stream_qos('reliable' if reliability == AUTO_RELIABILITY else reliability,
                               value('input_depth'), value('input_history'), 'input')
        adaptive = reliability == AUTO_RELIABILITY
        self.trackers = [AxleTracker(value('window_s'), value('spectrum_window_s'),
                                     value('spectrum_segment_s'), value('max_gap_s'))
                         for _ in AXLES]
        self._set_contact_loss_threshold()
        self._pending = [[] for _ in AXLES]
        self.last_receive_s = None
        self._last_received = [0] * len(AXLES)
        # The dynamics node's implied speed (its typed speed topic), NaN until one arrives.
        self._topic_speed_mps = math.nan

        self.status = MonitorStatus(self)
        self._prediction = PredictionCache(self.params, value('speed_band_mps'))
        self._build_inputs(force_qos, adaptive)
        self._build_outputs(adaptive)

    def _build_inputs(self, force_qos, adaptive):
        """Create the force, track and acceleration streams and the speed subscription."""
        value = self.option
        # Raw CDR taken in bulk with sequence numbers (ros/streams.py): exact loss counts.
        self.forces = StreamReader(self)
        self.batch_input = value('input_topics') == 'batch'
        if self.batch_input:
            self.forces.add(JointTrajectory, BATCH_TOPIC, force_qos, adaptive)
        elif value('input_topics') == 'per_axle':
            for topic in FORCE_TOPICS:
                self.forces.add(WrenchStamped, topic, force_qos, adaptive)
        else:
            raise ValueError(f"input_topics = {value('input_topics')!r} must be 'batch' or "
                             "'per_axle'")
        self.malformed_inputs = 0
        # As deep as the force input: a loss would break the profile and restart the windows.
        self.track = (TrackQualityInput(self, stream_qos('reliable', value('input_depth'),
                                                         'keep_last', 'track'))
                      if value('track_quality') else None)
        self.comfort = (RideComfort(self, force_qos, adaptive) if value('ride_comfort')
                        else None)
        self.create_subscription(TwistStamped, contract.SPEED_TOPIC, self._on_speed, LATCHED_QOS)

    def _build_outputs(self, adaptive):
        """Create the output topics, the model follower and the timers; log ready."""
        value = self.option
        self._state = StatePublisher(self, contract.STATE_TOPIC)
        self.outputs = MonitorOutputs(self)
        self._diagnostics_publisher = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._followed = {}
        self._model_changed = False
        self.follower = (ModelFollower(self, value('dynamics_node_name'), self._follow_model)
                         if value('follow_dynamics_node') else None)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.parameter_guard = ParameterGuard(self)  # last: called first, refusals stop there
        if adaptive or self.track is not None or self.comfort is not None:
            self._adapt_qos()
            self.create_timer(QOS_CHECK_PERIOD_S, self._adapt_qos)
        self.create_timer(PROCESS_PERIOD_S, self._drain)
        self.create_timer(1.0 / value('publish_hz'), self._publish_rms)
        self.create_timer(value('spectrum_period_s'), self._publish_spectra)
        self.create_timer(value('diagnostics_period_s'), self._publish_diagnostics)
        self.get_logger().info(
            f'{contract.READY_LOG}{FORCE_TOPICS[0]}..4 -> rms ({value("window_s"):g} s window, '
            f'{value("publish_hz"):g} Hz), psd (every {value("spectrum_period_s"):g} s over '
            f'{value("spectrum_window_s"):g} s), static wheel load '
            f'{self.params.static_wheel_load_n:.1f} N')

    @property
    def built(self):
        """Tell whether the streams and topics exist (always, unless managed and unconfigured)."""
        return hasattr(self, 'forces')

    def _adapt_qos(self):
        if not self.built:  # a callback queued before a lifecycle cleanup destroyed its timer
            return
        switched = self.forces.adapt() + (self.track.adapt() if self.track is not None else [])
        switched += self.comfort.adapt() if self.comfort is not None else []
        for topic, old, new in switched:
            self.get_logger().info(f'{topic}: subscription switched from {old} to {new} '
                                   'to match the publisher')

    @staticmethod
    def _check_dynamic(values):
        """Check the dynamic parameters :data:`CHECKED_DYNAMIC` (``{name: value}``)."""
        track, warn_fraction = values['track'], values['warn_fraction']
        wavelength_min_m, wavelength_max_m = values['wavelength_min_m'], values['wavelength_max_m']
        if track not in ('low', 'high'):
            raise ValueError(f"track = {track!r} must be 'low' or 'high'")
        if not (math.isfinite(wavelength_min_m) and math.isfinite(wavelength_max_m)
                and 0.0 < wavelength_min_m < wavelength_max_m):
            raise ValueError(
                f'wavelength_min_m = {wavelength_min_m!r}, wavelength_max_m = '
                f'{wavelength_max_m!r} must satisfy 0 < min < max [m]')
        require_positive('total_force_limit_n', values['total_force_limit_n'], 'N')
        for name in ('dynamic_force_limit_n', 'rms_limit_n'):
            limit = values[name]
            if not (math.isfinite(limit) and limit >= 0.0):
                raise ValueError(f'{name} = {limit!r} must be >= 0 [N] (0 = off)')
        if not 0.0 < warn_fraction <= 1.0:
            raise ValueError(f'warn_fraction = {warn_fraction!r} must be in (0, 1]')
        require_positive('stale_timeout_s', values['stale_timeout_s'], 's')

    def _on_set_parameters(self, parameters):
        values = {name: self.option(name) for name in CHECKED_DYNAMIC}
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        try:
            self._check_dynamic(values)
            params = self._model(parameters)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        prediction_names = {'track', 'wavelength_min_m', 'wavelength_max_m', 'speed_mps'}
        if touches_vehicle_parameters(parameters) or any(
                parameter.name in prediction_names for parameter in parameters):
            self.params = params
            self._set_contact_loss_threshold()
            self._prediction.reset(params)
        return SetParametersResult(successful=True)

    def _set_contact_loss_threshold(self):
        for tracker in self.trackers:
            tracker.contact_loss_threshold_n = -self.params.static_wheel_load_n

    def _model(self, changes=(), followed=None):
        # This node's vehicle parameters, with ROS parameter changes, under the followed
        # node's values (which win: the prediction is for the vehicle that is running).
        params = vehicle_parameters_from_node(self, changes)
        followed = self._followed if followed is None else followed
        if not followed:
            return params
        return type(params).from_dict({**params.to_dict(), **_as_fields(params, followed)},
                                      source=f'the parameters of {self.follower.target}')

    def _follow_model(self, values):
        followed = {**self._followed, **values}
        params = self._model(followed=followed)
        self._followed = followed
        if params == self.params:
            return False
        self.params = params
        self._set_contact_loss_threshold()
        self._prediction.reset(params)
        # Predict for the new model now and publish as soon as it is ready (_drain), not a
        # diagnostics period later: the prediction switches within one period of the change.
        self._update_prediction()
        self._model_changed = True
        return True

    def _update_prediction(self):
        speed_mps, speed_source = self.current_speed()
        self._prediction.update(speed_mps, self.option('track'), (
            self.option('wavelength_min_m'), self.option('wavelength_max_m')))
        return speed_mps, speed_source

    # ---- input ----
    def pump(self, timeout_s, service=None):
        """Wait up to ``timeout_s`` for force messages and queue what is ready (runner loop)."""
        if not self.active:  # an inactive managed node: the input waits in the readers
            time.sleep(timeout_s)
            return 0
        taken = 0
        samples, first_ns, last_ns = 0, None, None  # of axle 1, for the rate statuses
        for index in self.forces.wait(timeout_s):
            pending = self._pending[index]
            for data, _lost_before in self.forces.take(index, TAKE_BATCH):
                try:
                    if self.batch_input:
                        stamps = self._queue_batch(data)
                    else:
                        pending.append(decode_wrench_force_z(data))
                        stamps = (pending[-1][0],) if index == 0 else ()
                    if stamps:
                        samples += len(stamps)
                        first_ns = stamps[0] if first_ns is None else first_ns
                        last_ns = stamps[-1]
                except CdrError as exc:
                    self.malformed_inputs += 1
                    self.get_logger().error(f'malformed force message dropped ({exc})',
                                            throttle_duration_sec=5.0)
                taken += 1
        if samples:
            self.rates.tick(samples, first_ns, last_ns)
        if self.track is not None:
            self.track.pump()
        if self.comfort is not None:
            self.comfort.pump()
        return taken

    def _queue_batch(self, data):
        stamps, forces = decode_force_batch(data)
        for axle, pending in enumerate(self._pending):
            pending.extend((stamp, row[axle]) for stamp, row in zip(stamps, forces))
        return stamps

    def loss_of(self, index):
        # In batch mode the one batch subscription serves every axle.
        return self.forces.loss[0 if self.batch_input else index]

    def input_lost(self, index):
        """Force messages for axle ``index`` (0-based) never received (sequence numbers)."""
        return self.loss_of(index).lost

    def _on_speed(self, message):
        speed = message.twist.linear.x
        if math.isfinite(speed) and speed > 0.0:
            self._topic_speed_mps = speed

    def _drain(self):
        if not self.built:  # a callback queued before a lifecycle cleanup destroyed its timer
            return
        received_any = False
        for index, tracker in enumerate(self.trackers):
            chunk = self._pending[index]
            if not chunk:
                continue
            self._pending[index] = []
            received_any = True
            stamps_ns = np.fromiter((row[0] for row in chunk), dtype=np.int64,
                                    count=len(chunk))
            forces = np.fromiter((row[1] for row in chunk), dtype=float, count=len(chunk))
            finite = np.isfinite(forces)
            try:
                tracker.update(stamps_ns[finite], forces[finite])
            except ValueError as exc:  # a processing fault must never take the node down
                self.get_logger().error(f'axle {index + 1}: chunk dropped ({exc})')
        if received_any:
            self.last_receive_s = time.monotonic()
        if self._model_changed and np.all(np.isfinite(self.predicted_sigma_n())):
            self._model_changed = False
            self._publish_diagnostics()

    # ---- prediction ----
    def current_speed(self):
        """Return (speed [m/s] or NaN, source) used for the prediction."""
        configured = self.option('speed_mps')
        if configured > 0.0:
            return float(configured), 'parameter speed_mps'
        if math.isfinite(self._topic_speed_mps):
            return self._topic_speed_mps, f'{self.resolve_topic_name(contract.SPEED_TOPIC)} topic'
        return math.nan, 'none yet'

    @property
    def prediction_error(self):
        """Return the latest failure of a prediction job, in words ('' if none)."""
        return self._prediction.error

    def predicted_sigma_n(self):
        """sigma_Q1..4 [N], shape (4,), at the latest predicted speed; NaNs until known."""
        return self._prediction.predicted_sigma_n()

    def best_primary_damping_ratio(self, speed_mps):
        """Return the cached zeta_b minimising sigma_Q4 in the speed band, NaN if not ready."""
        return self._prediction.best_primary_damping_ratio(speed_mps)

    # ---- outputs ----
    def _publish_rms(self):
        if not self.active:
            return
        self._drain()
        self.outputs.publish_rms(self.trackers, self.predicted_sigma_n())

    def _publish_spectra(self):
        if not self.active:
            return
        self._drain()
        self.outputs.publish_spectra(self.trackers, self._prediction)
        if self.comfort is not None:
            self.comfort.publish()

    def _publish_diagnostics(self):
        if not self.built:  # a callback queued before a lifecycle cleanup destroyed its timer
            return
        self._drain()
        if self.follower is not None:
            self.follower.poll()
        speed_mps, speed_source = self._update_prediction()
        sigma = self.predicted_sigma_n()
        best_ratio = self.best_primary_damping_ratio(speed_mps)
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [self.status.axle(index, speed_mps, sigma, best_ratio)
                        for index in range(len(AXLES))]
        array.status.append(self.status.stream(speed_mps, speed_source))
        if self.comfort is not None:
            self.comfort.update_prediction(speed_mps)
            array.status.append(self.comfort.status(self.status.prefix, speed_mps))
        array.status.extend(self.rates.statuses('vt_dynamics'))
        self._diagnostics_publisher.publish(array)
        self._publish_state()

    def _publish_state(self):
        groups = dict(self.status.state_values)
        if self.comfort is not None and hasattr(self.comfort, 'state_values'):
            groups['ride_comfort'] = self.comfort.state_values
        self._state.publish({f'{group}/{key}': value for group, values in groups.items()
                             for key, value in state_fields(values).items()})

    def destroy_streams(self):
        """Stop the prediction worker (without waiting for a job) and the raw streams."""
        if not hasattr(self, 'forces'):
            return
        self._prediction.close()
        self.forces.destroy()
        if self.comfort is not None:
            self.comfort.destroy()
        if self.track is not None:
            self.track.destroy()
        del self.forces

    def destroy_node(self):
        """Destroy the streams, then the node."""
        self.destroy_streams()
        return super().destroy_node()


def _as_fields(params, values):
    """Turn followed ROS parameter values (ratios for the damping) into model fields."""
    fields = {name: value for name, value in values.items() if not name.endswith('_ratio')}
    ratios = params.replace(**fields).with_damping_ratios(
        primary=values.get('primary_damping_ratio'),
        secondary=values.get('secondary_damping_ratio'))
    for name in ('primary_damping_bogie_ns_per_m', 'secondary_damping_vehicle_ns_per_m'):
        fields[name] = getattr(ratios, name)
    return fields


def main(args=None):
    """Run the monitor until Ctrl-C; exit 1 with one line for bad parameters."""
    return run_node(ForceMonitor, args)


if __name__ == '__main__':
    sys.exit(main())
