"""
``vt-dynamics demo --estimate`` as a subprocess: the estimator live, and its report.

Simulated sensors replayed live into a ``track_estimator`` process, a recorder, and the
report of the estimate against the truth.
"""

import json
import subprocess

from vt_dynamics.ros.processes import console_script


def test_demo_estimate_writes_the_report_of_estimate_against_truth(ros_env, tmp_path):
    out = tmp_path / 'demo'
    completed = subprocess.run(
        [console_script('vt-dynamics'), 'demo', '--estimate', '--duration', '6',
         '--time-scale', '2', '--out', str(out)], env=ros_env, capture_output=True,
        text=True, timeout=400)
    assert completed.returncode == 0, completed.stderr[-2000:] + completed.stdout[-2000:]
    data = (out / 'estimate_report.png').read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    summary = json.loads((out / 'estimate_summary.json').read_text())
    # 16 s of profile at 250 km/h: about 2000 nodes of 0.5 m after the start.
    assert summary['profile_nodes'] > 1500, summary
    assert summary['profile_within_2_sigma'] > 0.9, summary
    assert summary['d1_correlation'] > 0.95, summary
    ratio = summary['force_axle_1_rms_estimate_n'] / summary['force_axle_1_rms_true_n']
    assert abs(ratio - 1.0) < 0.05, summary
    assert not [p for p in out.iterdir() if p.name.startswith('.')]
