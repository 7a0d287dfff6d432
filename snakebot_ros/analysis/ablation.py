"""Does a run's best bot use its sensors? Its trial with and without them, in its own worlds
(``analyze --ablation``).

For each finished run folder (one with ``robust.json``), the best genome is simulated in each
of the perturbed worlds its ``robust.json`` names, once as it is and once with the ``lrf``
terminal held at 0 (``evaluate --world W [--ablate-lrf]``), on the run's engine. A bot uses
its sensors when it loses fitness without them; it follows a wall without touching it when,
besides, it makes no wall contact (SPEC 6's "contactless wall following", the paper's third
strategy; :func:`verdict` uses the analysis's thresholds over the worlds' median, without its
chaos floor: the worlds' spread stands for it). Each run's record goes to
``ablation_<engine>.json`` in its folder, a table of runs to ``ablation.md`` and
``ablation.json``.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.analysis.runs import AnalysisInputError, load_run, read_json, trial_config
from snakebot_ros.analysis.strategies import (CONTACTLESS_MAX_EVENTS, sensing_cell,
                                              sensing_fields, uses_sensors)
from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.stats import BEST_FILE, GENERATIONS_FILE, ROBUST_FILE, RUN_CONFIG_FILE
from snakebot_ros.files import write_json
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.physics.engine import engine_problem
from snakebot_ros.sim.robust import perturbed_world
from snakebot_ros.sim.trial import run_trial

TABLE_FILE = 'ablation.md'
JSON_FILE = 'ablation.json'
VERDICTS = ('contactless sensor user', 'sensor user', 'sensors change it, no gain', 'blind')
LOSS_SHARE = 1 / 3
"""The share of its median fitness over the worlds that a best must lose without its sensors to
count towards the goal of bots that rely on them (a relative measure, beside the verdict's
absolute one)."""


@dataclass(frozen=True)
class FinishedRun:
    """A finished run's best genome and the worlds its ``robust.json`` scored it in."""

    directory: Path
    genome: Genome
    engine: str
    perturbation_set: str
    worlds: tuple[tuple[int, TrialConfig], ...]
    """Each world's seed and the run's trial in it, on the engine of ``robust.json``."""

    @property
    def record_file(self) -> Path:
        """Where the run's record goes: ``ablation_<engine>.json`` in its folder."""
        return self.directory / f'ablation_{self.engine}.json'


def finished_run(directory: Path) -> FinishedRun:
    """Read what the ablation of a finished run folder needs, every file checked first: an
    :class:`AnalysisInputError` (or a genome or perturbation set error) names the one at fault."""
    path = directory / ROBUST_FILE
    robust = read_json(path)
    if not isinstance(robust, dict):
        raise AnalysisInputError(f'{path}: expected a JSON object')
    seeds, engine, name = (robust.get(key) for key in ('seeds', 'engine', 'perturbation_set'))
    if not isinstance(seeds, list) or not seeds or not all(
            isinstance(seed, int) and not isinstance(seed, bool) for seed in seeds):
        raise AnalysisInputError(f'{path}: seeds must be a list of integers, got {seeds!r}')
    if not isinstance(engine, str) or not isinstance(name, str):
        raise AnalysisInputError(f'{path}: robust.json without engine and perturbation_set')
    problem = engine_problem(engine)
    if problem:
        raise AnalysisInputError(f'{path}: engine: {problem}')
    if not (directory / BEST_FILE).is_file():
        raise AnalysisInputError(f'{directory}: no {BEST_FILE}')
    base = trial_config(load_run(directory))
    base = dataclasses.replace(base, physics=dataclasses.replace(base.physics, engine=engine))
    perturbations = load_perturbation_set(name)
    worlds = tuple((seed, perturbed_world(base, perturbations, seed)) for seed in seeds)
    return FinishedRun(directory=directory, genome=load_genome(directory / BEST_FILE),
                       engine=engine, perturbation_set=name, worlds=worlds)


def is_run_folder(directory: Path) -> bool:
    """Whether ``directory`` holds a run, finished or not."""
    return any((directory / name).is_file() for name in (GENERATIONS_FILE, RUN_CONFIG_FILE,
                                                          ROBUST_FILE))


def world_pair(genome: Genome, trial: TrialConfig, seed: int) -> dict[str, Any]:
    """One world of one run: the best genome intact and with ``lrf`` held at 0."""
    intact = run_trial(genome, trial)
    blind = run_trial(genome, trial, ablate_lrf=True)
    assert intact.trace is not None
    summary = intact.summary()
    return {'world': seed, 'fitness': round(intact.fitness, 6),
            'fitness_lrf_held_at_0': round(blind.fitness, 6),
            'wall_contacts': summary['wall_contacts'],
            'wall_contacts_by_side': summary['wall_contacts_by_side'],
            'wall_contacts_lrf_held_at_0': blind.summary()['wall_contacts'],
            'sensors_fired': int(intact.trace.fired.any(axis=0).sum()),
            'sensors': int(intact.trace.fired.shape[1])}


def verdict(worlds: Sequence[dict[str, Any]]) -> str:
    """The analysis's thresholds (``snakebot_ros.analysis.strategies``) over the worlds:
    ``blind`` if no world changes without the sensors; a ``sensor user`` if the median of the
    worlds' losses is at least ``SENSOR_USE_MIN_DROP`` (10 points), ``contactless`` if the
    median count of wall contacts is at most ``CONTACTLESS_MAX_EVENTS`` too; otherwise the
    sensors only move it about. The analysis's chaos floor (a 1e-9 change of mass in one world)
    is not measured: a median over perturbed worlds already discounts one world's luck."""
    loss = [w['fitness'] - w['fitness_lrf_held_at_0'] for w in worlds]
    if not any(loss):
        return 'blind'
    if not uses_sensors(float(np.median(loss))):
        return 'sensors change it, no gain'
    contacts = float(np.median([w['wall_contacts'] for w in worlds]))
    return 'contactless sensor user' if contacts <= CONTACTLESS_MAX_EVENTS else 'sensor user'


def ablate(runs: Sequence[FinishedRun], *, workers: int, command: str) -> list[dict[str, Any]]:
    """Every world of every run, intact and blind, on ``workers`` processes; each run's record
    written to its ``ablation_<engine>.json`` and returned, in the order of ``runs``."""
    jobs = [(run.genome, trial, seed) for run in runs for seed, trial in run.worlds]
    with ProcessPoolExecutor(workers) as pool:
        done = iter(list(pool.map(world_pair, *zip(*jobs, strict=True))))
    records = []
    for run in runs:
        worlds = [next(done) for _ in run.worlds]
        record = {'command': command, 'run': str(run.directory), 'engine': run.engine,
                  'perturbation_set': run.perturbation_set,
                  # A genome with the wall terminals senses through them too (ablated: 0).
                  **sensing_fields(run.genome),
                  'verdict': verdict(worlds), 'worlds': worlds}
        write_json(run.record_file, record)
        records.append(record)
    return records


def loses_a_third(worlds: Sequence[dict[str, Any]]) -> bool:
    """Whether a run's median fitness over its worlds falls by at least a third with ``lrf``
    held at 0 (a median of 0 or less has nothing to lose)."""
    intact = float(np.median([w['fitness'] for w in worlds]))
    blind = float(np.median([w['fitness_lrf_held_at_0'] for w in worlds]))
    return intact > 0 and blind <= intact * (1 - LOSS_SHARE)


def table_lines(records: Sequence[dict[str, Any]], command: str) -> list[str]:
    """One Markdown row per run."""
    lines = ['| run | trees use `lrf` | worlds | sensors fire (median of the worlds) | median '
             'fitness | median with `lrf` at 0 | worlds changed by the ablation | loss without '
             'the sensors: median (range) | wall contacts (median) | verdict |',
             '| --- ' * 10 + '|']
    for r in records:
        worlds = r['worlds']
        changed = sum(w['fitness'] != w['fitness_lrf_held_at_0'] for w in worlds)
        loss = [w['fitness'] - w['fitness_lrf_held_at_0'] for w in worlds]
        lines.append(
            f'| `{r["run"]}` | {sensing_cell(r)} | {len(worlds)} '
            f'| {np.median([w["sensors_fired"] for w in worlds]):g} of {worlds[0]["sensors"]} '
            f'| {np.median([w["fitness"] for w in worlds]):.1f} '
            f'| {np.median([w["fitness_lrf_held_at_0"] for w in worlds]):.1f} '
            f'| {changed} | {np.median(loss):.1f} ({min(loss):.1f} to {max(loss):.1f}) '
            f'| {np.median([w["wall_contacts"] for w in worlds]):g} '
            f'| {r["verdict"]} |')
    counts = {v: sum(r['verdict'] == v for r in records) for v in VERDICTS}
    losing = [r['run'].rstrip('/').split('/')[-1] for r in records if loses_a_third(r['worlds'])]
    lines += ['', f'{len(records)} run(s): ' + ', '.join(f'{n} {v}' for v, n in counts.items())
              + '.', '', f'{len(losing)} of {len(records)} lose at least a third of their median '
              'fitness over the worlds without their sensors (the median with `lrf` at 0 at most '
              'two thirds of the median)' + (f': {", ".join(losing)}.' if losing else '.'),
              '', f'Made by `{command}`. Each run is scored in the worlds of its '
              '`robust.json` on its engine; "sensors fire" counts the segments whose sensor '
              'fired at least once; a wall contact is a period in which a side wall is touched '
              'after not being touched.']
    return lines
