"""The launch file and the parameter file (SPEC 9): the file names every parameter the nodes
declare, with their defaults, and a node started with it reads it through ROS parameters."""
from __future__ import annotations

import ast
import importlib.util
import json
import random
import subprocess
import sys
from pathlib import Path

import yaml

from snakebot_ros.config import RobotConfig
from snakebot_ros.ros import controller_node, sim_node
from tests.conftest import REPO
from tests.ros_support import ros_env

PARAMS = REPO / 'config' / 'snakebot.yaml'
LAUNCH = REPO / 'launch' / 'snakebot.launch.py'


def declared(module_path: Path) -> set[str]:
    """The names a node module passes to ``declare_parameter``."""
    tree = ast.parse(module_path.read_text(encoding='utf-8'))
    return {node.args[0].value for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') ==
            'declare_parameter' and node.args and isinstance(node.args[0], ast.Constant)}


def test_the_parameter_file_holds_every_parameter_with_its_default() -> None:
    params = yaml.safe_load(PARAMS.read_text(encoding='utf-8'))
    sim = params['sim_node']['ros__parameters']
    controller = params['controller']['ros__parameters']
    assert set(sim) == declared(Path(sim_node.__file__))
    assert set(controller) == declared(Path(controller_node.__file__))
    defaults = sim_node.build_parser().parse_args([])
    assert (sim['mode'], sim['scene'], sim['engine'], sim['duration_s']) == (
        defaults.mode, defaults.scene, defaults.engine, defaults.duration)
    assert sim['lrf_orientation_deg'] == 0.0
    assert sim['lrf_range_cm'] == RobotConfig().length_m * 100.0
    assert controller == {'genome': '', 'sensor_qos': 'reliable', 'readings_timeout_s': 0.2}


def test_a_node_reads_the_parameter_file(tmp_path: Path) -> None:
    params = yaml.safe_load(PARAMS.read_text(encoding='utf-8'))
    sim = params['sim_node']['ros__parameters']
    sim.update(engine='mujoco', duration_s=0.4, scene='open')
    custom = tmp_path / 'params.yaml'
    custom.write_text(yaml.safe_dump(params), encoding='utf-8')
    summary = tmp_path / 'summary.json'
    env = ros_env(random.SystemRandom().randint(101, 200), tmp_path)
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.ros.sim_node', '--exit-when-done',
                           '--summary', str(summary), '--ros-args', '--params-file',
                           str(custom)], env=env, capture_output=True, text=True, timeout=120,
                          cwd=REPO)
    assert done.returncode == 0, done.stderr
    recorded = json.loads(summary.read_text(encoding='utf-8'))
    assert recorded['engine'] == 'mujoco' and recorded['scene'] == 'open'
    assert recorded['periods'] == 10


def test_the_launch_file_declares_its_arguments_and_is_installed() -> None:
    tree = ast.parse(LAUNCH.read_text(encoding='utf-8'))
    table = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                 and getattr(node.targets[0], 'id', '') == 'ARGUMENTS')
    assert isinstance(table, ast.Dict)
    names = [key.value for key in table.keys if isinstance(key, ast.Constant)]
    assert names == ['genome', 'engine', 'scene', 'mode', 'world', 'params_file']
    setup = (REPO / 'setup.py').read_text(encoding='utf-8')
    assert "glob('launch/*.launch.py')" in setup and "glob('config/*.yaml')" in setup
    try:  # where ROS's launch is installed (not this checkout's launch/ folder), build it
        from launch import LaunchDescription  # noqa: F401
    except ImportError:
        return
    spec = importlib.util.spec_from_file_location('snakebot_launch', LAUNCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert len(module.generate_launch_description().entities) == len(names) + 1
