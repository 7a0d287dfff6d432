"""Best fitness per generation of every run of an experiment, as one PNG (matplotlib Agg).

``python -m snakebot_ros.evolution.plot EXPERIMENT_DIR OUT.png`` draws one line per run from its
``generations.csv``, read checked (:func:`snakebot_ros.evolution.stats.read_generations`), and
the dashed line of the experiment's success fitness (its configuration's ``success_fitness``,
:data:`snakebot_ros.sim.fitness.REACHED_FITNESS` when it records none). A damaged file is one
line on stderr naming it and the line or field, exit status 2, and no PNG is written.
"""
from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from snakebot_ros.evolution.stats import (EXPERIMENT_FILE, GENERATIONS_FILE, RUN_FOLDER_GLOB,
                                          SUMMARY_FILE, RunFileError, read_generations)
from snakebot_ros.sim.fitness import REACHED_FITNESS

PROG = 'plot'


def read_best(path: Path) -> tuple[list[int], list[float]]:
    """Generations and best fitness from a run's ``generations.csv``, checked: damage is a
    :class:`RunFileError` naming the file and the line."""
    columns = read_generations(path)
    return ([int(value) for value in columns['generation']],
            [float(value) for value in columns['best']])


def success_fitness(experiment: Path) -> float:
    """The success fitness the experiment's configuration records (``experiment.json``, or
    ``summary.json`` of an experiment without one), else
    :data:`~snakebot_ros.sim.fitness.REACHED_FITNESS`; a record that cannot be read, or whose
    ``config.success_fitness`` is not a positive finite number, is a :class:`RunFileError`."""
    for name in (EXPERIMENT_FILE, SUMMARY_FILE):
        path = experiment / name
        if not path.is_file():
            continue
        try:
            record = json.loads(path.read_text(encoding='utf-8'))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise RunFileError(f'{path}: unreadable ({error})') from None
        config = record.get('config') if isinstance(record, dict) else None
        if not isinstance(config, dict):
            raise RunFileError(f'{path}: no "config" object')
        if 'success_fitness' not in config:
            continue
        value = config['success_fitness']
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or value <= 0:
            raise RunFileError(f'{path}: config.success_fitness must be a positive number, got '
                               f'{value!r}')
        return float(value)
    return REACHED_FITNESS


def success_words(experiment: Path, success: float) -> str:
    """What the success line stands for: at 150, what 150 is in the scene the experiment's
    configuration records, by its fitness reading (``the end of the corridor``, ``7 L of planar
    displacement``); otherwise, or when the record names no usable scene, the success
    fitness."""
    from snakebot_ros.config import RobotConfig
    from snakebot_ros.scene import SceneError, load_scene

    if success != REACHED_FITNESS:
        return 'the success fitness'
    try:
        record = json.loads((experiment / EXPERIMENT_FILE).read_text(encoding='utf-8'))
        trial = record['config']['trial']
        scene = load_scene(trial['scene'], length_m=RobotConfig().length_m)
        words, _ = scene.goal_words(RobotConfig().length_m,
                                    trial.get('fitness_reading', 'displacement'))
    except (OSError, ValueError, KeyError, TypeError, SceneError):
        return 'the success fitness'
    return words if words != 'end of the corridor' else 'the end of the corridor'


def plot_best_fitness(experiment: Path, png: Path) -> None:
    """Write the plot of best fitness per generation for all runs of ``experiment``; every
    table is read, and checked, before anything is drawn or written."""
    success = success_fitness(experiment)
    tables = sorted(experiment.glob(f'{RUN_FOLDER_GLOB}/{GENERATIONS_FILE}'))
    curves = [(path.parent.name, *read_best(path)) for path in tables]
    figure = best_fitness_figure(curves, success, experiment.name,
                                 success_words(experiment, success))
    png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png)

    import matplotlib.pyplot as plt
    plt.close(figure)


def best_fitness_figure(curves: Sequence[tuple[str, Sequence[int], Sequence[float]]],
                        success: float, name: str, words: str = 'the success fitness') -> Any:
    """The figure of :func:`plot_best_fitness` (a matplotlib ``Figure``, not yet saved): a
    line per run of ``(run name, generations, best)``, whole generations on the axis, and the
    success line labelled with what it stands for (``words``)."""
    import matplotlib
    matplotlib.use('Agg')  # files only: no display on a build machine or in CI
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    figure, axes = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    for name, generations, best in curves:
        axes.plot(generations, best, marker='o', markersize=3, linewidth=1.4,
                  label=name.replace('_', ' '))
    axes.axhline(success, color='black', linestyle='--', linewidth=1.0,
                 label=f'{success:g}: {words}')
    axes.set_xlabel('generation')
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes.set_ylabel('best fitness')
    axes.set_title(f'Best fitness per generation: {name}')
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8, loc='best')
    figure.tight_layout()
    return figure


def main(argv: list[str] | None = None) -> int:
    """Command line: experiment directory and PNG path."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print('usage: python -m snakebot_ros.evolution.plot EXPERIMENT_DIR OUT.png',
              file=sys.stderr)
        return 2
    try:
        plot_best_fitness(Path(args[0]), Path(args[1]))
    except RunFileError as error:
        print(f'{PROG}: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
