"""``vt-dynamics replay`` / ``record`` refuse bad arguments with one line, before any ROS."""

from pathlib import Path
import subprocess
import sys

import pytest

VT_DYNAMICS = str(Path(sys.executable).parent / 'vt-dynamics')


@pytest.mark.slow  # three console-script children (~9 s)
def test_error_exits(tmp_path):
    missing = subprocess.run([VT_DYNAMICS, 'replay', str(tmp_path / 'none')],
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 1
    assert missing.stderr.startswith('error: ') and 'does not exist' in missing.stderr
    assert missing.stderr.count('\n') == 1
    (tmp_path / 'out').mkdir()
    existing = subprocess.run([VT_DYNAMICS, 'record', str(tmp_path / 'out')],
                              capture_output=True, text=True, timeout=60)
    assert existing.returncode == 1
    assert existing.stderr.strip() == f"error: output {str(tmp_path / 'out')!r} exists " \
                                      '(use --overwrite)'
    bad_rate = subprocess.run([VT_DYNAMICS, 'replay', str(tmp_path / 'out'), '--rate', '0'],
                              capture_output=True, text=True, timeout=60)
    assert bad_rate.returncode == 1 and '--rate must be > 0' in bad_rate.stderr
