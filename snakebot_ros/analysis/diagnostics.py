"""Why a run does or does not clear the corridor, from the run itself (``analyze --diagnose``).

For a run folder, from its ``generations.csv``, ``best_gen_XXX.json`` files and last
checkpoint, and one re-simulation of its best genome in the run's nominal world:

- how many bred offspring per generation were new genomes (needed a trial), the rest copies of
  genomes already scored: a measure of how fast the search stops exploring;
- which operators made each new best (crossover or copy of which component, mutation, jitter);
- the best genome's tree sizes per generation, and the final population's distinct genomes,
  tree sizes and numeric constants (range, share outside the initial [0, 2]);
- how often the best genome's commands ask a servo for more than its top speed (the waves it
  evolves are flattened by the servos then) and, for a rate-limited genome, how often its
  commands move at the limit (the controller flattens its waves then);
- whether its trees can make a travelling wave (``segment_id`` in them, ``travelling_wave``),
  its speed, how many of its sensors fire, how much of its fitness rests on them, and its wall
  contacts per side.

:func:`diagnose` computes it, :func:`write_run` writes ``diagnostics.json`` and
``diagnostics.png``, :func:`table_lines` makes one Markdown row per run.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.analysis.png import save_png
from snakebot_ros.analysis.strategies import sensing_cell, sensing_fields
from snakebot_ros.analysis.runs import (BEST_FILE, GENERATIONS_FILE, RUN_CONFIG_FILE,
                                        AnalysisInputError, RunStatistics, read_json,
                                        load_run, read_generations, trial_config)
from snakebot_ros.evolution.run import CHECKPOINT_FILE, ROBUST_FILE
from snakebot_ros.evolution.stats import best_of_generation_file
from snakebot_ros.files import write_json
from snakebot_ros.genome import Genome, genome_from_dict, load_genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.sim.trial import run_trial

JSON_FILE = 'diagnostics.json'
FIGURE_FILE = 'diagnostics.png'
TABLE_FILE = 'diagnostics.md'


@dataclass(frozen=True)
class Diagnosis:
    """One run's diagnostics and what its figure draws."""

    report: dict[str, Any]
    """What ``diagnostics.json`` holds."""
    asked_rad_s: np.ndarray
    """The speed each period's command change asks, per period and joint (rad/s)."""
    generations: np.ndarray
    best: np.ndarray
    mean: np.ndarray
    """The run's statistics per generation (mean NaN when not recorded)."""


def _constants(tree: tuple[object, ...]) -> list[float]:
    return [float(node) for node in tree if isinstance(node, float)]


def _integer(run: RunStatistics, key: str) -> int:
    inner = run.config.get('config')
    value = inner.get(key) if isinstance(inner, dict) else None
    if not isinstance(value, int) or isinstance(value, bool):
        raise AnalysisInputError(f'{run.directory / RUN_CONFIG_FILE}: config.{key} must be an '
                                 f'integer, got {value!r}')
    return value


def new_offspring_share(run: RunStatistics) -> list[float] | None:
    """The share of bred offspring per generation that needed a trial (None when every genome
    is scored again each generation, in fresh worlds: the count of trials then says nothing
    about novelty)."""
    inner = run.config.get('config')
    inner = inner if isinstance(inner, dict) else {}
    population, elite = _integer(run, 'population'), _integer(run, 'elite')
    if inner.get('robust_fresh', True) and int(inner.get('robust_worlds', 0) or 0) > 0:
        return None
    path = run.directory / GENERATIONS_FILE
    columns, _ = read_generations(path)
    evaluations = columns['evaluations'][:run.generations.size]
    if np.isnan(evaluations).any():
        raise AnalysisInputError(f'{path}: column evaluations missing')
    return [int(count) / (population if int(generation) == 0 else population - elite)
            for count, generation in zip(evaluations, run.generations, strict=True)]


def _history(run: RunStatistics) -> tuple[list[tuple[int, int]], list[dict[str, Any]]]:
    """The best genome's tree sizes per generation, and the operators of each new best."""
    sizes = []
    improvements = []
    previous = -math.inf
    for generation, best in zip(run.generations, run.best, strict=True):
        path = run.directory / best_of_generation_file(int(generation))
        if path.is_file():
            genome = load_genome(path)
            sizes.append((len(genome.horizontal), len(genome.vertical)))
            if float(best) > previous:
                # Which operators made the new best (recorded from this version on).
                improvements.append({'generation': int(generation), 'best': float(best),
                                     'operators': (genome.provenance or {}).get(
                                         'operators', 'initial population'
                                         if int(generation) == 0 else 'not recorded')})
        previous = max(previous, float(best))
    return sizes, improvements


def _final_population(directory: Path) -> dict[str, Any]:
    checkpoint = directory / CHECKPOINT_FILE
    if not checkpoint.is_file():
        return {}
    data = read_json(checkpoint)
    items = data.get('population') if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise AnalysisInputError(f'{checkpoint}: population must be a list of genomes')
    genomes = [genome_from_dict(item, source=str(checkpoint), max_range_cm=float('inf'))
               for item in items]
    keys = {(g.horizontal, g.vertical, g.lrf) for g in genomes}
    constants = [c for g in genomes for c in _constants(g.horizontal) + _constants(g.vertical)]
    return {'distinct_genomes': len(keys), 'population': len(genomes),
            'tree_sizes_median': float(np.median([len(g.horizontal) + len(g.vertical)
                                                  for g in genomes])),
            'constants': len(constants),
            'constants_min': min(constants, default=None),
            'constants_max': max(constants, default=None),
            'constants_outside_0_2': float(np.mean([not 0 <= c <= 2 for c in constants]))
            if constants else 0.0}


def _perturbed_median(directory: Path) -> float | None:
    path = directory / ROBUST_FILE
    if not path.is_file():
        return None
    data = read_json(path)
    median = data.get('median') if isinstance(data, dict) else None
    if median is not None and (not isinstance(median, (int, float)) or isinstance(median, bool)):
        raise AnalysisInputError(f'{path}: median must be a number, got {median!r}')
    return None if median is None else float(median)


def travelling_wave(genome: Genome) -> dict[str, bool]:
    """Whether each tree's command depends on the joint's place along the body: it uses
    ``segment_id``, or (vertical) ``adf``, the horizontal tree's value, when that one does. (A
    firing ``lrf`` differs from segment to segment too; ``sensors_fired`` says whether it can.)"""
    horizontal = uses(genome.horizontal, 'segment_id')
    return {'horizontal': horizontal,
            'vertical': uses(genome.vertical, 'segment_id')
            or (horizontal and uses(genome.vertical, 'adf'))}


def check_run(directory: Path) -> RunStatistics:
    """The run folder's statistics, refused (an :class:`AnalysisInputError` naming it) unless it
    holds a run that can be diagnosed: statistics and a best genome."""
    if not (directory / GENERATIONS_FILE).is_file() or not (directory / BEST_FILE).is_file():
        raise AnalysisInputError(f'{directory}: not a run folder with {GENERATIONS_FILE} and '
                                 f'{BEST_FILE}')
    run = load_run(directory)
    inner = run.config.get('config')
    if isinstance(inner, dict) and inner.get('method', 'gp') != 'gp':
        # Its offspring shares, tree sizes and final population are a GP run's alone.
        raise AnalysisInputError(f'{directory}: a --method {inner["method"]} run; --diagnose '
                                 "reads a GP run's population, trees and operators")
    return run


def diagnose(directory: Path) -> Diagnosis:
    """One run's diagnostics (see the module's description)."""
    run = check_run(directory)
    config = trial_config(run)
    new_share = new_offspring_share(run)
    sizes, improvements = _history(run)
    best = load_genome(directory / BEST_FILE)
    final = _final_population(directory)
    median = _perturbed_median(directory)
    result = run_trial(best, config)
    blind = run_trial(best, config, ablate_lrf=True, full_trace=False)
    assert result.trace is not None
    asked = np.abs(np.diff(result.trace.commands, axis=0)) / config.period_s
    rate = best.max_rate_deg_s
    binding = (float(np.mean(asked >= math.radians(rate) * (1.0 - 1e-9)))
               if rate is not None else None)
    report = {
        'run': str(directory), 'engine': config.physics.engine,
        'best_fitness': result.fitness, 'recorded_fitness': best.fitness,
        'speed_cm_s': result.speed_cm_s,
        'perturbed_median': median,
        'blind_fitness': blind.fitness,
        **sensing_fields(best),
        'sensors_fired': int(result.trace.fired.any(axis=0).sum()),
        'sensors': int(result.trace.fired.shape[1]),
        'travelling_wave': travelling_wave(best),
        'new_offspring_share': new_share,
        'best_tree_sizes': sizes,
        'improvements': improvements,
        'final_population': final,
        'command_speed_over_limit_share': float(np.mean(asked > config.robot.max_speed_rad_s)),
        'command_speed_p95_deg_s': float(np.degrees(np.percentile(asked, 95))),
        'max_rate_deg_s': rate,
        'rate_limit_binding_share': binding,
        'wall_contacts': result.wall_contacts,
        'servo_top_speed_rad_s': config.robot.max_speed_rad_s,
    }
    return Diagnosis(report=report, asked_rad_s=asked, generations=run.generations,
                     best=run.best, mean=run.mean)


FIGURE_DPI = 80
"""Dots per inch of ``diagnostics.png``: legible at 880 x 304 pixels, and small, since every
finished run of the long experiments commits one."""


def figure(diagnosis: Diagnosis, png: Path) -> None:
    """Best and mean fitness per generation with the share of new offspring, and the histogram
    of the speeds the best genome's commands ask against the servos' top speed."""
    save_png(diagnosis_figure(diagnosis), png, FIGURE_DPI)


def diagnosis_figure(diagnosis: Diagnosis) -> Any:
    """The figure of :func:`figure` (a matplotlib ``Figure``), not yet saved."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    report = diagnosis.report
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
    generations = [int(g) for g in diagnosis.generations]
    ax1.plot(generations, [float(b) for b in diagnosis.best], label='best')
    ax1.plot(generations, [float(m) for m in diagnosis.mean], label='mean')
    ax1.axhline(150, color='green', ls='--', lw=1)
    ax1.set_xlabel('generation')
    ax1.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax1.set_ylabel('fitness')
    if report['new_offspring_share'] is not None:
        ax1b = ax1.twinx()
        ax1b.plot(generations, report['new_offspring_share'], color='grey', ls=':',
                  label='new offspring share')
        ax1b.set_ylim(0, 1.05)
        ax1b.set_ylabel('share of bred offspring that were new')
    ax1.legend(loc='upper left', fontsize=8)
    ax2.hist(np.degrees(diagnosis.asked_rad_s.ravel()), bins=60, color='tab:blue')
    ax2.axvline(math.degrees(report['servo_top_speed_rad_s']), color='red', ls='--',
                label='servo top speed (100 deg/s)')
    if report['max_rate_deg_s'] is not None:
        ax2.axvline(report['max_rate_deg_s'], color='orange', ls=':',
                    label=f'command rate limit ({report["max_rate_deg_s"]:g} deg/s)')
    ax2.set_yscale('log')
    ax2.set_xlabel("speed the best genome's commands ask (deg/s)")
    ax2.legend(fontsize=8)
    fig.suptitle(f'{report["run"]}: best recorded {report["recorded_fitness"]:.1f}, '
                 f'nominal trial {report["best_fitness"]:.1f}, '
                 f'{100 * report["command_speed_over_limit_share"]:.0f} % of joint-periods '
                 'ask more than the servos give')
    fig.tight_layout()
    return fig


def write_run(diagnosis: Diagnosis, out: Path) -> None:
    """``diagnostics.json`` and ``diagnostics.png`` of one run, in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / JSON_FILE, diagnosis.report)
    figure(diagnosis, out / FIGURE_FILE)


def _share(value: float | None) -> str:
    return '-' if value is None else f'{100 * value:.0f} %'


def table_lines(reports: Sequence[dict[str, Any]], command: str) -> list[str]:
    """One Markdown row per run: what its best genome does and how its search ended."""
    lines = [
        '| run | recorded best | nominal fitness | speed (cm/s) | perturbed median | travelling '
        "wave (h / v) | commands at the rate limit | over the servos' 100 deg/s | trees use "
        '`lrf` | sensors fired | blind | wall contacts left / right | distinct genomes at the '
        'end | new offspring, last generation | operators of the best |',
        '| --- ' * 15 + '|',
    ]
    for r in reports:
        wave = r['travelling_wave']
        contacts = r['wall_contacts']
        final = r['final_population']
        median = r['perturbed_median']
        lines.append(
            f'| `{r["run"]}` | {r["recorded_fitness"]:.1f} | {r["best_fitness"]:.1f} '
            f'| {r["speed_cm_s"]:.1f} | {"-" if median is None else f"{median:.1f}"} '
            f'| {"yes" if wave["horizontal"] else "no"} / {"yes" if wave["vertical"] else "no"} '
            f'| {_share(r["rate_limit_binding_share"])} '
            f'| {_share(r["command_speed_over_limit_share"])} '
            f'| {sensing_cell(r)} | {r["sensors_fired"]} of {r["sensors"]} '
            f'| {r["blind_fitness"]:.1f} '
            f'| {contacts.get("left", 0)} / {contacts.get("right", 0)} '
            f'| {final.get("distinct_genomes", "-")} of {final.get("population", "-")} '
            f'| {_share(r["new_offspring_share"][-1] if r["new_offspring_share"] else None)} '
            f'| {r["improvements"][-1]["operators"] if r["improvements"] else "-"} |')
    lines += ['', f'Made by `{command}`. "Nominal fitness" is one trial in the run\'s nominal '
              'world (a robust-mode run records a mean over perturbed worlds instead); '
              '"perturbed median" is from the run\'s `robust.json`; "blind" is the nominal '
              'trial with `lrf` held at 0 (for a genome with the wall terminals, the wall '
              'estimator blinded too); "varies along the body": the tree uses `segment_id` '
              '(the vertical one also through `adf`), so a travelling wave is possible; shares '
              'are of joint-periods. A run that scores every genome again in fresh worlds each '
              'generation has no count of new offspring (`-`).']
    return lines
