"""Reading the committed CMA-ES baselines (``results/baselines/*``), which the separate script
that preceded ``evolver --method cmaes`` wrote (``baseline.json`` with its options, one
``seed_<s>/`` folder per run), as the evolver's configuration that reproduces them."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from snakebot_ros.evolution.config import EvolutionConfig, resolve
from snakebot_ros.evolution.executors import ROBUST_STATISTICS
from snakebot_ros.evolution.run import generation_trials
from snakebot_ros.genome import load_genome
from snakebot_ros.sim.trial import run_trial

PERIOD_S = 0.04


def legacy_options(record: dict[str, Any]) -> dict[str, Any]:
    """A ``baseline.json`` record's options, with the defaults of options the script added
    later: records older than an option ran without it."""
    return {'max_rate_deg_s': 0.0, 'robust_worlds': 0, 'robust_set': 'default',
            'robust_engines': [], 'robust_statistic': 'mean', 'family': 'open', 'x0': None,
            **record['options']}


def legacy_config(record: dict[str, Any]) -> EvolutionConfig:
    """The CMA-ES configuration of the evolver that runs what a ``baseline.json`` recorded: its
    seeds (consecutive) as runs, its trial budget as the budget, its start point as ``x0``."""
    options = legacy_options(record)
    seeds = sorted(options['seeds'])
    assert seeds == list(range(seeds[0], seeds[0] + len(seeds))), seeds
    config = resolve(
        'quick', method='cmaes', runs=len(seeds), seed=seeds[0], scene=options['scene'],
        engine=options['engine'], trial_periods=round(options['duration_s'] / PERIOD_S),
        budget=options['trials'], population=options['popsize'], sigma0=options['sigma0'],
        max_rate=options['max_rate_deg_s'], robust_worlds=options['robust_worlds'],
        perturbation_set=options['robust_set'], robust_engines=options['robust_engines'],
        robust_statistic=options['robust_statistic'], family=options['family'])
    assert config.cmaes is not None
    x0 = options['x0']
    return dataclasses.replace(config, cmaes=dataclasses.replace(
        config.cmaes, x0=None if x0 is None else tuple(x0)))


def replay_baseline_best(best: Path) -> float:
    """A committed baseline run's ``best.json`` scored again as the evolver's CMA-ES scores a
    candidate of its generation (one nominal trial, or that generation's perturbed worlds and
    the robust statistic): its recorded fitness, for this code's physics."""
    config = legacy_config(json.loads((best.parent.parent / 'baseline.json').read_text(
        encoding='utf-8')))
    genome = load_genome(best)
    provenance = genome.provenance or {}
    trials = generation_trials(config, config.trial, int(provenance['seed']),
                               int(provenance['generation']))
    fitness = [run_trial(genome, trial, full_trace=False).fitness for trial in trials]
    return ROBUST_STATISTICS[config.robust_statistic](
        fitness, [trial.physics.engine for trial in trials])
