"""Robust evolution: every genome scored in fresh perturbed worlds each generation, still a pure
function of the configuration and seed (worker count, resume)."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from snakebot_ros.evolution.config import EVOLUTION_TRIAL, EvolutionConfig
from snakebot_ros.evolution.executors import ROBUST_STATISTICS, ProcessExecutor
from snakebot_ros.evolution.operators import genome_key
from snakebot_ros.evolution.run import (NoProgress, RunState, _robust_outcomes,
                                        generation_world_seeds, on_engines,
                                        rescore_in_other_engines, run_evolution)
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial

CONFIG = EvolutionConfig(population=6, generations=3, runs=1, seed=2, robust_worlds=2,
                         trial=dataclasses.replace(EVOLUTION_TRIAL, periods=25))


def _run(workers: int, directory: Path,
         stop_after: int | None = None) -> tuple[list[list[str]], list[object], RunState]:
    with ProcessExecutor(workers) as executor:
        state = run_evolution(CONFIG, 0, directory, executor, stop_after=stop_after)
    rows = [line.split(',')[:6] for line in
            (directory / 'generations.csv').read_text().splitlines()]
    return rows, [(genome_key(g), g.fitness) for g in state.population], state


def test_robust_runs_are_worker_invariant_and_resume_exactly(tmp_path: Path) -> None:
    one = _run(1, tmp_path / 'one')
    two = _run(2, tmp_path / 'two')
    assert one[:2] == two[:2]
    _run(2, tmp_path / 'resumed', stop_after=1)
    resumed = _run(1, tmp_path / 'resumed')
    assert resumed[:2] == one[:2]
    # The record says where the run went on, and with which code.
    record = json.loads((tmp_path / 'resumed' / 'config.json').read_text())
    assert record['resumed'] == [{'generation': 1, 'code': record['code']}]
    assert 'resumed' not in json.loads((tmp_path / 'one' / 'config.json').read_text())


def test_robust_fitness_is_the_mean_over_the_generations_worlds(tmp_path: Path) -> None:
    _, _, state = _run(2, tmp_path / 'run')
    perturbations = load_perturbation_set()
    genome = state.population[0]
    worlds = generation_world_seeds(CONFIG.seed, state.generation, 2)
    assert len(set(worlds)) == 2
    scores = [run_trial(genome, dataclasses.replace(
        CONFIG.trial, world=perturbations.draw(seed, CONFIG.trial.robot))).fitness
        for seed in worlds]
    assert genome.fitness == float(np.mean(scores))
    # Fresh worlds each generation: generation 1 and 2 draw different worlds.
    assert generation_world_seeds(CONFIG.seed, 1, 2) != generation_world_seeds(CONFIG.seed, 2, 2)


def test_a_fixed_set_of_worlds_keeps_the_elite_s_score(tmp_path: Path) -> None:
    fixed = dataclasses.replace(CONFIG, robust_fresh=False)
    with ProcessExecutor(2) as executor:
        state = run_evolution(fixed, 0, tmp_path, executor)
    best = [row.best for row in state.rows]
    assert best == sorted(best)  # the same worlds every generation: the elite keeps its score
    # Bred generations simulate only genomes not yet scored in those worlds.
    assert all(row.evaluations <= fixed.population - fixed.elite for row in state.rows[1:])


def test_robust_mode_across_engines_scores_each_world_on_its_engine(tmp_path: Path) -> None:
    both = dataclasses.replace(CONFIG, generations=1, robust_engines=('mujoco', 'pybullet'))
    with ProcessExecutor(2) as executor:
        state = run_evolution(both, 0, tmp_path, executor)
    perturbations = load_perturbation_set()
    genome = max(state.population, key=lambda g: float(g.fitness or 0.0))
    seeds = generation_world_seeds(CONFIG.seed, 0, 2)
    scores = [run_trial(genome, dataclasses.replace(
        CONFIG.trial, physics=dataclasses.replace(CONFIG.trial.physics, engine=engine),
        world=perturbations.draw(seed, CONFIG.trial.robot))).fitness
        for seed, engine in zip(seeds, ('mujoco', 'pybullet'), strict=True)]
    assert scores[0] != scores[1]  # two engines, two trajectories
    assert genome.fitness == float(np.mean(scores))
    # The other engine's check says that engine was not unseen.
    with ProcessExecutor(1) as executor:
        other = rescore_in_other_engines(tmp_path, state, both, executor)
    assert set(other['engines']) == {'pybullet', 'ode'}
    assert other['engines']['pybullet']['scored_in_evolution'] is True
    assert other['engines']['ode']['scored_in_evolution'] is False
    # The top-level score is the lower one: the engine the gait transfers worst to.
    assert other['fitness'] == min(e['fitness'] for e in other['engines'].values())
    # Scored by the worst world instead, the same genome gets the smaller of the two.
    worst = dataclasses.replace(both, robust_statistic='min')
    with ProcessExecutor(1) as executor:
        outcome = _robust_outcomes([genome], worst, worst.trial, CONFIG.seed, 0, executor,
                                   NoProgress())[0]
    assert outcome.fitness == min(scores)


def test_the_worst_engine_s_mean_lets_no_engine_carry_a_gait() -> None:
    worst = ROBUST_STATISTICS['engine_min']
    assert worst([100.0, 10.0, 80.0, 30.0], ['mujoco', 'pybullet'] * 2) == 20.0
    assert worst([100.0, 10.0], ['mujoco', 'mujoco']) == 55.0  # one engine: the mean
    assert ROBUST_STATISTICS['mean']([100.0, 10.0], ['mujoco', 'pybullet']) == 55.0


def test_on_engines_alternates_and_leaves_worlds_alone_without_engines() -> None:
    worlds = [CONFIG.trial] * 5
    assert on_engines(worlds, ()) == worlds
    engines = [w.physics.engine for w in on_engines(worlds, ('mujoco', 'pybullet'))]
    assert engines == ['mujoco', 'pybullet', 'mujoco', 'pybullet', 'mujoco']


def test_the_time_estimate_counts_every_world_and_the_re_scored_elite() -> None:
    from snakebot_ros.evolution.run import trials_per_run
    plain = dataclasses.replace(CONFIG, robust_worlds=0)
    assert trials_per_run(plain) == 6 + 2 * (6 - plain.elite)
    assert trials_per_run(CONFIG) == 3 * 6 * 2  # fresh worlds: all 6 scored in 2 worlds each
    fixed = dataclasses.replace(CONFIG, robust_fresh=False)
    assert trials_per_run(fixed) == (6 + 2 * (6 - fixed.elite)) * 2
    assert trials_per_run(CONFIG, 0) == 0 and trials_per_run(CONFIG, 1) == 12
