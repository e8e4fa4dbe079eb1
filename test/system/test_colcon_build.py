"""The package builds with colcon as a ROS 2 user would build it, and the result runs."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

REPOSITORY = Path(__file__).resolve().parents[2]
COLCON = Path(sys.executable).with_name('colcon')


def tracked_files():
    """Files of the package as a clone has them (git knows; the tree may hold .venv, out/)."""
    result = subprocess.run(['git', 'ls-files', '-z'], cwd=REPOSITORY, capture_output=True,
                            check=False)
    if result.returncode != 0:
        return None
    return [name for name in result.stdout.decode().split('\0') if name]


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    if not COLCON.exists():
        pytest.skip(f'colcon is not installed next to {sys.executable}')
    workspace = tmp_path_factory.mktemp('workspace')
    source = workspace / 'src' / 'vt_dynamics'
    names = tracked_files()
    if names is None:
        shutil.copytree(REPOSITORY, source, ignore=shutil.ignore_patterns(
            '.venv', '.git', 'out', 'build', 'install', 'log', '*.egg-info', '__pycache__'))
    else:
        for name in names:
            target = source / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPOSITORY / name, target)
    env = dict(os.environ, PATH=f'{COLCON.parent}{os.pathsep}{os.environ.get("PATH", "")}')
    result = subprocess.run(
        [str(COLCON), 'build', '--event-handlers', 'console_direct-'], cwd=workspace, env=env,
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / 'install' / 'vt_dynamics'


def test_executables_config_and_index_are_installed(colcon_install):
    for executable in ('dynamics_node', 'irregularity_source', 'force_monitor', 'vt-dynamics'):
        path = colcon_install / 'lib' / 'vt_dynamics' / executable
        assert path.is_file() and os.access(path, os.X_OK), path
    share = colcon_install / 'share' / 'vt_dynamics'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'vehicle.yaml').is_file()
    assert list((share / 'launch').glob('*.launch.py'))
    assert (colcon_install / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / 'vt_dynamics').is_file()


def test_installed_package_runs_from_the_install_space(colcon_install, tmp_path):
    site_packages = next((colcon_install / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site_packages), AMENT_PREFIX_PATH=str(colcon_install))
    probe = ('import vt_dynamics, ament_index_python.packages as p; print(vt_dynamics.__file__);'
             " print(p.get_package_share_directory('vt_dynamics'))")
    result = subprocess.run([sys.executable, '-c', probe], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    module_file, share = result.stdout.split()
    assert Path(module_file).is_relative_to(colcon_install)
    assert Path(share) == colcon_install / 'share' / 'vt_dynamics'
    command = [str(colcon_install / 'lib' / 'vt_dynamics' / 'vt-dynamics'), 'sigma',
               '--speed-kmh', '250', '--params',
               str(colcon_install / 'share' / 'vt_dynamics' / 'config' / 'vehicle.yaml')]
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert '1864' in result.stdout
