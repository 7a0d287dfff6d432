#!/usr/bin/env python3
"""Steer by the range finders: read the oracle's offset from what every segment's LRF holds.

``scripts/steering_oracle.py`` steers the sidewinding family by the centre of mass's true
offset ``e`` from the corridor's centre line, and keeps the corridor far better than open
loop. A robot has no such signal. This asks whether its range finders give it: a linear
read-out ``e_hat = bias + w . lrf`` of the held proximities of all 15 segments (SPEC 2's
sensors, their three genes shared), fitted by ridge regression and then put in the oracle's
place, ``u = tanh(k_e e_hat / 10 cm + ...)``. It is a controller a robot can run; the genome
grammar cannot express it, as its ``lrf`` terminal gives joint i its own segment's reading
only.

1. The oracle-steered gait (``--start-from``, ``--feedback``) runs in ``--train-worlds`` and
   ``--test-worlds`` worlds of the ``model`` set per engine (seeds 2000+ and 3000+, apart
   from the checks' worlds 0-7 and the searches' 10 000 000+), recording at every period the
   true offset and the proximities of each range finder of the grid (``--orientations`` x
   ``--thresholds``, at ``--range``).
2. For each range finder a read-out is fitted on the training worlds of both engines together,
   and scored by R^2 on each engine's test worlds. The best of a layout is picked by those
   scores, so its R^2 is the best of many on the same worlds: an optimistic figure.
3. The range finder with the best worse-engine R^2 steers: the nominal world and worlds 0-7
   of ``--check-set`` on each engine, as the oracle's checks. ``--rounds`` more times the
   read-out is then fitted again with the states its own steering reached added (the true
   offsets as labels, trained as DAgger does), and checked again.

``--layouts`` adds range finders outside SPEC 2, to tell what limits the read-out: the same
radial rays read every period instead of held (``radial_raw``), and one ray at each end along
the body's axis (``ends``). Each layout's best read-out steers.

    .venv/bin/python scripts/lrf_steering.py --start-from results/baselines/open_x_from_open_\\
        engine_min_300/seed_1/best.json --feedback k_e=-3 arc=0.08 \\
        --out results/steering_oracle/lrf_steering

Writes ``result.json`` (every read-out's R^2, the chosen weights, the checks) and
``lrf_steering.md`` in ``--out``; progress on stdout. Exit status 2 for bad options or an
existing ``--out``.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import steering_oracle as oracle  # noqa: E402

from snakebot_ros.files import script_command, write_report  # noqa: E402
from snakebot_ros.perturb import load_perturbation_set, world_seeds  # noqa: E402
from snakebot_ros.sim.robust import perturbed_trials  # noqa: E402

PROG = 'lrf_steering'
TRAIN_SEED, TEST_SEED = 2000, 3000
RIDGE = 1e-3
"""Ridge penalty per sample on the weights (proximities lie in [0, 1])."""


def fit(features: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, float]:
    """Ridge regression of ``targets`` (n,) on ``features`` (n, m): weights and bias (the
    bias is not penalised)."""
    mean_x, mean_y = features.mean(axis=0), targets.mean()
    x, y = features - mean_x, targets - mean_y
    weights = np.linalg.solve(x.T @ x + RIDGE * len(x) * np.eye(x.shape[1]), x.T @ y)
    return weights, float(mean_y - mean_x @ weights)


def r_squared(features: np.ndarray, targets: np.ndarray, weights: np.ndarray,
              bias: float) -> float:
    """The share of the targets' variance the read-out explains (can be negative)."""
    residual = targets - (features @ weights + bias)
    spread = float(((targets - targets.mean()) ** 2).sum())
    return 1.0 - float((residual ** 2).sum()) / spread if spread > 0 else 0.0


def parse_feedback(items: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` items of the oracle's feedback numbers (gains and levers)."""
    found = oracle.parse_feedback(items, oracle.GAINS + tuple(oracle.LEVERS.values()))
    if found.get('k_psi', 0.0) != 0.0:
        raise ValueError('--feedback k_psi: the range finders give no direction of motion; '
                         'keep k_psi at 0')
    if found.get('k_e', 0.0) == 0.0:
        raise ValueError('--feedback: k_e is 0, so nothing would be steered by the offset')
    return found


def check(pool: ProcessPoolExecutor, values: dict[str, float], rate: float | None,
          estimator: oracle.Estimator | oracle.WallEstimator | None, check_set: Any,
          periods: int, label: str, prog: str = PROG) -> dict[str, Any]:
    """The nominal world and worlds 0-7 of the check set on each engine."""
    checks: dict[str, Any] = {}
    for engine in oracle.ENGINES:
        base = oracle.corridor(engine, periods)
        trials = [base, *perturbed_trials(base, check_set, world_seeds(0, 8))]
        found = [o.fitness for o in pool.map(oracle.simulate, [
            oracle.Job(values, t, max_rate_deg_s=rate, estimator=estimator) for t in trials])]
        checks[engine] = {'nominal': found[0], 'perturbed': found[1:],
                          'median': float(np.median(found[1:]))}
        print(f'{prog}: {label}: {engine}: nominal {found[0]:.1f}, perturbed median '
              f'{checks[engine]["median"]:.1f} (' + ', '.join(f'{f:.1f}' for f in found[1:])
              + ')', flush=True)
    return checks


def smoothed(held: np.ndarray, window: int) -> np.ndarray:
    """(sets, periods, segments) proximities as an estimator of that ``window`` sees them
    at each period (``steering_oracle.windowed``)."""
    return np.stack([np.array([oracle.windowed(readings[:k + 1], window)
                               for k in range(len(readings))]) for readings in held])


def collect(pool: ProcessPoolExecutor, values: dict[str, float], rate: float | None,
            estimator: oracle.Estimator | None, sensings: tuple[oracle.Sensing, ...],
            model: Any, periods: int, first_seed: int, count: int, window: int
            ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per engine: proximities (sensings, samples, segments) and true offsets (samples,)
    over ``count`` model worlds. Trials scored 0 by the blow-up or wall tests give none (a
    refit then lacks the states that failed)."""
    data = {}
    for engine in oracle.ENGINES:
        base = oracle.corridor(engine, periods)
        trials = perturbed_trials(base, model, [first_seed + i for i in range(count)])
        # With an estimator its own range finders are recorded first (``Outcome.held``).
        outcomes = [o for o in pool.map(oracle.simulate, [
            oracle.Job(values, t, max_rate_deg_s=rate, estimator=estimator,
                       record=() if estimator is not None else sensings)
            for t in trials]) if o.held is not None]
        data[engine] = (np.concatenate([smoothed(o.held, window) for o in outcomes], axis=1),
                        np.concatenate([o.offsets for o in outcomes]))
    return data


def add_imitation(parser: argparse.ArgumentParser, example: str) -> None:
    """The options of a script that steers an oracle-steered gait by its range finders: the
    gait, its feedback (``example``), the rays' range, the check set, and the common ones."""
    parser.add_argument('--start-from', type=Path, required=True,
                        help="an open-family baseline genome (its provenance's unit_box)")
    parser.add_argument('--feedback', nargs='+', required=True, metavar='NAME=VALUE',
                        help=f'the oracle feedback, e.g. {example}')
    parser.add_argument('--range', type=float, default=69.0, metavar='CM')
    parser.add_argument('--check-set', default='default')
    oracle.add_common(parser, 20.0)


def read_imitation(args: argparse.Namespace,
                   parse: Callable[[list[str]], dict[str, float]]
                   ) -> tuple[int, dict[str, float], float | None, dict[str, float], Any]:
    """``add_imitation``'s options checked (ValueError or OSError naming the option): the
    trial's periods, the steered gait's values (its feedback as ``parse`` reads it, the other
    levers 0), its rate limit, the feedback, and the check set."""
    periods = oracle.check_common(args)
    box, rate = oracle.read_start(args.start_from)
    feedback = parse(args.feedback)
    if not 5.0 <= args.range <= 69.0:
        raise ValueError(f'--range {args.range}: expected 5 to 69 cm (SPEC 2)')
    values = dict(oracle.values_of(np.array(box + [0.5] * len(oracle.FEEDBACK))), **feedback)
    return periods, values, rate, feedback, load_perturbation_set(args.check_set)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    add_imitation(parser, 'k_e=-3 arc=0.08')
    parser.add_argument('--orientations', nargs='+', type=float,
                        default=[0.0, 30.0, -30.0, 60.0, -60.0, 90.0, 150.0, 180.0, -150.0])
    parser.add_argument('--thresholds', nargs='+', type=float, default=[-40.0, 0.0, 40.0])
    parser.add_argument('--layouts', nargs='+', choices=oracle.LAYOUTS, default=['radial'],
                        help="radial (SPEC 2, held), radial_raw (read every period), ends "
                             "(one ray along the body's axis at each end); default radial")
    parser.add_argument('--train-worlds', type=int, default=6)
    parser.add_argument('--test-worlds', type=int, default=4)
    parser.add_argument('--window', type=int, default=1, metavar='PERIODS',
                        help='read out the mean proximities of the last PERIODS periods '
                             '(default 1: the current ones; 25 is one cycle of a 1 Hz gait)')
    parser.add_argument('--rounds', type=int, default=1,
                        help='refits on the states the read-out itself reached (default 1)')
    args = parser.parse_args(argv)
    try:
        periods, values, rate, feedback, check_set = read_imitation(args, parse_feedback)
        bad = [o for o in args.orientations if not -180 <= o <= 180] + \
            [t for t in args.thresholds if not -55 <= t <= 55]
        if bad:
            raise ValueError(f'{bad[0]:g}: orientations lie in [-180, 180], thresholds in '
                             '[-55, 55] degrees (SPEC 2)')
        if args.train_worlds < 1 or args.test_worlds < 1 or args.rounds < 0 \
                or args.window < 1:
            raise ValueError('--train-worlds, --test-worlds and --window need at least 1, '
                             '--rounds 0 or more')
        model = load_perturbation_set('model')
    except (OSError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    layouts = tuple(dict.fromkeys(args.layouts))
    sensings = tuple(
        [oracle.Sensing(o, args.range, t) for o in args.orientations for t in args.thresholds]
        if 'radial' in layouts else []) + tuple(
        [oracle.Sensing(o, args.range, 0.0, 'radial_raw') for o in args.orientations]
        if 'radial_raw' in layouts else []) + tuple(
        [oracle.Sensing(0.0, args.range, 0.0, 'ends')] if 'ends' in layouts else [])
    began = time.monotonic()
    args.out.mkdir(parents=True)
    with ProcessPoolExecutor(args.workers) as pool:
        print(f'{PROG}: recording {len(sensings)} range finder sets under the oracle in '
              f'{args.train_worlds} + {args.test_worlds} worlds per engine', flush=True)
        train = collect(pool, values, rate, None, sensings, model, periods, TRAIN_SEED,
                        args.train_worlds, args.window)
        test = collect(pool, values, rate, None, sensings, model, periods, TEST_SEED,
                       args.test_worlds, args.window)
        scored = []
        for j, sensing in enumerate(sensings):
            weights, bias = fit(np.concatenate([train[e][0][j] for e in oracle.ENGINES]),
                                np.concatenate([train[e][1] for e in oracle.ENGINES]))
            r2 = {e: r_squared(test[e][0][j], test[e][1], weights, bias)
                  for e in oracle.ENGINES}
            scored.append({'sensing': vars(sensing), 'test_r2': r2,
                           'weights': [float(w) for w in weights], 'bias': bias})
        oracle_checks = check(pool, values, rate, None, check_set, periods, 'oracle')
        steered = []
        for layout in layouts:
            # Each layout's read-out with the best worse-engine R^2 steers.
            chosen = max((j for j, s in enumerate(sensings) if s.layout == layout),
                         key=lambda j: min(scored[j]['test_r2'].values()))
            sensing = sensings[chosen]
            print(f'{PROG}: {layout}: best read-out: orientation {sensing.orientation_deg:g}, '
                  f'firing {sensing.threshold_deg:g} degrees: test R^2 ' + ', '.join(
                      f'{e} {r:.2f}' for e, r in scored[chosen]['test_r2'].items()), flush=True)
            steered.append({'layout': layout, 'sensing': vars(sensing),
                            'rounds': steer(pool, values, rate, sensing, chosen, train, test,
                                            scored[chosen], model, check_set, periods,
                                            args)})
    lines = [f'Read-outs of the offset from the LRF proximities of all segments (mean of the '
             f'last {args.window} period(s)), range {args.range:g} cm, fitted under the oracle '
             f'in {args.train_worlds} `model` worlds per engine, R^2 in {args.test_worlds} '
             'others.', '',
             '| layout | orientation (deg) | firing angle (deg) | R^2 MuJoCo | R^2 PyBullet |',
             '| --- | --- | --- | --- | --- |']
    lines += [f'| {s["sensing"]["layout"]} | {s["sensing"]["orientation_deg"]:g} | '
              + (f'{s["sensing"]["threshold_deg"]:g}' if s['sensing']['layout'] == 'radial'
                 else '-') + f' | {s["test_r2"]["mujoco"]:.2f} | '
              f'{s["test_r2"]["pybullet"]:.2f} |' for s in scored]
    lines += ['', f'Corridor checks (nominal, median of {args.check_set} worlds 0-7):', '',
              '| steered by | MuJoCo nominal | MuJoCo median | PyBullet nominal | '
              'PyBullet median |', '| --- | --- | --- | --- | --- |']
    for label, checks in [('oracle (true offset)', oracle_checks)] + [
            (f'{run["layout"]} read-out, round {r["round"]}', r['checks'])
            for run in steered for r in run['rounds']]:
        lines.append(f'| {label} | ' + ' | '.join(
            f'{checks[e]["nominal"]:.1f} | {checks[e]["median"]:.1f}' for e in oracle.ENGINES)
            + ' |')
    write_report(args.out, 'lrf_steering.md', lines, 'result.json', {
        'command': script_command(PROG, argv),
        'start_from': str(args.start_from), 'feedback': feedback, 'range_cm': args.range,
        'train_worlds': args.train_worlds, 'test_worlds': args.test_worlds,
        'window_periods': args.window,
        'check_set': args.check_set, 'read_outs': scored, 'oracle_checks': oracle_checks,
        'steered': steered, 'seconds': round(time.monotonic() - began, 1)})
    print('\n'.join(lines), flush=True)
    return 0


def steer(pool: ProcessPoolExecutor, values: dict[str, float], rate: float | None,
          sensing: oracle.Sensing, index: int, train: dict[str, Any], test: dict[str, Any],
          read_out: dict[str, Any], model: Any, check_set: Any, periods: int,
          args: argparse.Namespace) -> list[dict[str, Any]]:
    """The read-out steering, checked, then refitted ``args.rounds`` times on the states it
    reached itself (in fresh training worlds) and checked again."""
    features = np.concatenate([train[e][0][index] for e in oracle.ENGINES])
    targets = np.concatenate([train[e][1] for e in oracle.ENGINES])
    weights, bias = np.array(read_out['weights']), read_out['bias']
    rounds = []
    for round_ in range(args.rounds + 1):
        estimator = oracle.Estimator(sensing, tuple(float(w) for w in weights), bias,
                                     args.window)
        checks = check(pool, values, rate, estimator, check_set, periods,
                       f'{sensing.layout} read-out, round {round_}')
        rounds.append({'round': round_, 'samples': len(targets),
                       'weights': [float(w) for w in weights], 'bias': bias,
                       'test_r2_under_oracle': {
                           e: r_squared(test[e][0][index], test[e][1], weights, bias)
                           for e in oracle.ENGINES},
                       'checks': checks, 'robust_success': oracle.robust_success(checks)})
        if round_ == args.rounds:
            break
        reached = collect(pool, values, rate, estimator, (), model, periods,
                          TRAIN_SEED + 100 * (round_ + 1), args.train_worlds, args.window)
        features = np.concatenate([features] + [reached[e][0][0] for e in oracle.ENGINES])
        targets = np.concatenate([targets] + [reached[e][1] for e in oracle.ENGINES])
        weights, bias = fit(features, targets)
    return rounds


if __name__ == '__main__':
    sys.exit(main())
