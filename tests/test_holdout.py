"""Choosing a run's answer on holdout worlds (``evolver --holdout V``): the candidates, their
scores in real trials, the choice, the checks, and the once-only work."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.config import EVOLUTION_TRIAL, EvolutionConfig
from snakebot_ros.evolution.executors import ProcessExecutor, TrialOutcome
from snakebot_ros.evolution.holdout import (HOLDOUT_FILE, SELECTED_FILE, candidates,
                                            holdout_score, holdout_world_seeds,
                                            select_on_holdout)
from snakebot_ros.evolution.operators import genome_key
from snakebot_ros.evolution.run import generation_world_seeds, run_evolution
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import load_perturbation_set, world_seeds
from snakebot_ros.sim.trial import run_trial

CONFIG = EvolutionConfig(population=6, generations=3, runs=1, seed=4, robust_worlds=2,
                         robust_engines=('mujoco', 'pybullet'), perturbation_set='model',
                         trial=dataclasses.replace(EVOLUTION_TRIAL, periods=25))
WORLDS = 4


class Counting:
    """An executor of one worker process that counts the trials it runs."""

    def __init__(self, executor: ProcessExecutor) -> None:
        self.executor = executor
        self.trials = 0

    @property
    def workers(self) -> int:
        return self.executor.workers

    def map(self, genomes: Sequence[Genome], trial: TrialConfig | Sequence[TrialConfig],
            **kwargs: Any) -> list[TrialOutcome]:
        self.trials += len(genomes)
        return self.executor.map(genomes, trial, **kwargs)

    def close(self) -> None:
        self.executor.close()


def _select(directory: Path, generations: int, executor: Counting) -> dict[str, Any]:
    return select_on_holdout(
        directory, trial=CONFIG.trial, seed=CONFIG.seed, generations=generations,
        perturbation_set=CONFIG.perturbation_set, engines=CONFIG.robust_engines,
        other='pybullet', worlds=WORLDS, executor=executor, max_range_cm=CONFIG.max_range_cm)


@pytest.fixture(scope='module')
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    directory = tmp_path_factory.mktemp('holdout') / 'run_00'
    with ProcessExecutor(2) as executor:
        state = run_evolution(CONFIG, 0, directory, executor)
    return directory, len(state.rows)


def test_holdout_worlds_are_none_that_evolution_or_the_checks_use() -> None:
    for seed in (0, 4, 999):
        held = set(holdout_world_seeds(seed, 16))
        assert len(held) == 16
        used = set(world_seeds(seed, 8))
        for generation in range(200):
            used |= set(generation_world_seeds(seed, generation, 16))
        assert not held & used
    assert not set(holdout_world_seeds(0, 16)) & set(holdout_world_seeds(1, 16))


def test_the_holdout_score_is_the_worse_engine_s_median() -> None:
    score, medians = holdout_score([100.0, 10.0, 80.0, 30.0, 90.0, 50.0],
                                   ['mujoco', 'pybullet'] * 3)
    assert medians == {'mujoco': 90.0, 'pybullet': 30.0} and score == 30.0
    assert holdout_score([1.0, 9.0, 5.0], ['mujoco'] * 3)[0] == 5.0


def test_the_selected_genome_is_the_candidate_best_on_holdout_worlds(
        run: tuple[Path, int]) -> None:
    directory, generations = run
    with ProcessExecutor(1) as workers:
        executor = Counting(workers)
        record = _select(directory, generations, executor)
        again = Counting(workers)
        repeated = _select(directory, generations, again)
    found = candidates(directory, generations, max_range_cm=CONFIG.max_range_cm)
    assert 1 <= len(found) <= generations
    assert len({genome_key(g) for g in found}) == len(found)  # each distinct genome once
    rows = record['rows']
    assert isinstance(rows, list) and len(rows) == len(found)
    # Every holdout score comes from real trials in the holdout worlds, on alternating engines.
    perturbations = load_perturbation_set('model')
    seeds = holdout_world_seeds(CONFIG.seed, WORLDS)
    for genome, row in zip(found, rows, strict=True):
        fitness = [run_trial(genome, dataclasses.replace(
            CONFIG.trial, world=perturbations.draw(seed, CONFIG.trial.robot),
            physics=dataclasses.replace(CONFIG.trial.physics, engine=engine)),
            full_trace=False).fitness
            for seed, engine in zip(seeds, ['mujoco', 'pybullet'] * 2, strict=True)]
        assert row['holdout_fitness'] == fitness
        assert row['holdout_score'] == min(np.median(fitness[0::2]), np.median(fitness[1::2]))
    chosen = int(np.argmax([row['holdout_score'] for row in rows]))
    assert record['selected'] == chosen
    selected = load_genome(directory / SELECTED_FILE)
    assert genome_key(selected) == genome_key(found[chosen])
    assert selected.provenance is not None and 'selected_on_holdout' in selected.provenance
    # The checks are the selected genome's own trials, nominal on both engines.
    checks = record['checks']
    assert isinstance(checks, dict)
    assert checks['nominal'] == run_trial(selected, CONFIG.trial, full_trace=False).fitness
    assert checks['other_nominal'] == run_trial(selected, dataclasses.replace(
        CONFIG.trial, physics=dataclasses.replace(CONFIG.trial.physics, engine='pybullet')),
        full_trace=False).fitness
    assert len(checks['perturbed']) == len(checks['other_perturbed']) == 8
    assert executor.trials == len(found) * WORLDS + 2 + 16
    # Done once: asked again with the same worlds, nothing is simulated.
    assert repeated == record and again.trials == 0
    assert json.loads((directory / HOLDOUT_FILE).read_text()) == record


def test_holdout_on_resume_of_a_finished_experiment(tmp_path: Path) -> None:
    out = tmp_path / 'experiment'
    base = [sys.executable, '-m', 'snakebot_ros.cli.evolver', '--population', '6',
            '--generations', '2', '--trial-periods', '20', '--runs', '1', '--workers', '1',
            '--out', str(out)]
    assert subprocess.run(base, capture_output=True, text=True, timeout=120).returncode == 0
    assert not (out / 'run_00' / SELECTED_FILE).exists()
    before = (out / 'run_00' / 'best.json').read_bytes()
    result = subprocess.run([*base, '--resume', '--holdout', '3'], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'selected on 3 holdout worlds' in result.stdout
    assert (out / 'run_00' / 'best.json').read_bytes() == before  # the run is unchanged
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['holdout'][0]['genome'] == f'run_00/{SELECTED_FILE}'
    assert load_genome(out / 'run_00' / SELECTED_FILE).fitness is not None


class FailingFirst(Counting):
    """Like :class:`Counting`, with the first trial of every batch reported as not run."""

    def map(self, genomes: Sequence[Genome], trial: TrialConfig | Sequence[TrialConfig],
            **kwargs: Any) -> list[TrialOutcome]:
        outcomes = super().map(genomes, trial, **kwargs)
        return [TrialOutcome(0.0, failed=True, message='worker died'), *outcomes[1:]]


def test_a_holdout_with_trials_that_could_not_run_is_made_again(run: tuple[Path, int],
                                                                tmp_path: Path) -> None:
    source, generations = run
    directory = tmp_path / 'run'
    directory.mkdir()
    for generation in range(generations):
        name = f'best_gen_{generation:03d}.json'
        (directory / name).write_bytes((source / name).read_bytes())
    with ProcessExecutor(1) as workers:
        broken = _select(directory, generations, FailingFirst(workers))
        assert broken['failed'] == 2  # one in the candidates' batch, one in the checks'
        again = Counting(workers)
        record = _select(directory, generations, again)
    assert again.trials > 0 and record['failed'] == 0
    # The lost trial is run this time; the others are the same real trials as before.
    first, lost = record['rows'][0]['holdout_fitness'], broken['rows'][0]['holdout_fitness']
    assert lost[0] == 0.0 and first[1:] == lost[1:]
