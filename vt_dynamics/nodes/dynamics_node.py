"""
The live dynamics node: irregularity samples in, per-axle dynamic wheel forces out.

Topics, parameters, diagnostics keys, QoS and the service: ``doc/nodes/dynamics_node.md``
(its reference part generated from this module); names from :mod:`vt_dynamics.contract`.
This module is a thin rclpy adapter around :class:`vt_dynamics.engine.StreamingEngine`:
every number it publishes comes from the engine, whose outputs do not depend on how the
samples are grouped (one per message live, all that a wake-up took at once when the input is
ahead), so the node, ``vt-dynamics process`` and the tests agree bit for bit. Time follows the
input stamps, never the wall clock.

Input is taken in bulk with DDS sequence numbers (:mod:`vt_dynamics.ros.streams`): samples
lost in transport are counted (``input_lost``) and the engine re-synchronises after them.
Outputs are pre-serialised CDR (:mod:`vt_dynamics.io.cdr`); per-axle topics without a matched
reader are not published, the batch topic always is. The vertical carbody accelerations (the
engine's other outputs, positive up per REP 103) go out the same way on
``carbody/acceleration/front|centre|rear`` (``AccelStamped``) and ``carbody/acceleration/batch``,
each only while a reader is matched.
"""

import copy
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, PointStamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from vt_dynamics import contract
from vt_dynamics.analysis.measure import state_fields
from vt_dynamics.engine import DEFAULT_SUBSTEPS, MAX_SUBSTEPS, StreamingEngine
from vt_dynamics.engine import INPUT_LOST, InputLimits, REJECTION_KINDS, RESYNC_KINDS
from vt_dynamics.engine.hertz_contact import contact_loss_mask
from vt_dynamics.io.cdr import AccelTemplate, CdrError, decode_point_stamped
from vt_dynamics.io.cdr import encode_acceleration_batch, encode_force_batch, WrenchTemplate
from vt_dynamics.model.parameters import ParameterError
from vt_dynamics.nodes.options import declare_options, Option, OptionReader
from vt_dynamics.nodes.parameter_guard import GUARD_OPTIONS, ParameterGuard
from vt_dynamics.nodes.rate_diagnostics import InputRateDiagnostics, RATE_OPTIONS
from vt_dynamics.nodes.ros_parameters import declare_vehicle_parameters
from vt_dynamics.nodes.ros_parameters import touches_vehicle_parameters
from vt_dynamics.nodes.ros_parameters import vehicle_parameters_from_node
from vt_dynamics.nodes.runner import run_node
from vt_dynamics.ros.state_topic import StatePublisher
from vt_dynamics.ros.streams import (is_keep_all, publish_until_sent, qos_overriding_options,
                                     stream_qos, StreamReader)

INPUT_TOPIC = contract.IRREGULARITY_TOPIC
OUTPUT_TOPICS = contract.FORCE_TOPICS
BATCH_TOPIC = contract.BATCH_TOPIC
DIAGNOSTICS_TOPIC = contract.DIAGNOSTICS_TOPIC
#: At most one warning per rejection kind in this interval [s].
WARNING_INTERVAL_S = 5.0
#: Input silence after which the diagnostics warn [s].
INPUT_TIMEOUT_S = 2.0
#: Samples taken per wake-up at most, so the executor is serviced between batches.
TAKE_BATCH = 256
#: Output steps per ``carbody/acceleration/batch`` message (50 ms at 1 kHz), or fewer when a
#: segment ends or the oldest pending step waited ACCELERATION_BATCH_AGE_S: the ride comfort
#: works on a window of seconds, and a message per input sample made its decoding and the
#: node's extra publish a third of the monitor's CPU at real time (measured).
ACCELERATION_BATCH_STEPS = 50
#: Wall time after which pending acceleration steps go out anyway [s].
ACCELERATION_BATCH_AGE_S = 0.05


def _qos_options(prefix, topic, keep_all_effect):
    """Return the reliability, depth and history options of one stream (input or output)."""
    return {
        f'{prefix}_reliability': Option(
            'reliable', f"QoS reliability of {topic}: 'reliable' or 'best_effort'"),
        f'{prefix}_depth': Option(1000, f'QoS keep-last depth of {topic}', unit='messages',
                                  value_range=(1, 1000000)),
        f'{prefix}_history': Option(
            'keep_last', f"QoS history of {topic}: 'keep_last' or 'keep_all' ({keep_all_effect})"),
    }


#: Node options (nodes/options.py).
OPTIONS = {
    'rate_hz': Option(
        1000.0, 'output step rate [Hz]; its period must be whole ns', unit='Hz',
        value_range=(1.0, 100000.0)),
    'substeps': Option(
        DEFAULT_SUBSTEPS, 'model steps per output step (the model steps at rate_hz * substeps; '
        'outputs stay on the rate_hz grid); must divide the period into whole ns',
        value_range=(1, MAX_SUBSTEPS)),
    'contact': Option(
        'linear', "wheel/rail contact law: 'linear' (the paper's linearised k_H) or 'hertz' "
        '(Q = C_H delta^1.5 with loss of contact; C_H gives k_H at the static load)'),
    'max_irregularity_m': Option(0.1, 'largest accepted |z| of an input sample [m]', unit='m'),
    'max_speed_mps': Option(
        120.0, 'largest accepted implied speed between samples [m/s]', unit='m/s'),
    'max_gap_m': Option(5.0, 'a chainage step above this re-synchronises [m]', unit='m'),
    'max_gap_s': Option(2.0, 'a stamp step above this re-synchronises [s]', unit='s'),
    'publish_decimation': Option(
        1, 'publish every Nth output step (stamps stay on the grid) [1]',
        value_range=(1, 1000000)),
    'diagnostics_period_s': Option(1.0, f'period of the {DIAGNOSTICS_TOPIC} status [s]', unit='s',
                                   check='positive'),
    **_qos_options('input', INPUT_TOPIC, 'lossless: a faster writer is held back; with '
                   "'keep_last' a reader a full depth behind loses samples, counted as "
                   'input_lost'),
    **_qos_options('output', contract.FORCE_TOPIC_FAMILY, 'lossless: publishing waits for the '
                   'slowest keep_all reader, which holds back the input in turn'),
    **GUARD_OPTIONS,
}


class DynamicsNode(OptionReader, Node):
    """
    Stream irregularity samples through a :class:`StreamingEngine`; publish the wheel forces.

    Parameters
    ----------
    node_name : str
        Node name (default ``dynamics_node``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context=``, ``parameter_overrides=`` ...).

    Raises
    ------
    ValueError
        Invalid parameters (:class:`ParameterError`, engine or QoS errors) naming the parameter.

    """

    #: Build the model and the topics at construction (the managed variant waits for
    #: its configure transition: nodes/managed.py).
    build_at_init = True

    def __init__(self, node_name='dynamics_node', **kwargs):
        super().__init__(node_name, **kwargs)
        params = declare_vehicle_parameters(self, dynamic_ratios=True)
        declare_options(self, OPTIONS)
        declare_options(self, RATE_OPTIONS)
        self.declare_parameter('static_wheel_load_n', float(params.static_wheel_load_n),
                               ParameterDescriptor(
                                   name='static_wheel_load_n', read_only=True,
                                   description='Q0 [N]: static wheel load of the parameter '
                                   'set (informational; Delta Q is relative to it)'),
                               ignore_override=True)
        #: Whether input is taken and outputs published (always, unless managed).
        self.active = self.build_at_init
        if self.build_at_init:
            self.build()

    def build(self):
        """Build the engine, the topics, the service and the timer from the parameters."""
        params = vehicle_parameters_from_node(self)
        self.rates = InputRateDiagnostics(
            self, contract.status_prefix(self.get_namespace(), self.get_name()))
        self.check_options()
        option = self.option
        limits = InputLimits(
            max_irregularity_m=option('max_irregularity_m'),
            max_speed_mps=option('max_speed_mps'), max_gap_m=option('max_gap_m'),
            max_gap_s=option('max_gap_s'))
        self.engine = StreamingEngine(params, rate_hz=option('rate_hz'), limits=limits,
                                      substeps=option('substeps'), contact=option('contact'))
        # Linear law: Q0 + dQ < 0, a lift-off the model cannot represent; Hertz law: Q0 + dQ
        # = 0, a wheel really off the rail (hertz_contact.contact_loss_mask).
        self._static_load_n = float(params.static_wheel_load_n)
        #: Output samples (axle-steps) without contact, and those already reported.
        self.contact_loss_samples = 0
        self._contact_loss_reported = 0
        self.decimation = option('publish_decimation')
        input_qos = stream_qos(option('input_reliability'), option('input_depth'),
                               option('input_history'), 'input')
        output_qos = stream_qos(option('output_reliability'), option('output_depth'),
                                option('output_history'), 'output')
        self.output_retries = 0
        self.malformed_inputs = 0
        #: Messages published on wheel_force/batch.
        self.batch_messages = 0

        self._period_ns = self.engine.period_ns
        self._last_step_ns = None
        self._next_publish_ns = None
        self.published_steps = 0
        self.state_faults = 0
        self._faults_reported = 0
        self._waiting_logged = False
        self._synchronised_logged = False
        kinds = REJECTION_KINDS + RESYNC_KINDS + (INPUT_LOST,)
        self._warned_count = dict.fromkeys(kinds, 0)
        self._last_warning_s = dict.fromkeys(kinds, -math.inf)
        self._last_message = dict.fromkeys(kinds, '')
        self._last_input_monotonic_s = None
        self._diagnostics_counts = (0, dict(self.engine.counts), time.monotonic())
        self._build_topics(input_qos, output_qos)
        self._log_ready(params)

    def _build_topics(self, input_qos, output_qos):
        # Pre-serialised messages with the stamp and force patched in: cheaper than
        # serialising a WrenchStamped object per axle and step (doc/performance.md).
        self._templates = [WrenchTemplate(frame) for frame in contract.AXLE_FRAMES]
        # Not self._publishers: that is rclpy.Node's own list of every publisher it owns.
        self._force_publishers = [self._output_publisher(WrenchStamped, topic, output_qos)
                                  for topic in OUTPUT_TOPICS]
        # Lossless when the forces keep all (the node's option or a qos_overrides parameter).
        self._lossless_output = is_keep_all(self._force_publishers[0].qos_profile)
        self._batch_publisher = self._output_publisher(JointTrajectory, BATCH_TOPIC, output_qos)
        # The carbody accelerations: same QoS, decimation and reader check as the forces.
        self._acceleration_templates = [AccelTemplate(frame) for frame in contract.CARBODY_FRAMES]
        self._acceleration_publishers = [
            self._output_publisher(AccelStamped, topic, output_qos)
            for topic in contract.ACCELERATION_TOPICS]
        self._acceleration_batch_publisher = self._output_publisher(
            JointTrajectory, contract.ACCELERATION_BATCH_TOPIC, output_qos)
        # Matched-reader counts, asked per published sample, straight from the rcl handles.
        self._force_reader_counts = [publisher.handle.get_subscription_count
                                     for publisher in self._force_publishers]
        self._acceleration_reader_counts = [publisher.handle.get_subscription_count
                                            for publisher in self._acceleration_publishers]
        self._batch_reader_count = self._batch_publisher.handle.get_subscription_count
        self._acceleration_batch_reader_count = (
            self._acceleration_batch_publisher.handle.get_subscription_count)
        self.acceleration_batch_messages = 0
        #: Input messages taken and fully processed (their outputs published).
        self.processed_inputs = 0
        #: Acceleration steps not yet published on the batch topic: (stamps, rows), lists of
        #: the engine's arrays, and how many steps they hold.
        self._pending_accelerations = ([], [])
        self._pending_steps = 0
        self._pending_since_s = None
        self._diagnostics_publisher = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._state = StatePublisher(self, contract.STATE_TOPIC, speed=True)
        self._state_fields = {}
        # Taken in bulk with sequence numbers (ros/streams.py): exact input loss counts.
        self._input = StreamReader(self)
        self._input.add(PointStamped, INPUT_TOPIC, input_qos)
        self._service = None
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # After every declaration and the model's callback: refused changes never reach it.
        self.parameter_guard = ParameterGuard(self)
        self.create_timer(self.option('diagnostics_period_s'), self._publish_diagnostics)

    def _log_ready(self, params):
        self.get_logger().info(
            f'{contract.READY_LOG}{INPUT_TOPIC} -> {OUTPUT_TOPICS[0]}..4, '
            f'{contract.ACCELERATION_TOPIC_FAMILY} at '
            f'{self.engine.rate_hz:g} Hz ({self.engine.substeps} substeps, '
            f'{self.engine.contact} contact) '
            f'(decimation {self.decimation}), static wheel load {params.static_wheel_load_n:.1f}'
            f' N, damping ratios {params.primary_damping_ratio:.4g} / '
            f'{params.secondary_damping_ratio:.4g}')

    @property
    def vehicle_length_m(self):
        """Distance from the leading to the rear axle [m] that the profile must cover."""
        return float(self.engine.axle_distances_m[-1])

    # ---- input ----
    def pump(self, timeout_s, service=None):
        """
        Wait up to ``timeout_s`` for input, then process what is ready (the runner's loop).

        ``service`` (the runner's executor service) is called while a keep_all output is
        held back by a slow reader, so diagnostics and services keep running. An inactive
        managed node takes nothing (its input waits in the reader's history).
        """
        if not self.active:
            time.sleep(timeout_s)
            return 0
        self._service = service
        if not self._input.wait(timeout_s):
            self._flush_old_accelerations()
            return 0
        loss = self._input.loss[0]
        received_before = loss.received
        taken = self._input.take(0, TAKE_BATCH)
        # A writer after the first (a restarted source): its samples continue nothing.
        new_writer_at = (loss.new_stream_at - received_before - 1
                         if loss.streams_started > 1 else -1)
        samples = []  # decoded (stamp, chainage, z) since the last loss mark
        for index, (data, lost_before) in enumerate(taken):
            if lost_before or index == new_writer_at:
                self._run_guarded(self._process_many, samples)
                samples = []
                self._run_guarded(self._note_input_lost if lost_before
                                  else self._note_new_writer, lost_before)
            try:
                stamp_ns, chainage_m, _, z_up_m = decode_point_stamped(data)
            except CdrError as exc:
                self.malformed_inputs += 1
                self.get_logger().error(f'malformed input message dropped ({exc})',
                                        throttle_duration_sec=WARNING_INTERVAL_S)
                continue
            samples.append((stamp_ns, chainage_m, z_up_m))
        if samples:
            self.rates.tick(len(taken), samples[0][0], samples[-1][0])
        self._run_guarded(self._process_many, samples)
        self.processed_inputs = self._input.loss[0].received
        self._flush_old_accelerations()
        return len(taken)

    def _flush_old_accelerations(self):
        """Publish pending acceleration steps older than ACCELERATION_BATCH_AGE_S (wall)."""
        if self._pending_since_s is not None and (
                time.monotonic() - self._pending_since_s >= ACCELERATION_BATCH_AGE_S):
            self._run_guarded(lambda _: self._flush_accelerations(), None)

    def _run_guarded(self, step, argument):
        """Run ``step(argument)``; an unexpected error resets the engine (a state fault)."""
        try:
            step(argument)
        except Exception as exc:  # noqa: B902 - a callback must never take the node down
            self.engine.reset()
            self.state_faults += 1
            self.get_logger().error(f'sample processing failed ({exc!r}); engine reset')

    def _process_many(self, samples):
        """Feed consecutive samples to the engine in one push (the same bits as one by one)."""
        if len(samples) == 1:
            self._process(*samples[0])
        elif samples:
            self._process(*(list(column) for column in zip(*samples)))

    def _note_input_lost(self, lost):
        output = self.engine.mark_input_lost(lost)
        for kind, _index, text in output.events:
            self._note_event(kind, text)
        if output.forces_n.shape[0]:
            self._publish(output.stamps_ns, output.forces_n, output.accelerations_up_mps2)
        self._flush_accelerations()  # the segment ends here
        self._last_step_ns = self._next_publish_ns = None
        self._waiting_logged = self._synchronised_logged = False

    def _note_new_writer(self, _):
        """Re-synchronise on a new input writer's first sample, as a fresh engine would."""
        self._flush_accelerations()  # the segment ends here
        self.engine.reset()
        self._last_step_ns = self._next_publish_ns = None
        self._waiting_logged = self._synchronised_logged = False
        self.get_logger().warning(
            f'a new writer on {INPUT_TOPIC} (writer {self._input.loss[0].streams_started}, its '
            'sequence numbers start again): re-synchronising from its first sample')

    def _process(self, stamp_ns, chainage_m, z_up_m):
        """Push one sample (scalars) or consecutive samples (lists); publish what follows."""
        engine = self.engine
        self._last_input_monotonic_s = time.monotonic()
        if isinstance(stamp_ns, list):
            output = engine.push(stamp_ns, chainage_m, z_up_m)
        else:
            output = engine.push_sample(stamp_ns, chainage_m, z_up_m)
        for kind, _index, text in output.events:
            self._note_event(kind, text)
        if not engine.synchronised:
            if not self._waiting_logged:
                self._waiting_logged = True
                self._synchronised_logged = False
                self.get_logger().info(
                    'waiting for the profile to cover the vehicle '
                    f'({self.vehicle_length_m:.2f} m)')
        elif not self._synchronised_logged:
            self._synchronised_logged = True
            self._waiting_logged = False
            self.get_logger().info(
                f'synchronised: publishing from stamp {engine.origin_ns} ns on a '
                f'{self._period_ns} ns grid')
        forces = output.forces_n
        if forces.shape[0] == 0:
            return
        accelerations = output.accelerations_up_mps2
        if not (np.isfinite(forces).all() and np.isfinite(accelerations).all()):
            engine.reset()
            self.state_faults += 1
            self._waiting_logged = self._synchronised_logged = False
            self.get_logger().error(
                'non-finite wheel force computed: engine reset (state_fault)')
            return
        # Q0 + dQ < 0 (or = 0) exactly when dQ < -Q0 (or <= -Q0): a rounded sum keeps its
        # sign. One reduction in the common case, the per-sample mask only when needed.
        if forces.min() <= -self._static_load_n:
            self.contact_loss_samples += int(np.count_nonzero(contact_loss_mask(
                forces, self._static_load_n, self.engine.contact)))
        self._publish(output.stamps_ns, forces, accelerations)

    def _publish(self, stamps, forces, accelerations):
        """Publish output steps (numpy arrays from the engine) on the topics with readers."""
        last, next_publish, rows = self._published_rows(stamps)
        if rows is not None:  # decimation: only some steps go out
            stamps, forces, accelerations = stamps[rows], forces[rows], accelerations[rows]
        published = stamps.shape[0]
        if published:
            self._publish_steps(stamps, forces, accelerations)
        self._last_step_ns = last
        self._next_publish_ns = next_publish
        self.published_steps += published

    def _published_rows(self, stamps):
        """
        Return (last step, next step due, rows to publish or None for all) of ``stamps``.

        A new segment (start, gap, reset) publishes its first step, then every
        ``publish_decimation``-th; with decimation 1 that is every step.
        """
        period = self._period_ns
        decimation_ns = period * self.decimation
        last = self._last_step_ns
        next_publish = self._next_publish_ns
        if not stamps.shape[0]:
            return last, next_publish, None
        if self.decimation == 1:
            last = int(stamps[-1])
            return last, last + decimation_ns, None
        rows = []
        for row, step_ns in enumerate(stamps.tolist()):
            if last is None or step_ns != last + period or step_ns >= next_publish:
                rows.append(row)
                next_publish = step_ns + decimation_ns
            last = step_ns
        return last, next_publish, rows

    def _publish_steps(self, stamps, forces, accelerations):
        """Publish steps on the per-axle and per-point topics with readers, then the batches."""
        # Per-axle topics without a matched reader are skipped: a publish costs about 30 us
        # with a reader and still several us without one, and nobody could receive it. The
        # counts are asked of the rcl handles (rclpy's wrapper costs 3x as much per call).
        axles = [axle for axle, count in enumerate(self._force_reader_counts) if count()]
        points = [point for point, count in enumerate(self._acceleration_reader_counts)
                  if count()]
        if axles or points:
            self._publish_per_step(stamps.tolist(), forces.tolist(), accelerations.tolist(),
                                   axles, points)
        if self._batch_reader_count():
            self.batch_messages += 1
            self._send(self._batch_publisher, encode_force_batch(stamps, forces))
        if self._acceleration_batch_reader_count():
            self._queue_accelerations(stamps, accelerations)

    def _publish_per_step(self, stamps, forces, accelerations, axles, points):
        """One WrenchStamped per step and axle, one AccelStamped per step and point."""
        templates = self._templates
        publishers = self._force_publishers
        acceleration_templates = self._acceleration_templates
        acceleration_publishers = self._acceleration_publishers
        send = self._send
        for step_ns, row, row_a in zip(stamps, forces, accelerations):
            for axle in axles:
                send(publishers[axle], templates[axle].encode(step_ns, row[axle]))
            for point in points:
                send(acceleration_publishers[point],
                     acceleration_templates[point].encode(step_ns, row_a[point]))

    def _queue_accelerations(self, stamps, accelerations):
        """Add published steps to the pending acceleration batch; send it when it is full."""
        pending_stamps, pending_rows = self._pending_accelerations
        if pending_stamps and int(stamps[0]) != (
                int(pending_stamps[-1][-1]) + self._period_ns * self.decimation):
            self._flush_accelerations()  # a new segment starts a new message
            pending_stamps, pending_rows = self._pending_accelerations
        pending_stamps.append(stamps)
        pending_rows.append(accelerations)
        self._pending_steps += stamps.shape[0]
        if self._pending_since_s is None:
            self._pending_since_s = time.monotonic()
        if self._pending_steps >= ACCELERATION_BATCH_STEPS:
            self._flush_accelerations()

    def _flush_accelerations(self):
        """Publish the pending acceleration steps as one batch message (if any)."""
        stamps, rows = self._pending_accelerations
        self._pending_accelerations = ([], [])
        self._pending_steps = 0
        self._pending_since_s = None
        if stamps:
            self.acceleration_batch_messages += 1
            self._send(self._acceleration_batch_publisher,
                       encode_acceleration_batch(np.concatenate(stamps), np.concatenate(rows)))

    def _send(self, publisher, data):
        if self._lossless_output:
            self.output_retries += publish_until_sent(publisher, data, self._keep_going)
        else:
            # The rcl handle's own call: rclpy's wrapper adds a type check and a guard.
            publisher.handle.publish_raw(data)

    def _keep_going(self):
        # Between retries of a held-back publish: keep timers and services alive.
        if self._service is not None:
            self._service()
        return self.context.ok()

    def _note_event(self, kind, text):
        self._warned_count[kind] += 1
        self._last_message[kind] = text
        if kind == 'gap':
            self._waiting_logged = self._synchronised_logged = False
        self._flush_warning(kind, time.monotonic())

    def _flush_warning(self, kind, now_s):
        pending = self._warned_count[kind]
        if pending and now_s - self._last_warning_s[kind] >= WARNING_INTERVAL_S:
            label = 're-synchronisation' if kind in RESYNC_KINDS else 'rejected sample'
            self.get_logger().warning(
                f'{pending} {label}(s) {contract.rejection_log(kind)} since the last warning; '
                f'latest: '
                f'{self._last_message[kind]}')
            self._warned_count[kind] = 0
            self._last_warning_s[kind] = now_s

    # ---- service and parameters ----
    def _on_reset(self, request, response):
        if not self.built:
            response.success, response.message = False, 'not configured'
            return response
        self._flush_accelerations()
        self.engine.reset()
        self._last_step_ns = self._next_publish_ns = None
        self._waiting_logged = self._synchronised_logged = False
        response.success = True
        response.message = ('engine reset: state zeroed, profile forgotten; waiting for the '
                            f'profile to cover the vehicle ({self.vehicle_length_m:.2f} m)')
        self.get_logger().info(response.message)
        return response

    def _on_set_parameters(self, parameters):
        if not touches_vehicle_parameters(parameters):
            return SetParametersResult(successful=True)
        try:
            params = vehicle_parameters_from_node(self, parameters)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.engine.set_parameters(params)
        self.get_logger().info(
            f'model rebuilt: damping ratios {params.primary_damping_ratio:.4g} / '
            f'{params.secondary_damping_ratio:.4g}')
        return SetParametersResult(successful=True)

    def _output_publisher(self, msg_type, topic, qos):
        """Create a data publisher taking the standard ``qos_overrides.<topic>.publisher.*``."""
        return self.create_publisher(msg_type, topic, copy.copy(qos),
                                     qos_overriding_options=qos_overriding_options())

    # ---- diagnostics ----
    def diagnostic_status(self):
        """Return the current DiagnosticStatus of the input stream (and advance the period)."""
        engine = self.engine
        now_s = time.monotonic()
        accepted_before, counts_before, since_s = self._diagnostics_counts
        elapsed_s = max(now_s - since_s, 1e-9)
        counts = dict(engine.counts)
        self._diagnostics_counts = (engine.accepted_count, counts, now_s)
        for kind in counts:
            self._flush_warning(kind, now_s)
        level, reasons = self._status_reasons(counts, counts_before, now_s)
        status = DiagnosticStatus(
            level=level, hardware_id='vt_dynamics',
            name=contract.status_prefix(self.get_namespace(), self.get_name())
            + contract.NODE_STATUS_SUFFIX,
            message='; '.join(reasons) if reasons else 'running')
        values = self._status_values(engine.accepted_count - accepted_before, elapsed_s)
        status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        self._state_fields = state_fields(values)
        return status

    def _status_reasons(self, counts, counts_before, now_s):
        """Return the input stream status's (level, reasons in words) of this period."""
        engine = self.engine
        rejected = {kind: counts[kind] - counts_before[kind] for kind in REJECTION_KINDS
                    if counts[kind] > counts_before[kind]}
        lost = counts[INPUT_LOST] - counts_before[INPUT_LOST]
        reasons = []
        if lost:
            # Transport loss, not the track: say so in words a user can act on.
            reasons.append(f'input overrun: {lost} samples lost')
        level = DiagnosticStatus.OK
        if self.state_faults > self._faults_reported:
            level = DiagnosticStatus.ERROR
            reasons.append(f'{self.state_faults - self._faults_reported} state fault(s)')
            self._faults_reported = self.state_faults
        if rejected:
            reasons.append('rejected ' + ', '.join(f'{n} {kind}' for kind, n in rejected.items()))
        if self.contact_loss_samples > self._contact_loss_reported:
            new_samples = self.contact_loss_samples - self._contact_loss_reported
            reasons.append(
                f'wheel unloaded: {new_samples} axle-steps with Q0 + dQ < 0 (the linear model '
                "is outside its validity there: contact 'hertz' models it)"
                if self.engine.contact == 'linear' else
                f'wheel off the rail: {new_samples} axle-steps with no contact force (Hertz law)')
            self._contact_loss_reported = self.contact_loss_samples
        if self._last_input_monotonic_s is None:
            reasons.append('no input yet')
        elif now_s - self._last_input_monotonic_s > INPUT_TIMEOUT_S:
            reasons.append(f'no input for {now_s - self._last_input_monotonic_s:.1f} s')
        elif not engine.synchronised:
            reasons.append('waiting for the profile to cover the vehicle '
                           f'({self.vehicle_length_m:.2f} m)')
        if reasons and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
        return level, reasons

    def _status_values(self, accepted_in_period, elapsed_s):
        """Return the input stream status's values (numbers and flags) by key."""
        engine = self.engine
        lag_s = math.nan
        if engine.last_input_stamp_ns is not None and engine.last_output_stamp_ns is not None:
            lag_s = ((engine.last_input_stamp_ns - engine.last_output_stamp_ns)
                     / contract.NANOSECONDS_PER_SECOND)
        values = {
            'input_rate_hz': accepted_in_period / elapsed_s,
            contract.IMPLIED_SPEED: engine.implied_speed_mps,
            'lag_s': lag_s,
            contract.ACCEPTED: engine.accepted_count,
            'outputs': engine.output_count,
            contract.PUBLISHED_STEPS: self.published_steps,
            'synchronised': engine.synchronised,
            # DDS matches (not graph entries): who really receives, and from whom.
            'input_publishers': self._input.publisher_count(0),
            'output_subscribers': min(publisher.get_subscription_count()
                                      for publisher in self._force_publishers),
            'acceleration_subscribers': min(publisher.get_subscription_count()
                                            for publisher in self._acceleration_publishers),
            # The streams' history in effect (options or qos_overrides): lossless or not.
            'input_keep_all': is_keep_all(self._input.qos(0)),
            'output_keep_all': self._lossless_output,
        }
        values.update(engine.counts)
        values[contract.INPUT_LOSS_EVENTS] = engine.input_loss_events
        # Samples whose outputs are all published: a status sent from inside a held-back
        # publish (the executor runs then) must not count the samples still being processed.
        values[contract.INPUT_RECEIVED] = self.processed_inputs
        values[contract.INPUT_MISSED_AT_START] = self._input.loss[0].missed_at_start
        values['input_writers'] = self._input.loss[0].streams_started
        values[contract.MALFORMED_INPUTS] = self.malformed_inputs
        values[contract.OUTPUT_RETRIES] = self.output_retries
        values[contract.BATCH_MESSAGES] = self.batch_messages
        values['acceleration_batch_messages'] = self.acceleration_batch_messages
        values[contract.STATE_FAULTS] = self.state_faults
        values[contract.CONTACT_LOSS_SAMPLES] = self.contact_loss_samples
        values['parameter_changes_refused'] = self.parameter_guard.refused
        return values

    def destroy_streams(self):
        """Destroy the raw input stream (the other entities are rclpy's)."""
        if hasattr(self, '_input'):
            self._input.destroy()
            del self._input

    def destroy_node(self):
        """Destroy the input stream, then the node."""
        self.destroy_streams()
        return super().destroy_node()

    @property
    def built(self):
        """Tell whether the model and topics exist (always, unless managed and unconfigured)."""
        return hasattr(self, '_input')

    def _publish_diagnostics(self):
        if not self.built:  # a callback queued before a lifecycle cleanup destroyed its timer
            return
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [self.diagnostic_status(), *self.rates.statuses('vt_dynamics')]
        self._diagnostics_publisher.publish(array)
        # The same numbers for programs, on typed topics (the monitor's speed among them).
        self._state.publish(self._state_fields, self.engine.implied_speed_mps)


def main(args=None):
    """Run the dynamics node until Ctrl-C; exit 1 with one line for bad parameters."""
    return run_node(DynamicsNode, args)


if __name__ == '__main__':
    sys.exit(main())
