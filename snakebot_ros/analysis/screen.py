"""The screen of the paper's open readings (``analyze --screen DIR``).

``make screen`` runs one evolver experiment per *arm* into ``DIR/ARM``: the paper preset as it
is (``faithful``) and the same preset with one reading changed. Every arm runs the same seeds,
so each of its runs has a twin in the faithful arm. For each arm this counts the finished runs,
the runs whose best reached the end of the corridor in its single trial (the paper's measure),
the robust successes (median of at least 150 over 8 perturbed worlds and at least 150 on every
other engine), and gives the median best fitness with a distribution-free 95 % interval (order
statistics) and, against the faithful arm, seed for seed, how many runs did better and worse
and the exact two-sided sign-test p-value. The same for each run's median over its 8 perturbed
worlds (``robust.json``), the measure of a gait that holds off its one world. Only finished
runs count (``robust.json`` written).

It writes ``screen.md``, ``screen.json`` and ``screen.png`` (two panels: each run's best and
each run's perturbed median per arm, the medians and their intervals, the line at 150) into
``DIR``.

``analyze --compare REFERENCE DIR...`` makes the same table and figure for whole experiments
run with the same seeds, the first one the reference: the full-scale presets against each
other, or one preset on two engines (``comparison.md``, ``.json`` and ``.png`` in ``--out``).
"""
from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from snakebot_ros.analysis.runs import (AnalysisInputError, read_json, robustness_checked,
                                        run_folders)
from snakebot_ros.evolution.config import PAPER
from snakebot_ros.evolution.run import EXPERIMENT_FILE, ROBUST_FILE, RUN_FILE

REACHED = 150.0
REFERENCE_ARM = 'faithful'
TABLE_FILE = 'screen.md'
JSON_FILE = 'screen.json'
FIGURE_FILE = 'screen.png'
COMPARISON_FILES = ('comparison.md', 'comparison.json', 'comparison.png')
CONFIDENCE = 0.95
PAPER_REACHED = (14, 20)
"""The paper's count (its Table 1): 14 of 20 runs of 200 x 40 reached the corridor's end."""


@dataclass(frozen=True)
class RunOutcome:
    """What one finished run of an arm gave."""

    seed: int
    best: float
    evaluations: int
    reached: bool
    robust_success: bool
    perturbed_median: float


@dataclass(frozen=True)
class Arm:
    """One arm of the screen: its experiment folder, options and finished runs."""

    name: str
    options: dict[str, Any]
    runs: tuple[RunOutcome, ...]
    under_way: int
    """Runs started or planned that have not finished."""


def _number(record: dict[str, Any], key: str, path: Path) -> float:
    value = record.get(key)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(
            value):
        raise AnalysisInputError(f'{path}: {key} must be a finite number, got {value!r}')
    return float(value)


def _object(path: Path) -> dict[str, Any]:
    data = read_json(path)
    if not isinstance(data, dict):
        raise AnalysisInputError(f'{path}: expected a JSON object')
    return data


def read_arm(folder: Path) -> Arm:
    """One arm's experiment folder; a damaged file is an error naming it and its field."""
    record = _object(folder / EXPERIMENT_FILE)
    options = record.get('options')
    if not isinstance(options, dict):
        raise AnalysisInputError(f'{folder / EXPERIMENT_FILE}: no "options" object')
    runs = []
    started = run_folders(folder)
    for directory in started:
        if not robustness_checked(directory):
            continue
        status = _object(directory / RUN_FILE)
        robust = _object(directory / ROBUST_FILE)
        seed = status.get('seed')
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise AnalysisInputError(f'{directory / RUN_FILE}: seed must be an integer, got '
                                     f'{seed!r}')
        best = _number(status, 'best_fitness', directory / RUN_FILE)
        success = robust.get('robust_success')
        if not isinstance(success, bool):
            raise AnalysisInputError(f'{directory / ROBUST_FILE}: robust_success must be true '
                                     f'or false, got {success!r}')
        runs.append(RunOutcome(seed=seed, best=best,
                               evaluations=int(_number(status, 'evaluations',
                                                       directory / RUN_FILE)),
                               reached=best >= REACHED, robust_success=success,
                               perturbed_median=_number(robust, 'median',
                                                        directory / ROBUST_FILE)))
    planned = options.get('runs')
    total = planned if isinstance(planned, int) and not isinstance(planned, bool) else len(
        started)
    return Arm(folder.name, options, tuple(runs), max(0, total - len(runs)))


def read_screen(directory: Path) -> list[Arm]:
    """The arms in ``directory`` (every sub-folder holding an experiment), the faithful arm
    first; the faithful arm must be there."""
    if not directory.is_dir():
        raise AnalysisInputError(f'{directory}: no such directory')
    arms = [read_arm(path) for path in sorted(directory.iterdir())
            if (path / EXPERIMENT_FILE).is_file()]
    names = [arm.name for arm in arms]
    if REFERENCE_ARM not in names:
        raise AnalysisInputError(f'{directory}: no {REFERENCE_ARM}/ arm (an experiment of the '
                                 'paper preset as it is) to compare the others with; found '
                                 + (', '.join(names) or 'no experiment folder'))
    return sorted(arms, key=lambda arm: (arm.name != REFERENCE_ARM, arm.name))


def median_interval(values: list[float], confidence: float = CONFIDENCE
                    ) -> tuple[float, float] | None:
    """A distribution-free interval for the median: the order statistics x(k) and x(n+1-k)
    with the largest k whose coverage, 1 - 2 P(Binomial(n, 1/2) < k), is at least
    ``confidence``; None when even the range covers less (n < 6 at 95 %)."""
    ordered = sorted(values)
    n = len(ordered)
    best = None
    for k in range(1, n // 2 + 1):
        below = sum(math.comb(n, i) for i in range(k)) / 2 ** n
        if 1.0 - 2.0 * below >= confidence:
            best = k
        else:
            break
    if best is None:
        return None
    return ordered[best - 1], ordered[n - best]


def sign_test(better: int, worse: int) -> float:
    """The exact two-sided sign-test p-value of ``better`` against ``worse`` (ties left out)."""
    n = better + worse
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(better, worse) + 1)) / 2 ** n
    return min(1.0, 2.0 * tail)


def fisher_exact(hits: int, runs: int, reference_hits: int, reference_runs: int) -> float:
    """The exact two-sided p-value of Fisher's test that ``hits`` of ``runs`` and
    ``reference_hits`` of ``reference_runs`` come from one success rate: the probability, with
    the margins fixed, of every table no likelier than the one seen."""
    total, hit = runs + reference_runs, hits + reference_hits
    if total == 0:
        return 1.0

    def chance(k: int) -> float:
        return math.comb(runs, k) * math.comb(reference_runs, hit - k) / math.comb(total, hit)

    seen = chance(hits)
    tables = range(max(0, hit - reference_runs), min(runs, hit) + 1)
    return min(1.0, sum(chance(k) for k in tables if chance(k) <= seen * (1 + 1e-9)))


def reading(options: dict[str, Any]) -> str:
    """The options that set an arm apart from the paper preset as it is."""
    defaults = {'time_unit': 'second', 'mutation_per': 'offspring', 'selection': 'copy',
                'open_stage': 0, 'fitness_reading': 'displacement', 'wall_terminals': False}
    flags = {'fitness_reading': '--fitness'}
    changed = [f'{flags.get(key, "--" + key.replace("_", "-"))} {options[key]}'
               for key, value in defaults.items() if key in options and options[key] != value]
    return ' '.join(changed) or 'the paper preset'


def setup(options: dict[str, Any]) -> str:
    """What an experiment ran: its preset, engine and budget, and any reading it changed."""
    changed = reading(options)
    return (f'{options.get("preset")} preset, {options.get("engine")}, '
            f'{options.get("population")} x {options.get("generations")}'
            + ('' if changed == 'the paper preset' else f', {changed}'))


def read_experiments(folders: list[Path]) -> list[Arm]:
    """Whole experiments to compare, the first one the reference, each named by its folder
    (two of one name are refused)."""
    arms = [read_arm(folder) for folder in folders]
    names = [arm.name for arm in arms]
    for folder, arm in zip(folders, arms, strict=True):
        if names.count(arm.name) > 1:
            raise AnalysisInputError(f'{folder}: another experiment folder is also named '
                                     f'{arm.name}; compare folders of different names')
    return arms


def _paired(arm: Arm, reference: dict[int, float], measure: str) -> dict[str, Any]:
    """``measure`` of the arm's runs against the reference run of the same seed."""
    paired = [(getattr(run, measure), reference[run.seed]) for run in arm.runs
              if run.seed in reference]
    better = sum(mine > theirs for mine, theirs in paired)
    worse = sum(mine < theirs for mine, theirs in paired)
    return {'paired': len(paired), 'better': better, 'worse': worse,
            'p': sign_test(better, worse)}


def summarise(arms: list[Arm], describe: Callable[[dict[str, Any]], str] = reading
               ) -> list[dict[str, Any]]:
    """One record per arm: counts, median best and median perturbed median with their
    intervals, and the paired comparisons of both with the first arm (the reference)."""
    bests_of = {run.seed: run.best for run in arms[0].runs}
    reference_reached = sum(run.reached for run in arms[0].runs)
    perturbed_of = {run.seed: run.perturbed_median for run in arms[0].runs}
    rows = []
    for arm in arms:
        bests = [run.best for run in arm.runs]
        perturbed = [run.perturbed_median for run in arm.runs]
        interval, perturbed_interval = median_interval(bests), median_interval(perturbed)
        versus, robust_versus = _paired(arm, bests_of, 'best'), _paired(arm, perturbed_of,
                                                                        'perturbed_median')
        rows.append({
            'arm': arm.name, 'reference': arm is arms[0], 'reading': describe(arm.options),
            'finished': len(arm.runs),
            'under_way': arm.under_way,
            'reached_150': sum(run.reached for run in arm.runs),
            'reached_fisher_p': (fisher_exact(sum(run.reached for run in arm.runs),
                                              len(arm.runs), reference_reached,
                                              len(arms[0].runs))
                                 if arm.runs and arms[0].runs else None),
            'robust_successes': sum(run.robust_success for run in arm.runs),
            'median_best': statistics.median(bests) if bests else None,
            'median_best_interval': list(interval) if interval else None,
            'bests': bests, 'seeds': [run.seed for run in arm.runs],
            'perturbed_medians': perturbed,
            'median_perturbed': statistics.median(perturbed) if perturbed else None,
            'median_perturbed_interval': list(perturbed_interval) if perturbed_interval
            else None,
            'mean_trials': (statistics.fmean(run.evaluations for run in arm.runs)
                            if arm.runs else None),
            'paired_with_reference': versus['paired'], 'better': versus['better'],
            'worse': versus['worse'], 'sign_test_p': versus['p'],
            'perturbed_better': robust_versus['better'],
            'perturbed_worse': robust_versus['worse'],
            'perturbed_sign_test_p': robust_versus['p'],
        })
    return rows


def _cell(value: float | None, digits: int = 1) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _median_cell(row: dict[str, Any], key: str) -> str:
    interval = row[f'{key}_interval']
    span = f' ({interval[0]:.1f}-{interval[1]:.1f})' if interval else ' (too few runs)'
    return _cell(row[key]) + (span if row['finished'] else '')


def _p_cell(row: dict[str, Any]) -> str:
    p_value = row['reached_fisher_p']
    return '-' if row['reference'] or p_value is None else f'{p_value:.2g}'


def _versus_cell(row: dict[str, Any], prefix: str) -> str:
    if row['reference']:
        return '- | -'
    better, worse = row[f'{prefix}better'], row[f'{prefix}worse']
    p_value = row['perturbed_sign_test_p' if prefix else 'sign_test_p']
    return f'{better} / {worse} of {row["paired_with_reference"]} | {p_value:.2g}'


def table_lines(rows: list[dict[str, Any]], command: str, noun: str = 'arm') -> list[str]:
    """The screen (or a comparison of experiments, ``noun`` 'experiment') as a Markdown table,
    with what it counts."""
    reference = rows[0]['arm']
    lines = [f'Made by `{command}`. Each {noun}: the finished runs (of those planned), how many '
             'reached 150 in their single trial (the paper counts these; against '
             f"{reference}'s count, the exact two-sided p-value of Fisher's test), how many are "
             'robust successes, the mean number of trials a run scored; the median best with '
             'its 95 % '
             f'order-statistic interval and, seed for seed against {reference}, runs '
             "better / worse and the sign-test p-value; the same for the runs' medians over 8 "
             'perturbed worlds.',
             '',
             f'| {noun} | {"setup" if noun != "arm" else "reading"} | runs | reached 150 '
             '| p | robust | trials a run '
             f'| median best (95 % interval) | best: better / worse than {reference} | p '
             '| median perturbed median (95 % interval) | perturbed: better / worse | p |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for row in rows:
        planned = row['finished'] + row['under_way']
        lines.append(f'| {row["arm"]} | {row["reading"]} | {row["finished"]} of {planned} | '
                     f'{row["reached_150"]} | '
                     f'{_p_cell(row)} | '
                     f'{row["robust_successes"]} | '
                     f'{_cell(row["mean_trials"], 0)} | {_median_cell(row, "median_best")} | '
                     f'{_versus_cell(row, "")} | {_median_cell(row, "median_perturbed")} | '
                     f'{_versus_cell(row, "perturbed_")} |')
    return lines


def plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Per arm, each run's best fitness (left) and its median over the perturbed worlds
    (right), the medians and their intervals, and the line at 150."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, panels = plt.subplots(1, 2, figsize=(11, 4.4), sharey=True)
    top = max(REACHED * 1.08, *(b * 1.05 for row in rows for b in row['bests']))
    for axes, key, median, label in (
            (panels[0], 'bests', 'median_best', 'best fitness of a run (its one world)'),
            (panels[1], 'perturbed_medians', 'median_perturbed',
             'its median over 8 perturbed worlds')):
        for i, row in enumerate(rows):
            values = row[key]
            offsets = [(j - (len(values) - 1) / 2) * 0.04 for j in range(len(values))]
            axes.scatter([i + o for o in offsets], values, s=18, color='tab:blue', alpha=0.7,
                         zorder=3)
            if row[median] is not None:
                axes.hlines(row[median], i - 0.3, i + 0.3, color='black', zorder=4)
            if row[f'{median}_interval']:
                low, high = row[f'{median}_interval']
                axes.vlines(i + 0.34, low, high, color='black', linewidth=2, zorder=4)
        axes.axhline(REACHED, color='tab:red', linestyle='--', linewidth=1)
        axes.text(len(rows) - 0.5, REACHED, 'end of corridor', color='tab:red', ha='right',
                  va='bottom', fontsize=8)
        axes.set_xticks(range(len(rows)))
        axes.set_xticklabels([f'{row["arm"].replace("_", " ")}\n({row["finished"]} runs)'
                              for row in rows], fontsize=7, rotation=25, ha='right')
        axes.set_title(label, fontsize=9)
    panels[0].set_ylabel('fitness')
    panels[0].set_ylim(0, top)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def against_the_paper(rows: list[dict[str, Any]], arms: list[Arm]) -> dict[str, float]:
    """For each experiment of the paper's scale and scene with finished runs, the exact
    two-sided p-value of Fisher's test of its count of runs that reached 150 against the
    paper's 14 of 20."""
    hits, runs = PAPER_REACHED
    return {row['arm']: fisher_exact(row['reached_150'], row['finished'], hits, runs)
            for row, arm in zip(rows, arms, strict=True)
            if row['finished'] and _the_paper_s_measure(arm.options)}


def _the_paper_s_measure(options: dict[str, Any]) -> bool:
    """Whether an experiment's bests mean what the paper's do: 200 x 40 in the corridor,
    each best one nominal 20 s trial of an intact robot."""
    paper = (PAPER.population, PAPER.generations, PAPER.trial.scene, PAPER.trial.periods, 0)
    return ((options.get('population'), options.get('generations'),
             options.get('scene', paper[2]), options.get('trial_periods', paper[3]),
             options.get('robust_worlds', 0)) == paper
            and not options.get('limp') and not options.get('stuck'))


def against_the_paper_lines(rows: list[dict[str, Any]], p_values: dict[str, float]
                            ) -> list[str]:
    """:func:`against_the_paper` as a sentence under the table (nothing without a value)."""
    if not p_values:
        return []
    hits, runs = PAPER_REACHED
    return ['', f"Against the paper's {hits} of {runs} (its Table 1; Fisher's exact test): "
            + '; '.join(f'{row["arm"]} {row["reached_150"]} of {row["finished"]}, '
                        f'p = {p_values[row["arm"]]:.2g}' for row in rows
                        if row['arm'] in p_values) + '.']


def comparison_title(arms: list[Arm]) -> str:
    """What a comparison of experiments compares."""
    return (f'{", ".join(arm.name for arm in arms[1:])} against {arms[0].name}, seed for seed; '
            'bar: median, line: its 95 % interval')


def screen_title(arms: list[Arm]) -> str:
    """What the screen ran, from the faithful arm's options."""
    options = arms[0].options
    return (f'The readings screen: {options.get("population")} x {options.get("generations")}, '
            f'{options.get("engine")}, seeds from {options.get("seed")}; bar: median, '
            'line: its 95 % interval')
