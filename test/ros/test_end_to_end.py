"""
Acceptance 1, end to end over DDS: the time-domain force RMS equals the frequency-domain sigma_Q.

irregularity_source (ORE low, 3-100 m, 0.25 m, 10 km, 6-8x real time)
-> dynamics_node -> a probe on ``wheel_force/axle_1..4``. The RMS of each axle's published
force, after the first 5 s of simulated time (the start transient), must be within 2 % of
sigma_q(params, V) (measured offline with the same engine over 20 km: 0.1-0.3 %; the scatter
of a mean square falls as 1 / sqrt(length), so 10 km, half the run time, leaves it near
0.5 %, still four times inside the bound).

A Python subscriber cannot take 4 topics x 1 kHz at several times real time, so the node runs
with ``publish_decimation`` = 10: the decimated stream samples the same stationary force
signal at 100 Hz, so its mean square is an unbiased estimate of the same mean square (with
~11000 samples per axle its scatter stays far below 2 %). The decimated stream must be
complete: stamps exactly t0 + k * 10 dt with no k missing, and the node must have accepted
every input sample (so no input was dropped either).

The source -> node hop is flow-controlled (keep-all on both ends), so a busy machine slows
the feed instead of dropping input: the test needs no pacing margin to stay sound under load.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from vt_dynamics import contract
from vt_dynamics.analysis.measure import count_loss
from vt_dynamics.model.frequency import sigma_q
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.ros.background import InProcessNode


LENGTH_M = 10000.0
SPACING_M = 0.25
DECIMATION = 10
PERIOD_NS = 1_000_000
TRANSIENT_S = 5.0
#: Requested pace of the source (simulated seconds per wall second); with keep-all on the
#: source -> node hop the node holds the source back when it cannot keep up, so this is an
#: upper bound, not a margin to respect.
MAX_TIME_SCALE = 8.0
MAX_SAMPLE_RATE_HZ = 2000.0
QUEUE_DEPTH = 1000


class ForceCollector(InProcessNode):
    """
    Subscribes the four force topics and /diagnostics; spun in the test's thread.

    (``spin_thread=False``: a background thread cannot run the EventsExecutor, which holds
    the GIL while spinning in rclpy 7.1.6.)
    """

    def __init__(self, domain_id):
        super().__init__(domain_id, 'vt_e2e_probe', executor='events', spin_thread=False)

    def create_entities(self, node):
        # Keep-all: the node waits for this collector rather than dropping forces for it.
        qos = QoSProfile(depth=QUEUE_DEPTH, history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.received = [[] for _ in range(4)]
        self.subscriptions = [
            node.create_subscription(WrenchStamped, topic, self._on_force(axle), qos)
            for axle, topic in enumerate(contract.BAG_FORCE_TOPICS)]
        self.diagnostics = []
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 lambda m: self.diagnostics.append(m.status[0]), 100)

    def _on_force(self, axle):
        received = self.received[axle]

        def on_message(message):
            received.append((contract.stamp_to_ns(message.header.stamp),
                             message.wrench.force.z))
        return on_message

    def spin_until(self, predicate, timeout_s):
        return self.wait_until(predicate, timeout_s)

    def diagnostics_value(self, key):
        return {kv.key: kv.value for kv in self.diagnostics[-1].values}[key]


# The top of the paper's speed range, where the stiff modes matter most. The same engine is
# held to sigma_Q over 20 km at 150, 250 and 300 km/h offline (test_engine), the node equals
# it bit for bit over DDS (test_lossless), and 250 km/h runs live in test_advisor (axle 4
# within 3 % over 120 s) and test_demo (all axles): a live 150 km/h run (66 s) added only the
# DDS path again, at another speed, to a suite that must stay near 10 minutes.
@pytest.mark.parametrize('speed_kmh', [300.0])
def test_published_force_rms_matches_sigma_q(start_node, ros_env, speed_kmh):
    speed_mps = speed_kmh / 3.6
    n_samples = int(LENGTH_M / SPACING_M)
    time_scale = min(MAX_TIME_SCALE, MAX_SAMPLE_RATE_HZ * SPACING_M / speed_mps)
    collector = ForceCollector(int(ros_env['ROS_DOMAIN_ID']))
    try:
        node = start_node('dynamics_node', params={
            'publish_decimation': DECIMATION, 'diagnostics_period_s': 0.5,
            'input_history': 'keep_all', 'output_history': 'keep_all'})
        node.wait_for_log('ready: ', timeout_s=30.0)
        assert collector.spin_until(
            lambda: all(s.get_publisher_count() >= 1 for s in collector.subscriptions),
            timeout_s=30.0)
        started = time.monotonic()
        source = start_node('irregularity_source', params={
            'track': 'low', 'spacing_m': SPACING_M, 'length_m': LENGTH_M,
            'speed_mps': speed_mps, 'stamp_origin_s': 1000.0, 'time_scale': time_scale,
            'wait_for_subscribers': 1, 'exit_when_done': True, 'output_history': 'keep_all'})
        travel_s = LENGTH_M / speed_mps
        assert collector.spin_until(lambda: source.process.poll() is not None,
                                    timeout_s=travel_s / time_scale + 60.0)
        assert source.wait() == 0
        assert collector.spin_until(
            lambda: collector.diagnostics
            and collector.diagnostics_value('accepted') == str(n_samples)
            and int(collector.diagnostics_value('published_steps')) == min(
                len(r) for r in collector.received), timeout_s=180.0), (
            'accepted', collector.diagnostics_value('accepted') if collector.diagnostics
            else None, 'of', n_samples, 'published_steps',
            collector.diagnostics_value('published_steps') if collector.diagnostics else None,
            'received', [len(r) for r in collector.received])
        wall_s = time.monotonic() - started
        assert node.is_running()
    finally:
        collector.close()

    columns = [np.array(received) for received in collector.received]
    stamps = columns[0][:, 0].astype(np.int64)
    for column in columns[1:]:
        np.testing.assert_array_equal(column[:, 0].astype(np.int64), stamps)
    forces = np.column_stack([column[:, 1] for column in columns])
    loss = count_loss(stamps, int(stamps[0]), DECIMATION * PERIOD_NS)
    assert (loss.missing, loss.duplicates, loss.off_grid) == (0, 0, 0), loss
    # The stream reaches the end of the profile (less the engine's look-ahead).
    assert (1000.0 + travel_s) * 1e9 - stamps[-1] < 0.5e9

    params = VehicleTrackParameters()  # the node's defaults
    expected = sigma_q(params, speed_mps, track='low')
    steady = (stamps - stamps[0]) >= TRANSIENT_S * 1e9
    rms = np.sqrt(np.mean(forces[steady] ** 2, axis=0))
    error = rms / expected - 1.0
    print(f'{speed_kmh:.0f} km/h: {steady.sum()} samples/axle, wall {wall_s:.1f} s, '
          f'rms {np.round(rms, 1)} N, sigma_q {np.round(expected, 1)} N, '
          f'error {np.round(100 * error, 3)} %')
    assert np.all(np.abs(error) < 0.02), (rms, expected)
