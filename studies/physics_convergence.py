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

import argparse
import csv
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import Genome, LrfGenes
from snakebot_ros.gp.tree import parse
from snakebot_ros.sim.trial import run_trial

WAVE = '(* {a} ({f} (+ (* {w} time) (* {k} segment_id))))'
GAITS = {
    # name: (horizontal amplitude, vertical amplitude, omega rad/s, phase per segment); the sign
    # of the horizontal amplitude sets the direction of travel.
    f'{"+" if ah > 0 else "-"}{av}/{w}/{k}': (ah, av, w, k)
    for ah in (0.3, -0.3) for av in (0.4, 0.5) for w, k in ((4.0, 0.6), (3.0, 0.5))
}
SENSING = ('(* (+ 0.2 (* 0.3 lrf)) (cos (+ (* 3.5 time) (* 0.6 segment_id))))',
           '(* 0.5 (sin (+ (* 3.5 time) (* 0.6 segment_id))))')
SETTINGS = ([('dantzig', s, 50) for s in (2, 4, 5, 8, 10, 20, 40)]
            + [('pgs', s, 50) for s in (5, 10, 20)] + [('pgs', 10, 200)])
REFERENCE = ('dantzig', 80, 50)
CHAOS = ('chaos', 80, 50)
STRONG = 90.0
"""Reference fitness from which a gait counts as strong (its error is reported in %)."""
"""The reference with masses scaled by 1 + 1e-9."""


def reference_genomes() -> dict[str, Genome]:
    """The gaits the study integrates."""
    lrf = LrfGenes(orientation_deg=0.0, range_cm=40.0, threshold_deg=10.0)
    out = {}
    for name, (ah, av, w, k) in GAITS.items():
        out[name] = Genome(lrf, parse(WAVE.format(a=ah, f='cos', w=w, k=k), field='horizontal',
                                      allow_adf=False),
                           parse(WAVE.format(a=av, f='sin', w=w, k=k), field='vertical',
                                 allow_adf=True))
    out['sensing'] = Genome(lrf, parse(SENSING[0], field='horizontal', allow_adf=False),
                            parse(SENSING[1], field='vertical', allow_adf=True))
    return out


def plot_convergence(series: dict[str, list[tuple[float, float, float]]], floor: float,
                     title: str, path: Path) -> None:
    """Mean fitness error against the step and against the cost of a trial, one line per
    series of (step in ms, mean error, seconds per trial), with the chaos floor."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for ax in (ax1, ax2):
        ax.axhline(floor, color='grey', ls='--', label='chaos floor (mass x (1+1e-9))')
    for (name, points), marker in zip(series.items(), 'os^v', strict=False):
        ax1.plot([p[0] for p in points], [p[1] for p in points], marker=marker, label=name)
        ax2.plot([p[2] for p in points], [p[1] for p in points], marker=marker, label=name)
    ax1.set_xscale('log')
    ax1.set_xlabel('physics step (ms)')
    ax2.set_xlabel('wall time per 20 s trial (s)')
    for ax in (ax1, ax2):
        ax.set_ylabel('mean |fitness - reference|')
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def one(job: tuple[str, str, tuple[str, int, int]]) -> dict[str, object]:
    """Score one gait in one scene with one setting."""
    gait, scene, (solver, substeps, iterations) = job
    config = TrialConfig()
    if solver == 'chaos':
        solver = 'dantzig'
        config = replace(config, robot=replace(config.robot,
                                               mass_kg=config.robot.mass_kg * (1 + 1e-9)))
    physics = replace(PhysicsConfig(), solver=solver, substeps=substeps,
                      solver_iterations=iterations)
    config = replace(config, scene=scene, physics=physics)
    start = time.perf_counter()
    result = run_trial(reference_genomes()[gait], config)
    seconds = time.perf_counter() - start
    assert result.trace is not None
    speed = np.abs(np.diff(result.trace.joint_angles, axis=0)).max() / config.period_s
    return {'gait': gait, 'scene': scene, 'solver': job[2][0], 'substeps': substeps,
            'iterations': iterations, 'fitness': result.fitness, 'seconds': seconds,
            'max_period_speed_deg_s': math.degrees(speed), 'blew_up': result.blew_up}


def main() -> None:
    """Run the study and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default='results/physics_convergence')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--from-csv', action='store_true',
                        help='re-analyse OUT/convergence.csv instead of simulating again')
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.from_csv:
        with open(out / 'convergence.csv', newline='') as fh:
            rows: list[dict[str, object]] = [
                {k: (v if k in ('gait', 'scene', 'solver') else
                     v == 'True' if k == 'blew_up' else float(v) if '.' in v else int(v))
                 for k, v in r.items()} for r in csv.DictReader(fh)]
    else:
        jobs = [(g, s, setting) for g in reference_genomes() for s in ('corridor', 'open')
                for setting in [REFERENCE, CHAOS, *SETTINGS]]
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(one, jobs))
    ref = {(r['gait'], r['scene']): r['fitness'] for r in rows
           if (r['solver'], r['substeps'], r['iterations']) == REFERENCE}
    for r in rows:
        r['abs_error'] = abs(float(r['fitness']) - ref[(r['gait'], r['scene'])])  # type: ignore
    with open(out / 'convergence.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    # Strong gaits (reference fitness >= STRONG) are where chaos barely matters: a bot that
    # sidewinds freely. Marginal ones (stuck against a wall or not) flip on any perturbation.
    strong = {key for key, value in ref.items() if value >= STRONG}
    print(f'{"setting":<18}{"dt ms":>7}{"mean |err|":>12}{"max |err|":>11}{"bias":>8}'
          f'{"strong %":>10}{"s/trial":>9}{"max speed":>11}')
    summary = []
    for setting in [REFERENCE, CHAOS, *SETTINGS]:
        sel = [r for r in rows if (r['solver'], r['substeps'], r['iterations']) == setting]
        errs = [float(r['abs_error']) for r in sel]  # type: ignore[arg-type]
        bias = float(np.mean([float(r['fitness']) - ref[(r['gait'], r['scene'])]  # type: ignore
                              for r in sel]))
        strong_err = max(100 * abs(float(r['fitness']) / ref[(r['gait'], r['scene'])] - 1)  # type: ignore
                         for r in sel if (r['gait'], r['scene']) in strong)
        secs = float(np.mean([r['seconds'] for r in sel]))
        speed = max(float(r['max_period_speed_deg_s']) for r in sel)  # type: ignore
        label = f'{setting[0]}/{setting[1]}' + (f'/{setting[2]}it' if setting[0] == 'pgs' else '')
        summary.append((label, 40 / setting[1], float(np.mean(errs)), max(errs), secs, speed))
        print(f'{label:<18}{40 / setting[1]:>7.2f}{np.mean(errs):>12.2f}{max(errs):>11.2f}'
              f'{bias:>8.2f}{strong_err:>10.2f}{secs:>9.2f}{speed:>11.0f}')
    series = {solver: [(p[1], p[2], p[4]) for p, st in
                       zip(summary, [REFERENCE, CHAOS, *SETTINGS], strict=True)
                       if st[0] == solver and st[2] == 50 and st != REFERENCE]
              for solver in ('dantzig', 'pgs')}
    plot_convergence(series, summary[1][2], 'Fitness error against a 0.5 ms Dantzig reference '
                     f'({len(GAITS) + 1} gaits x 2 scenes)', out / 'convergence.png')
    print(f'strong gaits (reference fitness >= {STRONG:.0f}): '
          + ', '.join(f'{g} {sc}' for g, sc in sorted(strong)))
    print(f'wrote {out / "convergence.csv"} and {out / "convergence.png"}')


if __name__ == '__main__':
    main()
