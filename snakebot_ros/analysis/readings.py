"""A run's best by both fitness readings (``analyze --readings``): what a success by one reading
does by the other.

SPEC 5 scores the displacement of the centre of mass along the corridor; SPEC 10's ``path``
reading scores the length of its path, so that a body swaying in place scores too. For each
finished run folder the best genome is replayed in the run's nominal world on the run's engine
(its recorded trial, whatever reading the run selected by), and the table says:

- its fitness by both readings, and their ratio (path / displacement);
- whether it really reached the corridor's end within the trial (the centre of mass 7 L on,
  as SPEC 5's 150), and when;
- its strategy as ``analyze`` classifies it (:func:`snakebot_ros.analysis.strategies.classify`,
  with the nominal trial's sensor ablation), and its way with the walls whether or not it
  reached the end (``contacts``: the same rule on its side-wall contacts alone);
- its sensors: the verdict and the share of the perturbed median lost with ``lrf`` held at 0,
  from the run's ``ablation_<engine>.json`` when ``analyze --ablation`` has made it;
- its robust score by both readings: the median over the perturbed worlds of ``robust.json``
  on its own engine, and the nominal trial on each other engine.

The paths of every run's best are drawn in one figure, the walls behind them.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.analysis.png import save_png
from snakebot_ros.analysis.runs import AnalysisInputError, load_run, read_json, trial_config
from snakebot_ros.analysis.screen import PAPER_REACHED, fisher_exact
from snakebot_ros.analysis.ablation import LOSS_SHARE as LOSS_SHARE_GOAL
from snakebot_ros.analysis.strategies import classify
from snakebot_ros.config import ENGINES, TrialConfig
from snakebot_ros.evolution.config import PAPER
from snakebot_ros.evolution.stats import BEST_FILE, ROBUST_FILE
from snakebot_ros.genome import load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.fitness import REACHED_FITNESS
from snakebot_ros.sim.robust import perturbed_trials
from snakebot_ros.sim.trial import run_trial

TABLE_FILE = 'readings.md'
JSON_FILE = 'readings.json'
FIGURE_FILE = 'readings_paths.png'
READINGS = ('displacement', 'path')
MAX_PANELS = 40
"""The most runs drawn in one figure of paths."""
PATH_EVERY = 4
"""The figure's path keeps every this many periods' centre of mass (the readings use all)."""


def _both(result: Any) -> dict[str, float]:
    return {'displacement': float(result.fitness_displacement),
            'path': float(result.fitness_path)}


def _on(config: TrialConfig, engine: str) -> TrialConfig:
    import dataclasses
    return dataclasses.replace(config, physics=dataclasses.replace(config.physics,
                                                                   engine=engine))


def _goal_time_s(com: np.ndarray, scene: Scene, period_s: float) -> float | None:
    """When the centre of mass first got the goal distance on (along +X, or planar on a
    planar scene), in seconds from the start; None if it never did."""
    delta = com - com[0]
    distance = (np.hypot(delta[:, 0], delta[:, 1]) if scene.planar_fitness else delta[:, 0])
    reached = np.flatnonzero(distance >= scene.goal_distance_m)
    return None if not len(reached) else float(reached[0] * period_s)


def _median(values: Sequence[float]) -> float:
    return float(np.median(np.asarray(values, dtype=float)))


def _ablation(directory: Path, engine: str) -> dict[str, Any]:
    """The run's sensor ablation over its worlds, if ``analyze --ablation`` made it."""
    path = directory / f'ablation_{engine}.json'
    if not path.is_file():
        return {'verdict': 'not ablated'}
    record = read_json(path)
    worlds = record.get('worlds') or []
    intact = _median([w['fitness'] for w in worlds]) if worlds else float('nan')
    held = _median([w['fitness_lrf_held_at_0'] for w in worlds]) if worlds else float('nan')
    loss = 1.0 - held / intact if intact > 0 else 0.0
    return {'verdict': record.get('verdict', ''), 'median': intact, 'median_lrf_held_at_0': held,
            'loss_share': loss, 'relies_on_sensors': bool(loss >= LOSS_SHARE_GOAL)}


def run_row(directory: Path) -> dict[str, Any]:
    """Everything the table says of one finished run folder (see the module's docstring)."""
    run = load_run(directory)
    genome = load_genome(directory / BEST_FILE)
    config = trial_config(run)
    engine = config.physics.engine
    scene = load_scene(config.scene, length_m=config.robot.length_m)
    intact = run_trial(genome, config, scene=scene)
    ablated = run_trial(genome, config, scene=scene, ablate_lrf=True)
    assert intact.trace is not None
    scores = _both(intact)
    left, right = intact.wall_contacts.get('left', 0), intact.wall_contacts.get('right', 0)
    label = classify(fitness=scores['displacement'],
                     ablated_fitness=float(ablated.fitness_displacement),
                     left_contacts=left, right_contacts=right, blew_up=intact.blew_up)
    contacts = classify(fitness=REACHED_FITNESS, ablated_fitness=REACHED_FITNESS
                        - max(0.0, float(scores['displacement'] - ablated.fitness_displacement)),
                        left_contacts=left, right_contacts=right)
    robust = read_json(directory / ROBUST_FILE)
    perturbations = load_perturbation_set(robust.get('perturbation_set', 'default'))
    seeds = [int(seed) for seed in robust.get('seeds', [])]
    worlds = [run_trial(genome, trial, full_trace=False)
              for trial in perturbed_trials(_on(config, robust.get('engine', engine)),
                                            perturbations, seeds)]
    others = {name: _both(run_trial(genome, _on(config, name), scene=scene, full_trace=False))
              for name in ENGINES if name != engine}
    displacement = scores['displacement']
    com = intact.trace.com[:intact.periods + 1]
    return {
        'run': str(directory), 'engine': engine, 'scene': config.scene,
        'length_m': config.robot.length_m,
        'population': run.config.get('config', {}).get('population'),
        'generations': run.config.get('config', {}).get('generations'),
        'selected_by': genome.fitness_reading, 'recorded_fitness': genome.fitness,
        'fitness': scores,
        # None where the body made no headway: the ratio has no meaning there.
        'path_over_displacement': (scores['path'] / displacement if displacement > 0
                                   else None),
        'reached_end': bool(intact.reached_end),
        'end_time_s': _goal_time_s(com, scene, config.period_s),
        'strategy': label, 'contacts': contacts,
        'wall_contacts': {'left': left, 'right': right},
        'sensors': _ablation(directory, robust.get('engine', engine)),
        'perturbed_median': {reading: _median([_both(w)[reading] for w in worlds])
                             for reading in READINGS},
        'perturbed_median_recorded': robust.get('median'),
        'other_engines': others,
        # Every 4th period's sample (and the last): enough for the figure, small in git.
        'path_xy': [[round(float(x), 4), round(float(y), 4)]
                    for x, y in np.vstack([com[::PATH_EVERY, :2], com[-1:, :2]])],
    }


def rows_of(runs: Sequence[Path], *, workers: int = 1) -> list[dict[str, Any]]:
    """:func:`run_row` of each run, on ``workers`` processes, in the order given."""
    for directory in runs:
        if not (directory / ROBUST_FILE).is_file() or not (directory / BEST_FILE).is_file():
            raise AnalysisInputError(f'{directory}: not a finished run folder (no robust.json '
                                     'or best.json)')
    if workers <= 1 or len(runs) <= 1:
        return [run_row(directory) for directory in runs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_row, runs))


def _fmt(value: float | None, digits: int = 1) -> str:
    if value is None:
        return ''
    if not math.isfinite(value):
        return 'inf'
    return f'{value:.{digits}f}'


def table_lines(rows: Sequence[dict[str, Any]], command: str) -> list[str]:
    """The Markdown table of ``rows``, with counts of successes by each reading under it."""
    lines = [f'Made by `{command}`.', '',
             '| run | selected by | displacement | path | path / displacement | reached the end '
             '(time) | strategy | contacts (left, right) | sensors (loss of median) | '
             'perturbed median: displacement, path | other engines: displacement, path |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for row in rows:
        sensors = row['sensors']
        loss = (f" ({100 * sensors['loss_share']:.0f} %)" if 'loss_share' in sensors else '')
        ended = (f"yes ({row['end_time_s']:.1f} s)" if row['end_time_s'] is not None else 'no')
        others = '; '.join(f"{name} {_fmt(v['displacement'])}, {_fmt(v['path'])}"
                           for name, v in row['other_engines'].items())
        lines.append(
            f"| `{row['run']}` | {row['selected_by']} | {_fmt(row['fitness']['displacement'])} "
            f"| {_fmt(row['fitness']['path'])} | {_fmt(row['path_over_displacement'], 2)} | "
            f"{ended} | {row['strategy']} | {row['contacts']} ({row['wall_contacts']['left']}, "
            f"{row['wall_contacts']['right']}) | {sensors['verdict']}{loss} | "
            f"{_fmt(row['perturbed_median']['displacement'])}, "
            f"{_fmt(row['perturbed_median']['path'])} | {others} |")
    lines += ['', *summary_lines(rows)]
    return lines


def summary_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    """How many bests reach 150 by each reading, how many of those reach the end, and their
    ways with the walls and the sensors; for runs of the paper's scale, Fisher's exact test of
    the count against the paper's 14 of 20."""
    hits, runs = PAPER_REACHED
    paper_scale = bool(rows) and all(
        (row.get('population'), row.get('generations'), row.get('scene')) ==
        (PAPER.population, PAPER.generations, PAPER.trial.scene) for row in rows)
    out = []
    for reading in READINGS:
        winners = [row for row in rows if row['fitness'][reading] >= REACHED_FITNESS]
        ended = [row for row in winners if row['reached_end']]
        kinds: dict[str, int] = {}
        for row in winners:
            kinds[row['contacts']] = kinds.get(row['contacts'], 0) + 1
        users = sum(row['sensors'].get('relies_on_sensors', False) for row in winners)
        robust = sum(row['perturbed_median'][reading] >= REACHED_FITNESS
                     and all(v[reading] >= REACHED_FITNESS
                             for v in row['other_engines'].values()) for row in winners)
        ways = ', '.join(f'{count} {kind}' for kind, count in sorted(kinds.items()))
        test = (f"; against the paper's {hits} of {runs} (Fisher's exact test, two-sided): "
                f'p = {fisher_exact(len(winners), len(rows), hits, runs):.2g}'
                if paper_scale else '')
        out.append(f'- by {reading}: {len(winners)} of {len(rows)} reach 150{test}; '
                   f'{len(ended)} of them reach the end in the trial; robust by {reading}: '
                   f'{robust}; with the walls: {ways or "none"}; relying on their sensors (a '
                   f'third of the perturbed median lost without them): {users}')
    return out


def without_path(row: dict[str, Any]) -> dict[str, Any]:
    """A row as the JSON file keeps it: without the path's points (the figure's input)."""
    return {key: value for key, value in row.items() if key != 'path_xy'}


def draw_paths(rows: Sequence[dict[str, Any]], out: Path) -> Path | None:
    """Every run's centre-of-mass path in its scene, one panel each, walls in grey; None (and
    nothing drawn) for more than :data:`MAX_PANELS` runs, whose figure would be a poster."""
    if len(rows) > MAX_PANELS:
        return None
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    columns = min(5, max(1, len(rows)))
    lines = math.ceil(len(rows) / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(3.2 * columns, 2.2 * lines),
                                squeeze=False)
    scenes: dict[str, Scene] = {}
    for axis, row in zip(axes.flat, rows, strict=False):
        name = row['scene']
        if name not in scenes:
            scenes[name] = load_scene(name, length_m=row['length_m'])
        scene = scenes[name]
        for box in scene.boxes:
            (cx, cy, _), (hx, hy, _) = box.centre_m, box.half_extents_m
            axis.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, color='0.8'))
        xy = np.asarray(row['path_xy'])
        axis.plot(xy[:, 0], xy[:, 1], color='tab:blue', linewidth=0.8)
        axis.plot(xy[0, 0], xy[0, 1], 'o', color='tab:green', markersize=3)
        if not scene.planar_fitness:
            axis.axvline(scene.goal_distance_m, color='tab:red', linewidth=0.8, linestyle='--')
        axis.set_aspect('equal', adjustable='datalim')
        axis.set_title(f"{Path(row['run']).name}: {row['fitness']['displacement']:.0f} disp., "
                       f"{row['fitness']['path']:.0f} path", fontsize=8)
        axis.tick_params(labelsize=6)
    for axis in list(axes.flat)[len(rows):]:
        axis.set_visible(False)
    title = 'centre-of-mass paths of the bests (green: start; red dashes: the end, 7 L)'
    # A figure of one or two panels is narrower than the title: wrap it there.
    figure.suptitle(title if columns > 2 else title.replace(' (', '\n(', 1), fontsize=9)
    figure.tight_layout()
    return save_png(figure, out, 90)
