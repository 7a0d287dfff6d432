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

from snakebot_ros.config import MujocoSettings, PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.sim.trial import run_trial  # noqa: E402

Setting = tuple[str, float, int]
"""(integrator, time step in ms, solver iterations)."""
SETTINGS: list[Setting] = ([('implicitfast', dt, 20) for dt in (1, 2, 4, 5, 8, 10, 20)]
                           + [('implicitfast', 8, it) for it in (5, 50)]
                           + [('implicit', 8, 20), ('euler', 2, 20), ('euler', 4, 20),
                              ('euler', 8, 20)])
REFERENCE: Setting = ('implicitfast', 0.5, 50)
CHAOS: Setting = ('chaos', 0.5, 50)


def one(job: tuple[str, str, Setting]) -> dict[str, object]:
    """Score one gait in one scene with one setting."""
    gait, scene, (integrator, dt_ms, iterations) = job
    config = TrialConfig(scene=scene)
    if integrator == 'chaos':
        integrator = REFERENCE[0]
        config = replace(config, robot=replace(config.robot,
                                               mass_kg=config.robot.mass_kg * (1 + 1e-9)))
    settings = replace(MujocoSettings(), integrator=integrator, timestep_s=dt_ms / 1000,
                       iterations=iterations)
    config = replace(config, physics=replace(PhysicsConfig(), engine='mujoco',
                                             mujoco=settings))
    start = time.perf_counter()
    result = run_trial(reference_genomes()[gait], config)
    seconds = time.perf_counter() - start
    assert result.trace is not None
    angles = result.trace.joint_angles
    speed = np.abs(np.diff(angles, axis=0)).max() / config.period_s if len(angles) > 1 else 0.0
    return {'gait': gait, 'scene': scene, 'integrator': job[2][0], 'timestep_ms': dt_ms,
            'iterations': iterations, 'fitness': result.fitness, 'seconds': seconds,
            'max_period_speed_deg_s': math.degrees(speed), 'blew_up': result.blew_up}


def label(setting: Setting) -> str:
    """Short name of a setting."""
    return f'{setting[0]}/{setting[1]:g}ms/{setting[2]}it'


def main() -> None:
    """Run the study and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default='results/mujoco_convergence')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = [REFERENCE, CHAOS, *SETTINGS]
    jobs = [(g, s, setting) for g in reference_genomes() for s in ('corridor', 'open')
            for setting in settings]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs))
    key = {id(r): (str(r['integrator']), float(r['timestep_ms']),  # type: ignore[arg-type]
                   int(r['iterations'])) for r in rows}  # type: ignore[call-overload]
    ref = {(r['gait'], r['scene']): float(r['fitness']) for r in rows  # type: ignore[arg-type]
           if key[id(r)] == REFERENCE}
    for r in rows:
        r['abs_error'] = abs(float(r['fitness']) - ref[(r['gait'], r['scene'])])  # type: ignore
    with open(out / 'convergence.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    strong = {k for k, v in ref.items() if v >= STRONG}
    lines = [f'{"setting":<26}{"mean |err|":>11}{"max |err|":>10}{"bias":>8}{"strong %":>10}'
             f'{"s/trial":>9}{"max speed":>11}{"blow-ups":>9}']
    summary = []
    for setting in settings:
        sel = [r for r in rows if key[id(r)] == setting]
        errs = [float(r['abs_error']) for r in sel]  # type: ignore[arg-type]
        bias = float(np.mean([float(r['fitness']) - ref[(r['gait'], r['scene'])]  # type: ignore
                              for r in sel]))
        strong_errs = [100 * abs(float(r['fitness']) / ref[(r['gait'], r['scene'])] - 1)  # type: ignore
                       for r in sel if (r['gait'], r['scene']) in strong]
        secs = float(np.mean([r['seconds'] for r in sel]))  # type: ignore[misc]
        speed = max(float(r['max_period_speed_deg_s']) for r in sel)  # type: ignore[arg-type]
        blown = sum(bool(r['blew_up']) for r in sel)
        summary.append((setting, float(np.mean(errs)), secs))
        lines.append(f'{label(setting):<26}{np.mean(errs):>11.2f}{max(errs):>10.2f}{bias:>8.2f}'
                     f'{max(strong_errs, default=float("nan")):>10.2f}{secs:>9.3f}'
                     f'{speed:>11.0f}{blown:>9d}')
    lines.append(f'strong gaits (reference fitness >= {STRONG:.0f}): '
                 + ', '.join(f'{g} {sc} ({ref[(g, sc)]:.1f})' for g, sc in sorted(strong)))
    text = '\n'.join(lines)
    print(text)
    (out / 'summary.txt').write_text(text + '\n', encoding='utf-8')
    series = {integrator: [(st[1], e, t) for st, e, t in summary[2:]
                           if st[0] == integrator and st[2] == 20]
              for integrator in ('implicitfast', 'euler')}
    plot_convergence(series, summary[1][1], 'MuJoCo: fitness error against a 0.5 ms '
                     f'implicitfast reference ({len(reference_genomes())} gaits x 2 scenes)',
                     out / 'convergence.png')
    print(f'wrote {out}/convergence.csv, summary.txt and convergence.png')


if __name__ == '__main__':
    main()
