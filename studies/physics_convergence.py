"""Convergence study of the physics settings: how fitness depends on sub-steps and solver.

The gait of a 15-sphere chain is chaotic: tiny integration differences grow until two runs of the
same genome part ways. What matters for evolution is that fitness, the quantity being optimised,
is close to what a much finer integration gives. For several reference gaits (open-loop
sidewinders of both directions and of different frequency, wavelength and amplitude, and one that
uses its sensors) in the corridor and on the open plane, this script scores each genome at every
setting and at a fine-step reference (Dantzig solver, 80 sub-steps = 0.5 ms), and prints the mean
and worst error, the mean signed error (a bias), the wall time of a trial and the worst per-period
joint speed. It also measures the chaos floor: the same reference run with every segment's mass
changed by one part in a billion. No setting can be expected to agree with the reference better
than that floor. Run:

    .venv/bin/python studies/physics_convergence.py [--out results/physics_convergence]

It writes ``convergence.csv`` and ``convergence.png`` there.
"""
from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from snakebot_ros.analysis.validation import (STRONG, Job, Row, add_abs_error, chaos_floor,
                                              grid_jobs, plot_convergence, reference_fitness,
                                              reference_genomes, run_jobs, setting_errors,
                                              strong_gaits, study_parser, write_csv)
from snakebot_ros.config import PhysicsConfig, TrialConfig

Setting = tuple[str, int, int]
"""(solver, sub-steps of the 40 ms period, solver iterations)."""
SETTINGS: list[Setting] = ([('dantzig', s, 50) for s in (2, 4, 5, 8, 10, 20, 40)]
                           + [('pgs', s, 50) for s in (5, 10, 20)] + [('pgs', 10, 200)])
REFERENCE: Setting = ('dantzig', 80, 50)
CHAOS: Setting = ('chaos', 80, 50)
"""The reference with masses scaled by 1 + 1e-9."""
SCENES = ('corridor', 'open')
MEASURE = ('fitness', 'seconds', 'max_period_speed_deg_s', 'blew_up')


def trial_config(scene: str, setting: Setting) -> TrialConfig:
    """The trial of one setting in ``scene`` (PyBullet)."""
    solver, substeps, iterations = setting
    physics = PhysicsConfig(solver='dantzig' if solver == 'chaos' else solver, substeps=substeps,
                            solver_iterations=iterations)
    config = TrialConfig(scene=scene, physics=physics)
    return chaos_floor(config) if solver == 'chaos' else config


def jobs(settings: Sequence[Setting] = (REFERENCE, CHAOS, *SETTINGS)) -> list[Job]:
    """Every reference gait in every scene at every setting."""
    return grid_jobs(reference_genomes(), SCENES, settings, trial_config,
                     lambda s: {'solver': s[0], 'substeps': s[1], 'iterations': s[2]}, MEASURE)


def _setting(row: Row) -> tuple[object, ...]:
    return row['solver'], row['substeps'], row['iterations']


def read_rows(path: Path) -> list[Row]:
    """The rows of a ``convergence.csv``, typed again."""
    with open(path, newline='') as fh:
        return [{k: (v if k in ('gait', 'scene', 'solver') else
                     v == 'True' if k == 'blew_up' else float(v) if '.' in v else int(v))
                 for k, v in r.items()} for r in csv.DictReader(fh)]


def report(rows: list[Row], out: Path,
           settings: Sequence[Setting] = (REFERENCE, CHAOS, *SETTINGS)) -> None:
    """Write ``convergence.csv`` and ``convergence.png`` in ``out`` and print the table;
    ``settings`` starts with the reference and the chaos floor."""
    ref = reference_fitness(rows, lambda r: _setting(r) == REFERENCE)
    add_abs_error(rows, ref)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / 'convergence.csv')
    strong = strong_gaits(ref)
    print(f'{"setting":<18}{"dt ms":>7}{"mean |err|":>12}{"max |err|":>11}{"bias":>8}'
          f'{"strong %":>10}{"s/trial":>9}{"max speed":>11}')
    summary = []
    for setting in settings:
        errors = setting_errors([r for r in rows if _setting(r) == setting], ref, strong)
        label = f'{setting[0]}/{setting[1]}' + (f'/{setting[2]}it' if setting[0] == 'pgs' else '')
        summary.append((label, 40 / setting[1], errors.mean_abs, errors.max_abs, errors.seconds,
                        errors.max_speed_deg_s))
        print(f'{label:<18}{40 / setting[1]:>7.2f}{errors.mean_abs:>12.2f}'
              f'{errors.max_abs:>11.2f}{errors.bias:>8.2f}{errors.strong_pct:>10.2f}'
              f'{errors.seconds:>9.2f}{errors.max_speed_deg_s:>11.0f}')
    series = {solver: [(p[1], p[2], p[4]) for p, st in zip(summary, settings, strict=True)
                       if st[0] == solver and st[2] == 50 and st != REFERENCE]
              for solver in ('dantzig', 'pgs')}
    gaits = len({r['gait'] for r in rows})
    plot_convergence(series, summary[1][2], 'Fitness error against a 0.5 ms Dantzig reference '
                     f'({gaits} gaits x 2 scenes)', out / 'convergence.png')
    print(f'strong gaits (reference fitness >= {STRONG:.0f}): '
          + ', '.join(f'{g} {sc}' for g, sc in sorted(strong)))
    print(f'wrote {out / "convergence.csv"} and {out / "convergence.png"}')


def main(argv: Sequence[str] | None = None) -> None:
    """Run the study and print its table."""
    parser = study_parser(__doc__.split('\n')[0], out='results/physics_convergence')
    parser.add_argument('--from-csv', action='store_true',
                        help='re-analyse OUT/convergence.csv instead of simulating again')
    args = parser.parse_args(argv)
    rows = (read_rows(args.out / 'convergence.csv') if args.from_csv
            else run_jobs(jobs(), workers=args.workers))
    report(rows, args.out)


if __name__ == '__main__':
    main()
