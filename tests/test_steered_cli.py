"""A steered gait (SPEC 10) through the command lines a genome goes through: ``evaluate`` runs
it with the same options and summary, refuses a bad field in one line, and its ``--ablate-lrf``
blinds the wall estimator; ``analyze --genome`` simulates and reports it, and ``analyze`` of
its bag replays it."""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from snakebot_ros.config import TrialConfig
from snakebot_ros.sim.controllers import read_controller
from snakebot_ros.sim.trial import run_trial
from tests.conftest import REPO

STEERED = REPO / 'results' / 'wall_estimator' / 'steered.json'
DATA = json.loads(STEERED.read_text())
PERIODS_2S = 50


def evaluate(*args: str, command: str = 'evaluate') -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', f'snakebot_ros.cli.{command}', *args],
                          capture_output=True, text=True, timeout=300, cwd=REPO)


def analyze(*args: str) -> subprocess.CompletedProcess[str]:
    return evaluate(*args, command='analyze')


def _json(done: subprocess.CompletedProcess[str]) -> dict[str, object]:
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert isinstance(summary, dict)
    return summary


def test_evaluate_json_is_run_trials_fitness_to_the_digit() -> None:
    summary = _json(evaluate('--genome', str(STEERED), '--duration', '2', '--json'))
    for key in ('fitness', 'distance_cm', 'reached_end', 'wall_contacts', 'fitness_path',
                'fitness_displacement'):
        assert key in summary
    assert summary['periods'] == PERIODS_2S and summary['engine'] == 'pybullet'
    result = run_trial(read_controller(STEERED), replace(TrialConfig(), periods=PERIODS_2S))
    assert summary['fitness'] == round(result.fitness, 6)
    assert summary['distance_cm'] == round(result.distance_cm, 4)


def test_ablate_lrf_changes_a_steered_trial() -> None:
    args = ('--genome', str(STEERED), '--duration', '2', '--json', '--engine', 'mujoco')
    seeing = _json(evaluate(*args))
    done = evaluate(*args, '--ablate-lrf')
    blind = _json(done)
    assert 'wall estimator sees no range reading' in done.stderr
    assert blind['distance_cm'] != seeing['distance_cm']


def test_readable_summary_in_the_open_on_another_engine() -> None:
    done = evaluate('--genome', str(STEERED), '--duration', '0.4', '--scene', 'open',
                    '--engine', 'mujoco')
    assert done.returncode == 0, done.stderr
    assert 'open (mujoco)' in done.stdout and 'cm/s' in done.stdout


def test_one_perturbed_world_and_perturbed_worlds() -> None:
    one = _json(evaluate('--genome', str(STEERED), '--duration', '0.4', '--json',
                         '--engine', 'mujoco', '--world', '3'))
    assert 'world' in one
    many = _json(evaluate('--genome', str(STEERED), '--duration', '0.4', '--json',
                          '--engine', 'mujoco', '--perturb', '2', '--workers', '1'))
    assert many['worlds'] == 2 and len(many['fitness']) == 2  # type: ignore[arg-type]


def test_record_writes_a_bag_that_reads_back_as_the_steered_gait(tmp_path: Path) -> None:
    from snakebot_ros.bags import read_trial_bag

    bag = tmp_path / 'bag'
    summary = _json(evaluate('--genome', str(STEERED), '--duration', '0.4', '--json',
                             '--engine', 'mujoco', '--record', str(bag)))
    recorded = read_trial_bag(bag)
    assert recorded.genome == read_controller(STEERED)
    assert round(recorded.result.fitness, 6) == summary['fitness']


@pytest.mark.parametrize('change,field', [
    ({'feedback': {'k_e': 'fast', 'k_psi': 0.0}}, 'feedback.k_e'),
    ({'lrf': {**DATA['lrf'], 'sampling': 'sometimes'}}, 'lrf.sampling'),
    ({'gait': {**DATA['gait'], 'omega': 1e9}}, 'gait.omega'),
    ({'levers': {'steer_harder': 1.0}}, 'levers.steer_harder'),
    ({'colour': 'green'}, 'colour'),
    ({'imu': {'segment': 40}}, 'imu.segment'),
])
def test_a_bad_field_is_one_line_naming_it(tmp_path: Path, change: dict[str, object],
                                           field: str) -> None:
    path = tmp_path / 'steered.json'
    path.write_text(json.dumps({**DATA, **change}))
    done = evaluate('--genome', str(path), '--duration', '0.1')
    assert done.returncode == 2
    assert 'Traceback' not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and str(path) in lines[0]


def test_analyze_genome_reports_a_steered_trial_and_its_blinded_one(tmp_path: Path) -> None:
    out = tmp_path / 'analysis'
    done = analyze('--genome', str(STEERED), '--duration', '1', '--engine', 'mujoco',
                   '--no-render', '--out', str(out))
    assert done.returncode == 0, done.stderr
    assert 'range finders blinded' in done.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['genome']['kind'] == 'steered'
    assert summary['genome']['feedback'] == DATA['feedback']
    trial = _json(evaluate('--genome', str(STEERED), '--duration', '1', '--engine', 'mujoco',
                           '--json'))
    blind = _json(evaluate('--genome', str(STEERED), '--duration', '1', '--engine', 'mujoco',
                           '--json', '--ablate-lrf'))
    assert summary['fitness'] == pytest.approx(trial['fitness'], abs=1e-6)
    assert summary['sensor_use']['ablated_fitness'] == pytest.approx(blind['fitness'], abs=1e-6)
    report = (out / 'report.md').read_text()
    assert '## Steered gait' in report and 'k_psi' in report


def test_analyze_replays_a_steered_bag_to_its_recording(tmp_path: Path) -> None:
    bag, out = tmp_path / 'bag', tmp_path / 'analysis'
    done = evaluate('--genome', str(STEERED), '--duration', '0.6', '--engine', 'mujoco',
                    '--record', str(bag))
    assert done.returncode == 0, done.stderr
    done = analyze(str(bag), '--no-render', '--out', str(out))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['replay_matches'] is True and summary['genome']['kind'] == 'steered'


def test_the_shipped_steered_controller_replays_to_its_recorded_fitness_where_it_records() -> None:
    # genomes/steered.json names its engine and scene; evaluate runs it there, unasked.
    path = REPO / 'genomes' / 'steered.json'
    recorded = json.loads(path.read_text())
    done = evaluate('--genome', str(path), '--json')
    assert done.returncode == 0, done.stderr
    summary = _json(done)
    assert (summary['engine'], summary['scene']) == (recorded['provenance']['engine'],
                                                      recorded['provenance']['scene'])
    assert summary['fitness'] == pytest.approx(recorded['fitness'], abs=1e-6)


def test_perturbed_worlds_blinded_are_the_blinded_trials_of_those_worlds() -> None:
    # evaluate --perturb N --ablate-lrf: the sensor-use rule of issue 33 over the same worlds.
    from snakebot_ros.config import PhysicsConfig
    from snakebot_ros.perturb import load_perturbation_set, world_seeds
    options = ('--genome', str(STEERED), '--duration', '1.2', '--json', '--engine', 'mujoco',
               '--perturb', '2', '--seed', '100', '--workers', '1')
    seeing, blinded = _json(evaluate(*options)), _json(evaluate(*options, '--ablate-lrf'))
    assert blinded['ablate_lrf'] is True and seeing['ablate_lrf'] is False
    gait = read_controller(STEERED)
    config = TrialConfig(periods=30, physics=PhysicsConfig(engine='mujoco'))
    worlds = load_perturbation_set('default')
    expected = [run_trial(gait, replace(config, world=worlds.draw(seed)), ablate_lrf=True,
                          full_trace=False).fitness for seed in world_seeds(100, 2)]
    assert blinded['fitness'] == pytest.approx(expected, abs=1e-6)
    assert blinded['fitness'] != seeing['fitness']
