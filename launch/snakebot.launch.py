"""The simulated Snakebot and its controller: ``ros2 launch snakebot_ros snakebot.launch.py
genome:=G.json [engine:=ode] [scene:=open] [mode:=lockstep] [world:=SEED] [params_file:=F]
[exit_when_done:=true|false]``; ``genome`` is a GP genome or a steered gait.

``params_file`` (default: the installed ``config/snakebot.yaml``) gives every node parameter;
the launch arguments override it. In lockstep both nodes run on sim time, so the pair
reproduces ``evaluate`` bit for bit, and (``exit_when_done``, on by default there) the launch
ends when the trial does: the sim logs the fitness and exits, and the controller is stopped.
Its plain-Python twin, for a machine without ROS's launch, is ``python -m
snakebot_ros.ros.launching`` with the same arguments: both take their two nodes from
:func:`snakebot_ros.ros.launching.pair_lines`.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from snakebot_ros.ros.launching import LAUNCH_ARGUMENTS, PairLaunch, pair_lines


def _nodes(context: LaunchContext) -> list[object]:
    value = {name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS}
    params = value['params_file'] or os.path.join(
        get_package_share_directory('snakebot_ros'), 'config', 'snakebot.yaml')
    launch = PairLaunch.from_arguments(value)
    sim, controller = (
        Node(package='snakebot_ros', executable=line.executable, name=line.executable,
             arguments=list(line.arguments), parameters=[params, dict(line.parameters)],
             output='screen')
        for line in pair_lines(launch))
    actions: list[object] = [sim, controller]
    if launch.ends_with_trial:
        # The sim has logged the trial's fitness and exited: end the launch, which stops the
        # controller (SIGINT), instead of leaving it to wait for readings that never come.
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=sim,
            on_exit=[LogInfo(msg='the trial is over: stopping the controller'),
                     EmitEvent(event=Shutdown(reason='the trial is over'))])))
    return actions


def generate_launch_description() -> LaunchDescription:
    """The two nodes with their launch arguments."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in LAUNCH_ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
