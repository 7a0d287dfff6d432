#!/usr/bin/env python3
"""Write and check the results tables of the README and docs/ from the committed results.

The tables are made from the committed result files, so that they cannot go stale unnoticed:

- ``comparison`` (``README.md``): the paper's count next to the project's faithful preset
  (`paper`), its `improved` preset and the open-loop CMA-ES baseline at each preset's budget,
  the README's one results table. Per row: how many runs, how many reached 150 in one trial
  (the paper's count), how many are robust successes (the perturbed median over 8 worlds and
  the other engine both at 150 or more), the best run, and the spread of the perturbed medians
  and of the other engine's scores over the finished runs.
- ``gp-bests`` (``docs/evolution-and-presets.md``): what the best-of-run bots of the two
  full-scale GP experiments do, from their ``diagnostics.json`` (``analyze --diagnose``) and
  ``ablation.json`` (``analyze --ablation``).

    .venv/bin/python scripts/readme_tables.py                 # print them
    .venv/bin/python scripts/readme_tables.py --write         # rewrite them in their files
    .venv/bin/python scripts/readme_tables.py --check         # exit 1 if a file disagrees
    .venv/bin/python scripts/readme_tables.py --check README.md   # only that file's tables

Each table lives in one file (``HOMES``), between its ``<!-- NAME -->`` and ``<!-- /NAME -->``
lines. ``--write`` replaces them (all or nothing); ``--check`` exits 1 if a written table
differs from the results (a row whose experiment is still under way is only checked for being
there: its numbers change with every finished run). With a FILE, only the tables that live in
it.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from snakebot_ros.analysis.experiment_table import (REACHED, TableError, block, replace_blocks,
                                                    run_row)
from snakebot_ros.files import read_json_object

REPO = Path(__file__).resolve().parent.parent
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
    """'evolution' (an evolver experiment), 'screen' (``make screen``: one experiment per arm)
    or 'baseline' (a CMA-ES folder of the script that preceded ``evolver --method cmaes``:
    ``summary.json`` with one entry per seed)."""
    runs: int | None = None
    """How many runs the experiment makes, for one whose runs are one-run experiments of
    ``scripts/long_runs.py`` (no experiment-level ``experiment.json`` says it)."""
    both_readings: bool = False
    """An experiment selected by path length: its counts by displacement too, from
    ``readings/readings.json`` (``analyze --readings``), beside its own."""


ROWS = (
    Row("`paper` preset: Table 1's operators, 200 × 40, MuJoCo",
        'results/evolution/paper', '`evolver --preset paper --out results/evolution/paper`',
        'evolution'),
    Row('`paper` on ODE (other engine: the lower of the two)',
        'results/evolution/paper_ode',
        '`evolver --preset paper --engine ode --out results/evolution/paper_ode`',
        'evolution'),
    Row('readings screen: `paper` and 5 one-reading arms, 10 runs of 100 × 20, MuJoCo',
        'results/evolution/screen_mujoco', '`make -j6 screen SCREEN_WORKERS=1`', 'screen'),
    Row('`paper_steps`: `paper` with `time` in 40 ms steps, MuJoCo',
        'results/evolution/paper_steps',
        '`evolver --preset paper_steps --out results/evolution/paper_steps`',
        'evolution'),
    Row('`paper_path`: `paper` scored by path length, ODE',
        'results/evolution/paper_path_ode',
        '`evolver --preset paper_path --engine ode --out DIR`', 'evolution', runs=20,
        both_readings=True),
    Row('`paper_path` at 100 × 20, MuJoCo', 'results/evolution/paper_path_mujoco',
        'its `README.md`', 'evolution', runs=10, both_readings=True),
    Row('`improved`: mutation 0.3, constants nudged, 25 % wave seeds, 60 °/s, each genome the '
        'mean of 2 fresh `model` worlds',
        'results/evolution/improved',
        '`evolver --preset improved --workers 2 --out results/evolution/improved`',
        'evolution'),
    Row("CMA-ES, the 9-number open-loop sidewinding family, `paper`'s budget (7844 "
        'trials a run)', 'results/baselines/corridor_7844',
        '`evolver --method cmaes --runs 3 --budget 7844 --out DIR`', 'baseline'),
    Row("CMA-ES, the same family at `improved`'s settings and budget (16,000 trials a run)",
        'results/baselines/corridor_rate60_model4_4000',
        '`evolver --method cmaes --runs 2 --budget 4000 --max-rate 60 --robust 4 '
        '--perturb-set model --out DIR`', 'baseline'),
    Row('CMA-ES over the steered family, 2 + 2 `corridors` worlds a candidate',
        'results/evolution/steered_search',
        'its `README.md`', 'evolution', runs=5),
    Row("`paper_walls`: `paper` + the wall estimator's terminals, MuJoCo",
        'results/evolution/paper_walls',
        '`evolver --preset paper_walls --out DIR`', 'evolution', runs=10),
)


def _spread(values: list[float]) -> str:
    if not values:
        return '-'
    return f'{min(values):.1f}-{max(values):.1f} ({statistics.median(values):.1f})'


def _planned(folder: Path, found: int) -> int:
    """How many runs the experiment in ``folder`` was started with (``found`` if unrecorded)."""
    record = read_json_object(folder / 'experiment.json') or {}
    return int((record.get('options') or {}).get('runs') or found)


def _evolution(folder: Path, runs_planned: int | None = None) -> tuple[list[str], bool]:
    runs = sorted(p for p in folder.glob('run_*') if p.is_dir())
    if not runs and not (folder / 'experiment.json').is_file() and runs_planned is None:
        raise TableError(f'{folder} holds no run_* folder and no experiment.json')
    planned = runs_planned or _planned(folder, len(runs))
    return _run_cells(runs, planned, lambda run: 'run ' + run.name[4:])


def _screen(folder: Path) -> tuple[list[str], bool]:
    """The readings screen (``make screen``): every run of every arm, each arm an experiment."""
    arms = sorted(p for p in folder.iterdir() if (p / 'experiment.json').is_file())
    runs = [run for arm in arms for run in sorted(arm.glob('run_*')) if run.is_dir()]
    if not runs:
        raise TableError(f'{folder} holds no arm with a run_* folder')
    planned = sum(_planned(arm, len(list(arm.glob('run_*')))) for arm in arms)
    return _run_cells(runs, planned, lambda run: f'{run.parent.name} {run.name}')


def _counted(fact: dict) -> bool:
    """Whether the table counts a run (``run_row``'s facts): finished, with its perturbed
    median and other-engine score."""
    return bool(fact['done'] and fact['median'] is not None and fact['other'] is not None)


def _run_cells(runs: list[Path], planned: int, name_of: Callable[[Path], str]
               ) -> tuple[list[str], bool]:
    facts = []
    for run in runs:
        _, fact = run_row(run)
        if _counted(fact):
            facts.append((name_of(run), fact, float(fact['other'])))
    finished = len(facts) == planned
    if not facts:
        return [f'0 of {planned} finished', '-', '-', '-', '-', '-'], finished
    name, best, other = max(facts, key=lambda item: item[1]['best'])
    return [f'{len(facts)} of {planned}' + ('' if finished else ' finished (under way)'),
            f'{sum(f["reached"] for _, f, _ in facts)} of {len(facts)}',
            f'{sum(f["robust_success"] for _, f, _ in facts)} of {len(facts)}',
            f'{best["best"]:.1f} ({name}; {best["median"]:.1f}, {other:.1f})',
            _spread([f['median'] for _, f, _ in facts]),
            _spread([o for _, _, o in facts])], finished


def _finished_runs(folder: Path) -> list[Path]:
    """The runs of ``folder`` that the table counts."""
    return [run for run in sorted(p for p in folder.glob('run_*') if p.is_dir())
            if _counted(run_row(run)[1])]


def _by_displacement(folder: Path, cells: list[str], repo: Path) -> list[str]:
    """``cells`` with the counts of the bests read (``analyze --readings``) by displacement
    added to the reached and robust cells, by the table's own rules: reached, a best of 150
    or more; robust, a perturbed median and every other engine at 150 or more. A finished run
    not read yet is left out, and the cells then say how many were read."""
    finished = {str(run.relative_to(repo)) for run in _finished_runs(folder)}
    if not finished:
        return cells
    record = read_json_object(folder / 'readings' / 'readings.json')
    if not record or not record.get('runs'):
        raise TableError(f'{folder}: no readings/readings.json (analyze --readings)')
    runs = [run for run in record['runs'] if run['run'] in finished]

    def robust(run: dict) -> bool:
        return (run['perturbed_median']['displacement'] >= REACHED
                and all(o['displacement'] >= REACHED for o in run['other_engines'].values()))

    reached = sum(run['fitness']['displacement'] >= REACHED for run in runs)
    read = ('by displacement' if len(runs) == len(finished)
            else f'of {len(runs)} read by displacement')
    return [cells[0], f'{cells[1]}; {reached} {read}',
            f'{cells[2]}; {sum(map(robust, runs))} {read}', *cells[3:]]


def _baseline(folder: Path) -> list[str]:
    summary = read_json_object(folder / 'summary.json')
    if not summary or not summary.get('runs'):
        raise TableError(f'{folder}: no summary.json with runs (a CMA-ES baseline folder, '
                         'results/baselines/README.md)')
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


Line = tuple[str, bool]
"""A table line and whether it is final (False: the row of an experiment still under way)."""


def comparison_rows(repo: Path = REPO) -> list[Line]:
    """The lines of the ``comparison`` table."""
    lines = [(HEADER, True), ('| ' + ' | '.join(['---'] * 8) + ' |', True), (PAPER_ROW, True)]
    for row in ROWS:
        folder = repo / row.folder
        if row.kind == 'evolution':
            cells, final = _evolution(folder, row.runs)
            if row.both_readings:
                cells = _by_displacement(folder, cells, repo)
        elif row.kind == 'screen':
            cells, final = _screen(folder)
        else:
            cells, final = _baseline(folder), True
        # The folder, unless the command writes it and so names it already.
        where = '' if f'--out {row.folder}`' in row.command else f' (`{row.folder}/`)'
        lines.append((f'| {row.label}{where} | {row.command} | ' + ' | '.join(cells) + ' |',
                      final))
    return lines


GP_EXPERIMENTS = (('`paper`', 'results/evolution/paper'),
                  ('`improved`', 'results/evolution/improved'))
GP_HEADER = ('| experiment | bests diagnosed | speed, cm/s: range (median) | commands at the rate '
             'limit, share of joint-periods: range (median) | no travelling wave (`segment_id` '
             'in neither tree) | trees without `lrf` | sensors never fire (nominal world) | '
             'blind bot scores the same (nominal world) | ablation over 8 worlds | wall '
             'contacts a trial (nominal world): range (median) |')


def _percent(values: list[float]) -> str:
    return (f'{100 * min(values):.0f}-{100 * max(values):.0f} % '
            f'({100 * statistics.median(values):.0f} %)')


def _verdicts(folder: Path) -> str:
    ablation = read_json_object(folder / 'ablation.json')
    if not ablation or not ablation.get('runs'):
        return '-'
    counts: dict[str, int] = {}
    for run in ablation['runs']:
        counts[run['verdict']] = counts.get(run['verdict'], 0) + 1
    return ', '.join(f'{verdict}: {count}' for verdict, count in sorted(
        counts.items(), key=lambda item: -item[1]))


def gp_bests_rows(repo: Path = REPO) -> list[Line]:
    """The lines of the ``gp-bests`` table."""
    lines = [(GP_HEADER, True), ('| ' + ' | '.join(['---'] * 10) + ' |', True)]
    for label, name in GP_EXPERIMENTS:
        folder = repo / name
        diagnosed = (read_json_object(folder / 'diagnostics.json') or {}).get('runs') or []
        if not diagnosed:
            raise TableError(f'{folder / "diagnostics.json"}: no diagnosed runs '
                             '(analyze --diagnose EXPERIMENT_DIR)')
        planned = _planned(folder, len(diagnosed))
        limited = [run for run in diagnosed if run.get('max_rate_deg_s')]
        contacts = [run['wall_contacts']['left'] + run['wall_contacts']['right']
                    for run in diagnosed]
        cells = [
            f'{len(diagnosed)}' + ('' if len(diagnosed) == planned else
                                   f' of {planned} (under way)'),
            _spread([run['speed_cm_s'] for run in diagnosed]),
            _percent([run['rate_limit_binding_share'] for run in limited]) if limited
            else '(no limit)',
            str(sum(not any(run['travelling_wave'].values()) for run in diagnosed)),
            str(sum(not run['uses_lrf'] for run in diagnosed)),
            str(sum(run['sensors_fired'] == 0 for run in diagnosed)),
            str(sum(abs(run['blind_fitness'] - run['best_fitness']) <= 1e-9
                    for run in diagnosed)),
            _verdicts(folder),
            f'{min(contacts)}-{max(contacts)} ({statistics.median(contacts):g})']
        lines.append((f'| {label} (`{name}/`) | ' + ' | '.join(cells) + ' |',
                      len(diagnosed) == planned))
    return lines


TABLES = {'comparison': comparison_rows, 'gp-bests': gp_bests_rows}
"""Each table by the name of its markers."""
HOMES = {'comparison': 'README.md', 'gp-bests': 'docs/evolution-and-presets.md'}
"""The file each table lives in, relative to the repository."""


def table(name: str, repo: Path = REPO) -> str:
    """One table, as Markdown."""
    return '\n'.join(line for line, _ in TABLES[name](repo)) + '\n'


def tables_in(path: Path, repo: Path = REPO) -> list[str]:
    """The names of the tables that live in ``path`` (empty if none does)."""
    return [name for name, home in HOMES.items()
            if (repo / home).resolve() == path.resolve()]


def _names(path: Path, repo: Path, names: list[str] | None) -> list[str]:
    found = tables_in(path, repo) if names is None else names
    if not found:
        raise TableError(f'{path}: none of the generated tables lives here; they live in '
                         + ', '.join(sorted(set(HOMES.values()))))
    return found


def differences(path: Path, repo: Path = REPO, names: list[str] | None = None) -> list[str]:
    """Where the tables written in ``path`` differ from the results (empty: they do not);
    ``names``: the tables to check, by default those that live in ``path``."""
    lines = path.read_text(encoding='utf-8').split('\n')
    found = []
    for name in _names(path, repo, names):
        begin, end = block(lines, name, path)
        written = [line for line in lines[begin + 1:end] if line.strip()]
        wanted = TABLES[name](repo)
        if len(written) != len(wanted):
            found.append(f'{path}: table {name} has {len(written)} lines, the results give '
                         f'{len(wanted)}')
            continue
        for number, (have, (want, final)) in enumerate(zip(written, wanted, strict=True), 1):
            label = want.split(' | ')[0]
            if (final and have != want) or not have.startswith(label + ' | '):
                found.append(f'{path}: table {name}, line {number} differs from the '
                             f'results:\n  written: {have}\n  results: {want}')
    return found


def _files(repo: Path) -> dict[Path, list[str]]:
    files: dict[Path, list[str]] = {}
    for name, home in HOMES.items():
        files.setdefault(repo / home, []).append(name)
    return files


def check(repo: Path = REPO) -> list[str]:
    """Where any table differs from the results, in the file it lives in."""
    found = []
    for path, names in _files(repo).items():
        if not path.is_file():
            found.append(f'{path}: no such file (it holds the tables {", ".join(names)})')
            continue
        found += differences(path, repo, names)
    return found


def write(paths: list[Path] | None = None, repo: Path = REPO) -> None:
    """Replace the tables in ``paths`` (default: every file a table lives in) with the ones
    the results give; nothing is written unless every file has every marker."""
    files = _files(repo) if paths is None else {path: _names(path, repo, None)
                                                 for path in paths}
    blocks = {path: {name: table(name, repo) for name in names}
              for path, names in files.items()}
    for path, texts in blocks.items():
        if not path.is_file():
            raise TableError(f'{path}: no such file')
        lines = path.read_text(encoding='utf-8').split('\n')
        for name in texts:
            block(lines, name, path)
    for path, texts in blocks.items():
        replace_blocks(path, texts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    action = parser.add_mutually_exclusive_group()
    action.add_argument('--write', nargs='?', const='', type=str, metavar='FILE',
                        help='replace the tables between their markers (only those of FILE)')
    action.add_argument('--check', nargs='?', const='', type=str, metavar='FILE',
                        help='exit 1 if a written table differs from the results (only those '
                             'of FILE)')
    args = parser.parse_args(argv)
    target = args.write if args.write is not None else args.check
    path = Path(target) if target else None
    if path is not None and not path.is_file():
        print(f'readme_tables: error: {path}: no such file', file=sys.stderr)
        return 2
    try:
        if args.write is not None:
            write(None if path is None else [path])
        elif args.check is not None:
            found = check() if path is None else differences(path)
            for item in found:
                print(item, file=sys.stderr)
            return 1 if found else 0
        else:
            print('\n'.join(table(name) for name in TABLES), end='')
    except TableError as error:
        print(f'readme_tables: error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
