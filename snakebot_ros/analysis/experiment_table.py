"""The results table of an evolution experiment, from its run folders (``analyze --table``).

One Markdown row per run with its seed, how it ended, its best fitness and the best genome's
re-scoring on the other engine and over perturbed worlds (``other_engine.json``,
``robust.json``), then the counts the paper reports (reached 150) next to the robust ones. Runs
still under way show how far they got. Against a CMA-ES baseline folder (its ``summary.json``)
it also says how many finished runs beat the baseline's best, median and weakest run, by best
fitness and by perturbed median (the fair comparison when a run selects on a mean over
perturbed worlds). A Markdown file may hold a generated block between ``<!-- NAME -->`` and
``<!-- /NAME -->`` lines, which :func:`replace_blocks` rewrites (an experiment folder's README
shows its current table in a block called ``table``).
"""
from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

from snakebot_ros.analysis.runs import AnalysisInputError, run_folders
from snakebot_ros.evolution.config import ConfigError
from snakebot_ros.evolution.run import read_run_record
from snakebot_ros.evolution.stats import OTHER_ENGINE_FILE, ROBUST_FILE, RUN_CONFIG_FILE
from snakebot_ros.files import read_json_object, write_text
from snakebot_ros.sim.fitness import REACHED_FITNESS

REACHED = REACHED_FITNESS
TABLE_FILE = 'table.md'
README_FILE = 'README.md'
README_BLOCK = 'table'
"""The block of an experiment's README that shows its table."""


class TableError(AnalysisInputError):
    """An input folder or file that is not what the table needs; the message names it."""


def _number(record: dict[str, Any], key: str, path: Path) -> float:
    value = record.get(key)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise TableError(f'{path}: {key} must be a number, got {value!r}')
    return float(value)


def run_row(directory: Path) -> tuple[str, dict[str, Any]]:
    """The table row of one run folder and the facts the totals need."""
    try:
        status = read_run_record(directory) or {}
    except ConfigError as error:
        raise TableError(str(error)) from None
    config = read_json_object(directory / RUN_CONFIG_FILE) or {}
    other = read_json_object(directory / OTHER_ENGINE_FILE)
    robust = read_json_object(directory / ROBUST_FILE)
    if other is not None:
        _number(other, 'fitness', directory / OTHER_ENGINE_FILE)
    if robust is not None:
        for key in ('median', 'p10'):
            _number(robust, key, directory / ROBUST_FILE)
    seed = status.get('seed', config.get('seed', '?'))
    generations = int(status.get('generations', 0))
    stop = status.get('stop') or ''
    ended = f'{generations} ({stop})' if stop else f'{generations} so far'
    fitness = status.get('best_fitness')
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
                 'best': fitness, 'median': None if robust is None else robust['median'],
                 'other': None if other is None else other.get('fitness'),
                 'robust_success': robust_success,
                 'seen': bool(other and other.get('scored_in_evolution'))}


def _beaten(values: list[float], references: list[float]) -> str:
    best, median, weakest = max(references), statistics.median(references), min(references)
    return (f'{sum(v > best for v in values)} beat its best run ({best:.1f}), '
            f'{sum(v > median for v in values)} its median ({median:.1f}), '
            f'{sum(v > weakest for v in values)} its weakest run ({weakest:.1f})')


def baseline_problem(baseline: Path) -> str:
    """Why ``baseline`` is not a CMA-ES baseline folder the table can compare with ('' if it
    is one)."""
    summary = read_json_object(baseline / 'summary.json')
    if summary is None or not isinstance(summary.get('runs'), list) or not summary['runs']:
        return (f'{baseline}: no summary.json with runs (a CMA-ES baseline folder, as '
                'scripts/cmaes_baseline.py writes)')
    if not all(isinstance(run, dict) and isinstance(run.get(key), (int, float))
               for run in summary['runs']
               for key in ('best_fitness', 'perturbed_median', 'trials')):
        return (f'{baseline / "summary.json"}: a run without best_fitness, perturbed_median or '
                'trials')
    return ''


def against(facts: list[dict[str, Any]], baseline: Path) -> str:
    """How the finished runs compare with a CMA-ES baseline's runs, run for run."""
    problem = baseline_problem(baseline)
    if problem:
        raise TableError(problem)
    summary = read_json_object(baseline / 'summary.json') or {}
    done = [f for f in facts if f['done'] and f['best'] is not None]
    scored = [f for f in done if f['median'] is not None]
    options = summary.get('options', {})
    trials = sorted({int(run['trials']) for run in summary['runs']})
    by_best = _beaten([f['best'] for f in done], [r['best_fitness'] for r in summary['runs']])
    by_median = _beaten([f['median'] for f in scored],
                        [r['perturbed_median'] for r in summary['runs']])
    return (f'Against `{baseline}` ({len(summary["runs"])} CMA-ES runs of '
            f'{"/".join(map(str, trials))} candidates, scene {options.get("scene", "?")}): '
            f'of {len(done)} finished runs, by best fitness {by_best}; by perturbed median, of '
            f'{len(scored)}, {by_median}.')


def table(experiment: Path, baselines: list[Path] | None = None) -> str:
    """The Markdown table and totals of every ``run_*`` folder of ``experiment``, and how its
    finished runs compare with each of ``baselines``."""
    runs = run_folders(experiment)
    if not runs:
        raise TableError(f'{experiment} holds no run_* folder')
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
    for baseline in baselines or []:
        lines += ['', against(list(facts), baseline)]
    return '\n'.join(lines) + '\n'


def markers(name: str) -> tuple[str, str]:
    """The lines that open and close a generated block called ``name`` in a Markdown file."""
    return f'<!-- {name} -->', f'<!-- /{name} -->'


def block(lines: list[str], name: str, path: Path) -> tuple[int, int]:
    """The indices of the marker lines of block ``name`` in ``lines`` (read from ``path``)."""
    begin_marker, end_marker = markers(name)
    try:
        begin, end = lines.index(begin_marker), lines.index(end_marker)
    except ValueError:
        raise TableError(f'{path}: no {begin_marker} ... {end_marker} lines') from None
    if end < begin:
        raise TableError(f'{path}: {end_marker} comes before {begin_marker}')
    return begin, end


def has_block(path: Path, name: str) -> bool:
    """Whether the file ``path`` exists and has a line opening block ``name`` (whose end
    :func:`replace_blocks` then checks)."""
    try:
        return markers(name)[0] in path.read_text(encoding='utf-8').split('\n')
    except (OSError, UnicodeDecodeError):
        return False


def replace_blocks(path: Path, blocks: dict[str, str]) -> None:
    """Replace the lines between each block's markers in ``path`` with its text; nothing is
    written unless every block's markers are there."""
    lines = path.read_text(encoding='utf-8').split('\n')
    for name, text in blocks.items():
        begin, end = block(lines, name, path)
        lines[begin + 1:end] = text.rstrip('\n').split('\n')
    write_text(path, '\n'.join(lines))


def write_table(experiment: Path, baselines: list[Path]) -> tuple[str, list[Path]]:
    """The table of ``experiment`` (see :func:`table`) written to its ``table.md`` and, when its
    ``README.md`` has a ``table`` block, into that block; nothing is written unless both can
    be. Returns the table and the files written."""
    text = table(experiment, baselines)
    readme = experiment / README_FILE
    written = [experiment / TABLE_FILE]
    if has_block(readme, README_BLOCK):
        block(readme.read_text(encoding='utf-8').split('\n'), README_BLOCK, readme)
        written.append(readme)
    write_text(experiment / TABLE_FILE, text)
    if len(written) > 1:
        replace_blocks(readme, {README_BLOCK: text})
    return text, written
