#!/usr/bin/env python3
"""Where a gait goes in perturbed worlds, on both engines: one picture, seen from above.

For one genome, the centre of mass path and the final body of the nominal trial and of N
perturbed worlds (seeds ``seed * 1000 + i`` of a perturbation set, as ``evaluate --perturb``
draws them), one panel per engine over the scene's walls, each path labelled with its fitness.
A gait that is robust draws one bundle of paths; a chaotic one a fan, and where the fan stops
says which wall or corner holds it. The fitness and the heading (the direction of the centre of
mass's displacement, degrees from +X) of every trial go to a JSON file beside the picture.

    .venv/bin/python scripts/world_paths.py --genome G.json [--scene corridor] [--worlds 8]
        [--perturb-set default] [--seed 0] [--engines mujoco,pybullet] --out paths.png

Exit status 2 (one line) for an unreadable genome, scene or perturbation set, or an output
that exists.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig
from snakebot_ros.files import write_json
from snakebot_ros.genome import GenomeError, load_genome
from snakebot_ros.perturb import PerturbationError, load_perturbation_set, world_seeds
from snakebot_ros.scene import SceneError, load_scene
from snakebot_ros.sim.robust import perturbed_trials

PROG = 'world_paths'


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('--genome', required=True, type=Path, help='genome JSON file')
    parser.add_argument('--scene', default='corridor', help="'corridor' (default), 'open' or "
                        'a scene JSON file')
    parser.add_argument('--duration', type=float, default=20.0, metavar='SECONDS',
                        help='trial length (default 20)')
    parser.add_argument('--worlds', type=int, default=8, help='perturbed worlds (default 8)')
    parser.add_argument('--perturb-set', default='default',
                        help="perturbation set: 'default', 'model' or a JSON file")
    parser.add_argument('--seed', type=int, default=0, help='seed of the worlds (default 0)')
    parser.add_argument('--engines', default=','.join(ENGINES),
                        type=lambda text: [p.strip() for p in text.split(',') if p.strip()],
                        help='one panel per engine (default mujoco,pybullet)')
    parser.add_argument('--workers', type=int, default=None,
                        help='parallel trials (default: CPU count)')
    parser.add_argument('--out', required=True, type=Path,
                        help='new PNG file (the fitness values go to the same name .json)')
    return parser


def one_trial(genome: Any, trial: TrialConfig) -> dict[str, Any]:
    """A trial's fitness, centre-of-mass path (x, y) and final segment positions (x, y)."""
    from snakebot_ros.sim.trial import run_trial
    result = run_trial(genome, trial)
    trace = result.trace
    assert trace is not None
    shift = trace.com[-1, :2] - trace.com[0, :2]
    return {'fitness': float(result.fitness), 'blew_up': bool(result.blew_up),
            'heading_deg': float(np.degrees(np.arctan2(shift[1], shift[0]))),
            'com': trace.com[:, :2], 'final': trace.positions[-1][:, :2]}


def paths(genome: Any, scene: str, engines: list[str], perturbations: Any, seeds: list[int],
          workers: int | None, duration_s: float = 20.0) -> dict[str, list[dict[str, Any]]]:
    """Every trial, per engine: the nominal world first, then the perturbed ones."""
    from concurrent.futures import ProcessPoolExecutor
    trials = []
    periods = max(1, round(duration_s / TrialConfig().period_s))
    for engine in engines:
        base = TrialConfig(scene=scene, periods=periods, physics=PhysicsConfig(engine=engine))
        trials += [base, *perturbed_trials(base, perturbations, seeds)]
    with ProcessPoolExecutor(workers or os.cpu_count() or 1) as pool:
        outcomes = list(pool.map(one_trial, [genome] * len(trials), trials))
    found: dict[str, list[dict[str, Any]]] = {engine: [] for engine in engines}
    worlds = ['nominal', *seeds] * len(engines)
    for trial, world, outcome in zip(trials, worlds, outcomes, strict=True):
        found[trial.physics.engine].append({'world': world, **outcome})
    return found


def draw(found: dict[str, list[dict[str, Any]]], scene: Any, title: str, png: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from snakebot_ros.analysis.figures import draw_scene
    points = np.concatenate([t['com'] for trials in found.values() for t in trials] +
                            [np.array([[b.centre_m[0], b.centre_m[1]]]) for b in scene.boxes])
    width, height = np.ptp(points, axis=0) + 0.5
    n = len(found)
    if width > 2 * height:  # a corridor: panels one above the other
        figure, grid = plt.subplots(n, 1, figsize=(10, 0.8 + n * (8.5 * height / width + 1.2)),
                                    squeeze=False)
        axes = grid[:, 0]
    else:
        figure, grid = plt.subplots(1, n, figsize=(5.5 * n, 6), squeeze=False)
        axes = grid[0, :]
    for axis, (engine, trials) in zip(axes, found.items(), strict=True):
        draw_scene(axis, scene)
        for index, trial in enumerate(trials):
            label = f'{"nominal" if index == 0 else "world " + str(trial["world"])}: ' \
                    f'{trial["fitness"]:.0f}'
            (line,) = axis.plot(trial['com'][:, 0], trial['com'][:, 1],
                                linewidth=2.2 if index == 0 else 0.9, label=label, zorder=3)
            axis.plot(trial['final'][:, 0], trial['final'][:, 1], '.', markersize=3,
                      color=line.get_color(), zorder=4)
        median = float(np.median([t['fitness'] for t in trials[1:]])) if len(trials) > 1 \
            else trials[0]['fitness']
        axis.set_title(f'{engine}: nominal {trials[0]["fitness"]:.1f}, perturbed median '
                       f'{median:.1f}', fontsize=10)
        axis.set_aspect('equal')
        axis.set_xlabel('x (m)')
        axis.set_ylabel('y (m)')
        axis.legend(fontsize=6, ncol=3, loc='best', framealpha=0.6)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    figure.savefig(png, dpi=100, metadata={'Software': None})
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.out.exists() or args.out.with_suffix('.json').exists():
            raise ValueError(f'--out {args.out}: exists; give a new file')
        if not 0 < args.duration <= 3600:
            raise ValueError(f'--duration {args.duration}: expected 0 < seconds <= 3600')
        if args.seed < 0:
            raise ValueError(f'--seed {args.seed}: expected 0 or more')
        if args.workers is not None and args.workers < 1:
            raise ValueError(f'--workers {args.workers}: at least 1 worker is needed')
        if args.worlds < 0:
            raise ValueError(f'--worlds {args.worlds}: expected 0 or more')
        unknown = [e for e in args.engines if e not in ENGINES]
        if unknown or not args.engines:
            raise ValueError(f'--engines: expected some of {", ".join(ENGINES)}')
        genome = load_genome(args.genome)
        perturbations = load_perturbation_set(args.perturb_set)
        base = TrialConfig(scene=args.scene)
        scene = load_scene(args.scene, length_m=base.robot.length_m)
    except (ValueError, GenomeError, PerturbationError, SceneError, OSError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    seeds = world_seeds(args.seed, args.worlds)
    found = paths(genome, args.scene, args.engines, perturbations, seeds, args.workers,
                  args.duration)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    draw(found, scene, f'{args.genome} in {args.scene}: {args.worlds} worlds of '
         f'{perturbations.name} (seed {args.seed})', args.out)
    write_json(args.out.with_suffix('.json'), {
        'genome': str(args.genome), 'scene': args.scene, 'duration_s': args.duration,
        'perturbation_set': perturbations.name,
        'seeds': seeds, 'engines': {
            engine: [{k: v for k, v in t.items() if k not in ('com', 'final')} for t in trials]
            for engine, trials in found.items()}})
    for engine, trials in found.items():
        values = [t['fitness'] for t in trials]
        headings = [t['heading_deg'] for t in trials]
        print(f'{engine}: nominal {values[0]:.1f}; perturbed '
              + ', '.join(f'{v:.1f}' for v in values[1:])
              + f'; heading {min(headings):.0f} to {max(headings):.0f} deg', flush=True)
    print(f'wrote {args.out}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
