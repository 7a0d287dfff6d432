"""The simulated Snakebot and its evolved controller: ``ros2 launch snakebot_ros snakebot.launch.py
genome:=G.json [engine:=ode] [scene:=open] [mode:=lockstep] [world:=SEED] [params_file:=F]``.

``params_file`` (default: the installed ``config/snakebot.yaml``) gives every node parameter;
the launch arguments override it. In lockstep both nodes run on sim time, so the pair
reproduces ``evaluate`` bit for bit.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    'genome': ('', 'genome JSON file for the controller and the sensors'),
    'engine': ('pybullet', 'physics engine: pybullet, mujoco or ode'),
    'scene': ('corridor', 'shipped scene name or scene JSON file'),
    'mode': ('realtime', 'realtime (25 Hz wall clock) or lockstep (sim time)'),
    'world': ('', 'seed of a perturbed world (empty: the nominal world)'),
    'params_file': ('', 'parameter file (empty: the installed config/snakebot.yaml)'),
}


def _nodes(context: LaunchContext) -> list[Node]:
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params = value['params_file'] or os.path.join(
        get_package_share_directory('snakebot_ros'), 'config', 'snakebot.yaml')
    lockstep = value['mode'] == 'lockstep'
    sim_args = ['--genome', value['genome']] if value['genome'] else []
    if value['world']:
        sim_args += ['--world', value['world']]
    overrides = {'engine': value['engine'], 'scene': value['scene'], 'mode': value['mode'],
                 'use_sim_time': False}
    controller = {'use_sim_time': lockstep}
    if value['genome']:
        controller['genome'] = value['genome']
    return [Node(package='snakebot_ros', executable='sim_node', name='sim_node',
                 arguments=sim_args, parameters=[params, overrides], output='screen'),
            Node(package='snakebot_ros', executable='controller', name='controller',
                 arguments=['--genome', value['genome']] if value['genome'] else [],
                 parameters=[params, controller], output='screen')]


def generate_launch_description() -> LaunchDescription:
    """The two nodes with their launch arguments."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
