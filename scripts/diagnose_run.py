"""Why a run does or does not clear the corridor, from the run itself.

For a run directory (``results/evolution/paper/run_00``), from its ``generations.csv``,
``best_gen_XXX.json`` files and last checkpoint, and one re-simulation of its best genome in
the run's nominal world:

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

Writes ``diagnostics.json`` and ``diagnostics.png`` into ``--out`` (default: the run directory).
Given several runs (a shell glob), each gets its own files in its directory, and ``--table
DIR`` writes one row per run to ``DIR/diagnostics.md`` and ``DIR/diagnostics.json``.

Run: ``.venv/bin/python scripts/diagnose_run.py RUN_DIR... [--out DIR] [--table DIR]``.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.analysis.runs import load_run, trial_config
from snakebot_ros.files import read_json_object, script_command, write_json, write_report
from snakebot_ros.genome import Genome, genome_from_dict, load_genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.sim.trial import run_trial

PROG = 'diagnose_run'


def _constants(tree: tuple[object, ...]) -> list[float]:
    return [float(node) for node in tree if isinstance(node, float)]


def _new_offspring_share(run_dir: Path) -> tuple[list[dict[str, str]], list[float] | None]:
    """The run's statistics rows, and the share of bred offspring per generation that needed a
    trial (None when every genome is scored again each generation, in fresh worlds: the count
    of trials then says nothing about novelty)."""
    experiment = json.loads((run_dir / 'config.json').read_text())['config']
    population, elite = int(experiment['population']), int(experiment['elite'])
    with open(run_dir / 'generations.csv', newline='') as fh:
        rows = list(csv.DictReader(fh))
    if experiment.get('robust_fresh', True) and int(experiment.get('robust_worlds', 0) or 0) > 0:
        return rows, None
    share = [int(r['evaluations']) / (population if int(r['generation']) == 0 else
                                      population - elite) for r in rows]
    return rows, share


def _history(run_dir: Path, rows: list[dict[str, str]]
             ) -> tuple[list[tuple[int, int]], list[dict[str, Any]]]:
    """The best genome's tree sizes per generation, and the operators of each new best."""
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
    return sizes, improvements


def _final_population(run_dir: Path) -> dict[str, Any]:
    checkpoint = run_dir / 'checkpoint.json'
    if not checkpoint.is_file():
        return {}
    genomes = [genome_from_dict(item, source=str(checkpoint), max_range_cm=float('inf'))
               for item in json.loads(checkpoint.read_text())['population']]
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


def travelling_wave(genome: Genome) -> dict[str, bool]:
    """Whether each tree's command depends on the joint's place along the body: it uses
    ``segment_id``, or (vertical) ``adf``, the horizontal tree's value, when that one does. (A
    firing ``lrf`` differs from segment to segment too; ``sensors_fired`` says whether it can.)"""
    horizontal = uses(genome.horizontal, 'segment_id')
    return {'horizontal': horizontal,
            'vertical': uses(genome.vertical, 'segment_id')
            or (horizontal and uses(genome.vertical, 'adf'))}


def diagnose(run_dir: Path) -> tuple[dict[str, Any], np.ndarray, list[dict[str, str]]]:
    """One run's diagnostics, the speeds (rad/s) its best genome's commands ask, and the
    run's statistics rows (for the figure)."""
    config = trial_config(load_run(run_dir))
    rows, new_share = _new_offspring_share(run_dir)
    sizes, improvements = _history(run_dir, rows)
    best = load_genome(run_dir / 'best.json')
    result = run_trial(best, config)
    blind = run_trial(best, config, ablate_lrf=True, full_trace=False)
    assert result.trace is not None
    commands = result.trace.commands
    # The speed each period's command change asks.
    asked = np.abs(np.diff(commands, axis=0)) / config.period_s
    rate = best.max_rate_deg_s
    binding = (float(np.mean(asked >= math.radians(rate) * (1.0 - 1e-9)))
               if rate is not None else None)
    robust = read_json_object(run_dir / 'robust.json') or {}
    report = {
        'run': str(run_dir), 'engine': config.physics.engine,
        'best_fitness': result.fitness, 'recorded_fitness': best.fitness,
        'speed_cm_s': result.speed_cm_s,
        'perturbed_median': robust.get('median'),
        'blind_fitness': blind.fitness,
        'uses_lrf': bool(uses(best.horizontal, 'lrf') or uses(best.vertical, 'lrf')),
        'sensors_fired': int(result.trace.fired.any(axis=0).sum()),
        'sensors': int(result.trace.fired.shape[1]),
        'travelling_wave': travelling_wave(best),
        'new_offspring_share': new_share,
        'best_tree_sizes': sizes,
        'improvements': improvements,
        'final_population': _final_population(run_dir),
        'command_speed_over_limit_share': float(np.mean(asked > config.robot.max_speed_rad_s)),
        'command_speed_p95_deg_s': float(np.degrees(np.percentile(asked, 95))),
        'max_rate_deg_s': rate,
        'rate_limit_binding_share': binding,
        'wall_contacts': result.wall_contacts,
        'servo_top_speed_rad_s': config.robot.max_speed_rad_s,
    }
    return report, asked, rows


def _figure(report: dict[str, Any], rows: list[dict[str, str]], asked: np.ndarray,
            max_speed_rad_s: float, out: Path) -> None:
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
    if report['new_offspring_share'] is not None:
        ax1b = ax1.twinx()
        ax1b.plot(generations, report['new_offspring_share'], color='grey', ls=':',
                  label='new offspring share')
        ax1b.set_ylim(0, 1.05)
        ax1b.set_ylabel('share of bred offspring that were new')
    ax1.legend(loc='upper left', fontsize=8)
    ax2.hist(np.degrees(asked.ravel()), bins=60, color='tab:blue')
    ax2.axvline(math.degrees(max_speed_rad_s), color='red', ls='--',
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
    fig.savefig(out / 'diagnostics.png', dpi=110)
    plt.close(fig)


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
            f'| {"yes" if r["uses_lrf"] else "no"} | {r["sensors_fired"]} of {r["sensors"]} '
            f'| {r["blind_fitness"]:.1f} '
            f'| {contacts.get("left", 0)} / {contacts.get("right", 0)} '
            f'| {final.get("distinct_genomes", "-")} of {final.get("population", "-")} '
            f'| {_share(r["new_offspring_share"][-1] if r["new_offspring_share"] else None)} '
            f'| {r["improvements"][-1]["operators"] if r["improvements"] else "-"} |')
    lines += ['', f'Made by `{command}`. "Nominal fitness" is one trial in the run\'s nominal '
              'world (a robust-mode run records a mean over perturbed worlds instead); '
              '"perturbed median" is from the run\'s `robust.json`; "blind" is the nominal '
              'trial with `lrf` held at 0; "varies along the body": the tree uses `segment_id` '
              '(the vertical one also through `adf`), so a travelling wave is possible; shares '
              'are of joint-periods. A run that scores every genome again in fresh worlds each '
              'generation has no count of new offspring (`-`).']
    return lines


def main(argv: list[str] | None = None) -> int:
    """Diagnose one run or several."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n')[0])
    parser.add_argument('runs', type=Path, nargs='+', metavar='RUN_DIR')
    parser.add_argument('--out', type=Path, default=None,
                        help="where one run's diagnostics go (default: the run directory)")
    parser.add_argument('--table', type=Path, default=None, metavar='DIR',
                        help='also write one row per run to DIR/diagnostics.md and .json')
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        if not (run_dir / 'generations.csv').is_file() or not (run_dir / 'best.json').is_file():
            print(f'{PROG}: error: {run_dir}: not a finished run directory (no generations.csv '
                  'or best.json)', file=sys.stderr)
            return 2
    if args.out is not None and len(args.runs) > 1:
        print(f'{PROG}: error: --out takes one run; several runs write into their own '
              'directories', file=sys.stderr)
        return 2
    reports = []
    for run_dir in args.runs:
        out = args.out or run_dir
        out.mkdir(parents=True, exist_ok=True)
        report, asked, rows = diagnose(run_dir)
        write_json(out / 'diagnostics.json', report)
        _figure(report, rows, asked, report['servo_top_speed_rad_s'], out)
        print(json.dumps({k: v for k, v in report.items() if k not in ('new_offspring_share',
                                                                      'best_tree_sizes')}))
        reports.append(report)
    if args.table is not None:
        args.table.mkdir(parents=True, exist_ok=True)
        command = script_command(PROG, argv)
        write_report(args.table, 'diagnostics.md', table_lines(reports, command),
                     'diagnostics.json', {'command': command, 'runs': reports})
    return 0


if __name__ == '__main__':
    sys.exit(main())
