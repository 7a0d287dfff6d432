"""Choosing a run's answer in worlds no selection has seen (``evolver --holdout V``).

In robust mode with fresh worlds every generation, a run's ``best.json`` is the genome whose
score, in one generation's few worlds, was the highest of the whole run: the highest of many
noisy estimates, which overstates that genome (the winner's curse) and can crown a gait that is
chaotic elsewhere. The remedy is the one of any model selection: the candidates (the best of
every generation, each distinct genome once) are scored again in ``V`` validation worlds drawn
from a perturbation set (``--holdout-set``; the run's own by default) with seeds that neither
evolution nor the end-of-run checks use, on the run's engines in turn, and the one with the
highest *holdout score* is the run's *selected* genome (``selected.json``). The holdout score
is the median over the worlds, and with ``robust_engines`` the lower of the engines' medians,
so that neither one chaotic world nor one engine decides.

The selected genome then gets the same checks as ``best.json`` (nominal world on both engines,
8 worlds of the default set on both), recorded in ``holdout.json`` beside every candidate's
scores: the test set stays untouched by the choice.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.executors import Executor, by_engine
from snakebot_ros.evolution.cache import exact_key
from snakebot_ros.evolution.stats import HOLDOUT_FILE, SELECTED_FILE, best_of_generation_file
from snakebot_ros.files import write_json
from snakebot_ros.sim.controllers.base import read_controller, save_controller
from snakebot_ros.perturb import DEFAULT_SET, load_perturbation_set, world_seeds
from snakebot_ros.sim.robust import ROBUST_SUCCESS_WORLDS, on_engines, perturbed_trials

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

HOLDOUT_SEED_BASE = 10 ** 12
"""Holdout world seeds are ``HOLDOUT_SEED_BASE + run seed * 1000 + i``: far above evolution's
``(seed * 1000 + generation) * 1000 + i`` and the checks' ``seed * 1000 + i``."""


def holdout_world_seeds(seed: int, count: int) -> list[int]:
    """Seeds of a run's ``count`` holdout worlds."""
    return [HOLDOUT_SEED_BASE + seed * 1000 + i for i in range(count)]


def candidates(directory: Path, generations: int, *,
               max_range_cm: float) -> list[ControllerSpec]:
    """The distinct controllers (genomes, or steered gaits) among the bests of generations
    ``0 .. generations - 1`` (``best_gen_XXX.json``), first appearance first; fitness and
    provenance as recorded."""
    found: dict[Any, ControllerSpec] = {}
    for generation in range(generations):
        genome = read_controller(directory / best_of_generation_file(generation),
                                 max_range_cm=max_range_cm)
        found.setdefault(exact_key(genome), genome)
    return list(found.values())


def holdout_score(fitness: Sequence[float], engines: Sequence[str]) -> tuple[float,
                                                                              dict[str, float]]:
    """The lowest of the engines' median fitness, and each engine's median."""
    medians = by_engine(fitness, engines, np.median)
    return min(medians.values()), medians


def score_on_worlds(executor: Executor, genomes: Sequence[ControllerSpec],
                    worlds: Sequence[TrialConfig]) -> tuple[list[list[float]], int]:
    """Every genome's fitness in every world (one batch on the executor), and how many of
    those trials could not be run at all (scored 0)."""
    k = len(worlds)
    flat = executor.map([genome for genome in genomes for _ in range(k)], list(worlds) *
                        len(genomes))
    return ([[o.fitness for o in flat[i * k:(i + 1) * k]] for i in range(len(genomes))],
            sum(o.failed for o in flat))


def transfer_checks(genome: ControllerSpec, trial: TrialConfig, seed: int, other: str,
                    executor: Executor) -> dict[str, Any]:
    """The checks every run's answer gets: the nominal world and the default set's
    :data:`ROBUST_SUCCESS_WORLDS` worlds of ``seed``, on ``trial``'s engine and on ``other``."""
    elsewhere = dataclasses.replace(trial, physics=dataclasses.replace(trial.physics,
                                                                       engine=other))
    seeds = world_seeds(seed, ROBUST_SUCCESS_WORLDS)
    perturbations = load_perturbation_set(DEFAULT_SET)
    worlds = [trial, elsewhere, *perturbed_trials(trial, perturbations, seeds),
              *perturbed_trials(elsewhere, perturbations, seeds)]
    scores, failed = score_on_worlds(executor, [genome], worlds)
    fitness = scores[0]
    n = len(seeds)
    return {'failed': failed, 'engine': trial.physics.engine, 'other_engine': other,
            'nominal': fitness[0],
            'other_nominal': fitness[1], 'perturbation_set': perturbations.name,
            'seeds': seeds, 'perturbed': fitness[2:2 + n],
            'perturbed_median': float(np.median(fitness[2:2 + n])),
            'other_perturbed': fitness[2 + n:],
            'other_perturbed_median': float(np.median(fitness[2 + n:]))}


def select_on_holdout(directory: Path, *, trial: TrialConfig, seed: int, generations: int,
                      perturbation_set: str, engines: Sequence[str], other: str,
                      worlds: int, executor: Executor, max_range_cm: float,
                      announce: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Score the run's candidates in ``worlds`` holdout worlds, write ``selected.json`` and
    ``holdout.json``, and return the record. A record made with the same candidates and worlds
    is returned as it is (the work is done once, also across ``--resume``), unless some of its
    trials could not be run: then it is made again. ``announce`` is told, in one line, what is
    about to be scored."""
    path = directory / HOLDOUT_FILE
    found = candidates(directory, generations, max_range_cm=max_range_cm)
    seeds = holdout_world_seeds(seed, worlds)
    engines = list(engines) or [trial.physics.engine]
    identity = {'seeds': seeds, 'perturbation_set': perturbation_set, 'engines': engines,
                'candidates': [int((g.provenance or {}).get('generation', -1)) for g in found]}
    try:
        record: dict[str, Any] = json.loads(path.read_text(encoding='utf-8'))
        if all(record.get(key) == value for key, value in identity.items()) and \
                record.get('failed', 0) == 0 and (directory / SELECTED_FILE).is_file():
            return record
    except (OSError, ValueError):
        pass
    trials = on_engines(perturbed_trials(trial, load_perturbation_set(perturbation_set), seeds),
                        engines)
    if announce is not None:
        announce(f'choosing the answer among {len(found)} generation bests in {worlds} holdout '
                 f'worlds ({len(found) * len(trials)} trials), then checking it '
                 f'({2 + 2 * ROBUST_SUCCESS_WORLDS} trials)')
    scores, failed = score_on_worlds(executor, found, trials)
    rows: list[dict[str, Any]] = []
    totals: list[float] = []
    for genome, fitness in zip(found, scores, strict=True):
        score, medians = holdout_score(fitness, [t.physics.engine for t in trials])
        totals.append(score)
        rows.append({'generation': int((genome.provenance or {}).get('generation', -1)),
                     'fitness': genome.fitness, 'holdout_score': score,
                     'medians': medians, 'holdout_fitness': fitness})
    chosen = int(np.argmax(totals))
    selected = found[chosen]
    save_controller(dataclasses.replace(selected, provenance={
        **dict(selected.provenance or {}), 'selected_on_holdout': {
            'worlds': worlds, 'holdout_score': rows[chosen]['holdout_score']}}),
        directory / SELECTED_FILE, max_range_cm=max_range_cm)
    checks = transfer_checks(selected, trial, seed, other, executor)
    record = {**identity, 'worlds': worlds,
              'rule': 'highest lowest-engine median fitness over the holdout worlds',
              'rows': rows, 'selected': chosen,
              'selected_generation': rows[chosen]['generation'],
              'failed': failed + checks['failed'], 'checks': checks}
    write_json(path, record)
    return record


__all__ = ['HOLDOUT_FILE', 'SELECTED_FILE', 'candidates', 'holdout_score',
           'holdout_world_seeds', 'select_on_holdout', 'transfer_checks']
