#!/usr/bin/env python3
"""A picture of the wall estimator at work: the true and the estimated offset over a trial.

The oracle-steered gait (``--start-from``, ``--feedback``) runs in one world of the ``model``
set on each engine, recording the range finders of ``--sensing``
(``LAYOUT:ORIENTATION[:FIRING]``, as ``wall_steering.py`` takes them). The wall estimator with
``--memory`` is replayed on the recorded hits (it is causal: what it would estimate on that
trajectory) and drawn against the centre of mass's true offset from the corridor's centre
line, one panel per engine, with the periods in which a wall was hit marked.

    .venv/bin/python scripts/wall_estimate_figure.py --start-from results/steering_oracle/\\
        continued_4levers_8worlds_seed_1/best_gait.json --feedback k_e=-1.779572 \\
        k_psi=-0.323486 taper=0.002544 arc=0.092701 lift_taper=0.20037 phase=0.004644 \\
        --out results/steering_oracle/wall_estimate_figure

Writes ``wall_estimate.png`` and ``wall_estimate.json`` (the command, and each engine's R^2
and RMS error) in ``--out``. Exit status 2 for bad options or an existing ``--out``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lrf_steering  # noqa: E402
import steering_oracle as oracle  # noqa: E402
import wall_steering  # noqa: E402

from snakebot_ros.files import script_command, write_json  # noqa: E402
from snakebot_ros.perturb import load_perturbation_set  # noqa: E402
from snakebot_ros.sim.robust import perturbed_trials  # noqa: E402

PROG = 'wall_estimate_figure'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    lrf_steering.add_imitation(parser, 'k_e=-1.8 k_psi=-0.3 arc=0.09')
    parser.add_argument('--sensing', default='radial_raw:0',
                        metavar='LAYOUT:ORIENTATION[:FIRING]')
    parser.add_argument('--memory', type=int, default=5, metavar='PERIODS')
    parser.add_argument('--world', type=int, default=wall_steering.SEED,
                        help=f'the model world seed (default {wall_steering.SEED})')
    args = parser.parse_args(argv)
    try:
        periods, values, rate, feedback, _ = lrf_steering.read_imitation(
            args, lambda items: oracle.parse_feedback(
                items, oracle.GAINS + tuple(oracle.LEVERS.values())))
        sensing = wall_steering.parse_sensing(args.sensing, args.range)
        if args.memory < 1:
            raise ValueError(f'--memory {args.memory}: at least 1 period')
        if args.world < 0:
            raise ValueError(f'--world {args.world}: expected 0 or more')
        model = load_perturbation_set('model')
    except (OSError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    estimator = oracle.WallEstimator(sensing, args.memory)
    import matplotlib
    matplotlib.use('Agg')  # files only
    import matplotlib.pyplot as plt
    args.out.mkdir(parents=True)
    figure, axes = plt.subplots(len(oracle.ENGINES), 1, figsize=(9, 5.5), sharex=True)
    scores = {}
    for axis, engine in zip(axes, oracle.ENGINES, strict=True):
        world = perturbed_trials(oracle.corridor(engine, periods), model, [args.world])[0]
        outcome = oracle.simulate(oracle.Job(values, world, max_rate_deg_s=rate,
                                             record=(sensing,)))
        if outcome.points is None:
            axis.set_title(f'{engine}: the trial blew up (scored 0); nothing recorded')
            scores[engine] = None
            continue
        estimates = wall_steering.replay(estimator, outcome.points[0])
        scores[engine] = dict(wall_steering.accuracy(estimates, outcome.offsets),
                              fitness=outcome.fitness)
        seconds = np.arange(len(estimates)) * world.period_s
        axis.plot(seconds, 100 * outcome.offsets, color='black', label='true offset')
        axis.plot(seconds, 100 * estimates, color='tab:orange', label='estimated')
        hit = np.isfinite(outcome.points[0, :, :, 1]).any(axis=1)
        axis.plot(seconds[hit], np.full(hit.sum(), axis.get_ylim()[0]), '|',
                  color='tab:blue', label='a wall hit')
        axis.set_ylabel('offset (cm, + left)')
        axis.set_title(f'{engine}, model world {args.world}: R² {scores[engine]["r2"]:.2f}, '
                       f'RMS error {scores[engine]["rms_cm"]:.1f} cm, fitness '
                       f'{outcome.fitness:.1f}')
        axis.legend(loc='upper right', fontsize='small')
    axes[-1].set_xlabel('time (s)')
    label = wall_steering.label(estimator).rsplit(', direction', 1)[0]
    figure.suptitle(f'Wall estimator ({label}) under the oracle')
    figure.tight_layout()
    figure.savefig(args.out / 'wall_estimate.png', dpi=110)
    plt.close(figure)
    write_json(args.out / 'wall_estimate.json', {
        'command': script_command(PROG, argv), 'start_from': str(args.start_from),
        'feedback': feedback, 'sensing': vars(sensing), 'memory_periods': args.memory,
        'world': args.world, 'accuracy': scores})
    print(f'{PROG}: wrote {args.out / "wall_estimate.png"}: ' + ', '.join(
        f'{e} R² {s["r2"]:.2f}' if s else f'{e} blew up' for e, s in scores.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
