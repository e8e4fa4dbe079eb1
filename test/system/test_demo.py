"""
Acceptance 4, live end to end.

Source, dynamics node and monitor as separate processes; the ``vt-dynamics demo`` subcommand
as a subprocess; the launch file.
"""

import json
import math
from pathlib import Path
import re
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest

from vt_dynamics import contract
from vt_dynamics.ros.processes import console_script

ROOT = Path(__file__).resolve().parents[2]
FORCE_TOPICS = [f'/wheel_force/axle_{axle}' for axle in range(1, 5)]
SPEED_MPS = 250.0 / 3.6
#: Faster than real time only as far as the dynamics node keeps up on 2 loaded cores.
TIME_SCALE = 1.0  # at 1.5x the monitor once counted a gap (6000 messages/s in Python)
SIMULATED_S = 30.0


@pytest.mark.timing  # real time, the monitor unthrottled
def test_live_chain_rms_matches_prediction(start_node, ros_probe):
    start_node('force_monitor', params={'window_s': SIMULATED_S})
    dynamics = start_node('dynamics_node')
    rms = [ros_probe.collect(f'{topic}/rms', WrenchStamped, 10) for topic in FORCE_TOPICS]
    diagnostics = ros_probe.collect('/diagnostics', DiagnosticArray, 100)
    # The monitor reads the node's batched topic (one message per input sample).
    topic = '/wheel_force/batch'
    assert ros_probe.wait_for_subscribers(topic, 1, timeout_s=30), topic
    assert ros_probe.wait_for_publishers(topic, 1, timeout_s=30), topic
    start_node('irregularity_source', params={
        'time_scale': TIME_SCALE, 'wait_for_subscribers': 1, 'speed_mps': SPEED_MPS,
        'length_m': SPEED_MPS * (2.0 * SIMULATED_S + 20.0)})
    started = time.monotonic()
    latest = {}

    def simulated_enough():
        for array in diagnostics.messages()[-20:]:
            for status in array.status:
                latest[status.name] = status
        stream = latest.get('force_monitor: axle 4')
        values = {} if stream is None else {kv.key: kv.value for kv in stream.values}
        return int(values.get('samples', 0)) >= SIMULATED_S * 1000
    timeout_s = SIMULATED_S / TIME_SCALE * 2 + 30
    assert ros_probe.wait_until(simulated_enough, timeout_s=timeout_s), (
        {name: (status.message, {kv.key: kv.value for kv in status.values})
         for name, status in latest.items()}, dynamics.log_text()[-800:])
    wall_s = time.monotonic() - started
    time.sleep(1.2)
    for array in diagnostics.messages()[-10:]:
        for status in array.status:
            latest[status.name] = status
    stream = {kv.key: kv.value for kv in latest['force_monitor: stream'].values}
    assert (stream['lost_samples'], stream['gaps'], stream['restarts']) == ('0', '0', '0'), \
        stream
    for axle in range(1, 5):
        status = latest[f'force_monitor: axle {axle}']
        values = {kv.key: kv.value for kv in status.values}
        published = rms[axle - 1].messages()[-1].wrench.force.z
        predicted = float(values['predicted_sigma_n'])
        assert math.isfinite(published)
        assert abs(published / predicted - 1.0) < 0.15, (axle, published, predicted)
        assert status.level == b'\x00', status.message
    input_stream = latest['dynamics_node: input stream']
    assert input_stream.level == b'\x00', input_stream.message
    print(f'simulated {SIMULATED_S} s in {wall_s:.1f} s of wall time')


@pytest.mark.timing  # the demo at real time (0.38 x real time beside a parallel test, load 9)
def test_demo_subcommand_writes_report(ros_env, tmp_path):
    out = tmp_path / 'demo'
    completed = subprocess.run(
        [console_script('vt-dynamics'), 'demo', '--duration', '10', '--time-scale', '2',
         '--apply-advice-at', '2', '--out', str(out)], env=ros_env, capture_output=True,
        text=True, timeout=150)
    assert completed.returncode == 0, completed.stderr[-2000:] + completed.stdout[-2000:]
    # The advisor loop: the monitor's advice set on the running node.
    assert re.search(r'apply-advice: primary_damping_ratio = 0\.0\d+ set on /dynamics_node',
                     completed.stdout), completed.stdout[-2000:]
    assert f'ROS_DOMAIN_ID={ros_env["ROS_DOMAIN_ID"]}' in completed.stdout
    png = out / 'demo_report.png'
    data = png.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    width, height = int.from_bytes(data[16:20], 'big'), int.from_bytes(data[20:24], 'big')
    assert width >= 800 and height >= 600
    summary = json.loads((out / 'demo_summary.json').read_text())
    assert summary['simulated_s'] >= 10.0
    assert [entry['axle'] for entry in summary['axles']] == [1, 2, 3, 4]
    for entry in summary['axles']:
        assert entry['samples'] > 5000
        assert 0.7 < entry['rms_run_n'] / entry['predicted_sigma_n'] < 1.3, entry
    assert not [p for p in out.iterdir() if p.name.startswith('.tmp')]


@pytest.mark.timing  # real time, no loss: lost 203 beside a parallel test with a core busy
def test_demo_view_forwards_the_live_chain(ros_env, tmp_path):
    """``demo --view``: the real source -> dynamics node -> monitor chain, forwarded, no loss."""
    completed = subprocess.run(
        [console_script('vt-dynamics'), 'demo', '--duration', '3', '--view', '--view-port', '0',
         '--out', str(tmp_path / 'demo')], env=ros_env, capture_output=True, text=True,
        timeout=150)
    assert completed.returncode == 0, completed.stderr[-2000:] + completed.stdout[-2000:]
    assert re.search(r'Foxglove: open ws://127\.0\.0\.1:\d+ ', completed.stdout), \
        completed.stdout[:2000]
    summary = re.search(rf'{contract.VIEW_SUMMARY_LOG}(\d+) messages, lost (\d+): (.*)',
                        completed.stdout)
    assert summary, completed.stdout[-2000:]
    assert summary.group(2) == '0', summary.group(0)
    # A count may carry a note, e.g. '18 (missed at start 1)': a sample published before the
    # view's reader matched (counted apart from losses).
    counts = {topic: count.split(' ')[0] for topic, count in
              (part.split(': ') for part in summary.group(3).split(', '))}
    for topic in contract.FORCE_TOPICS + contract.RMS_TOPICS:
        assert int(counts.get(contract.absolute(topic), 0)) >= 1, (topic, summary.group(0))
    for topic in contract.FORCE_TOPICS:  # 3 s simulated at 1 kHz, from the first sample
        assert int(counts[contract.absolute(topic)]) >= 3000, summary.group(0)
    assert int(counts[contract.DIAGNOSTICS_TOPIC]) >= 1, summary.group(0)
