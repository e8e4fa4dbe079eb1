"""
Launch the live chain: irregularity source -> dynamics node -> force monitor.

Arguments (``name:=value``):

- ``namespace`` (default root): the vehicle's namespace; run several vehicles side by side
  with ``namespace:=train_1``, ``namespace:=train_2``.
- ``use_sim_time`` (default false): run every node on ``/clock`` (``vt-dynamics replay
  --clock``).
- ``params_file`` (default none): a parameter file for all three nodes, keyed ``/**`` or
  ``/**/<node name>`` (it then matches in any namespace), applied after each node's
  ``config/<node>.yaml`` from the package's share directory.
- ``lossless`` (default false): the lossless chain, every data stream KEEP_ALL and reliable
  (``config/lossless.yaml``, keyed ``/**``), so a slow reader holds its writer back.

The plan (which node gets which files and parameters) is
:func:`vt_dynamics.ros.launch_plan.chain_plan`,
the same the tests use. Needs a ROS 2 install with launch and launch_ros
(``ros2 launch vt_dynamics vt_dynamics.launch.py namespace:=train_1``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from vt_dynamics.ros.launch_plan import chain_plan, LOSSLESS_PARAMS

PACKAGE = 'vt_dynamics'


def _nodes(context):
    """Resolve the arguments and return one Node action per planned node."""
    namespace = LaunchConfiguration('namespace').perform(context)
    use_sim_time = LaunchConfiguration('use_sim_time').perform(context).lower() in (
        'true', '1', 'yes')
    params_file = LaunchConfiguration('params_file').perform(context)
    config_dir = os.path.join(get_package_share_directory(PACKAGE), 'config')
    files = [params_file] if params_file else []
    if LaunchConfiguration('lossless').perform(context).lower() in ('true', '1', 'yes'):
        files.insert(0, os.path.join(config_dir, LOSSLESS_PARAMS))
    plan = chain_plan(namespace, use_sim_time, files, config_dir)
    return [Node(package=PACKAGE, executable=node.executable, name=node.executable,
                 namespace=node.namespace, output='screen',
                 parameters=[str(path) for path in node.params_files] + [node.params])
            for node in plan]


def generate_launch_description():
    """Declare the arguments; the nodes are made once they are known."""
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='/',
                              description="the vehicle's namespace, e.g. train_1"),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='run on /clock (vt-dynamics replay --clock)'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='parameter file for all nodes (keyed /**)'),
        DeclareLaunchArgument('lossless', default_value='false',
                              description='every data stream KEEP_ALL (config/lossless.yaml)'),
        OpaqueFunction(function=_nodes),
    ])
