"""
The force monitor's track-quality input: the D1 longitudinal level of ``track/irregularity``.

The monitor also takes the irregularity stream (raw CDR, loss counted from sequence numbers)
and publishes, per completed 200 m window, the standard deviation of the longitudinal level
in the D1 band (3-25 m) on ``track/quality`` (``geometry_msgs/PointStamped``, frame
``track``: ``point.x`` = chainage of the window centre [m], ``point.z`` = the D1 standard
deviation [m], ``header.stamp`` = stamp of the latest sample taken). The filter, the window
and what of EN 13848 could not be confirmed: :mod:`vt_dynamics.analysis.track_quality`.
"""

from geometry_msgs.msg import PointStamped
import numpy as np

from vt_dynamics import contract
from vt_dynamics.analysis.track_quality import TrackQualityEstimator
from vt_dynamics.io.cdr import decode_point_stamped
from vt_dynamics.ros.streams import SingleStreamInput

#: Irregularity samples taken per pump at most.
TAKE_BATCH = 4096


class TrackQualityInput(SingleStreamInput):
    """
    Take the irregularity stream, estimate the D1 standard deviation, publish each window.

    Parameters
    ----------
    node : rclpy.node.Node
        The monitor.
    qos : rclpy.qos.QoSProfile
        QoS of the irregularity subscription (adaptive to the publisher's reliability).

    """

    def __init__(self, node, qos):
        super().__init__(node, PointStamped, contract.IRREGULARITY_TOPIC, qos, adaptive=True)
        self._publisher = node.create_publisher(PointStamped, contract.TRACK_QUALITY_TOPIC, 10)
        self._logger = node.get_logger()
        self.estimator = TrackQualityEstimator()
        #: Windows published and the latest one (or None).
        self.windows = 0
        self.latest = None

    def pump(self):
        """Take what is ready (no waiting), feed the estimator, publish completed windows."""
        taken, samples = self.take_decoded(decode_point_stamped, TAKE_BATCH)
        if not samples:
            return taken
        chainage = [sample[1] for sample in samples]
        z_up = [sample[3] for sample in samples]
        try:
            windows = self.estimator.update(np.array(chainage), np.array(z_up))
        except ValueError as exc:  # e.g. non-finite input: restart rather than stop
            self._logger.warning(f'track quality: chunk dropped ({exc})',
                                 throttle_duration_sec=5.0)
            self.estimator.reset()
            return taken
        message = PointStamped()
        message.header.frame_id = contract.TRACK_FRAME
        message.header.stamp.sec, message.header.stamp.nanosec = \
            contract.ns_to_sec_nanosec(samples[-1][0])
        for window in windows:
            message.point.x = 0.5 * (window.window_start_m + window.window_end_m)
            message.point.z = float(window.std_m)
            self._publisher.publish(message)
            self.windows += 1
            self.latest = window
        return taken
