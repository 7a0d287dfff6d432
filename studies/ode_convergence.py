"""Convergence study of the ODE engine's settings: how fitness depends on the stepper, the time
step and quickstep's iterations, with the chaos-floor method of ``physics_convergence.py``.

The reference gaits of ``physics_convergence.py`` (open-loop sidewinders of both directions and
one that uses its sensors), in the corridor and on the open plane, are scored at every setting and
at a fine reference (the direct ``step`` solver at 0.5 ms). The chaos floor is the reference with
every segment's mass changed by one part in a billion: no setting can be expected to agree with
the reference better than that. Contact softness (ERP, CFM) is a property of the modelled
material, held at its default. Besides the error, each row gives the cost of a trial and the
fastest joint motion of any period (the servos' limit is 100 deg/s: a stepper that does not hold
its motor constraints lets the joints run faster). The gaits evolution starts from are not
gentle: the random trees of a generation 0 slam joints against their stops and fold the body
onto itself, so every setting also scores 40 of them in the corridor, counting blow-ups and the
largest joint angle reached (the stops are at 55 degrees), with rigid stops and, for three steps,
ODE's default soft ones. Run:

    .venv/bin/python studies/ode_convergence.py [--out results/ode_convergence]

It writes ``convergence.csv``, ``stability.csv``, ``summary.txt`` and ``convergence.png`` there.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from snakebot_ros.analysis.validation import (STRONG, Job, Row, SettingErrors, add_abs_error,
                                              chaos_floor, grid_jobs, plot_convergence,
                                              reference_fitness, reference_genomes, run_jobs,
                                              setting_errors, strong_gaits, study_parser,
                                              write_csv, write_text)
from snakebot_ros.config import OdeSettings, PhysicsConfig, TrialConfig
from snakebot_ros.evolution.config import PAPER
from snakebot_ros.evolution.operators import initial_population
from snakebot_ros.genome import Genome

Setting = tuple[str, str, float, int, bool]
"""(solver, actuator, time step in ms, quickstep iterations, soft stops: ODE's default stop
ERP and CFM instead of rigid stops)."""
SETTINGS: list[Setting] = (
    [('step', 'universal', dt, 20, False) for dt in (1, 2, 4, 5, 8, 10, 40 / 3, 20, 40)]
    + [('step', 'universal', dt, 20, True) for dt in (8, 10, 40 / 3)]
    + [('quickstep', 'universal', dt, 20, False) for dt in (2, 4, 8, 10, 20)]
    + [('quickstep', 'universal', 8, it, False) for it in (50, 100, 200)]
    + [('step', 'amotor_euler', dt, 20, False) for dt in (4, 8, 10)])
REFERENCE: Setting = ('step', 'universal', 0.5, 20, False)
CHAOS: Setting = ('chaos', 'universal', 0.5, 20, False)
RANDOM_GENOMES = 40
"""Generation 0 of a paper run (seed 0): random trees, scored in the corridor at every setting
for blow-ups and for how far their joints are forced past the stops."""
SCENES = ('corridor', 'open')
MEASURE = ('fitness', 'cpu_seconds', 'max_period_speed_deg_s', 'max_angle_deg', 'blew_up')


def random_genomes() -> list[Genome]:
    """The first :data:`RANDOM_GENOMES` of a paper run's generation 0."""
    config = replace(PAPER, population=RANDOM_GENOMES)
    return initial_population(np.random.default_rng(PAPER.run_seed(0)), config)


def trial_config(scene: str, setting: Setting) -> TrialConfig:
    """The trial of one setting in ``scene`` (ODE)."""
    solver, actuator, dt_ms, iterations, soft = setting
    settings = replace(OdeSettings(), solver=REFERENCE[0] if solver == 'chaos' else solver,
                       actuator=actuator, timestep_s=dt_ms / 1000, iterations=iterations)
    if soft:
        settings = replace(settings, stop_erp=0.2, stop_cfm=1e-5)
    config = TrialConfig(scene=scene, physics=PhysicsConfig(engine='ode', ode=settings))
    return chaos_floor(config) if solver == 'chaos' else config


def _labels(setting: Setting) -> dict[str, object]:
    solver, actuator, dt_ms, iterations, soft = setting
    return {'solver': solver, 'actuator': actuator, 'timestep_ms': dt_ms,
            'iterations': iterations, 'soft_stops': soft}


def jobs(settings: Sequence[Setting] = (REFERENCE, CHAOS, *SETTINGS)) -> list[Job]:
    """Every reference gait in every scene at every setting."""
    return grid_jobs(reference_genomes(), SCENES, settings, trial_config, _labels, MEASURE)


def random_jobs(settings: Sequence[Setting] = SETTINGS,
                count: int = RANDOM_GENOMES) -> list[Job]:
    """The first ``count`` random genomes (gaits ``random N``) in the corridor at every
    setting."""
    genomes = {f'random {i}': genome for i, genome in enumerate(random_genomes()[:count])}
    return grid_jobs(genomes, ('corridor',), settings, trial_config, _labels, MEASURE)


def label(setting: Setting) -> str:
    """Short name of a setting."""
    solver, actuator, dt, iterations, soft = setting
    return (f'{solver}{"/amotor" if actuator == "amotor_euler" else ""}/{dt:.3g}ms'
            + (f'/{iterations}it' if solver == 'quickstep' else '')
            + ('/soft stops' if soft else ''))


def _label_rows(rows: list[Row]) -> None:
    for row in rows:
        row['setting'] = label((row['solver'], row['actuator'], row['timestep_ms'],
                                row['iterations'], row['soft_stops']))


def report(rows: list[Row], stability: list[Row], out: Path,
           settings: Sequence[Setting] = (REFERENCE, CHAOS, *SETTINGS),
           random_count: int = RANDOM_GENOMES) -> None:
    """Write ``convergence.csv``, ``stability.csv``, ``summary.txt`` and ``convergence.png``
    in ``out`` and print the table: ``rows`` are the reference gaits' (``settings`` starts
    with the reference and the chaos floor), ``stability`` the random genomes'."""
    _label_rows(rows)
    _label_rows(stability)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(stability, out / 'stability.csv')
    ref = reference_fitness(rows, lambda r: r['setting'] == label(REFERENCE))
    add_abs_error(rows, ref)
    write_csv(rows, out / 'convergence.csv')
    strong = strong_gaits(ref)
    lines = [f'{"setting":<30}{"mean |err|":>11}{"max |err|":>10}{"bias":>8}{"strong %":>10}'
             f'{"CPU s/trial":>12}{"max speed":>11}{"blow-ups":>9}   random genomes: '
             f'{"blow-ups":>8}{"angle p90":>10}{"max":>7}{"CPU s":>7}']
    summary: dict[Setting, SettingErrors] = {}
    for setting in settings:
        errors = setting_errors([r for r in rows if r['setting'] == label(setting)], ref,
                                strong, seconds_key='cpu_seconds')
        summary[setting] = errors
        line = (f'{label(setting):<30}{errors.mean_abs:>11.2f}{errors.max_abs:>10.2f}'
                f'{errors.bias:>8.2f}{errors.strong_pct:>10.2f}{errors.seconds:>12.3f}'
                f'{errors.max_speed_deg_s:>11.0f}{errors.blow_ups:>9d}')
        wild = [r for r in stability if r['setting'] == label(setting)]
        if wild:
            angles = [float(r['max_angle_deg']) for r in wild]
            line += (f'   {"":16}{sum(bool(r["blew_up"]) for r in wild):>8d}'
                     f'{np.percentile(angles, 90):>10.1f}{max(angles):>7.1f}'
                     f'{np.mean([float(r["cpu_seconds"]) for r in wild]):>7.3f}')
        lines.append(line)
    lines.append(f'strong gaits (reference fitness >= {STRONG:.0f}): '
                 + ', '.join(f'{g} {sc} ({ref[(g, sc)]:.1f})' for g, sc in sorted(strong)))
    lines.append(f"random genomes: {random_count} of a paper run's generation 0 in the "
                 'corridor; angle: the largest |joint angle| of a trial (stops at 55 deg)')
    write_text(lines, out / 'summary.txt')
    series = {name: [(st[2], summary[st].mean_abs, summary[st].seconds) for st in settings
                     if st in SETTINGS and st[0] == solver and st[1] == 'universal'
                     and st[3] == 20 and not st[4]]
              for name, solver in (('step (Dantzig LCP)', 'step'),
                                   ('quickstep, 20 iterations', 'quickstep'))}
    gaits = len({r['gait'] for r in rows})
    plot_convergence(series, summary[CHAOS].mean_abs, 'ODE: fitness error against a 0.5 ms '
                     f'step reference ({gaits} gaits x 2 scenes)', out / 'convergence.png')
    print(f'wrote {out}/convergence.csv, summary.txt and convergence.png')


def main(argv: Sequence[str] | None = None) -> None:
    """Run the study and print its table."""
    args = study_parser(__doc__.split('\n')[0], out='results/ode_convergence').parse_args(argv)
    report(run_jobs(jobs(), workers=args.workers),
           run_jobs(random_jobs(), workers=args.workers), args.out)


if __name__ == '__main__':
    main()
