"""The paper's open readings as recorded options (SPEC 9): the unit of ``time``, what the
mutation ratio counts, what the selection ratio is, and incremental evolution. The defaults
keep the readings of SPEC 3 and 6."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.analysis.runs import load_run, replay_as_scored
from snakebot_ros.evolution.config import (EVOLUTION_TRIAL, PAPER, ConfigError, EvolutionConfig,
                                           OperatorConfig, resolve)
from snakebot_ros.evolution.executors import ProcessExecutor
from snakebot_ros.evolution.operators import (breed, genome_key, initial_population,
                                              mutate_per_node)
from snakebot_ros.evolution.run import (OPTION_NAMES, plan_experiment, run_evolution,
                                        trials_per_run)
from snakebot_ros.genome import GenomeError, genome_from_dict, load_genome
from snakebot_ros.gp.evaluate import GaitProgram
from snakebot_ros.gp.tree import parse
from snakebot_ros.sim.trial import run_trial

SMALL = EvolutionConfig(population=10, generations=3, runs=1, seed=3,
                        trial=dataclasses.replace(EVOLUTION_TRIAL, periods=25))


def tree(text: str, adf: bool = False) -> tuple[object, ...]:
    return parse(text, field='vertical' if adf else 'horizontal', allow_adf=adf)


def test_a_time_counted_in_steps_is_written_in_the_genome_file() -> None:
    base = {'format': 'snakebot-genome/1',
            'lrf': {'orientation_deg': 0.0, 'range_cm': 30.0, 'threshold_deg': 0.0},
            'horizontal': '(* 0.01 time)', 'vertical': '0.0'}
    genome = genome_from_dict({**base, 'controller': {'time_unit': 'step'}})
    assert genome.time_unit == 'step' and genome.max_rate_deg_s is None
    assert genome.to_dict()['controller'] == {'time_unit': 'step'}
    assert 'controller' not in genome_from_dict(base).to_dict()  # seconds: SPEC 3, unwritten
    with pytest.raises(GenomeError, match='controller.time_unit'):
        genome_from_dict({**base, 'controller': {'time_unit': 'minute'}})
    with pytest.raises(GenomeError, match='controller'):
        genome_from_dict({**base, 'controller': {}})


def test_the_time_terminal_counts_control_periods_in_step_genomes() -> None:
    seconds = GaitProgram(tree('(* 0.01 time)'), tree('0.0', True), periods=50)
    steps = GaitProgram(tree('(* 0.01 time)'), tree('0.0', True), periods=50,
                        time_unit='step')
    lrf = np.zeros(14)
    for k in (0, 7, 49):
        np.testing.assert_allclose(seconds.commands(k, lrf)[0], 0.01 * k * 0.04)
        np.testing.assert_allclose(steps.commands(k, lrf)[0], 0.01 * k)
        # The precomputed table and the interpreter agree (the ROS controller uses the latter).
        np.testing.assert_array_equal(steps.commands(k, lrf)[0],
                                      steps.commands_at(k * 0.04, lrf)[0])
    with pytest.raises(ValueError, match='time_unit'):
        GaitProgram(tree('time'), tree('0.0', True), time_unit='hour')


def test_a_run_in_steps_stamps_every_genome_and_replays(tmp_path: Path) -> None:
    config = dataclasses.replace(SMALL, time_unit='step', generations=2)
    with ProcessExecutor(1) as executor:
        state = run_evolution(config, 0, tmp_path, executor)
    assert all(genome.time_unit == 'step' for genome in state.population)
    best = load_genome(tmp_path / 'best.json')
    data = json.loads((tmp_path / 'best.json').read_text())
    assert data['controller']['time_unit'] == 'step'
    assert run_trial(best, config.trial).fitness == best.fitness
    # The same trees read in seconds move otherwise.
    in_seconds = dataclasses.replace(best, time_unit='second')
    if any(node == 'time' for node in best.horizontal + best.vertical):
        assert run_trial(in_seconds, config.trial).fitness != best.fitness


def test_mutation_per_node_hits_each_node_at_the_rate() -> None:
    genomes = initial_population(np.random.default_rng(0), dataclasses.replace(PAPER,
                                                                                population=60))
    ops = dataclasses.replace(OperatorConfig(), mutation_rate=0.05, mutation_per='node')
    rng = np.random.default_rng(1)
    changed, nodes = 0, 0
    for genome in genomes:
        child = mutate_per_node(genome, rng, ops, PAPER.max_range_cm)
        changed += genome_key(child) != genome_key(genome)
        nodes += genome.size
    # An offspring of n nodes is mutated with probability 1 - 0.95^(n + 3): far more often
    # than one mutation per 20 offspring when trees are large.
    expected = sum(1 - 0.95 ** (g.size + 3) for g in genomes)
    assert abs(changed - expected) < 4 * np.sqrt(expected)
    assert changed > 0.05 * len(genomes) * 3
    none = dataclasses.replace(ops, mutation_rate=0.0)
    assert all(genome_key(mutate_per_node(g, rng, none, PAPER.max_range_cm)) == genome_key(g)
               for g in genomes)


def ranked_population(size: int = 50) -> tuple[list, list[float]]:  # type: ignore[type-arg]
    genomes = initial_population(np.random.default_rng(2), dataclasses.replace(PAPER,
                                                                                population=size))
    fitness = [float(i) for i in range(size)]  # genome i has fitness i
    return [dataclasses.replace(g, fitness=f) for g, f in zip(genomes, fitness,
                                                               strict=True)], fitness


def test_a_mating_pool_breeds_from_the_best_share_only() -> None:
    population, fitness = ranked_population()
    ops = dataclasses.replace(OperatorConfig(), selection='mating_pool', crossover_fraction=0.0,
                              mutation_rate=0.0)
    config = dataclasses.replace(PAPER, population=50, operators=ops)
    offspring = breed(population, fitness, np.random.default_rng(0), config)[config.elite:]
    pool = {genome_key(g) for g in population[-5:]}  # the best 10 %
    assert {genome_key(g) for g in offspring} <= pool
    assert len({genome_key(g) for g in offspring}) >= 3  # not one winner always


def test_a_generation_gap_replaces_only_the_worst_share(tmp_path: Path) -> None:
    population, fitness = ranked_population()
    ops = dataclasses.replace(OperatorConfig(), selection='generation_gap')
    config = dataclasses.replace(PAPER, population=50, operators=ops)
    next_generation = breed(population, fitness, np.random.default_rng(0), config)
    assert len(next_generation) == 50
    survivors = next_generation[:45]
    assert sorted(g.fitness for g in survivors) == fitness[5:]  # the best 90 % kept, scored
    assert all(g.fitness is None for g in next_generation[45:])
    # A run then simulates only the new 10 % of every generation.
    run = dataclasses.replace(SMALL, population=20, operators=ops)
    with ProcessExecutor(1) as executor:
        state = run_evolution(run, 0, tmp_path, executor)
    assert state.rows[0].evaluations == 20
    assert all(row.evaluations <= 2 for row in state.rows[1:])
    assert trials_per_run(run) == 20 + 2 * 2


def test_incremental_evolution_scores_an_open_stage_then_the_corridor(tmp_path: Path) -> None:
    config = dataclasses.replace(SMALL, generations=4, open_stage=2)
    with ProcessExecutor(2) as executor:
        state = run_evolution(config, 0, tmp_path, executor, stop_after=2)
        open_best = load_genome(tmp_path / 'best_gen_001.json')
        last_open = state.population
        state = run_evolution(config, 0, tmp_path, executor)
    open_trial = dataclasses.replace(config.trial, scene='open')
    assert run_trial(open_best, open_trial).fitness == open_best.fitness
    # The analysis replays each generation where the run scored it.
    run = load_run(tmp_path)
    assert replay_as_scored(run, open_best, 1) == open_best.fitness
    # Generation 2 is generation 1's population, every genome scored anew in the corridor.
    assert state.rows[2].evaluations == len({genome_key(g) for g in last_open})
    best = load_genome(tmp_path / 'best.json')
    assert best.provenance is not None and best.provenance['generation'] >= 2
    assert run_trial(best, config.trial).fitness == best.fitness
    assert replay_as_scored(run, best, best.provenance['generation']) == best.fitness
    assert trials_per_run(config) == 10 + 3 * 6 + 4


def test_readings_are_recorded_options_refused_when_wrong(tmp_path: Path) -> None:
    options = dict.fromkeys(OPTION_NAMES)
    options.update(preset='quick', time_unit='step', mutation_per='node',
                   selection='generation_gap', open_stage=3)
    experiment = plan_experiment(tmp_path / 'new', options, resume=False)
    config = experiment.config
    assert config.time_unit == 'step' and config.open_stage == 3
    assert config.operators.mutation_per == 'node'
    assert config.operators.selection == 'generation_gap'
    assert experiment.record()['options']['selection'] == 'generation_gap'
    # The paper preset keeps SPEC 3 and 6.
    assert (PAPER.time_unit, PAPER.open_stage, PAPER.operators.mutation_per,
            PAPER.operators.selection) == ('second', 0, 'offspring', 'copy')
    for changes, flag in (({'time_unit': 'minute'}, '--time-unit'),
                          ({'mutation_per': 'tree'}, '--mutation-per'),
                          ({'selection': 'roulette'}, '--selection'),
                          ({'open_stage': 40}, '--open-stage')):
        with pytest.raises(ConfigError, match=flag):
            resolve('paper', **changes)  # type: ignore[arg-type]
