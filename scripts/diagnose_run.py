"""Why a run does or does not clear the corridor, from the run itself (issue 10, item 4).

For a run directory (``results/evolution/paper/run_00``), from its ``generations.csv``,
``best_gen_XXX.json`` files and last checkpoint, and one re-simulation of its best genome:

- how many bred offspring per generation were new genomes (needed a trial), the rest copies of
  genomes already scored: a measure of how fast the search stops exploring;
- which operators made each new best (crossover or copy of which component, mutation, jitter);
- the best genome's tree sizes per generation, and the final population's distinct genomes,
  tree sizes and numeric constants (range, share outside the initial [0, 2]);
- how often the best genome's commands ask a servo for more than its top speed (the waves it
  evolves are flattened by the servos then), and how much of its fitness rests on its sensors.

Writes ``diagnostics.json`` and ``diagnostics.png`` into ``--out`` (default: the run directory).
Run: ``.venv/bin/python scripts/diagnose_run.py RUN_DIR [--out DIR]``.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from snakebot_ros.analysis.runs import load_run, trial_config
from snakebot_ros.genome import genome_from_dict, load_genome
from snakebot_ros.sim.trial import run_trial


def _constants(tree: tuple[object, ...]) -> list[float]:
    return [float(node) for node in tree if isinstance(node, float)]


def main() -> int:
    """Diagnose one run."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('run', type=Path)
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args()
    run_dir: Path = args.run
    if not (run_dir / 'generations.csv').is_file():
        print(f'diagnose_run: error: {run_dir}: not a run directory (no generations.csv)',
              file=sys.stderr)
        return 2
    out = args.out or run_dir
    out.mkdir(parents=True, exist_ok=True)
    config = trial_config(load_run(run_dir))
    experiment = json.loads((run_dir / 'config.json').read_text())['config']
    population, elite = int(experiment['population']), int(experiment['elite'])
    with open(run_dir / 'generations.csv', newline='') as fh:
        rows = list(csv.DictReader(fh))
    new_share = [int(r['evaluations']) / (population if int(r['generation']) == 0 else
                                          population - elite) for r in rows]
    sizes = []
    improvements = []
    previous = -math.inf
    for r in rows:
        path = run_dir / f'best_gen_{int(r["generation"]):03d}.json'
        if path.is_file():
            g = load_genome(path)
            sizes.append((len(g.horizontal), len(g.vertical)))
            if float(r['best']) > previous:
                # Which operators made the new best (recorded from this version on).
                improvements.append({'generation': int(r['generation']),
                                     'best': float(r['best']),
                                     'operators': (g.provenance or {}).get(
                                         'operators', 'initial population'
                                         if int(r['generation']) == 0 else 'not recorded')})
        previous = max(previous, float(r['best']))
    final: dict[str, object] = {}
    checkpoint = run_dir / 'checkpoint.json'
    if checkpoint.is_file():
        genomes = [genome_from_dict(item, source=str(checkpoint), max_range_cm=float('inf'))
                   for item in json.loads(checkpoint.read_text())['population']]
        keys = {(g.horizontal, g.vertical, g.lrf) for g in genomes}
        constants = [c for g in genomes for c in _constants(g.horizontal) + _constants(g.vertical)]
        final = {'distinct_genomes': len(keys), 'population': len(genomes),
                 'tree_sizes_median': float(np.median([len(g.horizontal) + len(g.vertical)
                                                       for g in genomes])),
                 'constants': len(constants),
                 'constants_min': min(constants, default=math.nan),
                 'constants_max': max(constants, default=math.nan),
                 'constants_outside_0_2': float(np.mean([not 0 <= c <= 2 for c in constants]))
                 if constants else 0.0}
    best = load_genome(run_dir / 'best.json')
    result = run_trial(best, config)
    blind = run_trial(best, config, ablate_lrf=True, full_trace=False)
    assert result.trace is not None
    commands = result.trace.commands
    asked = np.abs(np.diff(commands, axis=0)) / config.period_s
    saturated = float(np.mean(asked > config.robot.max_speed_rad_s))
    report = {
        'run': str(run_dir), 'engine': config.physics.engine,
        'best_fitness': result.fitness, 'recorded_fitness': best.fitness,
        'blind_fitness': blind.fitness,
        'new_offspring_share': new_share,
        'best_tree_sizes': sizes,
        'improvements': improvements,
        'final_population': final,
        'command_speed_over_limit_share': saturated,
        'command_speed_p95_deg_s': float(np.degrees(np.percentile(asked, 95))),
        'wall_contacts': result.wall_contacts,
    }
    (out / 'diagnostics.json').write_text(json.dumps(report, indent=2) + '\n')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
    generations = [int(r['generation']) for r in rows]
    ax1.plot(generations, [float(r['best']) for r in rows], label='best')
    ax1.plot(generations, [float(r['mean']) for r in rows], label='mean')
    ax1.axhline(150, color='green', ls='--', lw=1)
    ax1.set_xlabel('generation')
    ax1.set_ylabel('fitness')
    ax1b = ax1.twinx()
    ax1b.plot(generations, new_share, color='grey', ls=':', label='new offspring share')
    ax1b.set_ylim(0, 1.05)
    ax1b.set_ylabel('share of bred offspring that were new')
    ax1.legend(loc='upper left', fontsize=8)
    ax2.hist(np.degrees(asked.ravel()), bins=60, color='tab:blue')
    ax2.axvline(math.degrees(config.robot.max_speed_rad_s), color='red', ls='--',
                label='servo top speed (100 deg/s)')
    ax2.set_yscale('log')
    ax2.set_xlabel("speed the best genome's commands ask (deg/s)")
    ax2.legend(fontsize=8)
    fig.suptitle(f'{run_dir}: best {result.fitness:.1f}, {100 * saturated:.0f} % of joint-periods '
                 'ask more than the servos give')
    fig.tight_layout()
    fig.savefig(out / 'diagnostics.png', dpi=110)
    print(json.dumps({k: v for k, v in report.items() if k not in ('new_offspring_share',
                                                                  'best_tree_sizes')}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
