"""Where the two engines send the same gait, and whether its joints or its contacts decide it.

For each genome, one nominal trial on PyBullet and one on MuJoCo (and MuJoCo with its friction
or its contacts hardened) in ``--scene`` (``open_x`` by default: the open plane, progress along
+X). Prints per engine the fitness and the heading (direction of the centre of mass's
displacement, degrees from +X), then, measured in this one run:

- the two engines' heading difference, degrees;
- the RMS difference of the 28 joint angles between the engines over the trial, as a share of
  each joint's own amplitude (half its 5-95 % range), the largest over the joints: small when
  both engines move the body alike, so that what differs is how the ground answers;
- each MuJoCo contact variant's heading, to see whether MuJoCo's softness or friction cone
  hardness (``impratio``) is what turns the gait.

Writes ``heading.md`` in ``--out``. Run:

    .venv/bin/python studies/engine_heading.py --out results/engine_heading \\
        results/baselines/open_x_from_open_engine_min_300/seed_*/best.json ...
"""
from __future__ import annotations

import argparse
import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from snakebot_ros.config import MujocoSettings, PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.sim.trial import run_trial

BASE = MujocoSettings()
VARIANTS: dict[str, PhysicsConfig] = {
    'pybullet': PhysicsConfig(engine='pybullet'),
    'mujoco': PhysicsConfig(engine='mujoco'),
    'mujoco impratio 10': PhysicsConfig(engine='mujoco',
                                        mujoco=dataclasses.replace(BASE, impratio=10.0)),
    'mujoco contacts 5 ms, 2 ms steps': PhysicsConfig(engine='mujoco', mujoco=dataclasses.replace(
        BASE, contact_timeconst_s=0.005, timestep_s=0.002)),
}
"""PyBullet's nominal world, MuJoCo's, and MuJoCo with harder friction or stiffer contacts."""


def one(job: tuple[str, str, str]) -> tuple[str, str, float, float, np.ndarray]:
    """Fitness, heading and joint-angle trace of one genome in one variant."""
    path, variant, scene = job
    result = run_trial(load_genome(path), TrialConfig(scene=scene, physics=VARIANTS[variant]))
    trace = result.trace
    assert trace is not None
    shift = trace.com[-1, :2] - trace.com[0, :2]
    return (path, variant, float(result.fitness),
            float(np.degrees(np.arctan2(shift[1], shift[0]))), trace.joint_angles)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('genomes', nargs='+', type=Path)
    parser.add_argument('--scene', default='open_x')
    parser.add_argument('--out', type=Path, required=True)
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    jobs = [(str(g), v, args.scene) for g in args.genomes for v in VARIANTS]
    with ProcessPoolExecutor(args.workers) as pool:
        found = {(p, v): (f, h, j) for p, v, f, h, j in pool.map(one, jobs)}
    names = list(VARIANTS)
    lines = [f'Nominal trials in `{args.scene}`; fitness (heading, degrees from +X).', '',
             '| genome | ' + ' | '.join(names) + ' | heading difference, PyBullet - MuJoCo '
             '| joint angles, largest RMS difference / amplitude |',
             '| --- | ' + ' | '.join('---' for _ in names) + ' | --- | --- |']
    for genome in args.genomes:
        key = str(genome)
        cells = [f'{found[key, v][0]:.1f} ({found[key, v][1]:.1f})' for v in names]
        pb, mj = found[key, 'pybullet'], found[key, 'mujoco']
        difference = (pb[1] - mj[1] + 180.0) % 360.0 - 180.0
        amplitude = (np.percentile(mj[2], 95, axis=0) - np.percentile(mj[2], 5, axis=0)) / 2
        rms = np.sqrt(((pb[2] - mj[2]) ** 2).mean(axis=0))
        share = float(np.max(rms / np.maximum(amplitude, 1e-6)))
        lines.append(f'| `{key}` | ' + ' | '.join(cells) + f' | {difference:.1f} | {share:.2f} |')
        print(f'{key}: ' + ', '.join(f'{v} {c}' for v, c in zip(names, cells, strict=True))
              + f'; heading difference {difference:.1f} deg; joints: largest RMS difference '
              f'{share:.2f} of the amplitude', flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'heading.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    print(f'wrote {args.out / "heading.md"}')


if __name__ == '__main__':
    main()
