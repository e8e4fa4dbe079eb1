"""
The live track estimator: measured accelerations and speed in, track and wheel forces out.

A node of its own rather than a mode of the dynamics node: its input (one accelerometer
stream per sensor plus the speed) and its cost (a Kalman filter of about 150 states: its full
covariance recursion, about 0.3 ms per sample, until the periodic steady state takes over
after some hundred metres, then under 20 us) differ, and as its own process it runs beside a
dynamics node (the demo's ``--estimate``: forward model and estimator side by side) on
another core. A thin rclpy adapter around :class:`vt_dynamics.estimation.stream.EstimatorStream`,
the same object ``vt-dynamics estimate`` feeds from a bag: the rules that make a sample
depend on stamps only, so the node and the command give the same bits for the same messages.

Topics (relative, :mod:`vt_dynamics.contract`): subscribes ``sensors/acceleration/<sensor>``
(``AccelStamped``) for the configured sensors and ``vehicle/speed`` (``TwistStamped``);
publishes ``estimate/track/irregularity/axle_N`` (+ ``/std``, ``PointStamped``),
``estimate/wheel_force/axle_N`` (+ ``/std``, ``WrenchStamped``), the smoothed profile
``estimate/track/irregularity`` (+ ``/std``) and ``/diagnostics``.
"""

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, PointStamped, TwistStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from vt_dynamics import contract
from vt_dynamics.estimation.kalman import EstimatorConfig
from vt_dynamics.estimation.sensors import sensor_subset
from vt_dynamics.estimation.stream import EstimatorStream
from vt_dynamics.io.cdr import CdrError, decode_accel_linear_z, encode_point_stamped
from vt_dynamics.io.cdr import WrenchTemplate
from vt_dynamics.nodes.options import declare_options, Option, OptionReader
from vt_dynamics.nodes.ros_parameters import declare_vehicle_parameters
from vt_dynamics.nodes.ros_parameters import vehicle_parameters_from_node
from vt_dynamics.nodes.runner import run_node
from vt_dynamics.ros.streams import stream_qos

#: Node options (nodes/options.py).
OPTIONS = {
    'sensors': Option('all', 'sensors present: a subset name (all, axle_boxes, bogies, carbody, '
                      'bogies_carbody) or comma-separated sensor names'),
    'rate_hz': Option(1000.0, 'sample rate of the accelerations [Hz]', unit='Hz',
                      value_range=(1.0, 100000.0)),
    'noise_mps2': Option(0.02, 'white noise RMS of each sensor the filter assumes [m/s^2]',
                         unit='m/s^2'),
    'bias_std_mps2': Option(0.1, 'prior std of each sensor bias [m/s^2]', unit='m/s^2'),
    'lag_m': Option(25.0, 'fixed lag of the smoothed profile behind the leading axle [m]',
                    unit='m'),
    'track': Option('low', "ORE level of the prior: 'low', 'high' or A [m rad] as text"),
    'start_chainage_m': Option(0.0, 'odometer chainage of the leading axle at the first '
                               'sample [m]', unit='m'),
    'diagnostics_period_s': Option(1.0, f'period of the {contract.DIAGNOSTICS_TOPIC} status [s]',
                                   unit='s', check='positive'),
    'publish_decimation': Option(
        1, 'publish the per-axle topics every Nth sample (the profile topics always)',
        value_range=(1, 1000000)),
    'input_depth': Option(1000, 'QoS keep-last depth of the sensor and speed topics',
                          unit='messages', value_range=(1, 1000000)),
    'input_history': Option(
        'keep_last', "QoS history of the sensor topics: 'keep_last' or 'keep_all' (lossless: "
        'a faster writer is held back; with keep_last a reader a full depth behind loses '
        'samples, and a lost sensor value is left out of its sample, counted as incomplete)'),
}
#: Depth of every output stream (reliable keep-last): a second of samples.
STREAM_DEPTH = 1000


class TrackEstimatorNode(OptionReader, Node):
    """
    Run :class:`EstimatorStream` on live messages; publish every estimate it returns.

    Raises
    ------
    ValueError
        Invalid parameters, naming the parameter.

    """

    def __init__(self, node_name='track_estimator', **kwargs):
        """Declare the parameters, build the estimator, create the topics."""
        super().__init__(node_name, **kwargs)
        declare_options(self, OPTIONS)
        declare_vehicle_parameters(self)
        self.check_options()
        option = self.option
        track = option('track')
        try:
            track = float(track)
        except ValueError:
            pass
        sensors = sensor_subset(option('sensors'))
        config = EstimatorConfig(sensors=sensors, rate_hz=option('rate_hz'),
                                 noise_mps2=option('noise_mps2'),
                                 bias_std_mps2=option('bias_std_mps2'),
                                 smoother_lag_m=option('lag_m'), track=track)
        self.params = vehicle_parameters_from_node(self)
        self.stream = EstimatorStream(self.params, config, option('start_chainage_m'))
        self._create_topics(sensors)
        self.decimation = option('publish_decimation')
        self.samples = 0
        self.malformed = 0
        self.cost_s = 0.0
        self.create_timer(option('diagnostics_period_s'), self._publish_diagnostics)
        self.get_logger().info(f'{contract.READY_LOG}track_estimator with {len(sensors)} '
                               f'sensors ({", ".join(sensors)})')

    def _create_topics(self, sensors):
        qos = QoSProfile(depth=STREAM_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        input_qos = stream_qos('reliable', self.option('input_depth'),
                               self.option('input_history'), 'input')
        topic_of = dict(zip(contract.SENSOR_NAMES, contract.SENSOR_TOPICS))
        for name in sensors:
            self.create_subscription(AccelStamped, topic_of[name],
                                     lambda data, name=name: self._on_acceleration(name, data),
                                     input_qos, raw=True)
        self.create_subscription(TwistStamped, contract.SPEED_TOPIC, self._on_speed, input_qos)
        self._axle_publishers = [
            (self.create_publisher(PointStamped, topic, qos),
             self.create_publisher(PointStamped, std_topic, qos))
            for topic, std_topic in zip(contract.ESTIMATE_AXLE_IRREGULARITY_TOPICS,
                                        contract.ESTIMATE_AXLE_IRREGULARITY_STD_TOPICS)]
        self._force_publishers = [
            (self.create_publisher(WrenchStamped, topic, qos),
             self.create_publisher(WrenchStamped, std_topic, qos), WrenchTemplate(frame))
            for topic, std_topic, frame in zip(contract.ESTIMATE_FORCE_TOPICS,
                                               contract.ESTIMATE_FORCE_STD_TOPICS,
                                               contract.AXLE_FRAMES)]
        self._profile_publishers = (
            self.create_publisher(PointStamped, contract.ESTIMATE_IRREGULARITY_TOPIC, qos),
            self.create_publisher(PointStamped, contract.ESTIMATE_IRREGULARITY_STD_TOPIC, qos))
        self._diagnostics = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                                  10)

    def _on_acceleration(self, name, data):
        try:
            stamp, value = decode_accel_linear_z(data)
        except CdrError:
            self.malformed += 1
            return
        begin = time.process_time()
        steps = self.stream.add_acceleration(name, stamp, value)
        self.cost_s += time.process_time() - begin
        self._publish(steps)

    def _on_speed(self, message):
        begin = time.process_time()
        steps = self.stream.add_speed(contract.stamp_to_ns(message.header.stamp),
                                      message.twist.linear.x)
        self.cost_s += time.process_time() - begin
        self._publish(steps)

    def _publish(self, steps):
        distances = self.params.axle_distances_behind_front_m
        frame = contract.TRACK_FRAME
        for number, step in enumerate(steps, self.samples):
            stamp = step.stamp_ns
            self._publish_profile(stamp, step.profile, frame)
            if number % self.decimation:
                continue
            for j, (value_pub, std_pub) in enumerate(self._axle_publishers):
                x = step.front_chainage_m - distances[j]
                value_pub.publish(encode_point_stamped(stamp, x, 0.0,
                                                       float(step.irregularity_up_m[j]), frame))
                std_pub.publish(encode_point_stamped(stamp, x, 0.0,
                                                     float(step.irregularity_std_m[j]), frame))
            for j, (value_pub, std_pub, template) in enumerate(self._force_publishers):
                value_pub.publish(template.encode(stamp, float(step.forces_n[j])))
                std_pub.publish(template.encode(stamp, float(step.forces_std_n[j])))
        self.samples += len(steps)

    def _publish_profile(self, stamp, profile, frame):
        for x, z, std in profile:
            self._profile_publishers[0].publish(encode_point_stamped(stamp, x, 0.0, z, frame))
            self._profile_publishers[1].publish(encode_point_stamped(stamp, x, 0.0, std, frame))

    def _publish_diagnostics(self):
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name=contract.status_prefix(self.get_namespace(), self.get_name()) + ': estimate',
            message=f'{self.samples} samples estimated')
        cost = self.cost_s / self.samples * 1e6 if self.samples else 0.0
        values = {'samples': self.samples, 'malformed_inputs': self.malformed,
                  'cost_per_sample_us': f'{cost:.1f}', **self.stream.counts}
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(args=None):
    """Run the track estimator until Ctrl-C; exit 1 with one line for bad parameters."""
    return run_node(TrackEstimatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
