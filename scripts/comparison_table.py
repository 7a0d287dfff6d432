#!/usr/bin/env python3
"""The README's headline comparison, made from the committed results: the paper's count next
to the project's faithful preset (`paper`), its `improved` preset and the open-loop CMA-ES
baseline at each preset's budget (issue 10's "one table"). Per row: how many runs, how many
reached 150 in one trial (the paper's count), how many are robust successes (the perturbed
median over 8 worlds and the other engine both at 150 or more), the best run, and the spread
of the perturbed medians and of the other engine's scores over the finished runs.

    .venv/bin/python scripts/comparison_table.py                 # print it
    .venv/bin/python scripts/comparison_table.py --write README.md
    .venv/bin/python scripts/comparison_table.py --check README.md

``--write`` replaces the table between the README's ``<!-- comparison -->`` and
``<!-- /comparison -->`` lines; ``--check`` exits 1 if the README's table differs from the
results (a row whose experiment is still under way is only checked for being there: its
numbers change with every finished run).
"""
from __future__ import annotations

import argparse
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

from experiment_table import REACHED, TableError, run_row

from snakebot_ros.files import read_json_object

REPO = Path(__file__).resolve().parent.parent
BEGIN, END = '<!-- comparison -->', '<!-- /comparison -->'
HEADER = ('| row | command | runs | reached 150 in one trial | robust successes | '
          'best run: fitness (perturbed median, other engine) | perturbed medians: range '
          '(median) | other engine: range (median) |')
PAPER_ROW = ('| the paper (Table 1, its own simulator) | | 20 | 14 of 20 | not measured | | | |')


@dataclass(frozen=True)
class Row:
    label: str
    folder: str
    command: str
    kind: str
    """'evolution' (an evolver experiment) or 'baseline' (a cmaes_baseline.py folder)."""


ROWS = (
    Row("`paper` preset: Table 1's operators, population 200 × 40 generations, MuJoCo",
        'results/evolution/paper', '`evolver --preset paper --out results/evolution/paper`',
        'evolution'),
    Row('`improved` preset: mutation 0.3, constants nudged, duplicates bred again, 25 % wave '
        'seeds, 60 °/s, each genome the mean of 2 fresh `model` worlds',
        'results/evolution/improved',
        '`evolver --preset improved --workers 2 --out results/evolution/improved`', 'evolution'),
    Row("CMA-ES over the 9-number open-loop sidewinding family, the `paper` preset's budget "
        '(7844 trials a run)', 'results/baselines/corridor_7844',
        '`scripts/cmaes_baseline.py --scene corridor --seeds 0 1 2 --trials 1000 --out DIR`, '
        'then `--resume --trials 2500`, then `--resume --trials 7844`', 'baseline'),
    Row("CMA-ES, the same family at the `improved` preset's settings (60 °/s, each candidate "
        "the mean of 4 fresh `model` worlds) and budget (16,000 trials a run)",
        'results/baselines/corridor_rate60_model4_4000',
        '`scripts/cmaes_baseline.py --seeds 0 1 --trials 1000 --max-rate 60 --robust 4 '
        '--perturb-set model --out DIR`, then `--resume --trials 4000`', 'baseline'),
)


def _spread(values: list[float]) -> str:
    if not values:
        return '-'
    return f'{min(values):.1f}-{max(values):.1f} ({statistics.median(values):.1f})'


def _evolution(row: Row, folder: Path) -> tuple[list[str], bool]:
    runs = sorted(p for p in folder.glob('run_*') if p.is_dir())
    if not runs:
        raise TableError(f'{folder} holds no run_* folder')
    record = read_json_object(folder / 'experiment.json') or {}
    planned = (record.get('options') or {}).get('runs') or len(runs)
    facts = []
    for run in runs:
        _, fact = run_row(run)
        other = read_json_object(run / 'other_engine.json') or {}
        if fact['done'] and fact['median'] is not None and 'fitness' in other:
            facts.append((run.name.removeprefix('run_'), fact, float(other['fitness'])))
    finished = len(facts) == planned
    if not facts:
        return [f'0 of {planned} finished', '-', '-', '-', '-', '-'], finished
    name, best, other = max(facts, key=lambda item: item[1]['best'])
    return [f'{len(facts)} of {planned}' + ('' if finished else ' finished (under way)'),
            f'{sum(f["reached"] for _, f, _ in facts)} of {len(facts)}',
            f'{sum(f["robust_success"] for _, f, _ in facts)} of {len(facts)}',
            f'{best["best"]:.1f} (run {name}; {best["median"]:.1f}, {other:.1f})',
            _spread([f['median'] for _, f, _ in facts]),
            _spread([o for _, _, o in facts])], finished


def _baseline(folder: Path) -> list[str]:
    summary = read_json_object(folder / 'summary.json')
    if not summary or not summary.get('runs'):
        raise TableError(f'{folder}: no summary.json with runs (a scripts/cmaes_baseline.py '
                         'output folder)')
    runs = summary['runs']
    options = summary.get('options', {})
    worlds = max(1, int(options.get('robust_worlds') or 0))
    trials = sorted({int(run['trials']) * worlds for run in runs})
    best = max(runs, key=lambda run: run['best_fitness'])
    others = [float(run.get('other_engine_fitness') or 0.0) for run in runs]
    return [f'{len(runs)} × {"/".join(map(str, trials))} trials',
            f'{sum(run["best_fitness"] >= REACHED for run in runs)} of {len(runs)}',
            f'{sum(bool(run.get("robust_success")) for run in runs)} of {len(runs)}',
            f'{best["best_fitness"]:.1f} (seed {best["seed"]}; {best["perturbed_median"]:.1f}, '
            f'{float(best.get("other_engine_fitness") or 0.0):.1f})',
            _spread([float(run['perturbed_median']) for run in runs]), _spread(others)]


def rows(repo: Path = REPO) -> list[tuple[str, bool]]:
    """Each table line and whether it is final (False: an experiment still under way)."""
    lines = [(HEADER, True), ('| ' + ' | '.join(['---'] * 8) + ' |', True), (PAPER_ROW, True)]
    for row in ROWS:
        folder = repo / row.folder
        if row.kind == 'evolution':
            cells, final = _evolution(row, folder)
        else:
            cells, final = _baseline(folder), True
        lines.append((f'| {row.label} (`{row.folder}/`) | {row.command} | '
                      + ' | '.join(cells) + ' |', final))
    return lines


def table(repo: Path = REPO) -> str:
    """The Markdown table."""
    return '\n'.join(line for line, _ in rows(repo)) + '\n'


def _block(text: str, path: Path) -> tuple[int, int]:
    lines = text.split('\n')
    try:
        begin, end = lines.index(BEGIN), lines.index(END)
    except ValueError:
        raise TableError(f'{path}: no {BEGIN} ... {END} lines') from None
    if end < begin:
        raise TableError(f'{path}: {END} comes before {BEGIN}')
    return begin, end


def differences(readme: Path, repo: Path = REPO) -> list[str]:
    """Where the README's table differs from the results (empty: it does not)."""
    text = readme.read_text(encoding='utf-8')
    begin, end = _block(text, readme)
    written = [line for line in text.split('\n')[begin + 1:end] if line.strip()]
    wanted = rows(repo)
    if len(written) != len(wanted):
        return [f'{readme}: the table has {len(written)} lines, the results give {len(wanted)}']
    found = []
    for number, (have, (want, final)) in enumerate(zip(written, wanted, strict=True), 1):
        label = want.split(' | ')[0]
        if (final and have != want) or not have.startswith(label + ' | '):
            found.append(f'{readme}: table line {number} differs from the results:\n'
                         f'  written: {have}\n  results: {want}')
    return found


def write(readme: Path, repo: Path = REPO) -> None:
    """Replace the README's table with the one the results give."""
    text = readme.read_text(encoding='utf-8')
    begin, end = _block(text, readme)
    lines = text.split('\n')
    lines[begin + 1:end] = table(repo).rstrip('\n').split('\n')
    readme.write_text('\n'.join(lines), encoding='utf-8')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    action = parser.add_mutually_exclusive_group()
    action.add_argument('--write', type=Path, metavar='README',
                        help='replace the table between the markers of this file')
    action.add_argument('--check', type=Path, metavar='README',
                        help="exit 1 if this file's table differs from the results")
    args = parser.parse_args(argv)
    target = args.write or args.check
    if target is not None and not target.is_file():
        print(f'comparison_table: error: {target}: no such file', file=sys.stderr)
        return 2
    try:
        if args.write:
            write(args.write)
        elif args.check:
            found = differences(args.check)
            for item in found:
                print(item, file=sys.stderr)
            return 1 if found else 0
        else:
            print(table(), end='')
    except TableError as error:
        print(f'comparison_table: error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
