#!/usr/bin/env python3
"""Steer by the walls the range finders see: a state estimator in the oracle's place.

``scripts/lrf_steering.py`` found that no linear read-out of the range finders' proximities
gives the oracle's signal (the centre of mass's offset ``e`` from the corridor's centre line).
A read-out ignores what the robot knows of itself: where each ray starts and points, from its
joint angles and an inertial unit. ``steering_oracle.WallEstimator`` uses it: each reading
becomes a hit point beside the body, the hits on either side place that wall, and the offset
is minus the mean of the two walls' places (or half the nominal width from the one seen).

1. The oracle-steered gait (``--start-from``, ``--feedback``) runs in ``--worlds`` worlds of
   the ``model`` set per engine (seeds 3000+), recording every estimator's hit points; each
   estimator's offsets, replayed on them, are scored against the true ones (R^2, RMS error).
   The estimator is causal, so this is what it would estimate in that trajectory. A world
   whose trial the blow-up or wall tests score 0 records nothing (``recorded_worlds``).
2. Each estimator then steers in the oracle's place: the nominal world and worlds 0-7 of
   ``--check-set`` on each engine, as the oracle's checks (SPEC 8's robust-success rule).

Estimators are every ``--sensings`` x ``--memories`` x ``--speeds``: range finders as
``LAYOUT:ORIENTATION[:FIRING]`` (``radial`` is SPEC 2's held ray, ``radial_raw`` the same
ray read every period, ``ends`` one ray along the axis at each end), how many periods a wall's
last place is kept, and the forward speed (m/s) from which the direction of motion is
estimated (``true``: the oracle's own direction).

    .venv/bin/python scripts/wall_steering.py --start-from results/steering_oracle/\\
        continued_4levers_8worlds_seed_1/best_gait.json --feedback k_e=-1.779572 \\
        k_psi=-0.323486 taper=0.002544 arc=0.092701 lift_taper=0.20037 phase=0.004644 \\
        --out results/steering_oracle/wall_steering

Writes ``result.json`` and ``wall_steering.md`` in ``--out``; progress on stdout. Exit
status 2 for bad options or an existing ``--out``.
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lrf_steering  # noqa: E402
import steering_oracle as oracle  # noqa: E402

from snakebot_ros.files import script_command, write_report  # noqa: E402
from snakebot_ros.perturb import load_perturbation_set  # noqa: E402
from snakebot_ros.sim.robust import perturbed_trials  # noqa: E402

PROG = 'wall_steering'
SEED = 3000
"""The recording worlds' first seed (as ``lrf_steering``'s test worlds)."""


def parse_sensing(text: str, range_cm: float) -> oracle.Sensing:
    """``LAYOUT:ORIENTATION[:FIRING]`` as range finders (ValueError naming the item)."""
    layout, _, rest = text.partition(':')
    if layout not in oracle.LAYOUTS:
        raise ValueError(f'--sensings {text}: layout one of ' + ', '.join(oracle.LAYOUTS))
    try:
        numbers = [float(n) for n in rest.split(':')] if rest else [0.0]
    except ValueError:
        raise ValueError(f'--sensings {text}: expected LAYOUT:ORIENTATION[:FIRING]') from None
    orientation, firing = (numbers + [0.0])[:2] if len(numbers) <= 2 else (None, None)
    if orientation is None or not -180 <= orientation <= 180 or not -55 <= firing <= 55:
        raise ValueError(f'--sensings {text}: orientation in [-180, 180], firing angle in '
                         '[-55, 55] degrees (SPEC 2)')
    return oracle.Sensing(orientation, range_cm, firing, layout)


def parse_speed(text: str) -> float | None:
    """``true`` (None: the true direction) or a forward speed in m/s."""
    if text == 'true':
        return None
    try:
        speed = float(text)
    except ValueError:
        raise ValueError(f'--speeds {text}: expected true or m/s') from None
    if not 0 < speed <= 2:
        raise ValueError(f'--speeds {text}: expected 0 < m/s <= 2')
    return speed


def label(estimator: oracle.WallEstimator) -> str:
    s = estimator.sensing
    where = s.layout if s.layout == 'ends' else f'{s.layout} {s.orientation_deg:g}' + (
        f' firing {s.threshold_deg:g}' if s.layout == 'radial' else '')
    speed = 'true' if estimator.speed_m_s is None else f'{estimator.speed_m_s:g} m/s'
    return f'{where}, memory {estimator.memory}, direction {speed}'


def accuracy(estimates: np.ndarray, offsets: np.ndarray) -> dict[str, float]:
    """R^2 and RMS error (cm) of estimated against true offsets."""
    residual = estimates - offsets
    spread = float(((offsets - offsets.mean()) ** 2).sum())
    return {'r2': 1.0 - float((residual ** 2).sum()) / spread if spread > 0 else 0.0,
            'rms_cm': 100.0 * float(np.sqrt(np.mean(residual ** 2)))}


def replay(estimator: oracle.WallEstimator, points: np.ndarray) -> np.ndarray:
    """The estimator's offsets over a trial's recorded hit points (periods, segments, 3)."""
    tracker = oracle.WallTracker(estimator)
    return np.array([tracker.update(points[k], k) for k in range(len(points))])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    lrf_steering.add_imitation(parser, 'k_e=-1.8 k_psi=-0.3 arc=0.09')
    parser.add_argument('--sensings', nargs='+', metavar='LAYOUT:ORIENTATION[:FIRING]',
                        default=['radial_raw:0', 'radial:0:0', 'ends'])
    parser.add_argument('--memories', nargs='+', type=int, default=[5, 25], metavar='PERIODS')
    parser.add_argument('--speeds', nargs='+', default=['true', '0.2'], metavar='M_S',
                        help="'true' (the oracle's direction of motion) or forward speeds")
    parser.add_argument('--worlds', type=int, default=4,
                        help='model worlds per engine the accuracy is measured in')
    args = parser.parse_args(argv)
    try:
        periods, values, rate, feedback, check_set = lrf_steering.read_imitation(
            args, lambda items: oracle.parse_feedback(
                items, oracle.GAINS + tuple(oracle.LEVERS.values())))
        sensings = tuple(dict.fromkeys(parse_sensing(t, args.range) for t in args.sensings))
        speeds = [parse_speed(t) for t in dict.fromkeys(args.speeds)]
        if args.worlds < 1 or min(args.memories) < 1:
            raise ValueError('--worlds and --memories need at least 1')
        model = load_perturbation_set('model')
    except (OSError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    estimators = [oracle.WallEstimator(s, m, speed_m_s=v) for s in sensings
                  for m in dict.fromkeys(args.memories) for v in speeds]
    began = time.monotonic()
    args.out.mkdir(parents=True)
    with ProcessPoolExecutor(args.workers) as pool:
        print(f'{PROG}: recording {len(sensings)} range finder sets under the oracle in '
              f'{args.worlds} worlds per engine', flush=True)
        recorded = {}
        for engine in oracle.ENGINES:
            trials = perturbed_trials(oracle.corridor(engine, periods), model,
                                      [SEED + i for i in range(args.worlds)])
            recorded[engine] = [o for o in pool.map(oracle.simulate, [
                oracle.Job(values, t, max_rate_deg_s=rate, record=sensings) for t in trials])
                if o.points is not None]
        oracle_checks = lrf_steering.check(pool, values, rate, None, check_set, periods,
                                           'oracle', PROG)
        rows = []
        for estimator in estimators:
            j = sensings.index(estimator.sensing)
            scores = {engine: accuracy(
                np.concatenate([replay(estimator, o.points[j]) for o in outcomes]),
                np.concatenate([o.offsets for o in outcomes]))
                for engine, outcomes in recorded.items()}
            checks = lrf_steering.check(pool, values, rate, estimator, check_set, periods,
                                        label(estimator), PROG)
            rows.append({'estimator': {'sensing': vars(estimator.sensing),
                                       'memory_periods': estimator.memory,
                                       'width_m': estimator.width_m,
                                       'speed_m_s': estimator.speed_m_s},
                         'label': label(estimator), 'accuracy_under_oracle': scores,
                         'checks': checks, 'robust_success': oracle.robust_success(checks)})
    lines = [f'The offset estimated from the walls the rays hit (range {args.range:g} cm): '
             f'accuracy under the oracle in {args.worlds} `model` worlds per engine, then '
             f'steering in its place (nominal, median of {args.check_set} worlds 0-7).', '',
             '| steered by | R^2 MuJoCo | R^2 PyBullet | RMS error MuJoCo / PyBullet (cm) | '
             'MuJoCo nominal | MuJoCo median | PyBullet nominal | PyBullet median |',
             '| --- | --- | --- | --- | --- | --- | --- | --- |',
             '| oracle (true offset and direction) | 1 | 1 | 0 / 0 | ' + ' | '.join(
                 f'{oracle_checks[e]["nominal"]:.1f} | {oracle_checks[e]["median"]:.1f}'
                 for e in oracle.ENGINES) + ' |']
    lines += [f'| {row["label"]} | ' + ' | '.join(
        f'{row["accuracy_under_oracle"][e]["r2"]:.2f}' for e in oracle.ENGINES) + ' | '
        + ' / '.join(f'{row["accuracy_under_oracle"][e]["rms_cm"]:.1f}' for e in oracle.ENGINES)
        + ' | ' + ' | '.join(f'{row["checks"][e]["nominal"]:.1f} | '
                             f'{row["checks"][e]["median"]:.1f}' for e in oracle.ENGINES)
        + ' |' for row in rows]
    write_report(args.out, 'wall_steering.md', lines, 'result.json', {
        'command': script_command(PROG, argv), 'start_from': str(args.start_from),
        'feedback': feedback, 'range_cm': args.range, 'worlds': args.worlds,
        'recorded_worlds': {engine: len(outcomes) for engine, outcomes in recorded.items()},
        'check_set': args.check_set, 'oracle_checks': oracle_checks, 'estimators': rows,
        'seconds': round(time.monotonic() - began, 1)})
    print('\n'.join(lines), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
