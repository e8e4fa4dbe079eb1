"""
The live ``track_estimator`` node against ``vt-dynamics estimate``: the same bytes.

A simulated sensor bag (``simulate-sensors``: the forward engine's accelerations with noise
and a bias, the speed) is replayed into a live node in its own process; a recorder takes
every estimate topic (at an eighth of real time, so that one Python recorder keeps up with 18
topics on a shared machine with a core busy: at a quarter it kept 89 % of one there).
``estimate`` on the same bag, with no DDS, must give every message of every topic byte for
byte, as the forward path's node and ``process`` agree.
"""

from collections import defaultdict

from vt_dynamics import contract
from vt_dynamics.cli.main import main
from vt_dynamics.io.bags import iter_raw_messages
from vt_dynamics.io.cdr import decode_wrench_force_z
from vt_dynamics.io.estimate_bags import BAG_SPEED_TOPIC

ESTIMATE_TOPICS = [contract.absolute(topic) for topic in (
    contract.ESTIMATE_AXLE_IRREGULARITY_TOPICS + contract.ESTIMATE_AXLE_IRREGULARITY_STD_TOPICS
    + contract.ESTIMATE_FORCE_TOPICS + contract.ESTIMATE_FORCE_STD_TOPICS
    + (contract.ESTIMATE_IRREGULARITY_TOPIC, contract.ESTIMATE_IRREGULARITY_STD_TOPIC))]


def messages_by_topic(path):
    found = defaultdict(list)
    for topic, _, _, data in iter_raw_messages(path):
        found[topic].append(data)
    return found


def test_live_node_gives_the_offline_estimate_byte_for_byte(start_node, ros_probe, tmp_path):
    sensors = tmp_path / 'sensors'
    assert main(['simulate-sensors', str(sensors), '--length-m', '150', '--speed-kmh',
                 '200', '--sensors', 'axle_boxes,carbody_centre']) == 0
    offline = tmp_path / 'offline'
    assert main(['estimate', str(sensors), str(offline)]) == 0
    # Lossless input (keep_all + the replay's flow control): a sensor value dropped by a
    # loaded machine would be left out of its sample live and not offline.
    start_node('track_estimator', params={'sensors': 'axle_boxes,carbody_centre',
                                          'input_history': 'keep_all'})
    recorder = start_node('vt-dynamics', ['record', str(tmp_path / 'live'), '--topics',
                                          *ESTIMATE_TOPICS])
    # The last topic published per sample: once the probe has all of it, so has the recorder.
    last = ros_probe.collect(ESTIMATE_TOPICS[-3], contract.FORCE_TYPE, 10000)
    for topic in ESTIMATE_TOPICS:
        assert ros_probe.wait_for_subscribers(topic, 2 if topic == ESTIMATE_TOPICS[-3] else 1,
                                              timeout_s=30), topic
    inputs = [contract.absolute(topic) for topic in contract.SENSOR_TOPICS[:4]] + [
        contract.absolute(contract.SENSOR_TOPICS[7]), BAG_SPEED_TOPIC]
    replay = start_node('vt-dynamics', ['replay', str(sensors), '--topics', *inputs,
                                        '--rate', '0.125', '--wait-subscribers', '1',
                                        '--flow-control'])
    assert replay.wait(timeout_s=120) == 0, replay.log_text()
    expected = messages_by_topic(offline)
    samples = len(expected[ESTIMATE_TOPICS[0]])
    assert samples > 2000
    assert last.wait_for(samples, timeout_s=60), (len(last.messages()), samples)
    assert recorder.stop(timeout_s=30) == 0, recorder.log_text()
    live = messages_by_topic(tmp_path / 'live')
    assert sorted(live) == sorted(expected)
    # A Python recorder on a shared machine may drop some of 18 kHz-rate topics (it says so);
    # every message it has must be the offline one of the same stamp, byte for byte.
    for topic in ESTIMATE_TOPICS:
        offline_by_stamp = {data[4:12]: data for data in expected[topic]}
        assert len(offline_by_stamp) == len(expected[topic])
        assert len(live[topic]) >= 0.9 * len(expected[topic]), topic
        assert all(offline_by_stamp[data[4:12]] == data for data in live[topic]), topic
    # The probe took one topic whole: all of it, equal to offline.
    decoded = [decode_wrench_force_z(data) for data in expected[ESTIMATE_TOPICS[-3]]]
    assert [(contract.stamp_to_ns(m.header.stamp), m.wrench.force.z)
            for m in last.messages()] == decoded
