"""A lockstep pair ends with its trial (``exit_when_done``, on by default in lockstep): the twin
of the launch file as a user runs it, in a subprocess, and the launch file's wiring, built with
stand-ins for ROS's ``launch`` (which PyPI does not carry)."""
from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.ros import launching
from snakebot_ros.sim.result import readings_text
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, REPO
from tests.ros_support import ros_env

SIDEWINDER = GENOMES / 'sidewinder.json'
LAUNCH = REPO / 'launch' / 'snakebot.launch.py'


def test_exit_when_done_is_a_launch_argument_on_by_default_in_lockstep() -> None:
    default, text = launching.LAUNCH_ARGUMENTS['exit_when_done']
    assert default == '' and 'lockstep' in text

    def sim_parameters(**values: str) -> dict[str, Any]:
        sim, _ = launching.pair_lines(launching.PairLaunch.from_arguments(values))
        return dict(sim.parameters)

    assert sim_parameters(mode='lockstep')['exit_when_done'] is True
    assert 'exit_when_done' not in sim_parameters(mode='realtime')  # the file's value holds
    assert sim_parameters(mode='lockstep', exit_when_done='false')['exit_when_done'] is False
    assert sim_parameters(mode='realtime', exit_when_done='True')['exit_when_done'] is True
    assert launching.PairLaunch.from_arguments({'mode': 'lockstep'}).ends_with_trial
    assert not launching.PairLaunch.from_arguments({}).ends_with_trial
    with pytest.raises(ValueError, match="exit_when_done: expected true or false .* 'maybe'"):
        launching.PairLaunch.from_arguments({'exit_when_done': 'maybe'})


def _run_group(argv: list[str], *, env: dict[str, str], cwd: Path,
               timeout_s: float) -> tuple[int | None, str, str]:
    """``argv`` in a session of its own; on ``timeout_s`` the whole group (the twin and its
    nodes) is stopped and the status is None."""
    process = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = process.communicate(timeout=timeout_s)
        return process.returncode, out, err
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGINT)
        try:
            out, err = process.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            out, err = process.communicate()
        return None, out, err


def test_the_twin_in_lockstep_ends_with_its_trial_and_prints_its_fitness(
        tmp_path: Path) -> None:
    # The shipped parameter file but a short trial: nothing asks the sim to exit but the
    # launch's own default for lockstep.
    params = yaml.safe_load((REPO / 'config' / 'snakebot.yaml').read_text(encoding='utf-8'))
    assert params['sim_node']['ros__parameters']['exit_when_done'] is False
    params['sim_node']['ros__parameters']['duration_s'] = 0.4
    (tmp_path / 'params.yaml').write_text(yaml.safe_dump(params), encoding='utf-8')
    env = ros_env(launching.private_domain_id(), tmp_path)
    status, out, err = _run_group(
        [sys.executable, '-m', 'snakebot_ros.ros.launching', f'genome:={SIDEWINDER}',
         'scene:=open', 'engine:=mujoco', 'mode:=lockstep', 'params_file:=params.yaml'],
        env=env, cwd=tmp_path, timeout_s=120)
    assert status == 0, (status, err)
    offline = run_trial(load_genome(SIDEWINDER), TrialConfig(
        periods=10, scene='open', physics=PhysicsConfig(engine='mujoco')))
    scored = readings_text(offline.fitness_reading, offline.fitness_displacement,
                           offline.fitness_path)
    assert f'trial over: fitness {scored}, distance {offline.distance_cm:.1f} cm in 0.40 s ' \
           '(nominal world); exiting (exit_when_done)' in err
    assert 'launching: the trial is over; controller ended with status 0' in err
    assert 'Traceback' not in err


def test_the_twin_starts_no_controller_when_the_sim_refuses_to_start(tmp_path: Path) -> None:
    env = ros_env(launching.private_domain_id(), tmp_path)
    status, out, err = _run_group(
        [sys.executable, '-m', 'snakebot_ros.ros.launching', f'genome:={SIDEWINDER}',
         'scene:=nowhere', 'engine:=mujoco', 'mode:=lockstep'],
        env=env, cwd=tmp_path, timeout_s=120)
    assert status == 2, (status, err)
    # The sim's one line is the last thing the user reads: no controller was started.
    assert err.strip().splitlines()[-1].startswith('sim_node: error: nowhere: unknown scene')
    assert '[controller]' not in err and 'Traceback' not in err


class _Recorded:
    """A stand-in for a launch action or substitution: it keeps what it was made with."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration(_Recorded):
    def perform(self, context: dict[str, str]) -> str:
        return context[self.args[0]]


def _stand_ins(monkeypatch: pytest.MonkeyPatch) -> None:
    """ROS's ``launch``, ``launch_ros`` and ``ament_index_python`` as recording stand-ins."""
    names = {'launch': ['LaunchContext', 'LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'LogInfo',
                                'OpaqueFunction', 'RegisterEventHandler'],
             'launch.event_handlers': ['OnProcessExit'], 'launch.events': ['Shutdown'],
             'launch.substitutions': [], 'launch_ros': [], 'launch_ros.actions': ['Node'],
             'ament_index_python': [], 'ament_index_python.packages': []}
    for module_name, classes in names.items():
        module = types.ModuleType(module_name)
        for name in classes:
            setattr(module, name, type(name, (_Recorded,), {}))
        monkeypatch.setitem(sys.modules, module_name, module)
    sys.modules['launch.substitutions'].LaunchConfiguration = _Configuration  # type: ignore
    sys.modules['ament_index_python.packages'].get_package_share_directory = (  # type: ignore
        lambda name: f'/share/{name}')


def test_the_launch_file_ends_the_launch_when_the_sim_ends_its_trial(
        monkeypatch: pytest.MonkeyPatch) -> None:
    _stand_ins(monkeypatch)
    spec = importlib.util.spec_from_file_location('snakebot_launch_stood_in', LAUNCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    described = module.generate_launch_description()
    declared = [entity.args[0] for entity in described.args[0][:-1]]
    assert declared == list(launching.LAUNCH_ARGUMENTS)
    values = {name: default for name, (default, _) in launching.LAUNCH_ARGUMENTS.items()}

    lockstep = module._nodes({**values, 'genome': 'G.json', 'mode': 'lockstep'})
    assert [type(action).__name__ for action in lockstep] == ['Node', 'Node',
                                                              'RegisterEventHandler']
    sim, _, handler = lockstep
    assert sim.kwargs['executable'] == 'sim_node'
    assert sim.kwargs['parameters'][1]['exit_when_done'] is True
    on_exit = handler.args[0]
    assert type(on_exit).__name__ == 'OnProcessExit' and on_exit.kwargs['target_action'] is sim
    actions = on_exit.kwargs['on_exit']
    assert [type(action).__name__ for action in actions] == ['LogInfo', 'EmitEvent']
    assert type(actions[1].kwargs['event']).__name__ == 'Shutdown'
    # Real time, or asked not to: the launch runs until stopped.
    assert [type(a).__name__ for a in module._nodes(values)] == ['Node', 'Node']
    kept = module._nodes({**values, 'mode': 'lockstep', 'exit_when_done': 'false'})
    assert len(kept) == 2 and kept[0].kwargs['parameters'][1]['exit_when_done'] is False
