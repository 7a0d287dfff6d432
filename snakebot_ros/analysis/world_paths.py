"""Where a gait goes in perturbed worlds, on every engine: one picture, seen from above
(``analyze --paths``).

For one genome, the centre of mass path and the final body of the nominal trial and of N
perturbed worlds (seeds ``seed * 1000 + i`` of a perturbation set, as ``evaluate --perturb``
draws them), one panel per engine over the scene's walls, each path labelled with its fitness.
A gait that is robust draws one bundle of paths; a chaotic one a fan, and where the fan stops
says which wall or corner holds it. The fitness and the heading (the direction of the centre of
mass's displacement, degrees from +X) of every trial go to a JSON file beside the picture.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.files import write_json
from snakebot_ros.genome import Genome
from snakebot_ros.perturb import PerturbationSet
from snakebot_ros.scene import Scene
from snakebot_ros.sim.robust import perturbed_trials
from snakebot_ros.sim.trial import run_trial


def one_trial(genome: Genome, trial: TrialConfig) -> dict[str, Any]:
    """A trial's fitness, centre-of-mass path (x, y) and final segment positions (x, y)."""
    result = run_trial(genome, trial)
    trace = result.trace
    assert trace is not None
    shift = trace.com[-1, :2] - trace.com[0, :2]
    return {'fitness': float(result.fitness), 'blew_up': bool(result.blew_up),
            'heading_deg': float(np.degrees(np.arctan2(shift[1], shift[0]))),
            'com': trace.com[:, :2], 'final': trace.positions[-1][:, :2]}


def paths(genome: Genome, base: TrialConfig, engines: Sequence[str],
          perturbations: PerturbationSet, seeds: Sequence[int],
          workers: int | None) -> dict[str, list[dict[str, Any]]]:
    """Every trial of ``base`` per engine: the nominal world first, then the perturbed ones."""
    trials = []
    for engine in engines:
        nominal = dataclasses.replace(base, physics=dataclasses.replace(base.physics,
                                                                        engine=engine))
        trials += [nominal, *perturbed_trials(nominal, perturbations, seeds)]
    with ProcessPoolExecutor(workers or os.cpu_count() or 1) as pool:
        outcomes = list(pool.map(one_trial, [genome] * len(trials), trials))
    found: dict[str, list[dict[str, Any]]] = {engine: [] for engine in engines}
    worlds: list[str | int] = ['nominal', *seeds] * len(engines)
    for trial, world, outcome in zip(trials, worlds, outcomes, strict=True):
        found[trial.physics.engine].append({'world': world, **outcome})
    return found


def draw(found: dict[str, list[dict[str, Any]]], scene: Scene, title: str, png: Path) -> None:
    """The paths of :func:`paths`, one panel per engine over ``scene``'s walls, into ``png``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from snakebot_ros.analysis.figures import draw_scene
    points = np.concatenate([t['com'] for trials in found.values() for t in trials] +
                            [np.array([[b.centre_m[0], b.centre_m[1]]]) for b in scene.boxes])
    width, height = np.ptp(points, axis=0) + 0.5
    n = len(found)
    if width > 2 * height:  # a corridor: panels one above the other
        figure, grid = plt.subplots(n, 1, figsize=(10, 0.8 + n * (8.5 * height / width + 1.2)),
                                    squeeze=False)
        axes = grid[:, 0]
    else:
        figure, grid = plt.subplots(1, n, figsize=(5.5 * n, 6), squeeze=False)
        axes = grid[0, :]
    for axis, (engine, trials) in zip(axes, found.items(), strict=True):
        draw_scene(axis, scene)
        for index, trial in enumerate(trials):
            label = f'{"nominal" if index == 0 else "world " + str(trial["world"])}: ' \
                    f'{trial["fitness"]:.0f}'
            (line,) = axis.plot(trial['com'][:, 0], trial['com'][:, 1],
                                linewidth=2.2 if index == 0 else 0.9, label=label, zorder=3)
            axis.plot(trial['final'][:, 0], trial['final'][:, 1], '.', markersize=3,
                      color=line.get_color(), zorder=4)
        median = float(np.median([t['fitness'] for t in trials[1:]])) if len(trials) > 1 \
            else trials[0]['fitness']
        axis.set_title(f'{engine}: nominal {trials[0]["fitness"]:.1f}, perturbed median '
                       f'{median:.1f}', fontsize=10)
        axis.set_aspect('equal')
        axis.set_xlabel('x (m)')
        axis.set_ylabel('y (m)')
        axis.legend(fontsize=6, ncol=3, loc='best', framealpha=0.6)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    figure.savefig(png, dpi=100, metadata={'Software': None})
    plt.close(figure)


def write_paths(found: dict[str, list[dict[str, Any]]], scene: Scene, png: Path, *,
                genome_path: str, scene_name: str, duration_s: float,
                perturbations: PerturbationSet, seed: int, seeds: Sequence[int]) -> Path:
    """The picture of :func:`draw` into ``png`` and the numbers of every trial into the JSON
    file of the same name, which is returned."""
    record = png.with_suffix('.json')
    png.parent.mkdir(parents=True, exist_ok=True)
    draw(found, scene, f'{genome_path} in {scene_name}: {len(seeds)} worlds of '
         f'{perturbations.name} (seed {seed})', png)
    write_json(record, {
        'genome': genome_path, 'scene': scene_name, 'duration_s': duration_s,
        'perturbation_set': perturbations.name,
        'seeds': list(seeds), 'engines': {
            engine: [{k: v for k, v in t.items() if k not in ('com', 'final')} for t in trials]
            for engine, trials in found.items()}})
    return record
