"""
The force monitor's diagnostics: one status per axle and one for the input stream.

Kept apart from the node (``force_monitor.py``) so that the node stays the ROS adapter; the
statuses read the monitor's trackers, loss counters and parameters through its public
attributes. Keys and levels: ``doc/nodes/force_monitor.md``.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np

from vt_dynamics import contract
from vt_dynamics.analysis.limits import (check_wheel_forces, GMTT0088_SOURCE,
                                         GMTT0088_WHEEL_FORCE_LIMIT_N, Limit, OK, WARN, worst)
from vt_dynamics.contract import AXLES


class MonitorStatus:
    """
    Build the force monitor's ``DiagnosticStatus`` messages.

    Parameters
    ----------
    monitor : vt_dynamics.nodes.force_monitor.ForceMonitor
        The node reported on.

    """

    def __init__(self, monitor):
        self._monitor = monitor
        #: Start of every status name: the monitor's fully qualified name, no leading '/'.
        self.prefix = contract.status_prefix(monitor.get_namespace(), monitor.get_name())
        # (time, received, gaps, lost, restarts, input_lost) at the previous stream status.
        self._last_report = (time.monotonic(), 0, 0, 0, 0, 0)
        #: The values of the latest status of each kind, by group (``axle_1``, ``stream``).
        self.state_values = {}

    def limits(self):
        """Return the (total, dynamic, rms) limits of the monitor's parameters."""
        m = self._monitor
        fraction = m.option('warn_fraction')
        total = Limit('total vertical wheel force Q0 + dQ', m.option('total_force_limit_n'),
                      'N', GMTT0088_SOURCE if m.option('total_force_limit_n')
                      == GMTT0088_WHEEL_FORCE_LIMIT_N else 'configured total_force_limit_n',
                      fraction)
        dynamic = None
        if m.option('dynamic_force_limit_n') > 0.0:
            dynamic = Limit('dynamic wheel force |dQ|', m.option('dynamic_force_limit_n'),
                            'N', 'configured dynamic_force_limit_n', fraction)
        rms = None
        if m.option('rms_limit_n') > 0.0:
            rms = Limit(f'RMS of dQ over {m.option("window_s"):g} s',
                        m.option('rms_limit_n'), 'N', 'configured rms_limit_n', fraction)
        return total, dynamic, rms

    def axle(self, index, speed_mps, sigma_n, best_ratio):
        """Return the DiagnosticStatus of one axle."""
        m = self._monitor
        tracker = m.trackers[index]
        q0 = m.params.static_wheel_load_n
        window_max_dq, window_max_abs = tracker.window_peaks_n
        rms_window = tracker.rms_window_n
        rms_run = tracker.run.value
        predicted = float(sigma_n[index])
        if tracker.run.count == 0:
            level, message = WARN, 'no force data yet'
        else:
            total, dynamic, rms_limit = self.limits()
            # max(.) of these two is the window's max dQ and max |.| its max |dQ|.
            results = check_wheel_forces(q0, [window_max_dq, -window_max_abs], total, dynamic)
            if rms_limit is not None:
                results.append(rms_limit.check(rms_window))
            level, message = worst(results)
            if level == OK:
                message = 'within limits'
            window_min_dq = tracker.window_min_dq_n
            if q0 + window_min_dq <= 0.0:
                # Lift-off in the window: below zero the linear contact model is outside its
                # validity; exactly zero is the Hertz law's wheel off the rail.
                unloaded = (f'wheel unloaded: min Q0 + dQ = {q0 + window_min_dq:.0f} N < 0 '
                            '(the linear model is outside its validity)'
                            if q0 + window_min_dq < 0.0 else
                            'wheel off the rail: Q0 + dQ = 0 N (Hertz contact)')
                message = unloaded if level == OK else f'{message}; {unloaded}'
                level = max(level, WARN)
        values = {
            contract.RMS_WINDOW: rms_window,
            contract.RMS_RUN: rms_run,
            contract.PREDICTED_SIGMA: predicted,
            'ratio': rms_run / predicted if predicted > 0.0 else math.nan,
            'ratio_window': rms_window / predicted if predicted > 0.0 else math.nan,
            'max_abs_n': tracker.run.peak_abs if tracker.run.count else math.nan,
            'max_total_force_n': q0 + tracker.max_dq_n if tracker.run.count else math.nan,
            'window_max_abs_n': window_max_abs,
            'window_max_total_force_n': q0 + window_max_dq,
            'min_total_force_n': q0 + tracker.min_dq_n if tracker.run.count else math.nan,
            'window_min_total_force_n': q0 + tracker.window_min_dq_n,
            # Most unloading in the window as a fraction of the static load (1 = lift-off).
            'window_unloading_ratio': -tracker.window_min_dq_n / q0,
            contract.CONTACT_LOSS_SAMPLES: tracker.contact_loss_samples,
            'static_wheel_load_n': q0,
            'samples': tracker.run.count,
            contract.RECEIVED: tracker.received,
            'gaps': tracker.gaps,
            'lost_samples': tracker.lost_samples,
            'restarts': tracker.restarts,
            'spectra': m.outputs.spectra_published[index],
            'best_primary_damping_ratio': best_ratio,
            'speed_mps': speed_mps,
            contract.INPUT_LOST: m.input_lost(index),
            contract.INPUT_MISSED_AT_START: m.loss_of(index).missed_at_start,
            'matched_publishers': m.forces.publisher_count(
                0 if m.batch_input else index),
        }
        if tracker.spectrum_error:
            values['spectrum_error'] = tracker.spectrum_error
        return self.make(level, f'axle {AXLES[index]}', message, values)

    def stream(self, speed_mps, speed_source):
        """Return the status of the input stream; starts a new reporting period."""
        m = self._monitor
        now_s = time.monotonic()
        trackers = m.trackers
        received = sum(tracker.received for tracker in trackers)
        gaps = max(tracker.gaps for tracker in trackers)
        lost = sum(tracker.lost_samples for tracker in trackers)
        restarts = max(tracker.restarts for tracker in trackers)
        input_lost = sum(loss.lost for loss in m.forces.loss)
        (since_s, received_before, gaps_before, lost_before, restarts_before,
         input_lost_before) = self._last_report
        self._last_report = (now_s, received, gaps, lost, restarts, input_lost)
        rate_hz = (received - received_before) / len(trackers) / max(now_s - since_s, 1e-9)
        silent_s = math.inf if m.last_receive_s is None else now_s - m.last_receive_s
        stale = silent_s > m.option('stale_timeout_s')
        # Topics with a matched writer: tells "no publisher (yet)" from "a silent publisher".
        n_topics = len(m.forces.topics)
        matched_topics = sum(1 for index in range(n_topics)
                             if m.forces.publisher_count(index) >= 1)
        reasons = self._stream_reasons(
            (matched_topics, n_topics), (silent_s, stale),
            (input_lost - input_lost_before, gaps - gaps_before, lost - lost_before,
             restarts - restarts_before))
        periods = [tracker.period_s for tracker in trackers if tracker.period_s is not None]
        values = {
            'rate_hz': rate_hz,
            'period_s': periods[0] if periods else math.nan,
            contract.RECEIVED: received,
            'gaps': gaps,
            'lost_samples': lost,
            contract.INPUT_LOST: input_lost,
            'input_messages': sum(loss.received for loss in m.forces.loss),
            # Writers seen per topic: a restarted node is a new writer numbering from 1.
            'input_writers': max(loss.streams_started for loss in m.forces.loss),
            'input_topics': ','.join(m.forces.topics),
            'input_reliability': ','.join(m.forces.reliability(index)
                                          for index in range(len(m.forces.topics))),
            contract.MALFORMED_INPUTS: m.malformed_inputs,
            'period_changes': max(tracker.period_changes for tracker in trackers),
            'repeats': sum(tracker.repeats for tracker in trackers),
            'restarts': restarts,
            'spectrum_resets': max(tracker.spectrum_resets for tracker in trackers),
            'stale': stale or m.last_receive_s is None,
            'silent_s': silent_s,
            'speed_mps': speed_mps,
            'speed_source': speed_source,
            contract.MATCHED_TOPICS: matched_topics,
            # How many force topics this monitor subscribes (1 in batch mode, else 4).
            contract.SUBSCRIBED_TOPICS: n_topics,
            'batch_input': m.batch_input,
        }
        self._add_track_and_model(values)
        return self.make(WARN if reasons else OK, 'stream',
                         '; '.join(reasons) if reasons else 'receiving', values)

    def _stream_reasons(self, matched, silence, new_counts):
        """
        Return the stream status's reasons in words.

        ``matched`` is (topics with a writer, topics), ``silence`` (seconds since the last
        force message, stale?), ``new_counts`` the period's (input lost, gaps, lost samples,
        restarts).
        """
        (matched_topics, n_topics), (silent_s, stale) = matched, silence
        input_lost, gaps, lost, restarts = new_counts
        reasons = []
        if self._monitor.last_receive_s is None:
            reasons.append(f'stale input (no force message yet; {matched_topics} of '
                           f'{n_topics} force topics matched)')
        elif stale:
            reasons.append(f'stale input (no force message for {silent_s:.1f} s)')
        if input_lost:
            # Missed by this monitor (transport), not missing from the dynamics node's output.
            reasons.append(f'input overrun: {input_lost} force messages lost')
        if gaps:
            reasons.append(f'{gaps} gap(s)')
        if lost:
            reasons.append(f'{lost} lost sample(s)')
        if restarts:
            reasons.append(f'{restarts} restart(s) of the force stream')
        return reasons

    def _add_track_and_model(self, values):
        """Add the track-quality and model-source values to the stream status's ``values``."""
        m = self._monitor
        if m.track is not None:
            latest = m.track.latest
            values['d1_std_m'] = latest.std_m if latest is not None else math.nan
            values['d1_window_end_m'] = latest.window_end_m if latest is not None else math.nan
            values['d1_windows'] = m.track.windows
            values['track_input_lost'] = m.track.loss.lost
            values['track_restarts'] = m.track.estimator.restarts
        follower = m.follower
        values['primary_damping_ratio'] = m.params.primary_damping_ratio
        values['model_source'] = 'own parameters' if follower is None else (
            f'{follower.target} parameters' if follower.synchronised
            else f'own parameters ({follower.target} not seen yet)')
        if m.prediction_error:
            values['prediction_error'] = m.prediction_error

    def make(self, level, suffix, message, values):
        """Return a status named ``<prefix>: <suffix>`` with ``values`` formatted."""
        status = DiagnosticStatus(level=bytes([level]), name=self.prefix + f': {suffix}',
                                  hardware_id='vt_dynamics', message=message)
        # The same numbers for programs: the monitor's state topic (``axle_1/received``, ...).
        self.state_values[suffix.replace(' ', '_')] = values
        status.values = [KeyValue(key=key, value=format_value(value))
                         for key, value in values.items()]
        return status


def format_value(value):
    """Format a diagnostics value as its KeyValue string (floats exactly, bools lower)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (np.floating, np.integer)):
        return repr(value.item())
    return str(value)
