"""scripts/transfer_table.py: each run's best, nominal, perturbed and on the other engine."""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'transfer_table.py'


@pytest.fixture(scope='module')
def script() -> ModuleType:
    spec = importlib.util.spec_from_file_location('transfer_table', SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules['transfer_table'] = module
    spec.loader.exec_module(module)
    return module


def _run(directory: Path, median_share: float, other_share: float, nominal: float,
         seen: bool, other_median_share: float | None) -> None:
    directory.mkdir(parents=True)
    shutil.copy(ROOT / 'genomes' / 'sidewinder.json', directory / 'best.json')
    (directory / 'config.json').write_text(json.dumps({'config': {'trial': {'scene': 'open'}}}))
    robust = {'median': median_share * nominal, 'engine': 'mujoco', 'seeds': [7000, 7001]}
    if other_median_share is not None:
        robust['other_engine_perturbed'] = {'median': other_median_share * nominal}
    (directory / 'robust.json').write_text(json.dumps(robust))
    (directory / 'other_engine.json').write_text(json.dumps(
        {'fitness': other_share * nominal, 'engine': 'pybullet', 'scored_in_evolution': seen}))


def test_shares_of_the_nominal_score_and_the_goal_count(
        script: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = load_genome(ROOT / 'genomes' / 'sidewinder.json')
    nominal = run_trial(genome, TrialConfig(scene='open', physics=PhysicsConfig(
        engine='mujoco')), full_trace=False).fitness
    _run(tmp_path / 'exp' / 'run_00', 0.9, 0.85, nominal, seen=False, other_median_share=0.7)
    # A run made before robust.json held the other engine's median: simulated here.
    _run(tmp_path / 'exp' / 'run_01', 0.95, 0.5, nominal, seen=True, other_median_share=None)
    (tmp_path / 'exp' / 'run_02').mkdir()  # under way: no row
    assert script.main([str(tmp_path / 'exp')]) == 0
    out = capsys.readouterr().out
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
    assert script.main([str(tmp_path / 'empty')]) == 2


def test_the_holdout_choice_is_tabled_with_its_own_checks(
        script: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = load_genome(ROOT / 'genomes' / 'sidewinder.json')
    nominal = run_trial(genome, TrialConfig(scene='open', physics=PhysicsConfig(
        engine='mujoco')), full_trace=False).fitness
    run = tmp_path / 'exp' / 'run_00'
    _run(run, 0.2, 0.2, nominal, seen=False, other_median_share=0.2)  # best.json fails
    shutil.copy(ROOT / 'genomes' / 'sidewinder.json', run / 'selected.json')
    (run / 'holdout.json').write_text(json.dumps({
        'engines': ['mujoco', 'pybullet'], 'selected': 1,
        'rows': [{'holdout_score': 10.0}, {'holdout_score': 77.0}],
        'checks': {'engine': 'mujoco', 'other_engine': 'pybullet', 'seeds': [7000],
                   'perturbed_median': 0.9 * nominal, 'other_nominal': 0.95 * nominal,
                   'other_perturbed_median': 0.85 * nominal}}))
    assert script.main(['--selected', str(tmp_path / 'exp')]) == 0
    out = capsys.readouterr().out
    assert '| run | holdout score |' in out
    assert (f'| exp/run_00 | 77.0 | {nominal:.1f} | {0.9 * nominal:.1f} (90%) | '
            f'{0.95 * nominal:.1f} (95%) | {0.85 * nominal:.1f} (85%) * |') in out
    assert '1 of 1 keep at least 80%' in out
    assert script.main([str(tmp_path / 'exp')]) == 0  # best.json: the run fails the goal
    assert '0 of 1 keep at least 80%' in capsys.readouterr().out
    (tmp_path / 'plain' / 'run_00').parent.mkdir()
    _run(tmp_path / 'plain' / 'run_00', 0.9, 0.9, nominal, seen=False, other_median_share=0.9)
    assert script.main(['--selected', str(tmp_path / 'plain')]) == 2  # no holdout choice
