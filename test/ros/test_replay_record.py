"""End-to-end tests of ``vt-dynamics record`` and ``replay`` as real processes over DDS."""

from pathlib import Path
import re
import signal
import sys
import time

from geometry_msgs.msg import PointStamped
import numpy as np
import pytest

from vt_dynamics.io.bags import bag_summary, read_irregularity


TOPIC = '/track/irregularity'
RATE_HZ = 200.0
VT_DYNAMICS = str(Path(sys.executable).parent / 'vt-dynamics')


def _publish(publisher, count, first=0, rate_hz=RATE_HZ):
    """Publish samples k = first .. first+count-1 on a monotonic schedule; return send times."""
    sent_ns = []
    t0 = time.monotonic()
    for k in range(first, first + count):
        delay = t0 + (k - first) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        message = PointStamped()
        message.header.stamp.sec = 100 + k // 1000
        message.header.stamp.nanosec = (k % 1000) * 1_000_000
        message.header.frame_id = 'track'
        message.point.x = 0.5 * k
        message.point.z = 1e-4 * k
        publisher.publish(message)
        sent_ns.append(time.monotonic_ns())
    return sent_ns


def _expected(ks):
    ks = np.asarray(ks)
    return (100_000_000_000 + ks * 1_000_000, 0.5 * ks, 1e-4 * ks)


def _start_record(start_node, ros_probe, out, storage):
    publisher = ros_probe.publisher(TOPIC, PointStamped)
    recorder = start_node('vt-dynamics', ['record', str(out), '--storage', storage,
                                          '--topics', TOPIC])
    # Matched by our writer, not merely listed in the graph: else the first samples are lost.
    assert ros_probe.wait_for_matched(publisher, 1, timeout_s=30), recorder.log_text()
    return publisher, recorder


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_record_then_replay(ros_probe, start_node, tmp_path, storage):
    out = tmp_path / 'bag'
    publisher, recorder = _start_record(start_node, ros_probe, out, storage)
    _publish(publisher, 200)
    time.sleep(0.5)
    assert recorder.stop(timeout_s=10) == 0, recorder.log_text()
    assert 'wrote 200 messages' in recorder.log_text()
    stamps_ns, chainage_m, z_m = read_irregularity(out)
    expected = _expected(np.arange(200))
    np.testing.assert_array_equal(stamps_ns, expected[0])
    np.testing.assert_array_equal(chainage_m, expected[1])
    np.testing.assert_array_equal(z_m, expected[2])
    summary = bag_summary(out)
    # Bag times are receive times, spanning about the 1 s of publishing.
    assert 0.8 < summary['duration_s'] < 1.5

    if storage == 'sqlite3':
        return
    received = ros_probe.collect(TOPIC, PointStamped)
    rate = 4.0
    replay = start_node('vt-dynamics', ['replay', str(out), '--rate', str(rate),
                                        '--wait-subscribers', '1'])
    assert received.wait_for(200, timeout_s=30), (len(received), replay.log_text())
    assert replay.wait(timeout_s=10) == 0
    assert f'{TOPIC}: 200' in replay.log_text()
    messages = received.messages()
    np.testing.assert_array_equal(received.stamps_ns(), expected[0])
    np.testing.assert_array_equal([m.point.z for m in messages], expected[2])
    scheduled_s = summary['duration_s'] / rate
    published = re.search(r'published 200 messages in ([0-9.]+) s', replay.log_text())
    assert published, replay.log_text()
    published_s = float(published.group(1))
    # The pacing is the replay's: never ahead of the schedule, and (even when late under CPU
    # load) clearly faster than real time. Receive times cannot judge it: on a loaded machine
    # a reliable repair holds the tail back by a heartbeat period (a 0.97 s span was seen), and
    # a late first delivery shortens the span below the schedule (0.16 s for 0.25 s).
    assert scheduled_s - 0.001 <= published_s <= 0.5 * summary['duration_s']


def test_replay_publishes_clock(ros_probe, start_node, tmp_path):
    out = tmp_path / 'bag'
    publisher, recorder = _start_record(start_node, ros_probe, out, 'mcap')
    _publish(publisher, 100)
    time.sleep(0.5)
    assert recorder.stop(timeout_s=10) == 0
    summary = bag_summary(out)
    clock = ros_probe.collect('/clock', 'rosgraph_msgs/msg/Clock')
    data = ros_probe.collect(TOPIC, PointStamped)
    replay = start_node('vt-dynamics', ['replay', str(out), '--clock', '--rate', '2',
                                        '--topics', TOPIC, '--wait-subscribers', '1'])
    assert data.wait_for(100, timeout_s=30), replay.log_text()
    assert replay.wait(timeout_s=10) == 0
    assert ros_probe.wait_until(lambda: clock.messages()[-1].clock.sec * 1_000_000_000
                                + clock.messages()[-1].clock.nanosec == summary['end_ns'],
                                timeout_s=5)
    clock_ns = np.array([m.clock.sec * 1_000_000_000 + m.clock.nanosec
                         for m in clock.messages()])
    # With every message plus >= 100 Hz between: at least one per message.
    assert clock_ns.size >= 100
    assert np.all(np.diff(clock_ns) >= 0)
    assert clock_ns[0] >= summary['start_ns'] and clock_ns[-1] == summary['end_ns']


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_during_record_keeps_all_but_last_second(ros_probe, start_node, tmp_path,
                                                         storage):
    out = tmp_path / 'bag'
    publisher, recorder = _start_record(start_node, ros_probe, out, storage)
    sent_ns = _publish(publisher, 400)
    recorder.send_signal(signal.SIGKILL)
    killed_ns = time.monotonic_ns()
    assert recorder.wait(timeout_s=10) == -signal.SIGKILL
    stamps_ns, chainage_m, _ = read_irregularity(out)
    ks = np.round(chainage_m / 0.5).astype(int)
    # A gap-free prefix, with every sample sent more than 1 s before the kill.
    assert ks.tolist() == list(range(ks.size))
    old_enough = sum(1 for t in sent_ns if killed_ns - t > 1_000_000_000)
    assert old_enough > 150
    assert ks.size >= old_enough
    np.testing.assert_array_equal(stamps_ns, _expected(ks)[0])


def test_record_follows_a_best_effort_publisher(ros_probe, start_node, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    out = tmp_path / 'bag'
    publisher = ros_probe.publisher(TOPIC, PointStamped, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    recorder = start_node('vt-dynamics', ['record', str(out), '--topics', TOPIC])
    assert recorder.wait_for_log(f'recording {TOPIC}', timeout_s=30)
    assert ros_probe.wait_for_matched(publisher, 1, timeout_s=30), recorder.log_text()
    _publish(publisher, 200, rate_hz=200.0)
    time.sleep(0.5)
    assert recorder.stop(timeout_s=10) == 0, recorder.log_text()
    # Best effort on loopback at 200 Hz: every sample arrives, or the loss is in the summary.
    summary = re.search(r'wrote (\d+) messages to .*, lost (\d+)', recorder.log_text())
    assert summary and int(summary.group(1)) + int(summary.group(2)) == 200, \
        recorder.log_text()
    assert int(summary.group(1)) > 0
    stamps_ns, _, _ = read_irregularity(out)
    assert set(stamps_ns.tolist()) <= set(_expected(np.arange(200))[0].tolist())
