"""A vehicle's chain in a namespace, without ROS: config keys, chain_plan, the launch file."""

import ast
from pathlib import Path
import re

import pytest

from vt_dynamics.ros.launch_plan import chain_plan, EXECUTABLES, normalise_namespace
import yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
LAUNCH_FILE = ROOT / 'launch' / 'vt_dynamics.launch.py'


def test_config_files_match_in_any_namespace():
    for path in sorted(CONFIG.glob('*.yaml')):
        keys = list(yaml.safe_load(path.read_text(encoding='utf-8')))
        assert keys and all(key == '/**' or re.fullmatch(r'/\*\*/\w+', key) for key in keys), \
            f'{path.name}: keys {keys} match only the root namespace (use /** or /**/<node>)'


def test_chain_plan_arguments():
    plan = chain_plan('train_1/', use_sim_time=True, params_files=['vehicle.yaml'],
                      config_dir=CONFIG, params={'dynamics_node': {'rate_hz': 2000.0}})
    assert [node.executable for node in plan] == list(EXECUTABLES)
    monitor = plan[2].ros_arguments()
    assert monitor == ['--ros-args', '-r', '__ns:=/train_1', '--params-file',
                       str(CONFIG / 'force_monitor.yaml'), '--params-file', 'vehicle.yaml',
                       '-p', 'use_sim_time:=true']
    assert plan[1].ros_arguments()[-2:] == ['-p', 'rate_hz:=2000.0']
    assert chain_plan()[0].ros_arguments() == ['--ros-args', '-p', 'use_sim_time:=false']
    with pytest.raises(ValueError, match='not a valid ROS name'):
        normalise_namespace('train-1')


def test_launch_file_declares_namespace_sim_time_and_params_file():
    # launch and launch_ros are not on the package index (no ROS install here): check the
    # launch file's arguments and that its nodes come from chain_plan, on its source.
    tree = ast.parse(LAUNCH_FILE.read_text(encoding='utf-8'))
    declared = {node.args[0].value for node in ast.walk(tree) if isinstance(node, ast.Call)
                and getattr(node.func, 'id', '') == 'DeclareLaunchArgument'}
    assert declared == {'namespace', 'use_sim_time', 'params_file', 'lossless'}
    called = {getattr(node.func, 'id', '') for node in ast.walk(tree)
              if isinstance(node, ast.Call)}
    assert {'chain_plan', 'OpaqueFunction', 'Node'} <= called
