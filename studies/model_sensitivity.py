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

import csv
from collections.abc import Sequence
from pathlib import Path

from snakebot_ros.analysis.validation import Job, Row, run_jobs, study_parser, write_text
from snakebot_ros.config import PhysicsConfig, TrialConfig, WorldVariation
from snakebot_ros.genome import load_genome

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


def trial_config(variant: str, scene: str) -> TrialConfig:
    """The trial of one variant in ``scene``."""
    world = VARIANTS[variant]
    return TrialConfig(scene=scene,
                       physics=PhysicsConfig(engine='pybullet' if world is None else 'mujoco'),
                       world=world if world is not None else WorldVariation())


def jobs(genomes: Sequence[str], scene: str) -> list[Job]:
    """Each genome file in every variant."""
    return [Job(load_genome(path), trial_config(variant, scene),
                labels={'genome': path, 'variant': variant}, full_trace=False)
            for path in genomes for variant in VARIANTS]


def report(rows: list[Row], genomes: Sequence[str], scene: str, out: Path) -> None:
    """Write ``sensitivity.csv`` and ``sensitivity.md`` in ``out`` and print the table."""
    fitness = {(r['genome'], r['variant']): r['fitness'] for r in rows}
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'sensitivity.csv', 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(['genome', *VARIANTS])
        for path in genomes:
            writer.writerow([path, *(round(fitness[(path, v)], 4) for v in VARIANTS)])
    lines = [f'Fitness on the {scene} scene (`studies/model_sensitivity.py`).', '',
             '| genome | ' + ' | '.join(VARIANTS) + ' |',
             '| --- |' + ' --- |' * len(VARIANTS)]
    for path in genomes:
        lines.append(f'| `{path}` | ' + ' | '.join(f'{fitness[(path, v)]:.1f}'
                                                   for v in VARIANTS) + ' |')
    write_text(lines, out / 'sensitivity.md')


def main(argv: Sequence[str] | None = None) -> None:
    """Score every genome in every variant and print the table."""
    parser = study_parser(__doc__.split('\n')[0], out='results/model_sensitivity')
    parser.add_argument('genomes', nargs='+')
    parser.add_argument('--scene', default='open')
    args = parser.parse_args(argv)
    rows = run_jobs(jobs(args.genomes, args.scene), workers=args.workers)
    report(rows, args.genomes, args.scene, args.out)


if __name__ == '__main__':
    main()
