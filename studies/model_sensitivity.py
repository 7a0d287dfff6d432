"""Which gaits lean on one exact model: genomes scored on PyBullet and on MuJoCo with each of
the model's own uncertain parameters moved alone (servo torque-speed slope, rotor inertia,
contact softness), the three the ``model`` perturbation set draws.

A gait that transfers between the engines should not care much which of these it meets; the
table shows whether the ones that do not transfer are the ones that care. Writes
``sensitivity.csv`` and ``sensitivity.md`` in ``--out``. Run:

    .venv/bin/python studies/model_sensitivity.py --scene open \\
        --out results/model_sensitivity genomes/sidewinder.json \\
        results/baselines/open_300/seed_*/best.json ...
"""
from __future__ import annotations

import argparse
import csv
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

from snakebot_ros.config import PhysicsConfig, TrialConfig, WorldVariation
from snakebot_ros.genome import load_genome
from snakebot_ros.sim.trial import run_trial

VARIANTS: dict[str, WorldVariation | None] = {
    'pybullet': None,
    'mujoco': WorldVariation(),
    'servo slope x2': WorldVariation(servo_stiffness_scale=2.0),
    'rotor inertia x0.5': WorldVariation(rotor_inertia_scale=0.5),
    'rotor inertia x2': WorldVariation(rotor_inertia_scale=2.0),
    'contacts 16 ms': WorldVariation(contact_timeconst_scale=0.8),
    'contacts 30 ms': WorldVariation(contact_timeconst_scale=1.5),
}
"""Each column: PyBullet's nominal world, MuJoCo's, and MuJoCo with one parameter moved."""


def one(job: tuple[str, str, str]) -> tuple[str, str, float]:
    """Fitness of one genome in one variant."""
    path, variant, scene = job
    world = VARIANTS[variant]
    engine = 'pybullet' if world is None else 'mujoco'
    config = TrialConfig(scene=scene, physics=PhysicsConfig(engine=engine))
    if world is not None:
        config = replace(config, world=world)
    return path, variant, run_trial(load_genome(path), config, full_trace=False).fitness


def main() -> None:
    """Score every genome in every variant and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('genomes', nargs='+')
    parser.add_argument('--scene', default='open')
    parser.add_argument('--out', type=Path, default=Path('results/model_sensitivity'))
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    jobs = [(path, variant, args.scene) for path in args.genomes for variant in VARIANTS]
    with ProcessPoolExecutor(args.workers) as pool:
        fitness = {(path, variant): value for path, variant, value in pool.map(one, jobs)}
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / 'sensitivity.csv', 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(['genome', *VARIANTS])
        for path in args.genomes:
            writer.writerow([path, *(round(fitness[(path, v)], 4) for v in VARIANTS)])
    lines = [f'Fitness on the {args.scene} scene (`studies/model_sensitivity.py`).', '',
             '| genome | ' + ' | '.join(VARIANTS) + ' |',
             '| --- |' + ' --- |' * len(VARIANTS)]
    for path in args.genomes:
        lines.append(f'| `{path}` | ' + ' | '.join(f'{fitness[(path, v)]:.1f}'
                                                   for v in VARIANTS) + ' |')
    text = '\n'.join(lines) + '\n'
    (args.out / 'sensitivity.md').write_text(text, encoding='utf-8')
    print(text)


if __name__ == '__main__':
    main()
