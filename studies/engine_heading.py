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

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from snakebot_ros.analysis.validation import Job, Row, run_jobs, study_parser
from snakebot_ros.config import MujocoSettings, PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome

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
MEASURE = ('fitness', 'heading_deg', 'joint_angles')


def jobs(genomes: Sequence[Path], scene: str) -> list[Job]:
    """Each genome file in every variant, a nominal trial in ``scene``."""
    return [Job(load_genome(path), TrialConfig(scene=scene, physics=VARIANTS[variant]),
                labels={'genome': str(path), 'variant': variant}, measure=MEASURE)
            for path in genomes for variant in VARIANTS]


def report(rows: list[Row], genomes: Sequence[Path], scene: str, out: Path) -> None:
    """Write ``heading.md`` in ``out``, printing a line per genome."""
    found = {(r['genome'], r['variant']): r for r in rows}
    names = list(VARIANTS)
    lines = [f'Nominal trials in `{scene}`; fitness (heading, degrees from +X).', '',
             '| genome | ' + ' | '.join(names) + ' | heading difference, PyBullet - MuJoCo '
             '| joint angles, largest RMS difference / amplitude |',
             '| --- | ' + ' | '.join('---' for _ in names) + ' | --- | --- |']
    for genome in genomes:
        key = str(genome)
        cells = [f'{found[key, v]["fitness"]:.1f} ({found[key, v]["heading_deg"]:.1f})'
                 for v in names]
        pb, mj = found[key, 'pybullet'], found[key, 'mujoco']
        difference = (pb['heading_deg'] - mj['heading_deg'] + 180.0) % 360.0 - 180.0
        joints_pb, joints_mj = pb['joint_angles'], mj['joint_angles']
        amplitude = (np.percentile(joints_mj, 95, axis=0)
                     - np.percentile(joints_mj, 5, axis=0)) / 2
        rms = np.sqrt(((joints_pb - joints_mj) ** 2).mean(axis=0))
        share = float(np.max(rms / np.maximum(amplitude, 1e-6)))
        lines.append(f'| `{key}` | ' + ' | '.join(cells) + f' | {difference:.1f} | {share:.2f} |')
        print(f'{key}: ' + ', '.join(f'{v} {c}' for v, c in zip(names, cells, strict=True))
              + f'; heading difference {difference:.1f} deg; joints: largest RMS difference '
              f'{share:.2f} of the amplitude', flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'heading.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    print(f'wrote {out / "heading.md"}')


def main(argv: Sequence[str] | None = None) -> None:
    """Run every genome in every variant and write the table."""
    parser = study_parser(__doc__.split('\n\n')[0], out=None)
    parser.add_argument('genomes', nargs='+', type=Path)
    parser.add_argument('--scene', default='open_x')
    args = parser.parse_args(argv)
    rows = run_jobs(jobs(args.genomes, args.scene), workers=args.workers)
    report(rows, args.genomes, args.scene, args.out)


if __name__ == '__main__':
    main()
