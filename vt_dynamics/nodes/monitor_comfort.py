"""
The force monitor's ride comfort: live and predicted a_wz (Wb) and Sperling's Wz per point.

The monitor takes the dynamics node's ``carbody/acceleration/batch`` (every published step of
one input sample per message, loss counted from sequence numbers: one message per sample
instead of three per step) and keeps the latest ``spectrum_window_s`` per carbody point
(:class:`vt_dynamics.analysis.live_comfort.ComfortWindow`). Every ``spectrum_period_s`` it
publishes on ``carbody/comfort`` (``std_msgs/Float64MultiArray``, 4 x 3, rows labelled
``a_wz_mps2``, ``a_wz_predicted_mps2``, ``sperling_wz``, ``sperling_wz_predicted``, columns
front, centre, rear; NaN until known), and its diagnostics status ``<monitor>: ride comfort``
gives the values with the comfort scales (ISO 2631-1 Annex C for a_wz, Sperling's ride
quality for Wz). The prediction (the model's acceleration PSD at the monitor's speed, track
and band, for the parameters it follows) runs on a worker thread: tens of milliseconds.
"""

from concurrent.futures import ThreadPoolExecutor
import math
import threading

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory

from vt_dynamics import contract
from vt_dynamics.analysis.comfort import iso2631_comfort, sperling_ride_quality
from vt_dynamics.analysis.live_comfort import ComfortWindow, predicted_comfort
from vt_dynamics.io.cdr import decode_acceleration_batch
from vt_dynamics.ros.streams import SingleStreamInput

#: Acceleration batch messages taken per pump at most.
TAKE_BATCH = 1024
#: Relative speed change that triggers a new prediction [-] (as the force prediction's).
SPEED_TOLERANCE = 1e-3
#: Rows of the published array.
ROWS = (contract.COMFORT_AWZ, contract.COMFORT_AWZ_PREDICTED, contract.COMFORT_WZ,
        contract.COMFORT_WZ_PREDICTED)


#: Diagnostics key stems of one carbody point's live values: a_wz, its ISO 2631-1 comfort,
#: Wz and its Sperling ride quality; then those of the predicted values.
LIVE_KEYS = (contract.COMFORT_AWZ, 'iso2631_comfort', contract.COMFORT_WZ,
             'sperling_ride_quality')
PREDICTED_KEYS = (contract.COMFORT_AWZ_PREDICTED, 'iso2631_comfort_predicted',
                  contract.COMFORT_WZ_PREDICTED, 'sperling_ride_quality_predicted')


def _point_values(comfort, index, point, keys):
    """Return the diagnostics values of carbody point ``index`` of ComfortValues ``comfort``."""
    a_wz, wz = float(comfort.a_wz_mps2[index]), float(comfort.wz[index])
    texts = (f'{a_wz:.4f}', iso2631_comfort(a_wz), f'{wz:.3f}', sperling_ride_quality(wz))
    return {f'{key}_{point}': text for key, text in zip(keys, texts)}


class ComfortPrediction:
    """The predicted comfort for (model, speed, track, band), computed off the caller."""

    def __init__(self):
        self._lock = threading.Lock()
        self._key = None
        self._values = None
        self._pending = None
        #: The latest failure of a prediction job, in words ('' if none).
        self.error = ''
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='comfort')

    def update(self, params, speed_mps, track, band_m):
        """Ask for the prediction of these inputs (no-op while one is pending or current)."""
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            return
        with self._lock:
            current = self._pending or self._key
            if current is not None and current[0] == params and current[2:] == (
                    track, tuple(band_m)) and abs(speed_mps / current[1] - 1.0) <= \
                    SPEED_TOLERANCE:
                return
            if self._pending is not None:
                return  # one job at a time; asked again next period
            key = (params, float(speed_mps), track, tuple(band_m))
            self._pending = key
        future = self._worker.submit(predicted_comfort, params, speed_mps, track, band_m)
        future.add_done_callback(lambda done: self._done(key, done))

    def _done(self, key, future):
        with self._lock:
            self._pending = None
            try:
                self._values = future.result()
                self._key = key
                self.error = ''
            except Exception as exc:  # noqa: B902 - reported in the diagnostics
                self.error = f'comfort prediction failed: {exc}'

    def values(self, params=None):
        """Return (ComfortValues or None, speed [m/s]) of the latest prediction for params."""
        with self._lock:
            if self._values is None or (params is not None and self._key[0] != params):
                return None, math.nan
            return self._values, self._key[1]

    def close(self):
        """Stop the worker without waiting for a running job."""
        self._worker.shutdown(wait=False, cancel_futures=True)


class RideComfort(SingleStreamInput):
    """
    Take the acceleration batch, evaluate and publish the comfort, report it in diagnostics.

    Parameters
    ----------
    node : ForceMonitor
        The monitor (its ``params`` and ``option()`` are read).
    qos : rclpy.qos.QoSProfile
        QoS of the acceleration subscription.
    adaptive : bool
        Follow the publisher's reliability (as the force input).

    """

    def __init__(self, node, qos, adaptive):
        super().__init__(node, JointTrajectory, contract.ACCELERATION_BATCH_TOPIC, qos, adaptive)
        self._node = node
        self._publisher = node.create_publisher(Float64MultiArray, contract.COMFORT_TOPIC, 10)
        self.window = ComfortWindow(node.option('spectrum_window_s'),
                                    node.option('comfort_segment_s'))
        self.prediction = ComfortPrediction()
        #: Latest live ComfortValues (None until the window is full), steps taken, published.
        self.live = None
        self.steps = 0
        self.published = 0

    def pump(self):
        """Take what is ready (no waiting) into the window."""
        taken, batches = self.take_decoded(decode_acceleration_batch, TAKE_BATCH)
        stamps, rows = [], []
        for batch_stamps, batch_rows in batches:
            stamps.extend(batch_stamps)
            rows.extend(batch_rows)
        if stamps:
            values = np.asarray(rows, dtype=float)
            finite = np.all(np.isfinite(values), axis=1)
            self.window.update(np.asarray(stamps, dtype=np.int64)[finite], values[finite])
            self.steps += len(stamps)
        return taken

    def update_prediction(self, speed_mps):
        """Ask for the prediction at this speed for the monitor's model, track and band."""
        node = self._node
        self.prediction.update(node.params, speed_mps, node.option('track'), (
            node.option('wavelength_min_m'), node.option('wavelength_max_m')))

    def _predicted(self):
        return self.prediction.values(self._node.params)

    def publish(self):
        """Evaluate the window and publish the live and predicted values."""
        self.pump()
        self.live = self.window.evaluate()
        predicted, _ = self._predicted()
        nan = [math.nan] * len(contract.CARBODY_POINTS)
        rows = [self.live.a_wz_mps2.tolist() if self.live else nan,
                predicted.a_wz_mps2.tolist() if predicted else nan,
                self.live.wz.tolist() if self.live else nan,
                predicted.wz.tolist() if predicted else nan]
        message = Float64MultiArray()
        n = len(contract.CARBODY_POINTS)
        message.layout.dim = [
            MultiArrayDimension(label='|'.join(ROWS), size=len(ROWS), stride=len(ROWS) * n),
            MultiArrayDimension(label='|'.join(contract.CARBODY_POINTS), size=n, stride=n)]
        message.data = [float(value) for row in rows for value in row]
        self._publisher.publish(message)
        self.published += 1

    def status(self, prefix, speed_mps):
        """Return the ride comfort DiagnosticStatus."""
        predicted, predicted_speed = self._predicted()
        live = self.live
        values = {contract.ACCELERATIONS_RECEIVED: self.steps,
                  contract.ACCELERATIONS_LOST: self.loss.lost,
                  'window_s': self.window.window_s,
                  'window_filled_s': (self.window.samples * self.window.period_s
                                      if self.window.period_s else 0.0),
                  'window_restarts': self.window.restarts,
                  'weighting': 'Wb (EN 12299 / ISO 2631-4 vertical), Welch PSD over the window',
                  'predicted_at_speed_mps': predicted_speed}
        # The numbers (before the text formatting below) for the monitor's state topic.
        self.state_values = dict(values)
        for index, point in enumerate(contract.CARBODY_POINTS):
            for comfort, keys in ((live, LIVE_KEYS), (predicted, PREDICTED_KEYS)):
                if comfort is not None:
                    values.update(_point_values(comfort, index, point, keys))
        level, reasons = DiagnosticStatus.OK, []
        if self.prediction.error:
            level = DiagnosticStatus.WARN
            reasons.append(self.prediction.error)
        if live is None:
            level = DiagnosticStatus.WARN
            reasons.append('no accelerations yet' if self.steps == 0 else
                           f'filling the {self.window.window_s:g} s window')
        else:
            worst = int(np.argmax(live.a_wz_mps2))
            reasons.append(
                f'a_wz {live.a_wz_mps2[worst]:.3f} m/s^2 at the {contract.CARBODY_POINTS[worst]}'
                f' ({iso2631_comfort(live.a_wz_mps2[worst])}), Wz {np.max(live.wz):.2f} '
                f'({sperling_ride_quality(np.max(live.wz))})')
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            reasons.append('no speed for the prediction yet')
        return DiagnosticStatus(
            level=level, name=prefix + contract.COMFORT_STATUS_SUFFIX, hardware_id='vt_dynamics',
            message='; '.join(reasons),
            values=[KeyValue(key=key, value=str(value)) for key, value in values.items()])

    def destroy(self):
        """Stop the prediction worker and destroy the subscription (before the node)."""
        self.prediction.close()
        super().destroy()
