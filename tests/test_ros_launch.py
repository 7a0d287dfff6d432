"""The launch file, its plain-Python twin and the parameter file (SPEC 9): the file names every
parameter the nodes declare, with their defaults; a node started with a parameter file runs as
its options would make it run; the twin starts the pair that the launch file starts."""
from __future__ import annotations

import ast
import importlib.util
import json
import re
import subprocess
import sys
from argparse import Namespace
from pathlib import Path
from typing import Any

import pytest
import yaml

from snakebot_ros.config import PhysicsConfig, RobotConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.ros import controller_node, launching, sim_node
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, REPO
from tests.ros_support import ros_env

PARAMS = REPO / 'config' / 'snakebot.yaml'
LAUNCH = REPO / 'launch' / 'snakebot.launch.py'
SIDEWINDER = GENOMES / 'sidewinder.json'


def declared(module_path: Path) -> set[str]:
    """The names a node module passes to ``declare_parameter``."""
    tree = ast.parse(module_path.read_text(encoding='utf-8'))
    return {node.args[0].value for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') ==
            'declare_parameter' and node.args and isinstance(node.args[0], ast.Constant)}


class _Parameter:
    def __init__(self, value: Any) -> None:
        self.value = value


class DeclaringNode:
    """Stands in for the sim node: records every parameter declared and its default, and
    answers with the parameter file's value where it has one (as rclpy would)."""

    def __init__(self, overrides: dict[str, Any] | None = None) -> None:
        self.declared: dict[str, Any] = {}
        self.overrides = overrides or {}

    def declare_parameter(self, name: str, default: Any) -> _Parameter:
        assert name not in self.declared, name
        self.declared[name] = default
        return _Parameter(self.overrides.get(name, default))


def _sim_settings(argv: list[str], overrides: dict[str, Any] | None = None
                  ) -> tuple[DeclaringNode, sim_node.Settings]:
    node = DeclaringNode(overrides)
    options: Namespace = sim_node.build_parser().parse_args(argv)
    return node, sim_node._settings(node, options)  # type: ignore[arg-type]


def _params() -> dict[str, Any]:
    loaded: dict[str, Any] = yaml.safe_load(PARAMS.read_text(encoding='utf-8'))
    return loaded


def test_the_parameter_file_holds_every_parameter_with_its_default() -> None:
    params = _params()
    sim = params['sim_node']['ros__parameters']
    controller = params['controller']['ros__parameters']
    node, _ = _sim_settings([])
    # Every parameter the node declares, in the file's order, with the default it declares
    # (its option's default): the same names, values and types.
    assert list(node.declared) == list(sim) == list(sim_node.PARAMETERS)
    for name, value in node.declared.items():
        assert type(sim[name]) is type(value) and sim[name] == value, name
    assert sim['lrf_range_cm'] == RobotConfig().length_m * 100.0
    assert set(controller) == declared(Path(controller_node.__file__))
    assert controller == {'genome': '', 'sensor_qos': 'reliable', 'readings_timeout_s': 0.2}


def test_the_file_at_its_defaults_leaves_the_options_be() -> None:
    # A file that lists every parameter at its default (the shipped one) must not undo the
    # options: the "none" values (empty, -1, false) leave them, the others agree with them.
    argv = ['--genome', str(SIDEWINDER), '--world', '7', '--summary', 'out.json',
            '--exit-when-done', '--start-on-command', '--foxglove', '9000']
    _, by_options = _sim_settings(argv)
    _, with_file = _sim_settings(argv, _params()['sim_node']['ros__parameters'])
    assert with_file == by_options
    assert (with_file.summary, with_file.exit_when_done, with_file.foxglove_port) == (
        'out.json', True, 9000)
    assert with_file.config.world.noise_seed == 7
    genome = load_genome(SIDEWINDER)
    assert with_file.orientation_deg == genome.lrf.orientation_deg


def test_the_sim_takes_the_genome_s_engine_and_scene_unless_told(tmp_path: Path) -> None:
    # One rule with evaluate: a genome made on MuJoCo in the open runs there, through the
    # options, the shipped parameter file and the launch file's parameters alike.
    import dataclasses

    from snakebot_ros.genome import save_genome
    genome = tmp_path / 'g.json'
    save_genome(dataclasses.replace(load_genome(SIDEWINDER), fitness_reading='path',
                                    provenance={'engine': 'mujoco', 'scene': 'open'}), genome)
    shipped = _params()['sim_node']['ros__parameters']
    for overrides in (None, shipped):
        _, settings = _sim_settings(['--genome', str(genome)], overrides)
        config = settings.config
        assert (config.physics.engine, config.scene, config.fitness_reading) == (
            'mujoco', 'open', 'path')
        assert settings.note == ('sim_node: engine mujoco, scene open, scored by the path '
                                 'reading, as the genome records (--engine, --scene to change)')
    _, told = _sim_settings(['--genome', str(genome)], {'engine': 'pybullet',
                                                         'scene': 'corridor'})
    assert (told.config.physics.engine, told.config.scene) == ('pybullet', 'corridor')
    _, plain = _sim_settings([])
    assert (plain.config.physics.engine, plain.config.scene, plain.note) == (
        'pybullet', 'corridor', '')
    sim, _ = launching.pair_lines(launching.PairLaunch(genome=str(genome), mode='lockstep'))
    assert 'engine' not in sim.parameters and 'scene' not in sim.parameters


@pytest.mark.parametrize('name, value, message', [
    ('mode', 'fast', 'mode: expected one of realtime, lockstep'),
    ('world', -2, 'world: expected a seed >= 0'),
    ('drop_rate', 1.0, 'drop_rate: expected a probability below 1'),
    ('latency_ms', 2000.0, 'latency_ms: expected 0 to 1000'),
    ('markers_hz', -1.0, 'markers_hz: expected 0 to 1000'),
    ('foxglove_port', 70000, 'foxglove_port: expected -1 (off)'),
    ('lrf_threshold_deg', 200.0, 'lrf_threshold_deg: expected [-180, 180]'),
])
def test_a_bad_parameter_is_refused_with_its_name(name: str, value: Any, message: str) -> None:
    with pytest.raises(sim_node.UsageError, match=re.escape(message)):
        _sim_settings([], {name: value})


def _run_sim(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = ros_env(launching.private_domain_id(), tmp_path)
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.ros.sim_node', *args], env=env,
                          capture_output=True, text=True, timeout=120, cwd=REPO)


def _summary(path: Path) -> dict[str, Any]:
    summary: dict[str, Any] = json.loads(path.read_text(encoding='utf-8'))
    summary.pop('wall_time_s')
    return summary


def test_a_parameter_file_runs_the_node_as_its_options_do(tmp_path: Path) -> None:
    # Options and parameters are two ways to one run: a perturbed world of a given set, on
    # MuJoCo, in the open, 0.4 s, writing its summary and exiting when done.
    by_flags = tmp_path / 'flags.json'
    done = _run_sim(tmp_path, '--engine', 'mujoco', '--scene', 'open', '--duration', '0.4',
                    '--world', '1000', '--perturb-set', 'model', '--markers-hz', '0',
                    '--summary', str(by_flags), '--exit-when-done')
    assert done.returncode == 0, done.stderr
    params = _params()
    by_file = tmp_path / 'file.json'
    params['sim_node']['ros__parameters'].update(
        engine='mujoco', scene='open', duration_s=0.4, world=1000, perturb_set='model',
        markers_hz=0.0, summary=str(by_file), exit_when_done=True)
    custom = tmp_path / 'params.yaml'
    custom.write_text(yaml.safe_dump(params), encoding='utf-8')
    done = _run_sim(tmp_path, '--ros-args', '--params-file', str(custom))
    assert done.returncode == 0, done.stderr
    recorded = _summary(by_file)
    assert recorded == _summary(by_flags)
    assert (recorded['engine'], recorded['scene'], recorded['periods']) == ('mujoco', 'open', 10)
    assert recorded['world']['noise_seed'] == 1000  # a perturbed world, drawn from 'model'
    assert 'no markers' in done.stderr
    # Without the file's world the trial is another one: the parameters did change the run.
    nominal = tmp_path / 'nominal.json'
    done = _run_sim(tmp_path, '--engine', 'mujoco', '--scene', 'open', '--duration', '0.4',
                    '--summary', str(nominal), '--exit-when-done')
    assert done.returncode == 0, done.stderr
    assert 'world' not in _summary(nominal)


def test_the_launch_file_and_its_twin_start_the_same_pair() -> None:
    source = LAUNCH.read_text(encoding='utf-8')
    assert 'from snakebot_ros.ros.launching import LAUNCH_ARGUMENTS, PairLaunch, pair_lines' in (
        source)
    assert list(launching.LAUNCH_ARGUMENTS) == ['genome', 'engine', 'scene', 'mode', 'world',
                                                'params_file', 'exit_when_done']
    # Under ros2 launch a declared default counts as given: only 'mode' has one, so that the
    # parameter file's engine, scene, genome and world hold.
    assert {name: default for name, (default, _) in launching.LAUNCH_ARGUMENTS.items()
            if default} == {'mode': 'realtime'}
    sim, controller = launching.pair_lines(launching.PairLaunch.from_arguments(
        {'genome': 'G.json', 'engine': 'ode', 'scene': 'open', 'mode': 'lockstep',
         'world': '12', 'params_file': ''}))
    assert (sim.executable, controller.executable) == ('sim_node', 'controller')
    assert dict(sim.parameters) == {'use_sim_time': False, 'mode': 'lockstep', 'engine': 'ode',
                                    'scene': 'open', 'genome': 'G.json', 'world': 12,
                                    'exit_when_done': True}
    assert dict(controller.parameters) == {'use_sim_time': True, 'genome': 'G.json'}
    assert controller.arguments == ('--genome', 'G.json')
    command = sim.command(Path('p.yaml'))
    assert command[1:] == ['-m', 'snakebot_ros.ros.sim_node', '--ros-args', '--params-file',
                           'p.yaml', '-p', 'use_sim_time:=false', '-p', 'mode:=lockstep',
                           '-p', 'engine:=ode', '-p', 'scene:=open', '-p', 'genome:=G.json',
                           '-p', 'world:=12', '-p', 'exit_when_done:=true']
    # Real time: the controller on the wall clock; nothing given, nothing overridden.
    sim, controller = launching.pair_lines(launching.PairLaunch.from_arguments({}))
    assert dict(sim.parameters) == {'use_sim_time': False, 'mode': 'realtime'}
    assert dict(controller.parameters) == {'use_sim_time': False}
    for bad, message in (({'mode': 'fast'}, 'mode: expected'), ({'world': 'x'}, 'world:'),
                         ({'genome_file': 'G'}, "unknown launch argument 'genome_file'")):
        with pytest.raises(ValueError, match=message):
            launching.PairLaunch.from_arguments(bad)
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
    assert len(module.generate_launch_description().entities) == len(
        launching.LAUNCH_ARGUMENTS) + 1


def test_the_twin_runs_the_pair_in_lockstep_to_the_fitness_of_evaluate(tmp_path: Path) -> None:
    params = _params()
    summary = tmp_path / 'summary.json'
    # The engine comes from the file, the genome and the file by paths from where the user is.
    params['sim_node']['ros__parameters'].update(duration_s=0.4, summary=str(summary),
                                                 exit_when_done=True, engine='mujoco')
    (tmp_path / 'params.yaml').write_text(yaml.safe_dump(params), encoding='utf-8')
    (tmp_path / 'g.json').write_text(SIDEWINDER.read_text(encoding='utf-8'), encoding='utf-8')
    env = ros_env(launching.private_domain_id(), tmp_path)
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.ros.launching', 'genome:=g.json',
         'mode:=lockstep', 'params_file:=params.yaml'],
        env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    # The scene is the one the genome records (the open plane).
    offline = run_trial(load_genome(SIDEWINDER),
                        TrialConfig(periods=10, scene='open',
                                    physics=PhysicsConfig(engine='mujoco')))
    recorded = _summary(summary)
    assert recorded['periods'] == 10 and recorded['engine'] == 'mujoco'
    assert recorded['scene'] == 'open'
    assert recorded['fitness'] == offline.summary()['fitness']
    # A wrong argument: one line, status 2, nothing started.
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.ros.launching', 'mode=lockstep'],
                          env=env, capture_output=True, text=True, timeout=60, cwd=REPO)
    assert done.returncode == 2 and done.stderr.count('\n') == 1, done.stderr
    assert 'expected NAME:=VALUE' in done.stderr


def test_the_twin_takes_files_from_the_user_s_directory(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / 'g.json').write_text('{}')
    (tmp_path / 'room.json').write_text('{}')
    monkeypatch.chdir(tmp_path)
    launch = launching._from_here(launching.PairLaunch.from_arguments(
        {'genome': 'g.json', 'scene': 'room.json', 'params_file': 'p.yaml'}))
    assert (launch.genome, launch.scene, launch.params_file) == (
        str(tmp_path / 'g.json'), str(tmp_path / 'room.json'), str(tmp_path / 'p.yaml'))
    # A shipped scene's name stays a name.
    assert launching._from_here(launching.PairLaunch(scene='open')).scene == 'open'


def test_a_node_s_log_is_what_its_own_process_wrote(tmp_path: Path) -> None:
    # Two processes of one name share a log file (appended); each one's log() is its own, so
    # a test waiting for a line never takes an earlier process's line for it.
    path = tmp_path / 'sim.log'
    for word in ('first', 'second'):
        node = launching.NodeProcess('x', [], dict(), path, command=[
            sys.executable, '-c', f'import sys; sys.stderr.write("{word} trial of\\n")'])
        assert node.wait(30) == 0
        assert node.log() == f'{word} trial of\n'
    assert path.read_text() == 'first trial of\nsecond trial of\n'


def test_a_relayed_node_s_log_is_kept_and_passed_on_whole(
        capfd: pytest.CaptureFixture[str]) -> None:
    # The twin relays the sim's stderr (to see its start line): every line reaches the screen,
    # the last one too, before wait() returns.
    node = launching.NodeProcess('x', [], {}, screen=True, relay=True, command=[
        sys.executable, '-c', 'import sys; sys.stderr.write("up: a trial of\\nsim_node: error: '
        'no\\n"); sys.exit(2)'])
    assert node.wait(30) == 2
    assert node.log() == 'up: a trial of\nsim_node: error: no\n'
    assert capfd.readouterr().err == node.log()
