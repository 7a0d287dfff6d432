#!/usr/bin/env python3
"""Does a run's best bot use its sensors? Its trial with and without them, in its own worlds.

For each finished run folder (one with ``robust.json``), the best genome is simulated in each
of the perturbed worlds its ``robust.json`` names, once as it is and once with the ``lrf``
terminal held at 0 (``evaluate --world W [--ablate-lrf]``), on the run's engine. A bot uses
its sensors when it loses fitness without them; it follows a wall without touching it when,
besides, it makes no wall contact (SPEC 6's "contactless wall following", the paper's third
strategy; ``verdict`` uses the analysis's thresholds over the worlds' median, without its chaos
floor: the worlds' spread stands for it). Writes ``ablation_<engine>.json``
into each run folder and, with ``--table DIR``, one row per run to ``DIR/ablation.md`` and
``DIR/ablation.json``.

    .venv/bin/python scripts/ablation.py results/evolution/improved/run_* \\
        --table results/evolution/improved
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.analysis.runs import load_run, trial_config
from snakebot_ros.analysis.strategies import CONTACTLESS_MAX_EVENTS, uses_sensors
from snakebot_ros.files import read_json_object, script_command, write_json, write_report
from snakebot_ros.genome import load_genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial

PROG = 'ablation'


def world_pair(job: tuple[str, int]) -> dict[str, Any]:
    """One world of one run: the best genome intact and with ``lrf`` held at 0."""
    directory, seed = Path(job[0]), job[1]
    robust = read_json_object(directory / 'robust.json') or {}
    config = trial_config(load_run(directory))
    config = replace(config, physics=replace(config.physics, engine=robust['engine']))
    config = replace(config, world=load_perturbation_set(robust['perturbation_set']).draw(
        seed, config.robot))
    genome = load_genome(directory / 'best.json')
    intact = run_trial(genome, config)
    blind = run_trial(genome, config, ablate_lrf=True)
    assert intact.trace is not None
    summary = intact.summary()
    return {'world': seed, 'fitness': round(intact.fitness, 6),
            'fitness_lrf_held_at_0': round(blind.fitness, 6),
            'wall_contacts': summary['wall_contacts'],
            'wall_contacts_by_side': summary['wall_contacts_by_side'],
            'wall_contacts_lrf_held_at_0': blind.summary()['wall_contacts'],
            'sensors_fired': int(intact.trace.fired.any(axis=0).sum()),
            'sensors': int(intact.trace.fired.shape[1])}


VERDICTS = ('contactless sensor user', 'sensor user', 'sensors change it, no gain', 'blind')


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
            f'| `{r["run"]}` | {"yes" if r["uses_lrf"] else "no"} | {len(worlds)} '
            f'| {np.median([w["sensors_fired"] for w in worlds]):g} of {worlds[0]["sensors"]} '
            f'| {np.median([w["fitness"] for w in worlds]):.1f} '
            f'| {np.median([w["fitness_lrf_held_at_0"] for w in worlds]):.1f} '
            f'| {changed} | {np.median(loss):.1f} ({min(loss):.1f} to {max(loss):.1f}) '
            f'| {np.median([w["wall_contacts"] for w in worlds]):g} '
            f'| {r["verdict"]} |')
    counts = {v: sum(r['verdict'] == v for r in records) for v in VERDICTS}
    lines += ['', f'{len(records)} run(s): ' + ', '.join(f'{n} {v}' for v, n in counts.items())
              + '.', '', f'Made by `{command}`. Each run is scored in the worlds of its '
              '`robust.json` on its engine; "sensors fire" counts the segments whose sensor '
              'fired at least once; a wall contact is a period in which a side wall is touched '
              'after not being touched.']
    return lines


def main(argv: list[str] | None = None) -> int:
    """Ablate the sensors of each finished run's best."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n')[0])
    parser.add_argument('runs', type=Path, nargs='+', metavar='RUN_DIR')
    parser.add_argument('--table', type=Path, default=None, metavar='DIR',
                        help='also write one row per run to DIR/ablation.md and .json')
    parser.add_argument('--workers', type=int, default=1)
    args = parser.parse_args(argv)
    args.runs = list(dict.fromkeys(args.runs))  # a folder named twice is ablated once
    finished = [d for d in args.runs if (d / 'robust.json').is_file()]
    for directory in args.runs:
        robust = read_json_object(directory / 'robust.json')
        if robust is None:
            if (directory / 'generations.csv').is_file():
                print(f'{PROG}: {directory}: not finished (no robust.json), left out',
                      file=sys.stderr)
                continue
            print(f'{PROG}: error: {directory}: not a run folder', file=sys.stderr)
            return 2
        if not {'seeds', 'engine', 'perturbation_set'} <= set(robust) or \
                not (directory / 'best.json').is_file():
            print(f'{PROG}: error: {directory}: robust.json without seeds, engine and '
                  'perturbation_set, or no best.json', file=sys.stderr)
            return 2
    if args.workers < 1 or not finished:
        print(f'{PROG}: error: ' + ('--workers must be at least 1' if args.workers < 1 else
                                    'no finished run folder given'), file=sys.stderr)
        return 2
    jobs = [(str(d), int(seed)) for d in finished
            for seed in (read_json_object(d / 'robust.json') or {})['seeds']]
    with ProcessPoolExecutor(args.workers) as pool:
        done = list(pool.map(world_pair, jobs))
    command = script_command(PROG, argv)
    records = []
    for directory in finished:
        robust = read_json_object(directory / 'robust.json') or {}
        genome = load_genome(directory / 'best.json')
        worlds = [w for (d, _), w in zip(jobs, done, strict=True) if d == str(directory)]
        record = {'command': command, 'run': str(directory), 'engine': robust['engine'],
                  'perturbation_set': robust['perturbation_set'],
                  'uses_lrf': bool(uses(genome.horizontal, 'lrf') or uses(genome.vertical, 'lrf')),
                  'verdict': verdict(worlds), 'worlds': worlds}
        write_json(directory / f'ablation_{robust["engine"]}.json', record)
        records.append(record)
    lines = table_lines(records, command)
    if args.table is not None:
        args.table.mkdir(parents=True, exist_ok=True)
        write_report(args.table, 'ablation.md', lines, 'ablation.json',
                     {'command': command, 'runs': records})
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
