"""Where the two engines part: the same sidewinding wave at rising commanded joint speeds.

Open-loop sidewinders, horizontal ``-a cos(w t + 0.6 i)`` and vertical ``a sin(w t + 0.6 i)``,
for amplitudes ``a`` and frequencies ``w`` whose peak commanded speed ``a w`` runs from well
below the servos' 100 deg/s (1.75 rad/s) to three times it, on the open plane in both engines.
Prints the MuJoCo / PyBullet ratio of the planar distance against the peak commanded speed, and
writes ``sweep.csv`` and ``sweep.png``. ``--max-rate 60`` rate-limits the waves' commands to
60 deg/s (``Genome.max_rate_deg_s``). Run:

    .venv/bin/python studies/engine_speed_sweep.py [--out results/engine_speed_sweep]
    .venv/bin/python studies/engine_speed_sweep.py --max-rate 60 \
        --out results/engine_speed_sweep/rate_60
    .venv/bin/python studies/engine_speed_sweep.py --max-rate 60 --amplitudes 0.5 \
        --omegas 4 6 8 --phases 0.2 0.4 0.6 --out results/engine_speed_sweep/rate_60_phases
"""
from __future__ import annotations

import argparse
import csv
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from snakebot_ros.config import ENGINES, PhysicsConfig, RobotConfig, TrialConfig
from snakebot_ros.genome import Genome, LrfGenes
from snakebot_ros.gp.tree import parse
from snakebot_ros.sim.trial import run_trial

AMPLITUDES = (0.2, 0.4, 0.6, 0.8)
OMEGAS = (2.0, 4.0, 6.0)


def wave(a: float, w: float, max_rate_deg_s: float | None = None, k: float = 0.6) -> Genome:
    """The sidewinder of amplitude ``a`` (rad), frequency ``w`` (rad/s) and phase ``k`` (rad)
    per joint."""
    phase = f'(+ (* {w} time) (* {k} segment_id))'
    return Genome(LrfGenes(0.0, 30.0, 0.0),
                  parse(f'(* {-a} (cos {phase}))', field='horizontal', allow_adf=False),
                  parse(f'(* {a} (sin {phase}))', field='vertical', allow_adf=True),
                  max_rate_deg_s=max_rate_deg_s)


def one(job: tuple[float, float, float, str, float | None]) -> dict[str, object]:
    """Distance of one wave on one engine."""
    a, w, k, engine, rate = job
    result = run_trial(wave(a, w, rate, k), TrialConfig(scene='open',
                                                        physics=PhysicsConfig(engine=engine)),
                       full_trace=False)
    return {'amplitude_rad': a, 'omega_rad_s': w, 'phase_rad': k,
            'peak_speed_deg_s': math.degrees(a * w), 'engine': engine,
            'distance_cm': result.distance_cm, 'blew_up': result.blew_up}


def main() -> None:
    """Run the sweep and print it."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default='results/engine_speed_sweep')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--max-rate', type=float, default=None, metavar='DEG_S',
                        help='rate-limit the commands to DEG_S deg/s (default: no limit)')
    parser.add_argument('--amplitudes', type=float, nargs='+', default=list(AMPLITUDES))
    parser.add_argument('--omegas', type=float, nargs='+', default=list(OMEGAS))
    parser.add_argument('--phases', type=float, nargs='+', default=[0.6],
                        help='phase per joint k (rad), default 0.6')
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    waves = [(a, w, k) for a in args.amplitudes for w in args.omegas for k in args.phases]
    jobs = [(a, w, k, e, args.max_rate) for a, w, k in waves for e in ENGINES]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs))
    with open(out / 'sweep.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    by = {(r['amplitude_rad'], r['omega_rad_s'], r['phase_rad'], r['engine']): r for r in rows}
    top = math.degrees(RobotConfig().max_speed_rad_s)
    points = []
    print(f'{"a rad":>6}{"w rad/s":>9}{"k rad":>7}{"peak deg/s":>12}{"PyBullet cm":>13}'
          f'{"MuJoCo cm":>11}{"ratio":>8}')
    for a, w, k in waves:
        pb = float(by[(a, w, k, 'pybullet')]['distance_cm'])  # type: ignore[arg-type]
        mj = float(by[(a, w, k, 'mujoco')]['distance_cm'])  # type: ignore[arg-type]
        ratio = mj / pb if pb > 1.0 else float('nan')
        peak = math.degrees(a * w)
        points.append((peak, ratio))
        print(f'{a:>6.1f}{w:>9.1f}{k:>7.1f}{peak:>12.0f}{pb:>13.1f}{mj:>11.1f}{ratio:>8.2f}')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.scatter([p[0] for p in points], [p[1] for p in points])
    ax.axvline(top, color='red', ls='--', label='servo top speed (100 deg/s)')
    ax.axhline(1.0, color='grey', lw=1)
    ax.set_xlabel('peak commanded joint speed (deg/s)')
    ax.set_ylabel('MuJoCo / PyBullet distance in 20 s')
    ax.set_yscale('log')
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title('Sidewinders on the open plane in both engines' + (
        f',\ncommands rate-limited to {args.max_rate:g} deg/s' if args.max_rate else ''))
    fig.tight_layout()
    fig.savefig(out / 'sweep.png', dpi=110)
    print(f'wrote {out}/sweep.csv and sweep.png')


if __name__ == '__main__':
    main()
