"""A steered gait (SPEC 10) through ROS: ``sim_node`` mounts its range finders and publishes
the IMU of its segment, ``controller`` builds each period's observation from the joint states,
the raw readings and the IMU and steps the same controller as the offline trial, so a lockstep
pair over real DDS is ``evaluate`` of the same file to the last digit (in a perturbed world with
an imperfect IMU too); in real time the trial runs and ends with a fitness; a bad file is one
line naming the field, exit status 2.

Short trials on MuJoCo, in the corridor, where the estimator sees the walls from the start.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.controllers import read_controller
from snakebot_ros.sim.trial import run_trial
from tests.conftest import REPO
from tests.ros_support import RosGraph, assert_same_trial, graph_fixtures, lockstep_trial

STEERED = REPO / 'results' / 'wall_estimator' / 'steered.json'
DATA = json.loads(STEERED.read_text())
HELD = {**DATA, 'lrf': {**DATA['lrf'], 'sampling': 'held', 'threshold_deg': 5.0},
        'imu': {'segment': 4}}
"""The same gait reading its sensors as SPEC 2 holds them, on another segment's IMU."""
PERIODS = 50
MUJOCO = TrialConfig(periods=PERIODS, physics=PhysicsConfig(engine='mujoco'))


graph, _clean = graph_fixtures('steered')


def _run(*args: str, env: dict[str, str] | None = None,
         timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    """``python ARGS`` in the checkout."""
    return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          timeout=timeout_s, cwd=REPO, env=env)


def _steers(data: dict[str, Any]) -> None:
    """The test means something only if the estimator moves the gait within the trial."""
    spec = read_controller(data)
    seeing = run_trial(spec, MUJOCO).trace
    blind = run_trial(spec, MUJOCO, ablate_lrf=True).trace
    assert seeing is not None and blind is not None
    assert np.abs(seeing.commands - blind.commands).max() > 0.01


def test_lockstep_is_evaluate_of_the_steered_file_to_the_last_digit(
        graph: RosGraph, tmp_path: Path) -> None:
    _steers(DATA)
    summary = lockstep_trial(graph, STEERED, tmp_path, PERIODS, engine='mujoco')
    reference = run_trial(read_controller(STEERED), MUJOCO)
    assert_same_trial(graph, summary, reference, PERIODS)
    assert 'steered controller' in graph.started[1].log()
    done = _run('-m', 'snakebot_ros.cli.evaluate', '--genome', str(STEERED), '--engine',
                'mujoco', '--duration', str(PERIODS * 0.04), '--json')
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['fitness'] == summary['fitness']


def test_held_sampling_on_another_imu_segment_is_the_offline_trial(
        graph: RosGraph, tmp_path: Path) -> None:
    # The sim publishes the IMU of the segment the file names: the controller refuses any
    # other segment's, so the trial runs only if the sim followed the file.
    _steers(HELD)
    path = tmp_path / 'held.json'
    path.write_text(json.dumps(HELD))
    summary = lockstep_trial(graph, path, tmp_path, PERIODS, engine='mujoco')
    reference = run_trial(read_controller(HELD), MUJOCO)
    assert reference.trace is not None
    assert 0 < reference.trace.fired.sum() < reference.trace.fired.size  # held, not every one
    every = run_trial(read_controller({**HELD, 'lrf': DATA['lrf']}), MUJOCO)
    assert every.fitness != reference.fitness
    assert_same_trial(graph, summary, reference, PERIODS)
    assert 'IMU on segment_04' in graph.started[0].log()


def test_a_world_with_an_imperfect_imu_through_ros_is_the_offline_trial_in_that_world(
        graph: RosGraph, tmp_path: Path) -> None:
    # World 3 of the imu set: attitude, rate and acceleration noise, biases and a yaw drift on
    # top of the default set's range-finder noise, dropouts and delay.
    world = load_perturbation_set('imu').draw(3)
    assert world.imu_attitude_noise_rad > 0.0 and world.imu_yaw_drift_rad_s != 0.0
    config = dataclasses.replace(MUJOCO, world=world)
    summary = lockstep_trial(graph, STEERED, tmp_path, PERIODS, engine='mujoco',
                             extra=('--world', '3', '--perturb-set', 'imu'))
    reference = run_trial(read_controller(STEERED), config)
    assert summary['fitness'] != run_trial(read_controller(STEERED), MUJOCO).fitness
    assert summary['world'] == reference.summary()['world']
    assert_same_trial(graph, summary, reference, PERIODS)


@pytest.mark.parametrize('module', ['snakebot_ros.ros.controller_node',
                                    'snakebot_ros.ros.sim_node'])
def test_a_bad_steered_file_is_one_line_naming_the_field(graph: RosGraph, tmp_path: Path,
                                                         module: str) -> None:
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps({**DATA, 'feedback': {'k_e': 30.0, 'k_psi': 0.0}}))
    done = _run('-m', module, '--genome', str(path), env=graph.env)
    assert done.returncode == 2
    prog = 'controller' if module.endswith('controller_node') else 'sim_node'
    assert done.stderr.strip().splitlines() == [
        f'{prog}: error: {path}: feedback.k_e: must be in [-10, 10] 1/(10 cm), got 30.0']
    # The option keeps its name, and says what it takes.
    helped = _run('-m', module, '--help', env=graph.env)
    assert 'a GP genome or a steered gait' in ' '.join(helped.stdout.split())


def test_the_real_time_script_runs_both_ways_and_ends_with_fitnesses(tmp_path: Path) -> None:
    out = tmp_path / 'steered.json'
    done = _run('scripts/ros_steered.py', '--engine', 'mujoco', '--duration', '1',
                '--out', str(out), timeout_s=300)
    assert done.returncode == 0, done.stderr
    record = json.loads(out.read_text())
    assert record['lockstep_is_offline'] is True
    assert record['lockstep']['fitness'] == record['offline']['fitness']
    realtime = record['realtime']
    assert realtime['periods'] == 25 and np.isfinite(realtime['fitness'])
    assert realtime['engine'] == 'mujoco' and realtime['latency_ms'] == 20.0
    assert record['command'].startswith('scripts/ros_steered.py --engine mujoco')


def test_the_committed_real_time_result_replays_its_offline_fitness() -> None:
    record = json.loads((REPO / 'results' / 'ros_steered' / 'steered.json').read_text())
    spec = read_controller(REPO / record['genome'])
    config = TrialConfig(physics=PhysicsConfig(engine=record['offline']['engine']))
    assert run_trial(spec, config).summary()['fitness'] == record['offline']['fitness']
    assert record['lockstep']['fitness'] == record['offline']['fitness']


def test_a_genome_with_wall_terminals_runs_through_the_nodes_as_offline(
        graph: RosGraph, tmp_path: Path) -> None:
    # The GP kind that reads the IMU (controller.walls) goes through the same seam: the
    # controller subscribes to /snakebot/imu for it, and lockstep is the offline trial.
    from snakebot_ros.genome import save_genome
    from tests.test_wall_terminals import walls_genome
    path = tmp_path / 'walls.json'
    save_genome(walls_genome(), path)
    summary = lockstep_trial(graph, path, tmp_path, PERIODS, engine='mujoco')
    reference = run_trial(read_controller(path), MUJOCO)
    assert_same_trial(graph, summary, reference, PERIODS)
