"""Convergence study of MuJoCo's settings: how fitness depends on time step, integrator and
solver iterations, with the chaos-floor method of ``physics_convergence.py``.

The reference gaits of ``physics_convergence.py`` (open-loop sidewinders and one that uses its
sensors), in the corridor and on the open plane, are scored at every setting and at a fine
reference (implicitfast, 0.5 ms, 50 iterations). The chaos floor is the reference with every
segment's mass changed by one part in a billion: no setting can be expected to agree with the
reference better than that. Contact softness (``contact_timeconst_s``) is a property of the
modelled material, not a numerical setting, so it is held at its default; MuJoCo keeps a contact's
time constant at least two steps long, which changes the physics at the coarsest steps. Run:

    .venv/bin/python studies/mujoco_convergence.py [--out results/mujoco_convergence]

It writes ``convergence.csv``, ``summary.txt`` and ``convergence.png`` there.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from snakebot_ros.analysis.validation import (STRONG, Job, Row, add_abs_error, chaos_floor,
                                              grid_jobs, plot_convergence, reference_fitness,
                                              reference_genomes, run_jobs, setting_errors,
                                              strong_gaits, study_parser, write_csv, write_text)
from snakebot_ros.config import MujocoSettings, PhysicsConfig, TrialConfig

Setting = tuple[str, float, int]
"""(integrator, time step in ms, solver iterations)."""
SETTINGS: Sequence[Setting] = (
    [('implicitfast', dt, 20) for dt in (1, 2, 4, 5, 8, 10, 20)]
    + [('implicitfast', 8, it) for it in (5, 50)]
    + [('implicit', 8, 20), ('euler', 2, 20), ('euler', 4, 20), ('euler', 8, 20)])
REFERENCE: Setting = ('implicitfast', 0.5, 50)
CHAOS: Setting = ('chaos', 0.5, 50)
SCENES = ('corridor', 'open')
MEASURE = ('fitness', 'seconds', 'max_period_speed_deg_s', 'blew_up')


def trial_config(scene: str, setting: Setting) -> TrialConfig:
    """The trial of one setting in ``scene`` (MuJoCo)."""
    integrator, dt_ms, iterations = setting
    settings = replace(MujocoSettings(),
                       integrator=REFERENCE[0] if integrator == 'chaos' else integrator,
                       timestep_s=dt_ms / 1000, iterations=iterations)
    config = TrialConfig(scene=scene, physics=PhysicsConfig(engine='mujoco', mujoco=settings))
    return chaos_floor(config) if integrator == 'chaos' else config


def jobs(settings: Sequence[Setting] = (REFERENCE, CHAOS, *SETTINGS)) -> list[Job]:
    """Every reference gait in every scene at every setting."""
    return grid_jobs(reference_genomes(), SCENES, settings, trial_config,
                     lambda s: {'integrator': s[0], 'timestep_ms': s[1], 'iterations': s[2]},
                     MEASURE)


def label(setting: Setting) -> str:
    """Short name of a setting."""
    return f'{setting[0]}/{setting[1]:g}ms/{setting[2]}it'


def _setting(row: Row) -> Setting:
    return str(row['integrator']), float(row['timestep_ms']), int(row['iterations'])


def report(rows: list[Row], out: Path,
           settings: Sequence[Setting] = (REFERENCE, CHAOS, *SETTINGS)) -> None:
    """Write ``convergence.csv``, ``summary.txt`` and ``convergence.png`` in ``out`` and print
    the table; ``settings`` starts with the reference and the chaos floor."""
    ref = reference_fitness(rows, lambda r: _setting(r) == REFERENCE)
    add_abs_error(rows, ref)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / 'convergence.csv')
    strong = strong_gaits(ref)
    lines = [f'{"setting":<26}{"mean |err|":>11}{"max |err|":>10}{"bias":>8}{"strong %":>10}'
             f'{"s/trial":>9}{"max speed":>11}{"blow-ups":>9}']
    summary = []
    for setting in settings:
        errors = setting_errors([r for r in rows if _setting(r) == setting], ref, strong)
        summary.append((setting, errors.mean_abs, errors.seconds))
        lines.append(f'{label(setting):<26}{errors.mean_abs:>11.2f}{errors.max_abs:>10.2f}'
                     f'{errors.bias:>8.2f}{errors.strong_pct:>10.2f}{errors.seconds:>9.3f}'
                     f'{errors.max_speed_deg_s:>11.0f}{errors.blow_ups:>9d}')
    lines.append(f'strong gaits (reference fitness >= {STRONG:.0f}): '
                 + ', '.join(f'{g} {sc} ({ref[(g, sc)]:.1f})' for g, sc in sorted(strong)))
    write_text(lines, out / 'summary.txt')
    series = {integrator: [(st[1], e, t) for st, e, t in summary[2:]
                           if st[0] == integrator and st[2] == 20]
              for integrator in ('implicitfast', 'euler')}
    gaits = len({r['gait'] for r in rows})
    plot_convergence(series, summary[1][1], 'MuJoCo: fitness error against a 0.5 ms '
                     f'implicitfast reference ({gaits} gaits x 2 scenes)',
                     out / 'convergence.png')
    print(f'wrote {out}/convergence.csv, summary.txt and convergence.png')


def main(argv: Sequence[str] | None = None) -> None:
    """Run the study and print its table."""
    args = study_parser(__doc__.split('\n')[0], out='results/mujoco_convergence').parse_args(argv)
    report(run_jobs(jobs(), workers=args.workers), args.out)


if __name__ == '__main__':
    main()
