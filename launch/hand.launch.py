"""``ros2 launch dlr_hand_control hand.launch.py [sim_mode:=lockstep]``: the node suite.

The same processes as ``dlr-hand bringup`` (config/bringup.yaml): ``hand_sim`` and one
``joint_controller`` per finger, renamed ``<finger>_controller``. The controllers take the
``joint_controller`` section of config/joint_controller.yaml as parameters (a params file keyed
by the original node name would not match the renamed nodes), plus their joints. The
controllers take their time from the hand state stamps, so in lockstep they run without
``use_sim_time`` too (as with ``dlr-hand bringup``: it would only cost a ``/clock`` message
per step). Keep discovery on this host with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in the environment (see docs/interfaces.md).
"""

from __future__ import annotations

from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = 'dlr_hand_control'
FINGERS = ('thumb', 'index', 'middle', 'ring')


def _section(path: Path, node_name: str) -> dict:
    """The ros__parameters of one node section of a params file."""
    document = yaml.safe_load(path.read_text(encoding='utf-8'))
    return dict(document[node_name]['ros__parameters'])


def _nodes(context, *args, **kwargs):
    config = Path(get_package_share_directory(PACKAGE)) / 'config'
    sim_mode = LaunchConfiguration('sim_mode').perform(context)
    controller_defaults = _section(config / 'joint_controller.yaml', 'joint_controller')
    nodes = [Node(
        package=PACKAGE, executable='hand_sim', name='hand_sim', output='screen',
        parameters=[str(config / 'hand_sim.yaml'), {'sim_mode': sim_mode}])]
    for finger in FINGERS:
        joints = [f'{finger}_{suffix}' for suffix in ('abd', 'mcp', 'pip')]
        nodes.append(Node(
            package=PACKAGE, executable='joint_controller', name=f'{finger}_controller',
            output='screen',
            parameters=[controller_defaults, {'joints': joints}]))
    return nodes


def generate_launch_description() -> LaunchDescription:
    """hand_sim + four joint_controllers."""
    return LaunchDescription([
        DeclareLaunchArgument('sim_mode', default_value='realtime',
                              choices=['realtime', 'lockstep'],
                              description='hand_sim sim_mode'),
        OpaqueFunction(function=_nodes),
    ])
