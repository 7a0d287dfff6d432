"""The run's fitness cache: two genomes share a key exactly when they make the same trial.

A genome that cannot sense is keyed by its command table, so its sensor alleles and the text
of its trees do not enter; a sensing genome is keyed by its exact identity. Each case is
checked against real trials: genomes that share a key score the same, bit for bit.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.evolution.cache import FitnessCache, behaviour_key
from snakebot_ros.evolution.config import PAPER
from snakebot_ros.evolution.operators import initial_population
from snakebot_ros.evolution.run import generation_rng
from snakebot_ros.genome import Genome, LrfGenes
from snakebot_ros.gp.tree import parse
from snakebot_ros.sim.trial import run_trial

TRIAL = TrialConfig(periods=60, physics=PhysicsConfig(engine='mujoco'))
WAVE_H = '(* 0.5 (cos (+ (* 3.5 time) (* 0.5 segment_id))))'
WAVE_V = '(* 0.9 (sin (+ (* 3.5 time) (* 0.5 segment_id))))'


def genome(horizontal: str = WAVE_H, vertical: str = WAVE_V, *, orientation: float = 51.0,
           range_cm: float = 45.0, threshold: float = 31.0) -> Genome:
    return Genome(lrf=LrfGenes(orientation, range_cm, threshold),
                  horizontal=parse(horizontal, field='horizontal', allow_adf=False),
                  vertical=parse(vertical, field='vertical', allow_adf=True))


def fitness(of: Genome) -> float:
    return run_trial(of, TRIAL, full_trace=False).fitness


def test_a_blind_genome_is_its_command_table_whatever_its_sensor_alleles() -> None:
    one = genome()
    other = genome(orientation=-120.0, range_cm=9.0, threshold=-40.0)
    assert behaviour_key(one, TRIAL) == behaviour_key(other, TRIAL)
    assert fitness(one) == fitness(other)


def test_a_blind_genome_is_its_command_table_whatever_its_trees_text() -> None:
    # x * 1, x + 0 and x itself are the same floats in every period.
    one = genome()
    other = genome(horizontal=f'(+ 0 (* 1 {WAVE_H}))', vertical=f'(* {WAVE_V} 1)')
    assert behaviour_key(one, TRIAL) == behaviour_key(other, TRIAL)
    assert fitness(one) == fitness(other)


def test_a_different_command_or_rate_limit_is_another_trial() -> None:
    one = genome()
    assert behaviour_key(genome(horizontal=WAVE_H.replace('0.5', '0.51', 1)), TRIAL) != \
        behaviour_key(one, TRIAL)
    limited = dataclasses.replace(one, max_rate_deg_s=60.0)
    assert behaviour_key(limited, TRIAL) != behaviour_key(one, TRIAL)
    assert fitness(limited) != fitness(one)
    stepped = dataclasses.replace(one, time_unit='step')
    assert behaviour_key(stepped, TRIAL) != behaviour_key(one, TRIAL)


def test_a_sensing_genome_is_keyed_by_its_alleles_and_trees() -> None:
    sensing = '(* lrf (* 0.5 (cos (+ (* 3.5 time) (* 0.5 segment_id)))))'
    one = genome(horizontal=sensing)
    assert behaviour_key(genome(horizontal=sensing), TRIAL) == behaviour_key(one, TRIAL)
    for other in (genome(horizontal=sensing, threshold=-10.0),
                  genome(horizontal=sensing, orientation=-90.0),
                  genome(horizontal=f'(* 1 {sensing})')):
        assert behaviour_key(other, TRIAL) != behaviour_key(one, TRIAL)
    # Through adf, the vertical tree senses too.
    through_adf = genome(horizontal=sensing, vertical='(* 0.9 adf)')
    assert behaviour_key(through_adf, TRIAL)[0] == 'exact'


def test_keys_belong_to_one_trial_configuration() -> None:
    one = genome()
    longer = dataclasses.replace(TRIAL, periods=61)
    assert behaviour_key(one, longer) != behaviour_key(one, TRIAL)
    cache = FitnessCache()
    cache.table(TRIAL)[behaviour_key(one, TRIAL)] = 1.0
    assert cache.table(longer) == {} and len(cache) == 1


def test_the_keys_of_a_generation_0_split_it_into_blind_and_sensing_genomes() -> None:
    # Not every genome of Table 1's generation 0 is blind, nor every one sensing: both keys
    # are in use, and each key is worked out once per genome identity.
    config = dataclasses.replace(PAPER, population=40)
    population = initial_population(generation_rng(3, 0), config)
    cache = FitnessCache()
    keys = cache.keys(population, TRIAL)
    kinds = {key[0] for key in keys}
    assert kinds == {'table', 'exact'}
    assert cache.keys(population, TRIAL) == keys
    blind = [g for g, key in zip(population, keys, strict=True) if key[0] == 'table']
    moved = dataclasses.replace(blind[0], lrf=LrfGenes(0.0, 5.0, 0.0))
    assert cache.keys([moved], TRIAL)[0] == keys[population.index(blind[0])]


@pytest.mark.parametrize('seed', [1, 2])
def test_genomes_that_share_a_key_score_alike(seed: int) -> None:
    # Random blind genomes with their alleles redrawn: the same trial, bit for bit.
    config = dataclasses.replace(PAPER, population=30)
    population = initial_population(generation_rng(seed, 0), config)
    rng = np.random.default_rng(seed)
    blind = [g for g in population if behaviour_key(g, TRIAL)[0] == 'table'][:3]
    assert blind
    for one in blind:
        other = dataclasses.replace(one, lrf=LrfGenes(float(rng.uniform(-180, 180)),
                                                      float(rng.uniform(5, 60)),
                                                      float(rng.uniform(-55, 55))))
        assert behaviour_key(other, TRIAL) == behaviour_key(one, TRIAL)
        assert fitness(other) == fitness(one)
