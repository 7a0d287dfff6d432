"""The simulated Snakebot and its evolved controller: ``ros2 launch snakebot_ros snakebot.launch.py
genome:=G.json [engine:=ode] [scene:=open] [mode:=lockstep] [world:=SEED] [params_file:=F]``.

``params_file`` (default: the installed ``config/snakebot.yaml``) gives every node parameter;
the launch arguments override it. In lockstep both nodes run on sim time, so the pair
reproduces ``evaluate`` bit for bit. Its plain-Python twin, for a machine without ROS's launch,
is ``python -m snakebot_ros.ros.launching`` with the same arguments: both take their two nodes
from :func:`snakebot_ros.ros.launching.pair_lines`.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from snakebot_ros.ros.launching import LAUNCH_ARGUMENTS, PairLaunch, pair_lines


def _nodes(context: LaunchContext) -> list[Node]:
    value = {name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS}
    params = value['params_file'] or os.path.join(
        get_package_share_directory('snakebot_ros'), 'config', 'snakebot.yaml')
    return [Node(package='snakebot_ros', executable=line.executable, name=line.executable,
                 arguments=list(line.arguments), parameters=[params, dict(line.parameters)],
                 output='screen')
            for line in pair_lines(PairLaunch.from_arguments(value))]


def generate_launch_description() -> LaunchDescription:
    """The two nodes with their launch arguments."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in LAUNCH_ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
