#!/usr/bin/env python3
"""Does a lever steer? How far a sidewinding gait's body turns when a lever is held.

A closed loop can keep a bot in the corridor only through a lever that turns the body one way
when pushed one way and the other way when pushed back, in every world and on both engines.
For each genome of the open-loop family (``scripts/cmaes_baseline.py``'s ``best.json``) and
each lever of ``scripts/steering_oracle.py`` (``--levers``; by default ``taper``, the bending
amplitude graded along the body, and ``arc``, a bending offset on every joint) held at
``u = -1, 0, +1`` times a magnitude, this measures on the open plane how many degrees the
body's axis (first sphere to last) turns over the trial, in the nominal world and ``--worlds``
perturbed ones, per engine.

A lever *steers* in a world when pushing it each way turns the body opposite ways relative
to not pushing it (``turn(+1) - turn(0)`` and ``turn(-1) - turn(0)`` of opposite signs), and
it steers *alike* when the sign of ``turn(+1) - turn(0)`` is the same in every world on both
engines. Writes ``levers.md`` (and ``levers.json``) in ``--out``:

    .venv/bin/python scripts/steering_levers.py --out results/steering_oracle/levers \\
        results/baselines/open_model4_both_engine_min_300/seed_0/best.json \\
        results/baselines/corridor_2500/seed_0/best.json \\
        results/baselines/open_x_from_open_engine_min_300/seed_1/best.json --magnitudes 0.08 0.4
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import steering_oracle as oracle  # noqa: E402

from snakebot_ros.config import PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.files import script_command, write_report  # noqa: E402
from snakebot_ros.perturb import load_perturbation_set, world_seeds  # noqa: E402
from snakebot_ros.sim.robust import perturbed_trials  # noqa: E402

PROG = 'steering_levers'
PUSHES = (-1.0, 0.0, 1.0)


def verdict(turns: dict[str, dict[float, list[float]]]) -> tuple[int, int, bool]:
    """(worlds where the lever steers, worlds, whether it steers alike everywhere)."""
    steers, signs, count = 0, set(), 0
    for by_push in turns.values():
        for plus, zero, minus in zip(by_push[1.0], by_push[0.0], by_push[-1.0], strict=True):
            up, down = plus - zero, minus - zero
            count += 1
            steers += int(up * down < 0)
            signs.add(bool(up > 0))
    return steers, count, steers == count and len(signs) == 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('genomes', nargs='+', type=Path)
    parser.add_argument('--magnitudes', nargs='+', type=float, default=[0.08])
    parser.add_argument('--worlds', type=int, default=3)
    parser.add_argument('--levers', nargs='+', choices=list(oracle.LEVERS),
                        default=oracle.DEFAULT_LEVERS,
                        help='the levers to hold (default: ' + ' '.join(oracle.DEFAULT_LEVERS)
                        + ')')
    oracle.add_common(parser, 10.0)
    args = parser.parse_args(argv)
    try:
        periods = oracle.check_common(args)
        if args.worlds < 0:
            raise ValueError(f'--worlds {args.worlds}: expected 0 or more')
        starts = {str(path): oracle.read_start(path) for path in args.genomes}
        levers = tuple(dict.fromkeys(args.levers))
    except (OSError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    perturbations = load_perturbation_set('default')
    keys, jobs = [], []
    for name, (box, rate) in starts.items():
        gait = oracle.values_of(np.array(box + [0.5] * len(oracle.FEEDBACK)))
        for lever in levers:
            for magnitude in args.magnitudes:
                for engine in oracle.ENGINES:
                    base = TrialConfig(scene='open_x', periods=periods,
                                       physics=PhysicsConfig(engine=engine))
                    for world in [base, *perturbed_trials(base, perturbations,
                                                          world_seeds(0, args.worlds))]:
                        for push in PUSHES:
                            keys.append((name, lever, magnitude, engine, push))
                            jobs.append(oracle.Job(dict(gait, **{lever: magnitude}), world,
                                                   constant_u=push, max_rate_deg_s=rate))
    with ProcessPoolExecutor(args.workers) as pool:
        outcomes = list(pool.map(oracle.simulate, jobs, chunksize=2))
    table: dict[tuple[str, str, float], dict[str, dict[float, list[float]]]] = {}
    speed: dict[tuple[str, str], list[float]] = {}
    for (name, lever, magnitude, engine, push), outcome in zip(keys, outcomes, strict=True):
        cell = table.setdefault((name, lever, magnitude), {})
        cell.setdefault(engine, {p: [] for p in PUSHES})[push].append(
            round(outcome.body_turn_deg, 1))
        if push == 0.0 and lever == levers[0] and magnitude == args.magnitudes[0]:
            speed.setdefault((name, engine), []).append(round(outcome.fitness, 1))
    lines = [f'Body turn over {args.duration:g} s on `open_x`, degrees (nominal world, then '
             f'default-set worlds 0-{args.worlds - 1}), with the lever held at u = -1 / 0 / +1.',
             " The last column is the gait's own `open_x` fitness (u = 0) over those worlds, "
             'median.', '',
             '| genome | lever, magnitude (rad) | engine | u = -1 | u = 0 | u = +1 | steers '
             'in | alike | fitness |', '| --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    record = []
    for (name, lever, magnitude), cell in table.items():
        steers, count, alike = verdict(cell)
        for engine, by_push in cell.items():
            lines.append(f'| `{name}` | {lever} {magnitude:g} | {engine} | '
                         + ' | '.join(' '.join(f'{t:.0f}' for t in by_push[p]) for p in PUSHES)
                         + f' | {steers} of {count} | {"yes" if alike else "no"} | '
                         f'{np.median(speed[name, engine]):.1f} |')
        record.append({'genome': name, 'lever': lever, 'magnitude_rad': magnitude,
                       'turns_deg': {e: {str(p): t for p, t in b.items()}
                                     for e, b in cell.items()},
                       'steers_in': steers, 'worlds': count, 'alike': alike,
                       'open_x_fitness': {e: speed[name, e] for e in cell}})
    args.out.mkdir(parents=True)
    write_report(args.out, 'levers.md', lines, 'levers.json', {
        'command': script_command(PROG, argv),
        'duration_s': args.duration, 'worlds': args.worlds, 'levers': record})
    print('\n'.join(lines), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
