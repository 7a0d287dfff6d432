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

import argparse
import csv
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from physics_convergence import STRONG, plot_convergence, reference_genomes  # noqa: E402

from snakebot_ros.config import OdeSettings, PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.evolution.config import PAPER  # noqa: E402
from snakebot_ros.evolution.operators import initial_population  # noqa: E402
from snakebot_ros.genome import Genome  # noqa: E402
from snakebot_ros.sim.trial import run_trial  # noqa: E402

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


def random_genomes() -> list[Genome]:
    """The first :data:`RANDOM_GENOMES` of a paper run's generation 0."""
    config = replace(PAPER, population=RANDOM_GENOMES)
    return initial_population(np.random.default_rng(PAPER.run_seed(0)), config)


def one(job: tuple[str, str, Setting]) -> dict[str, object]:
    """Score one gait in one scene with one setting (a gait named ``random N`` is the N-th
    random genome)."""
    gait, scene, (solver, actuator, dt_ms, iterations, soft) = job
    config = TrialConfig(scene=scene)
    if solver == 'chaos':
        solver = REFERENCE[0]
        config = replace(config, robot=replace(config.robot,
                                               mass_kg=config.robot.mass_kg * (1 + 1e-9)))
    settings = replace(OdeSettings(), solver=solver, actuator=actuator,
                       timestep_s=dt_ms / 1000, iterations=iterations)
    if soft:
        settings = replace(settings, stop_erp=0.2, stop_cfm=1e-5)
    config = replace(config, physics=replace(PhysicsConfig(), engine='ode', ode=settings))
    genome = (random_genomes()[int(gait.split()[1])] if gait.startswith('random ')
              else reference_genomes()[gait])
    start = time.process_time()
    result = run_trial(genome, config)
    seconds = time.process_time() - start
    assert result.trace is not None
    angles = result.trace.joint_angles
    speed = np.abs(np.diff(angles, axis=0)).max() / config.period_s if len(angles) > 1 else 0.0
    return {'gait': gait, 'scene': scene, 'solver': job[2][0], 'actuator': actuator,
            'timestep_ms': dt_ms, 'iterations': iterations, 'soft_stops': soft,
            'fitness': result.fitness, 'cpu_seconds': seconds,
            'max_period_speed_deg_s': math.degrees(speed),
            'max_angle_deg': math.degrees(float(np.abs(angles).max())) if len(angles) else 0.0,
            'blew_up': result.blew_up}


def label(setting: Setting) -> str:
    """Short name of a setting."""
    solver, actuator, dt, iterations, soft = setting
    return (f'{solver}{"/amotor" if actuator == "amotor_euler" else ""}/{dt:.3g}ms'
            + (f'/{iterations}it' if solver == 'quickstep' else '')
            + ('/soft stops' if soft else ''))


def main() -> None:
    """Run the study and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default='results/ode_convergence')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = [REFERENCE, CHAOS, *SETTINGS]
    jobs = [(g, s, setting) for g in reference_genomes() for s in ('corridor', 'open')
            for setting in settings]
    randoms = [(f'random {i}', 'corridor', setting) for i in range(RANDOM_GENOMES)
               for setting in SETTINGS]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs, chunksize=2))
        stability = list(pool.map(one, randoms, chunksize=4))
    for row, (_, _, setting) in zip(rows + stability, jobs + randoms, strict=True):
        row['setting'] = label(setting)
    with open(out / 'stability.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(stability[0]))
        writer.writeheader()
        writer.writerows(stability)
    ref = {(r['gait'], r['scene']): float(r['fitness']) for r in rows  # type: ignore[arg-type]
           if r['setting'] == label(REFERENCE)}
    for r in rows:
        r['abs_error'] = abs(float(r['fitness']) - ref[(r['gait'], r['scene'])])  # type: ignore
    with open(out / 'convergence.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    strong = {k for k, v in ref.items() if v >= STRONG}
    lines = [f'{"setting":<30}{"mean |err|":>11}{"max |err|":>10}{"bias":>8}{"strong %":>10}'
             f'{"CPU s/trial":>12}{"max speed":>11}{"blow-ups":>9}   random genomes: '
             f'{"blow-ups":>8}{"angle p90":>10}{"max":>7}{"CPU s":>7}']
    summary: dict[Setting, tuple[float, float]] = {}
    for setting in settings:
        sel = [r for r in rows if r['setting'] == label(setting)]
        signed = [float(r['fitness']) - ref[(r['gait'], r['scene'])]  # type: ignore[arg-type]
                  for r in sel]
        errs = np.abs(signed)
        strong_errs = [100 * abs(float(r['fitness']) / ref[(r['gait'], r['scene'])] - 1)  # type: ignore
                       for r in sel if (r['gait'], r['scene']) in strong]
        secs = float(np.mean([float(r['cpu_seconds']) for r in sel]))  # type: ignore[arg-type]
        speed = max(float(r['max_period_speed_deg_s']) for r in sel)  # type: ignore[arg-type]
        blown = sum(bool(r['blew_up']) for r in sel)
        summary[setting] = (float(errs.mean()), secs)
        line = (f'{label(setting):<30}{errs.mean():>11.2f}{errs.max():>10.2f}'
                f'{np.mean(signed):>8.2f}{max(strong_errs, default=float("nan")):>10.2f}'
                f'{secs:>12.3f}{speed:>11.0f}{blown:>9d}')
        wild = [r for r in stability if r['setting'] == label(setting)]
        if wild:
            angles = [float(r['max_angle_deg']) for r in wild]  # type: ignore[arg-type]
            line += (f'   {"":16}{sum(bool(r["blew_up"]) for r in wild):>8d}'
                     f'{np.percentile(angles, 90):>10.1f}{max(angles):>7.1f}'
                     f'{np.mean([float(r["cpu_seconds"]) for r in wild]):>7.3f}')  # type: ignore
        lines.append(line)
    lines.append(f'strong gaits (reference fitness >= {STRONG:.0f}): '
                 + ', '.join(f'{g} {sc} ({ref[(g, sc)]:.1f})' for g, sc in sorted(strong)))
    lines.append(f"random genomes: {RANDOM_GENOMES} of a paper run's generation 0 in the "
                 'corridor; angle: the largest |joint angle| of a trial (stops at 55 deg)')
    text = '\n'.join(lines)
    print(text)
    (out / 'summary.txt').write_text(text + '\n', encoding='utf-8')
    series = {name: [(st[2], *summary[st]) for st in SETTINGS
                     if st[0] == solver and st[1] == 'universal' and st[3] == 20 and not st[4]]
              for name, solver in (('step (Dantzig LCP)', 'step'),
                                   ('quickstep, 20 iterations', 'quickstep'))}
    plot_convergence(series, summary[CHAOS][0], 'ODE: fitness error against a 0.5 ms step '
                     f'reference ({len(reference_genomes())} gaits x 2 scenes)',
                     out / 'convergence.png')
    print(f'wrote {out}/convergence.csv, summary.txt and convergence.png')


if __name__ == '__main__':
    main()
