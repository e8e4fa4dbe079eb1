"""
Sim time: the source, the dynamics node and the force monitor on a bag's clock.

With ``use_sim_time`` and ``replay --clock`` they all run on bag time (stamps, pacing,
diagnostics), as real processes over DDS.

The bag's clock starts at 5000 s, far from the wall clock (1.7e9 s and up), so a stamp taken
from the wall clock anywhere in the chain shows.
"""

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
import numpy as np
import pytest

from vt_dynamics import contract

NS = contract.NANOSECONDS_PER_SECOND
BAG_ORIGIN_S = 5000.0
SIM = {'use_sim_time': True}


@pytest.mark.timing  # paced on the replay's clock at 4x real time: beside a parallel test
# with a core busy the dynamics node's diagnostics missed the bag's time span
def test_chain_runs_on_bag_time(start_node, ros_probe, tmp_path):
    bag = tmp_path / 'clock_bag'
    # 0.4 km at 100 km/h: 14.4 s of bag time, on a topic nothing listens to (only /clock
    # matters here).
    maker = start_node('vt-dynamics', ['make-profile', str(bag), '--length-km', '0.4',
                                       '--speed-kmh', '100', '--stamp-origin-s',
                                       str(BAG_ORIGIN_S), '--topic', '/time_master/profile'])
    assert maker.wait(timeout_s=60) == 0, maker.log_text()
    bag_end_s = BAG_ORIGIN_S + 400.0 / (100 / 3.6)

    irregularity = ros_probe.collect(contract.absolute(contract.IRREGULARITY_TOPIC),
                                     PointStamped, 10000)
    rms = ros_probe.collect(contract.absolute(contract.RMS_TOPICS[0]), WrenchStamped, 100)
    diagnostics = ros_probe.collect(contract.DIAGNOSTICS_TOPIC, DiagnosticArray, 100)
    monitor = start_node('force_monitor', params={**SIM, 'window_s': 1.0})
    node = start_node('dynamics_node', params=SIM)
    length_m, spacing_m = 200.0, 0.25
    source = start_node('irregularity_source', params={
        **SIM, 'length_m': length_m, 'spacing_m': spacing_m, 'wait_for_subscribers': 1})
    for process in (monitor, node, source):
        process.wait_for_log('ready|profile of', timeout_s=30)
    replay = start_node('vt-dynamics', ['replay', str(bag), '--clock', '--rate', '4',
                                        '--wait-subscribers', '1'])
    samples = int(length_m / spacing_m)  # chainage 0 .. length - spacing
    assert irregularity.wait_for(samples, timeout_s=40), (len(irregularity),
                                                          source.log_text())
    assert ros_probe.wait_until(lambda: len(rms) >= 2, timeout_s=20), monitor.log_text()
    assert replay.wait(timeout_s=40) == 0, replay.log_text()

    stamps_s = irregularity.stamps_ns() / NS
    # The source took its origin from the ROS clock (bag time) and paced on it: the profile's
    # 2.9 s of travel at 250 km/h fit inside the bag's clock.
    assert BAG_ORIGIN_S <= stamps_s[0] and stamps_s[-1] <= bag_end_s, stamps_s[[0, -1]]
    assert np.all(np.diff(stamps_s) > 0)
    assert np.all((BAG_ORIGIN_S <= rms.stamps_ns() / NS) & (rms.stamps_ns() / NS <= bag_end_s))
    by_node = {}
    for array in diagnostics.messages():
        for status in array.status:
            node_name = status.name.partition(': ')[0]
            by_node.setdefault(node_name, []).append(contract.stamp_to_ns(array.header.stamp))
    for name in ('dynamics_node', 'force_monitor'):
        assert name in by_node, sorted(by_node)
        stamps = np.array(by_node[name]) / NS
        assert np.all((BAG_ORIGIN_S <= stamps) & (stamps <= bag_end_s + 1.0)), (name, stamps)
