"""Best fitness per generation of every run of an experiment, as one PNG (matplotlib Agg).

``python -m snakebot_ros.evolution.plot EXPERIMENT_DIR OUT.png`` draws one line per run from its
``generations.csv`` and the dashed line of the success fitness (150: the corridor's end in 20 s).
"""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def read_best(path: Path) -> tuple[list[int], list[float]]:
    """Generations and best fitness from a run's ``generations.csv``."""
    with open(path, encoding='utf-8', newline='') as stream:
        rows = list(csv.DictReader(stream))
    return [int(row['generation']) for row in rows], [float(row['best']) for row in rows]


def plot_best_fitness(experiment: Path, png: Path) -> None:
    """Write the plot of best fitness per generation for all runs of ``experiment``."""
    import matplotlib
    matplotlib.use('Agg')  # files only: no display on a build machine or in CI
    import matplotlib.pyplot as plt

    success = 150.0
    summary_path = experiment / 'summary.json'
    if summary_path.exists():
        summary = json.loads(summary_path.read_text(encoding='utf-8'))
        success = float(summary['config']['success_fitness'])
    figure, axes = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    for path in sorted(experiment.glob('run_*/generations.csv')):
        generations, best = read_best(path)
        axes.plot(generations, best, marker='o', markersize=3, linewidth=1.4,
                  label=path.parent.name.replace('_', ' '))
    axes.axhline(success, color='black', linestyle='--', linewidth=1.0,
                 label=f'{success:g}: end of the corridor in 20 s')
    axes.set_xlabel('generation')
    axes.set_ylabel('best fitness')
    axes.set_title(f'Best fitness per generation: {experiment.name}')
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8, loc='best')
    figure.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    """Command line: experiment directory and PNG path."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print('usage: python -m snakebot_ros.evolution.plot EXPERIMENT_DIR OUT.png',
              file=sys.stderr)
        return 2
    plot_best_fitness(Path(args[0]), Path(args[1]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
