"""``analyze --transfer-table``: each run's best, nominal, perturbed and on the other engine."""
from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial
from tests.analyze_support import analyze, refused
from tests.conftest import GENOMES

SIDEWINDER = GENOMES / 'sidewinder.json'


@pytest.fixture(scope='module')
def nominal() -> float:
    """The shipped sidewinder's fitness on the open plane on MuJoCo, the runs' own trial."""
    return run_trial(load_genome(SIDEWINDER), TrialConfig(scene='open', physics=PhysicsConfig(
        engine='mujoco')), full_trace=False).fitness


def _run(directory: Path, median_share: float, other_share: float, nominal: float,
         seen: bool, other_median_share: float | None) -> None:
    directory.mkdir(parents=True)
    shutil.copy(SIDEWINDER, directory / 'best.json')
    (directory / 'config.json').write_text(json.dumps({'config': {'trial': {'scene': 'open'}}}))
    robust = {'median': median_share * nominal, 'engine': 'mujoco', 'seeds': [7000, 7001]}
    if other_median_share is not None:
        robust['other_engine_perturbed'] = {'median': other_median_share * nominal}
    (directory / 'robust.json').write_text(json.dumps(robust))
    (directory / 'other_engine.json').write_text(json.dumps(
        {'fitness': other_share * nominal, 'engine': 'pybullet', 'scored_in_evolution': seen}))


def test_shares_of_the_nominal_score_and_the_goal_count(
        nominal: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = load_genome(SIDEWINDER)
    _run(tmp_path / 'exp' / 'run_00', 0.9, 0.85, nominal, seen=False, other_median_share=0.7)
    # A run made before robust.json held the other engine's median: simulated here.
    _run(tmp_path / 'exp' / 'run_01', 0.95, 0.5, nominal, seen=True, other_median_share=None)
    (tmp_path / 'exp' / 'run_02').mkdir()  # under way: no row
    code, out, err = analyze(['--transfer-table', str(tmp_path / 'exp')], capsys)
    assert code == 0, err
    selection = float(genome.fitness or 0.0)
    assert (f'| exp/run_00 | {selection:.1f} | {nominal:.1f} | {0.9 * nominal:.1f} (90%) | '
            f'{0.85 * nominal:.1f} (85%) | {0.7 * nominal:.1f} (70%) |') in out
    trial = TrialConfig(scene='open', physics=PhysicsConfig(engine='pybullet'))
    worlds = [load_perturbation_set().draw(seed, trial.robot) for seed in (7000, 7001)]
    median = float(np.median([run_trial(genome, dataclasses.replace(trial, world=world),
                                        full_trace=False).fitness for world in worlds]))
    assert f'(50%) | {median:.1f} ({median / nominal:.0%}) * |' in out
    assert 'the engine is not' in out
    assert '1 of 2 keep at least 80%' in out
    assert f"{int(median / nominal >= 0.8)} with the other engine's perturbed median" in out
    (tmp_path / 'empty').mkdir()
    refused(['--transfer-table', str(tmp_path / 'exp'), str(tmp_path / 'empty')], capsys,
            'empty', 'no finished run')
    refused(['--transfer-table', str(tmp_path / 'nosuch')], capsys, 'nosuch')


def test_the_holdout_choice_is_tabled_with_its_own_checks(
        nominal: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / 'exp' / 'run_00'
    _run(run, 0.2, 0.2, nominal, seen=False, other_median_share=0.2)  # best.json fails
    shutil.copy(SIDEWINDER, run / 'selected.json')
    (run / 'holdout.json').write_text(json.dumps({
        'engines': ['mujoco', 'pybullet'], 'selected': 1,
        'rows': [{'holdout_score': 10.0}, {'holdout_score': 77.0}],
        'checks': {'engine': 'mujoco', 'other_engine': 'pybullet', 'seeds': [7000],
                   'perturbed_median': 0.9 * nominal, 'other_nominal': 0.95 * nominal,
                   'other_perturbed_median': 0.85 * nominal}}))
    code, out, _ = analyze(['--transfer-table', str(tmp_path / 'exp'), '--selected'], capsys)
    assert code == 0 and '| run | holdout score |' in out
    assert (f'| exp/run_00 | 77.0 | {nominal:.1f} | {0.9 * nominal:.1f} (90%) | '
            f'{0.95 * nominal:.1f} (95%) | {0.85 * nominal:.1f} (85%) * |') in out
    assert '1 of 1 keep at least 80%' in out
    code, out, _ = analyze(['--transfer-table', str(tmp_path / 'exp')], capsys)
    assert code == 0 and '0 of 1 keep at least 80%' in out  # best.json fails the goal
    _run(tmp_path / 'plain' / 'run_00', 0.9, 0.9, nominal, seen=False, other_median_share=0.9)
    refused(['--transfer-table', str(tmp_path / 'plain'), '--selected'], capsys,
            'plain', 'holdout choice')
    refused(['--table', str(tmp_path / 'plain'), '--selected'], capsys,
            '--selected goes with --transfer-table')


def test_a_damaged_check_names_its_file_and_field(
        nominal: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / 'exp' / 'run_00'
    _run(run, 0.9, 0.9, nominal, seen=False, other_median_share=0.9)
    (run / 'other_engine.json').write_text(json.dumps({'engine': 'pybullet'}))
    refused(['--transfer-table', str(tmp_path / 'exp')], capsys, 'other_engine.json',
            'fitness')
