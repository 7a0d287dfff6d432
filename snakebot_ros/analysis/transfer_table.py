"""How the bests of evolver or baseline runs transfer: one Markdown row per run
(``analyze --transfer-table``).

For every run folder (an evolver experiment's ``run_*`` or a baseline's ``seed_*``) the best
genome (``best.json``) is scored once more in the nominal world of the engine and scene it was
made in, and set beside the checks the run already wrote: its median over the 8 perturbed
worlds of the default set (``robust.json``) and its score on the other engine (the nominal
world; ``other_engine.json``, or the baseline's ``robust.json``), and its median on the other
engine over the same 8 perturbed worlds (``robust.json``'s ``other_engine_perturbed``, or
simulated here for runs made before it was recorded), each also as a share of the nominal
score. A gait that transfers keeps at least 80 % of it over perturbed worlds and on the other
engine (the transfer goal); the count is given with the other engine's nominal score and with
its median. With ``selected``, each evolver run's answer chosen on holdout worlds
(``evolver --holdout``: ``selected.json``, its checks in ``holdout.json``) instead of
``best.json``; the selection column is then its holdout score.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.analysis.runs import AnalysisInputError
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.evolution.stats import (BEST_FILE, EXPERIMENT_FILE, HOLDOUT_FILE,
                                          OTHER_ENGINE_FILE, ROBUST_FILE, RUN_CONFIG_FILE,
                                          SELECTED_FILE)
from snakebot_ros.files import read_json_object
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.controllers.base import read_controller
from snakebot_ros.sim.robust import perturbed_world
from snakebot_ros.sim.trial import run_trial, scored_by

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

GOAL = 0.8
"""Share of the nominal fitness a transferring gait keeps."""


def _field(record: dict[str, Any], path: Path, *keys: str) -> Any:
    """``record[keys[0]][keys[1]]...``, or an error naming the file and the field."""
    value: Any = record
    for depth, key in enumerate(keys):
        if not isinstance(value, dict) or key not in value:
            raise AnalysisInputError(f'{path}: no field {".".join(keys[:depth + 1])}')
        value = value[key]
    return value


def selected_checks(run: Path) -> dict[str, Any] | None:
    """The checks of the run's holdout choice, or None if it has none."""
    path = run / HOLDOUT_FILE
    record = read_json_object(path)
    if record is None or not (run / SELECTED_FILE).is_file():
        return None
    selected = _field(record, path, 'selected')
    rows = _field(record, path, 'rows')
    if not isinstance(selected, int) or not isinstance(rows, list) or \
            not 0 <= selected < len(rows) or not isinstance(rows[selected], dict):
        raise AnalysisInputError(f'{path}: selected must index rows, got {selected!r}')
    other_engine = _field(record, path, 'checks', 'other_engine')
    return {'genome': SELECTED_FILE, 'median': _field(record, path, 'checks',
                                                        'perturbed_median'),
            'engine': _field(record, path, 'checks', 'engine'),
            'seeds': _field(record, path, 'checks', 'seeds'),
            'other': _field(record, path, 'checks', 'other_nominal'),
            'other_engine': other_engine,
            'seen': other_engine in _field(record, path, 'engines'),
            'other_median': _field(record, path, 'checks', 'other_perturbed_median'),
            'selection': _field(rows[selected], path, 'holdout_score')}


def checks(run: Path) -> dict[str, Any] | None:
    """The run's own checks (perturbed median, other engine), or None if it has none yet."""
    path = run / ROBUST_FILE
    robust = read_json_object(path)
    if robust is None or not (run / BEST_FILE).is_file():
        return None
    if 'perturbed' in robust:  # a baseline seed: both checks in robust.json
        options = (read_json_object(run.parent / 'baseline.json') or {}).get('options', {})
        other_engine = _field(robust, path, 'other_engine', 'engine')
        return {'median': _field(robust, path, 'perturbed', 'median'),
                'engine': _field(robust, path, 'perturbed', 'engine'),
                'seeds': _field(robust, path, 'perturbed', 'seeds'),
                'other': _field(robust, path, 'other_engine', 'fitness'),
                'other_engine': other_engine,
                'seen': other_engine in options.get('robust_engines', []),
                'other_median': None}
    other_path = run / OTHER_ENGINE_FILE
    other = read_json_object(other_path)
    if other is None:
        return None
    # Runs made before other_engine.json said so: the experiment's options tell.
    options = (read_json_object(run.parent / EXPERIMENT_FILE) or {}).get('options', {})
    engine = _field(other, other_path, 'engine')
    seen = other.get('scored_in_evolution', engine in options.get('robust_engines', []))
    perturbed = robust.get('other_engine_perturbed') or {}
    return {'median': _field(robust, path, 'median'), 'engine': _field(robust, path, 'engine'),
            'seeds': _field(robust, path, 'seeds'),
            'other': _field(other, other_path, 'fitness'), 'other_engine': engine,
            'seen': bool(seen),
            'other_median': perturbed.get('median') if isinstance(perturbed, dict) else None}


def median_elsewhere(genome: ControllerSpec, trial: TrialConfig, seeds: list[int]) -> float:
    """The genome's median over the default set's worlds of ``seeds`` in ``trial``."""
    perturbations = load_perturbation_set()
    return float(np.median([run_trial(genome, perturbed_world(trial, perturbations, seed),
                                      full_trace=False).fitness for seed in seeds]))


def scene_of(run: Path) -> str:
    """The scene the run's trials were in (its config, or the baseline's record)."""
    path = run / RUN_CONFIG_FILE
    config = read_json_object(path)
    if config is not None:
        return str(_field(config, path, 'config', 'trial', 'scene'))
    record = read_json_object(run.parent / 'baseline.json') or {}
    return str(record.get('options', {}).get('scene', 'corridor'))


def row(run: Path, selected: bool = False) -> tuple[str, bool, bool] | None:
    """The table row of one run (its holdout choice if ``selected``) and whether it meets the
    goals with the other engine's nominal score and with its median (None: not finished)."""
    found = selected_checks(run) if selected else checks(run)
    if found is None:
        return None
    genome = read_controller(run / found.get('genome', BEST_FILE))
    # Scored by the reading the genome records, as the run scored it.
    trial = scored_by(TrialConfig(scene=scene_of(run),
                                  physics=PhysicsConfig(engine=found['engine'])), genome)
    nominal = run_trial(genome, trial, full_trace=False).fitness
    other_median = found['other_median']
    if other_median is None:
        other_median = median_elsewhere(genome, dataclasses.replace(
            trial, physics=PhysicsConfig(engine=found['other_engine'])), found['seeds'])
    shares = [value / nominal if nominal > 0 else 0.0
              for value in (found['median'], found['other'], other_median)]
    mark = ' *' if found['seen'] else ''
    selection = found.get('selection', genome.fitness)
    text = (f'| {run.parent.name}/{run.name} | {float(selection or 0.0):.1f} | '
            f'{nominal:.1f} | {found["median"]:.1f} ({shares[0]:.0%}) | '
            f'{found["other"]:.1f} ({shares[1]:.0%}) | '
            f'{other_median:.1f} ({shares[2]:.0%}){mark} |')
    return (text, shares[0] >= GOAL and shares[1] >= GOAL,
            shares[0] >= GOAL and shares[2] >= GOAL)


def run_dirs(folder: Path) -> list[Path]:
    """The run folders of an evolver experiment (``run_*``) or a baseline (``seed_*``)."""
    return sorted(p for p in folder.glob('*') if p.is_dir()
                  and p.name.startswith(('run_', 'seed_')))


def table_lines(folders: list[Path], selected: bool = False) -> list[str]:
    """The table of every finished run of ``folders`` and the counts of those meeting the
    goals; a folder without a finished run (with ``selected``, without a holdout choice) is
    an :class:`AnalysisInputError` naming it."""
    rows: list[tuple[str, bool, bool]] = []
    for folder in folders:
        if not folder.is_dir():
            raise AnalysisInputError(f'{folder}: no such directory')
        found = [r for r in (row(run, selected) for run in run_dirs(folder)) if r is not None]
        if not found:
            what = 'run with a holdout choice' if selected else 'finished run'
            raise AnalysisInputError(f'{folder} holds no {what}')
        rows += found
    heading = 'holdout score' if selected else 'selection fitness'
    lines = [f'| run | {heading} | nominal | perturbed median (share) | '
             'other engine, nominal (share) | other engine, perturbed median (share) |',
             '| --- | --- | --- | --- | --- | --- |', *(text for text, _, _ in rows), '',
             f'{sum(ok for _, ok, _ in rows)} of {len(rows)} keep at least {GOAL:.0%} of their '
             'nominal fitness both over perturbed worlds and on the other engine (nominal); '
             f"{sum(ok for _, _, ok in rows)} with the other engine's perturbed median."]
    if any(text.endswith('* |') for text, _, _ in rows):
        lines.append('* the other engine scored this gait in perturbed worlds during evolution '
                     '(--robust-engines): its nominal world is unseen, the engine is not.')
    return lines
