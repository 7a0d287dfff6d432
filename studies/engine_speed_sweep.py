"""Where the two engines part: the same sidewinding wave at rising commanded joint speeds.

Open-loop sidewinders, horizontal ``-a cos(w t + 0.6 i)`` and vertical ``a sin(w t + 0.6 i)``,
for amplitudes ``a`` and frequencies ``w`` whose peak commanded speed ``a w`` runs from well
below the servos' 100 deg/s (1.75 rad/s) to three times it, on the open plane in both engines.
Prints the MuJoCo / PyBullet ratio of the planar distance against the peak commanded speed, and
writes ``sweep.csv`` and ``sweep.png``. ``--max-rate 60`` rate-limits the waves' commands to
60 deg/s (``Genome.max_rate_deg_s``). The waves are points of the ``wave`` gait family
(``snakebot_ros.evolution.families``). Run:

    .venv/bin/python studies/engine_speed_sweep.py [--out results/engine_speed_sweep]
    .venv/bin/python studies/engine_speed_sweep.py --max-rate 60 \
        --out results/engine_speed_sweep/rate_60
    .venv/bin/python studies/engine_speed_sweep.py --max-rate 60 --amplitudes 0.5 \
        --omegas 4 6 8 --phases 0.2 0.4 0.6 --out results/engine_speed_sweep/rate_60_phases
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from snakebot_ros.analysis.validation import Job, Row, run_jobs, study_parser, wave, write_csv
from snakebot_ros.config import ENGINES, PhysicsConfig, RobotConfig, TrialConfig

AMPLITUDES = (0.2, 0.4, 0.6, 0.8)
OMEGAS = (2.0, 4.0, 6.0)
MEASURE = ('distance_cm', 'blew_up')


def jobs(waves: Sequence[tuple[float, float, float]],
         max_rate_deg_s: float | None = None) -> list[Job]:
    """Each wave (amplitude ``a``, rad; frequency ``w``, rad/s; phase ``k`` per joint, rad),
    lifting ``-a cos(w t + k i)`` and bending ``a sin(w t + k i)``, on the open plane on every
    engine."""
    return [Job(wave(-a, a, w, k, max_rate_deg_s=max_rate_deg_s),
                TrialConfig(scene='open', physics=PhysicsConfig(engine=engine)),
                labels={'amplitude_rad': a, 'omega_rad_s': w, 'phase_rad': k,
                        'peak_speed_deg_s': math.degrees(a * w), 'engine': engine},
                measure=MEASURE, full_trace=False)
            for a, w, k in waves for engine in ENGINES]


def report(rows: list[Row], waves: Sequence[tuple[float, float, float]], out: Path,
           max_rate_deg_s: float | None = None) -> None:
    """Write ``sweep.csv`` and ``sweep.png`` in ``out`` and print the ratios."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / 'sweep.csv')
    by = {(r['amplitude_rad'], r['omega_rad_s'], r['phase_rad'], r['engine']): r for r in rows}
    top = math.degrees(RobotConfig().max_speed_rad_s)
    points = []
    print(f'{"a rad":>6}{"w rad/s":>9}{"k rad":>7}{"peak deg/s":>12}{"PyBullet cm":>13}'
          f'{"MuJoCo cm":>11}{"ratio":>8}')
    for a, w, k in waves:
        pb = float(by[(a, w, k, 'pybullet')]['distance_cm'])
        mj = float(by[(a, w, k, 'mujoco')]['distance_cm'])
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
        f',\ncommands rate-limited to {max_rate_deg_s:g} deg/s' if max_rate_deg_s else ''))
    fig.tight_layout()
    fig.savefig(out / 'sweep.png', dpi=110)
    plt.close(fig)
    print(f'wrote {out}/sweep.csv and sweep.png')


def main(argv: Sequence[str] | None = None) -> None:
    """Run the sweep and print it."""
    parser = study_parser(__doc__.split('\n')[0], out='results/engine_speed_sweep')
    parser.add_argument('--max-rate', type=float, default=None, metavar='DEG_S',
                        help='rate-limit the commands to DEG_S deg/s (default: no limit)')
    parser.add_argument('--amplitudes', type=float, nargs='+', default=list(AMPLITUDES))
    parser.add_argument('--omegas', type=float, nargs='+', default=list(OMEGAS))
    parser.add_argument('--phases', type=float, nargs='+', default=[0.6],
                        help='phase per joint k (rad), default 0.6')
    args = parser.parse_args(argv)
    waves = [(a, w, k) for a in args.amplitudes for w in args.omegas for k in args.phases]
    report(run_jobs(jobs(waves, args.max_rate), workers=args.workers), waves, args.out,
           args.max_rate)


if __name__ == '__main__':
    main()
