"""How the bests of evolver or baseline runs transfer: one Markdown row per run.

For every run folder (an evolver experiment's ``run_*`` or a baseline's ``seed_*``) the best
genome (``best.json``) is scored once more in the nominal world of the engine and scene it was
made in, and set beside the checks the run already wrote: its median over the 8 perturbed
worlds of the default set (``robust.json``) and its score on the other engine (the nominal world;
``other_engine.json``, or the baseline's ``robust.json``), and its median on the other engine
over the same 8 perturbed worlds (``robust.json``'s ``other_engine_perturbed``, or simulated here
for runs made before it was recorded), each also as a share of the nominal score. A gait that
transfers keeps at least 80 % of it over perturbed worlds and on the other engine (the
transfer goal); the count is given with the other engine's nominal score and with its median.

    .venv/bin/python scripts/transfer_table.py results/robust_mode/open_both [more dirs ...]

With ``--selected``, each evolver run's answer chosen on holdout worlds (``evolver --holdout``:
``selected.json``, its checks in ``holdout.json``) instead of ``best.json``; the selection column
is then its holdout score.

Prints the table and the counts of runs meeting the 80 % goals. Exit status 2 if a folder holds
no finished run.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from snakebot_ros.files import read_json_object

import numpy as np

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial

GOAL = 0.8
"""Share of the nominal fitness a transferring gait keeps."""


_json = read_json_object


def selected_checks(run: Path) -> dict[str, Any] | None:
    """The checks of the run's holdout choice, or None if it has none."""
    record = _json(run / 'holdout.json')
    if record is None or not (run / 'selected.json').is_file():
        return None
    found = record['checks']
    return {'genome': 'selected.json', 'median': found['perturbed_median'],
            'engine': found['engine'], 'seeds': found['seeds'],
            'other': found['other_nominal'], 'other_engine': found['other_engine'],
            'seen': found['other_engine'] in record['engines'],
            'other_median': found['other_perturbed_median'],
            'selection': record['rows'][record['selected']]['holdout_score']}


def checks(run: Path) -> dict[str, Any] | None:
    """The run's own checks (perturbed median, other engine), or None if it has none yet."""
    robust = _json(run / 'robust.json')
    if robust is None or not (run / 'best.json').is_file():
        return None
    if 'perturbed' in robust:  # a baseline seed: both checks in robust.json
        options = (_json(run.parent / 'baseline.json') or {}).get('options', {})
        other_engine = robust['other_engine']['engine']
        return {'median': robust['perturbed']['median'],
                'engine': robust['perturbed']['engine'], 'seeds': robust['perturbed']['seeds'],
                'other': robust['other_engine']['fitness'], 'other_engine': other_engine,
                'seen': other_engine in options.get('robust_engines', []),
                'other_median': None}
    other = _json(run / 'other_engine.json')
    if other is None:
        return None
    # Runs made before other_engine.json said so: the experiment's options tell.
    options = (_json(run.parent / 'experiment.json') or {}).get('options', {})
    seen = other.get('scored_in_evolution',
                     other['engine'] in options.get('robust_engines', []))
    return {'median': robust['median'], 'engine': robust['engine'], 'seeds': robust['seeds'],
            'other': other['fitness'], 'other_engine': other['engine'], 'seen': bool(seen),
            'other_median': robust.get('other_engine_perturbed', {}).get('median')}


def median_elsewhere(genome: Genome, trial: TrialConfig, seeds: list[int]) -> float:
    """The genome's median over the default set's worlds of ``seeds`` in ``trial``."""
    perturbations = load_perturbation_set()
    return float(np.median([run_trial(genome, dataclasses.replace(
        trial, world=perturbations.draw(seed, trial.robot)), full_trace=False).fitness
        for seed in seeds]))


def scene_of(run: Path) -> str:
    """The scene the run's trials were in (its config, or the baseline's record)."""
    config = _json(run / 'config.json')
    if config is not None:
        return str(config['config']['trial']['scene'])
    record = _json(run.parent / 'baseline.json') or {}
    return str(record.get('options', {}).get('scene', 'corridor'))


def row(run: Path, selected: bool = False) -> tuple[str, bool, bool] | None:
    """The table row of one run (its holdout choice if ``selected``) and whether it meets the
    goals with the other engine's nominal score and with its median (None: not finished)."""
    found = selected_checks(run) if selected else checks(run)
    if found is None:
        return None
    genome = load_genome(run / found.get('genome', 'best.json'))
    trial = TrialConfig(scene=scene_of(run), physics=PhysicsConfig(engine=found['engine']))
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('folders', type=Path, nargs='+',
                        help='evolver experiment or baseline output folders')
    parser.add_argument('--selected', action='store_true',
                        help="each run's answer chosen on holdout worlds (selected.json, "
                             'evolver --holdout) instead of best.json')
    args = parser.parse_args(argv)
    rows: list[tuple[str, bool, bool]] = []
    for folder in args.folders:
        runs = sorted(p for p in folder.glob('*') if p.is_dir()
                      and p.name.startswith(('run_', 'seed_')))
        found = [r for r in (row(run, args.selected) for run in runs) if r is not None]
        if not found:
            what = 'run with a holdout choice' if args.selected else 'finished run'
            print(f'transfer_table: error: {folder} holds no {what}', file=sys.stderr)
            return 2
        rows += found
    selection = 'holdout score' if args.selected else 'selection fitness'
    print(f'| run | {selection} | nominal | perturbed median (share) | '
          'other engine, nominal (share) | other engine, perturbed median (share) |')
    print('| --- | --- | --- | --- | --- | --- |')
    for text, _, _ in rows:
        print(text)
    print(f'\n{sum(ok for _, ok, _ in rows)} of {len(rows)} keep at least {GOAL:.0%} of their '
          'nominal fitness both over perturbed worlds and on the other engine (nominal); '
          f"{sum(ok for _, _, ok in rows)} with the other engine's perturbed median.")
    if any(text.endswith('* |') for text, _, _ in rows):
        print('* the other engine scored this gait in perturbed worlds during evolution '
              '(--robust-engines): its nominal world is unseen, the engine is not.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
