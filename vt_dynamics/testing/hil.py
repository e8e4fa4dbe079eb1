"""
Hardware-in-the-loop runs: the project's nodes as processes, a paced profile in, forces out.

A :class:`HilRun` starts the dynamics node (and optionally the force monitor) on an isolated
ROS domain, waits until the probe's publisher and subscriptions have matched, feeds
irregularity samples from the probe at a chosen pace (recording each send time), records the
four force topics with their stamps and receive times, and stops everything on exit, also
when the test fails. :meth:`HilRun.report` measures the run against the in-process
:class:`~vt_dynamics.engine.StreamingEngine` fed the same samples one by one
(:func:`reference_run`): loss on the stamp grid, latency from the input sample an output
depends on (the push after which its stamp first appears) to the output's reception, output
period jitter, real-time factor, and CPU and RSS of every process.

Example::

    from vt_dynamics.testing.hil import HilRun, ore_profile, reference_run

    def test_real_time():
        profile = ore_profile(duration_s=10.0)
        with HilRun(monitor=True) as run:
            run.feed(profile, pace=1.0)
            run.wait_for_outputs(reference_run(profile).count)
            report = run.report(reference_run(profile))
        assert report.lost == 0 and abs(report.rtf - 1.0) < 0.01
"""

from array import array
from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

from vt_dynamics import contract
from vt_dynamics.analysis.measure import (LatencyStats, latest_state, period_jitter,
                                          real_time_factor, state_group)
from vt_dynamics.engine import rate_to_period_ns
from vt_dynamics.ros.domain import isolated_ros_env, MATCH_SETTLE_S
from vt_dynamics.ros.processes import NodeProcess
# The pieces of a run, importable from here as before the split.
from vt_dynamics.testing.hil_inputs import (  # noqa: F401
                                            BATCH_TOPIC, CHUNK_SAMPLES, concatenate_profiles,
                                            DEFAULT_ORIGIN_NS, DEFAULT_SPEED_MPS, default_vehicle,
                                            FORCE_TOPICS, INPUT_TOPIC, limits_from_node_params,
                                            ore_profile, Profile, reference_run, ReferenceRun)
from vt_dynamics.testing.hil_meter import ProcessMeter, ProcessUsage, rss_slope  # noqa: F401
from vt_dynamics.testing.hil_probe import ForceRecorder, HilProbe  # noqa: F401
from vt_dynamics.testing.hil_report import grid_loss, HilReport  # noqa: F401


@dataclass(frozen=True)
class HilTiming:
    """The clocks of a :class:`HilRun`."""

    #: Period of the CPU / RSS samples [s].
    meter_period_s: float = 1.0
    #: Time allowed for start-up and matching [s].
    start_timeout_s: float = 30.0


class HilRun:
    """
    The project's nodes as separate processes on an isolated domain, driven from a probe.

    Parameters
    ----------
    env : dict, optional
        Child environment (default :func:`isolated_ros_env`: a fresh domain, localhost).
    node_params : dict, optional
        ``-p`` parameters of the dynamics node (input limits go into :meth:`limits`).
    monitor : bool or dict
        Also start the force monitor; a dict gives its ``-p`` parameters.
    log_dir : path, optional
        Folder of the node logs (default a new temporary folder).
    diagnostics : bool
        Also record ``/diagnostics`` (``self.diagnostics``, a probe Collector).
    timing : HilTiming, optional
        Period of the CPU / RSS samples and the time allowed for start-up and matching.
    dynamics_code : str, optional
        Python code to run in place of the dynamics node (a stand-in, e.g. a plain relay that
        measures what rclpy and DDS alone cost); it must log ``ready: `` once up and
        ``of kind non_finite`` on its first NaN sample (see :meth:`handshake`).

    Notes
    -----
    Use as a context manager: on exit (also by an exception) every process is stopped
    (SIGINT, then SIGTERM, then SIGKILL of its process group) and the probe closed.

    """

    def __init__(self, env=None, node_params=None, monitor=False, log_dir=None,
                 diagnostics=False, timing=None, dynamics_code=None):
        self.env = dict(env) if env is not None else isolated_ros_env()
        self.domain_id = int(self.env['ROS_DOMAIN_ID'])
        self.node_params = dict(node_params or {})
        self.with_monitor = monitor is True or isinstance(monitor, dict)
        self.monitor_params = dict(monitor) if isinstance(monitor, dict) else {}
        self.with_diagnostics = bool(diagnostics)
        self.dynamics_code = dynamics_code
        self.log_dir = Path(log_dir) if log_dir is not None else Path(
            tempfile.mkdtemp(prefix='vt_hil_'))
        timing = timing if timing is not None else HilTiming()
        self.start_timeout_s = float(timing.start_timeout_s)
        self.period_ns = rate_to_period_ns(float(self.node_params.get('rate_hz', 1000.0)))
        self.meter = ProcessMeter(timing.meter_period_s)
        self.nodes = {}
        self.probe = None
        self.recorders = []
        self.diagnostics = None
        self.sent_ns = array('q')
        self._sent_count = 0
        self._message = None
        self._publisher = None
        self._starts = {}
        self.feed_window_s = None
        self.pace = None
        self.primer_samples = 0
        self._switch_interval = None

    # ---- life cycle ----
    def limits(self):
        """Return the engine input limits matching the dynamics node's parameters."""
        return limits_from_node_params(self.node_params)

    def start(self):
        """Start the nodes and the probe, wait for matching; returns self."""
        try:
            self.start_dynamics_node()
            if self.with_monitor:
                self._start_node('force_monitor', self.monitor_params)
            # The monitor's state topic says when its subscriptions have matched (see
            # wait_matched); the probe always follows it.
            self.probe = HilProbe(self.domain_id, diagnostics=self.with_diagnostics)
            self.recorders = self.probe.recorders
            self.diagnostics = self.probe.diagnostics
            self._publisher = self.probe.publisher
            self._message = self.probe.message
            self.wait_matched()
            self.handshake()
            self.meter.watch('probe (feeds + records)', os.getpid())
            self.meter.start()
            # The feeding thread must get the GIL back promptly from the executor thread.
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(0.0005)
        except BaseException:
            self.close()
            raise
        return self

    def _start_node(self, executable, params, code=None):
        count = self._starts.get(executable, 0)
        self._starts[executable] = count + 1
        node = NodeProcess(None if code else executable, code=code, params=params or None,
                           env=self.env, log_path=self.log_dir / f'{executable}-{count}.log')
        self.nodes[executable] = node.start()
        node.wait_for_log(contract.READY_LOG, timeout_s=self.start_timeout_s)
        self.meter.watch(executable, node.pid)
        return node

    def start_dynamics_node(self):
        """Start (or start again) the dynamics node and wait for its 'ready' line."""
        return self._start_node('dynamics_node', self.node_params, self.dynamics_code)

    def kill_dynamics_node(self, signum=9):
        """Kill the dynamics node's process group with ``signum`` (default SIGKILL)."""
        node = self.nodes['dynamics_node']
        node.send_signal(signum)
        node.wait(timeout_s=10.0)

    def wait_matched(self, timeout_s=None):
        """
        Wait until the dynamics node subscribes the probe's input and publishes every topic.

        With the monitor, also until each force topic has two subscriptions and the monitor's
        diagnostics report all four force subscriptions matched to a writer (then
        ``MATCH_SETTLE_S`` more for the writer's side). A subscription the graph lists is
        not matched yet: discovery that misses its first announcements on a loaded machine
        retries only every few seconds, and the monitor would miss the start of the run.

        Raises
        ------
        TimeoutError
            Not matched in time.

        """
        timeout_s = self.start_timeout_s if timeout_s is None else timeout_s

        def matched():
            # The monitor reads the node's batched topic; the probe the per-axle ones.
            return (self._publisher.get_subscription_count() >= 1
                    and all(r.subscription.get_publisher_count() >= 1 for r in self.recorders)
                    and all(self.probe.node.count_subscribers(topic) >= 1
                            for topic in FORCE_TOPICS)
                    and (not self.with_monitor
                         or self.probe.node.count_subscribers(BATCH_TOPIC) >= 1))
        if not self.probe.wait_until(matched, timeout_s=timeout_s):
            raise TimeoutError(f'nodes did not match the probe within {timeout_s} s on '
                               f'domain {self.domain_id}')
        if self.with_monitor:
            if not self.probe.wait_until(self._monitor_matched, timeout_s=timeout_s):
                raise TimeoutError(f'the force monitor did not match the dynamics node within '
                                   f'{timeout_s} s on domain {self.domain_id}')
            time.sleep(MATCH_SETTLE_S)

    def _monitor_matched(self):
        stream = state_group(latest_state(self.probe.monitor_state.messages()), 'stream')
        return stream.get(contract.MATCHED_TOPICS, 0) > 0 \
            and stream.get(contract.MATCHED_TOPICS) == stream.get(contract.SUBSCRIBED_TOPICS)

    def handshake(self, timeout_s=None):
        """
        Make sure the dynamics node receives the probe's samples before the profile starts.

        Matching seen from the probe's writer is one-sided: the node's reader may match the
        writer later and then drop what was sent before (volatile durability). So NaN
        samples (rejected and counted as ``non_finite``, no other effect on the engine) go
        out every 20 ms until the node logs its warning about them. Their number is in
        :attr:`primer_samples` (the node counts those sent after its reader matched).

        Raises
        ------
        TimeoutError
            The node never logged the warning.

        """
        timeout_s = self.start_timeout_s if timeout_s is None else timeout_s
        node = self.nodes['dynamics_node']
        message = self._message
        deadline = time.monotonic() + timeout_s
        while contract.rejection_log('non_finite') not in node.log_text():
            if time.monotonic() > deadline or not node.is_running():
                raise TimeoutError(f'the dynamics node did not receive samples from the probe '
                                   f'within {timeout_s} s (log {node.log_path})')
            message.header.stamp.sec, message.header.stamp.nanosec = 0, 0
            message.point.x = message.point.z = float('nan')
            self._publisher.publish(message)
            self.primer_samples += 1
            time.sleep(0.02)

    def close(self):
        """Stop every process, then close the probe (idempotent)."""
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        self.meter.stop()
        try:
            # Processes first: with no traffic left the probe's executor shuts down promptly.
            for node in self.nodes.values():
                node.stop()
        finally:
            if self.probe is not None:
                self.probe.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, exc_type, exc, traceback):
        self.close()
        return False

    # ---- feeding ----
    def send(self, stamp_ns, chainage_m, z_up_m):
        """Publish one sample and record its send time (``time.monotonic_ns``)."""
        message = self._message
        message.header.stamp.sec, message.header.stamp.nanosec = contract.ns_to_sec_nanosec(
            stamp_ns)
        message.point.x = float(chainage_m)
        message.point.z = float(z_up_m)
        self.sent_ns.append(time.monotonic_ns())
        self._publisher.publish(message)
        self._sent_count += 1

    def feed(self, profile, pace=1.0, outputs_after=None, chunk_samples=CHUNK_SAMPLES,
             timeout_s=30.0):
        """
        Send the samples of ``profile`` at a pace, or flow-controlled.

        Parameters
        ----------
        profile : Profile or tuple
            (stamps_ns, chainage_m, z_up_m), each shape (n,).
        pace : float or None
            Sample i goes out ``(t_i - t_0) / pace`` after the first (1.0 = real time). None:
            flow control, ``chunk_samples`` at a time, each chunk followed by a wait until
            every axle has the outputs ``outputs_after`` (per-sample cumulative count of
            output steps since the start of this run, e.g. from
            :attr:`ReferenceRun.outputs_after`) says.
        outputs_after : array_like of int, optional
            Required with ``pace=None``, shape (n,).
        chunk_samples : int
            Samples per chunk with ``pace=None``.
        timeout_s : float
            Time allowed per chunk with ``pace=None`` [s].

        """
        stamps, chainage, z_up = (np.asarray(a) for a in profile)
        stamps_list, x_list, z_list = stamps.tolist(), chainage.tolist(), z_up.tolist()
        started_s = time.monotonic()
        self.pace = pace
        if pace is None:
            if outputs_after is None:
                raise ValueError('outputs_after is required for flow control (pace=None)')
            outputs_after = np.asarray(outputs_after)
            for begin in range(0, len(stamps_list), chunk_samples):
                end = min(begin + chunk_samples, len(stamps_list))
                for i in range(begin, end):
                    self.send(stamps_list[i], x_list[i], z_list[i])
                due = int(outputs_after[end - 1])
                if begin == 0 or due == int(outputs_after[begin - 1]):
                    # No outputs to wait for (rejections, re-synchronisation): wait for the
                    # node's reader to acknowledge instead (slower: heartbeat period), so the
                    # keep-last queues cannot overrun.
                    self._wait_acked(timeout_s)
                self.wait_for_outputs(due, timeout_s=timeout_s)
        else:
            if not (math.isfinite(pace) and pace > 0.0):
                raise ValueError(f'pace = {pace!r} must be a positive finite number or None')
            first = stamps_list[0] if stamps_list else 0
            start_ns = time.monotonic_ns()
            for stamp, x, z in zip(stamps_list, x_list, z_list):
                due_ns = start_ns + int((stamp - first) / pace)
                delay_ns = due_ns - time.monotonic_ns()
                if delay_ns > 0:
                    time.sleep(delay_ns * 1e-9)
                self.send(stamp, x, z)
        window = (started_s, time.monotonic())
        if self.feed_window_s is None:
            self.feed_window_s = window
        else:
            self.feed_window_s = (self.feed_window_s[0], window[1])

    def _wait_acked(self, timeout_s):
        from rclpy.duration import Duration
        if not self._publisher.wait_for_all_acked(Duration(seconds=timeout_s)):
            raise TimeoutError(f'the dynamics node did not acknowledge the samples within '
                               f'{timeout_s} s')

    def pause(self, duration_s):
        """Send nothing for ``duration_s`` [s]."""
        time.sleep(duration_s)

    def wait_for_outputs(self, count, timeout_s=30.0):
        """
        Wait until every axle has received ``count`` messages.

        Raises
        ------
        TimeoutError
            With the per-axle counts.

        """
        ok = self.probe.wait_until(lambda: all(len(r) >= count for r in self.recorders),
                                   timeout_s=timeout_s, period_s=0.005)
        if not ok:
            raise TimeoutError(f'expected {count} outputs per axle within {timeout_s} s, got '
                               f'{[len(r) for r in self.recorders]}')

    # ---- results ----
    def received(self):
        """
        Return what arrived: per-axle (stamps_ns, force_n, receive_ns), in arrival order.

        Returns
        -------
        list of tuple
            Four tuples of arrays, each shape (n_axle,).

        """
        return [recorder.arrays() for recorder in self.recorders]

    def received_forces(self):
        """
        Return (stamps_ns shape (n,), forces [N] shape (n, 4)) when all axles got the same.

        Raises
        ------
        AssertionError
            The axles received different stamp sequences.

        """
        axes = self.received()
        for stamps, _, _ in axes[1:]:
            np.testing.assert_array_equal(stamps, axes[0][0])
        return axes[0][0], np.column_stack([force for _, force, _ in axes])

    def report(self, reference, first_input=0):
        """
        Measure the run against ``reference`` (the engine fed the same samples).

        Parameters
        ----------
        reference : ReferenceRun
            Of the samples sent from input ``first_input`` of this run on.
        first_input : int
            Index in this run's send record of the reference's input 0.

        Returns
        -------
        HilReport

        """
        self.meter.sample_once()
        axes = self.received()
        expected = reference.stamps_ns
        send_ns = np.frombuffer(self.sent_ns, dtype=np.int64)[first_input:]
        lost = duplicates = unexpected = 0
        arrival = np.full((expected.size, 4), np.iinfo(np.int64).max, dtype=np.int64)
        max_error = 0.0
        for axle, (stamps, forces, receive) in enumerate(axes):
            lost += grid_loss(stamps, expected, self.period_ns)
            _, counts = np.unique(stamps, return_counts=True)
            duplicates += int(np.sum(counts - 1))
            unexpected += int(np.count_nonzero(~np.isin(stamps, expected)))
            order = np.argsort(stamps, kind='stable')
            position = np.searchsorted(stamps[order], expected)
            position = np.minimum(position, max(stamps.size - 1, 0))
            if stamps.size:
                found = stamps[order][position] == expected
                rows = order[position[found]]
                arrival[found, axle] = receive[rows]
                if found.any():
                    error = np.abs(forces[rows] - reference.forces_n[found, axle])
                    max_error = max(max_error, float(error.max()))
        complete = np.all(arrival != np.iinfo(np.int64).max, axis=1)
        latency_s = (arrival.max(axis=1)[complete]
                     - send_ns[reference.source_index[complete]]).astype(float) * 1e-9
        if latency_s.size:
            latency = LatencyStats(
                count=int(latency_s.size), unmatched=int(expected.size - latency_s.size),
                p50_s=float(np.percentile(latency_s, 50)),
                p99_s=float(np.percentile(latency_s, 99)), max_s=float(latency_s.max()),
                mean_s=float(latency_s.mean()))
        else:
            nan = float('nan')
            latency = LatencyStats(0, int(expected.size), nan, nan, nan, nan)
        stamps_1, _, receive_1 = axes[0]
        jitter = rtf = None
        pace = self.pace
        if stamps_1.size >= 2:
            nominal = self.period_ns * 1e-9 / pace if pace else None
            jitter = period_jitter(receive_1, nominal)
            rtf = real_time_factor(stamps_1, receive_1)
        first_send = send_ns[0] if send_ns.size else 0
        last_receive = max((int(r.max()) for _, _, r in axes if r.size), default=first_send)
        window = self.feed_window_s or (None, None)
        usage = {name: self.meter.usage(name, window[0], None) for name in self.meter.series}
        return HilReport(
            expected=int(expected.size), received=[int(a[0].size) for a in axes], lost=lost,
            duplicates=duplicates, unexpected=unexpected, latency=latency, jitter=jitter,
            rtf=float('nan') if rtf is None else rtf, max_force_error_n=max_error,
            force_scale_n=float(np.abs(reference.forces_n).max()) if expected.size else 0.0,
            usage=usage, wall_s=(last_receive - int(first_send)) * 1e-9, pace=pace)
