#!/usr/bin/env python3
"""The results table of an evolution experiment, from its run folders: one Markdown row per
run with its seed, how it ended, its best fitness and the best genome's re-scoring on the other
engine and over perturbed worlds (``other_engine.json``, ``robust.json``), then the counts the
paper reports (reached 150) next to the robust ones. Runs still under way show how far they got.

    .venv/bin/python scripts/experiment_table.py results/evolution/paper
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from snakebot_ros.files import read_json_object

REACHED = 150.0


_json = read_json_object


def run_row(directory: Path) -> tuple[str, dict[str, Any]]:
    """The table row of one run folder and the facts the totals need."""
    checkpoint = _json(directory / 'checkpoint.json') or {}
    config = _json(directory / 'config.json') or {}
    other = _json(directory / 'other_engine.json')
    robust = _json(directory / 'robust.json')
    seed = checkpoint.get('seed', config.get('seed', '?'))
    generations = int(checkpoint.get('generation', -1)) + 1
    stop = checkpoint.get('stop') or ''
    ended = f'{generations} ({stop})' if stop else f'{generations} so far'
    best = checkpoint.get('best') or {}
    fitness = best.get('fitness') if isinstance(best, dict) else None
    done = bool(stop) and other is not None and robust is not None
    other_text = '-' if other is None else (
        f'{other["fitness"]:.2f}' + (' (blew up)' if other.get('blew_up') else '')
        + (' *' if other.get('scored_in_evolution') else ''))
    robust_text = '-' if robust is None else f'{robust["median"]:.2f} / {robust["p10"]:.2f}'
    robust_success = (done and robust is not None and other is not None
                      and robust['median'] >= REACHED and other['fitness'] >= REACHED)
    row = (f'| {directory.name.removeprefix("run_")} | {seed} | {ended} | '
           f'{"-" if fitness is None else f"{fitness:.2f}"} | {other_text} | {robust_text} |')
    return row, {'done': bool(stop), 'reached': fitness is not None and fitness >= REACHED,
                 'robust_success': robust_success,
                 'seen': bool(other and other.get('scored_in_evolution'))}


def table(experiment: Path) -> str:
    """The Markdown table and totals of every ``run_*`` folder of ``experiment``."""
    runs = sorted(p for p in experiment.glob('run_*') if p.is_dir())
    if not runs:
        raise SystemExit(f'experiment_table: error: {experiment} holds no run_* folder')
    rows, facts = zip(*(run_row(run) for run in runs), strict=True)
    done = [f for f in facts if f['done']]
    lines = ['| run | seed | generations | best (evolved engine) | other engine | '
             'perturbed median / p10 |', '| --- | --- | --- | --- | --- | --- |', *rows, '',
             f'{len(done)} run(s) finished; {sum(f["reached"] for f in done)} reached 150 '
             f'(single trial); {sum(f["robust_success"] for f in done)} robust success(es) '
             '(perturbed median and other engine both at least 150).']
    if any(f['seen'] for f in facts):
        lines.append('* the other engine scored this gait in perturbed worlds during evolution '
                     '(--robust-engines): its nominal world is unseen, the engine is not.')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('experiment', type=Path)
    args = parser.parse_args(argv)
    if not args.experiment.is_dir():
        print(f'experiment_table: error: {args.experiment}: no such directory', file=sys.stderr)
        return 2
    print(table(args.experiment), end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())
