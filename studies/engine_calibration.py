"""Cross-engine calibration: the same gaits in PyBullet (the reference), MuJoCo and ODE.

The reference gaits of the convergence studies and the shipped ``genomes/sidewinder.json``,
on the open plane and in the corridor, scored in every engine with its chosen settings:
fitness, distance, heading of the centre of mass's displacement (degrees from +X) and the
MuJoCo / PyBullet and ODE / PyBullet ratios. Strong gaits (PyBullet fitness >= 90) are the
ones the calibration is judged on: a freely sidewinding body, where chaos barely matters; the
others are marginal and flip on a change of one part in a billion in any engine. Run:

    .venv/bin/python studies/engine_calibration.py [--out results/engine_calibration]

It writes ``calibration.csv`` and ``summary.txt`` there.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from snakebot_ros.analysis.validation import (STRONG, Job, Row, grid_jobs, reference_genomes,
                                              run_jobs, study_parser, write_csv, write_text)
from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig
from snakebot_ros.genome import Genome, load_genome

REPO = Path(__file__).resolve().parents[1]
SCENES = ('open', 'corridor')
MEASURE = ('fitness', 'distance_cm', 'heading_deg', 'wall_contacts', 'blew_up')


def genomes() -> dict[str, Genome]:
    """The convergence studies' gaits and the shipped sidewinder."""
    return {**reference_genomes(),
            'sidewinder.json': load_genome(REPO / 'genomes' / 'sidewinder.json')}


def jobs() -> list[Job]:
    """Every gait in every scene on every engine, with its chosen settings."""
    return grid_jobs(genomes(), SCENES, ENGINES,
                     lambda scene, engine: TrialConfig(scene=scene,
                                                       physics=PhysicsConfig(engine=engine)),
                     lambda engine: {'engine': engine}, MEASURE)


def report(rows: list[Row], out: Path) -> None:
    """Write ``calibration.csv`` and ``summary.txt`` in ``out`` and print the table."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / 'calibration.csv')
    by = {(r['gait'], r['scene'], r['engine']): r for r in rows}
    lines = [f'{"gait":<16}{"scene":<10}{"PyBullet":>10}{"MuJoCo":>9}{"ODE":>9}{"MJ/PB":>8}'
             f'{"ODE/PB":>8}{"heading PB":>12}{"MJ":>7}{"ODE":>7}{"contacts PB/MJ/ODE":>20}']
    strong: dict[str, list[float]] = {'mujoco': [], 'ode': []}
    for gait in dict.fromkeys(r['gait'] for r in rows):
        for scene in SCENES:
            found = {e: by[(gait, scene, e)] for e in ENGINES}
            fit = {e: float(found[e]['fitness']) for e in ENGINES}
            fp = fit['pybullet']
            ratios = {e: fit[e] / fp if abs(fp) > 1e-9 else float('nan')
                      for e in ('mujoco', 'ode')}
            mark = ' *' if fp >= STRONG else ''
            if fp >= STRONG:
                for e in strong:
                    strong[e].append(ratios[e])
            contacts = '/'.join(str(found[e]['wall_contacts']) for e in ENGINES)
            lines.append(f'{gait:<16}{scene:<10}{fp:>10.2f}{fit["mujoco"]:>9.2f}'
                         f'{fit["ode"]:>9.2f}{ratios["mujoco"]:>8.3f}{ratios["ode"]:>8.3f}'
                         + ''.join(f'{float(found[e]["heading_deg"]):>{w}.1f}'
                                   for e, w in zip(ENGINES, (12, 7, 7), strict=True))
                         + f'{contacts:>20}{mark}')
    for engine, values in strong.items():
        lines.append(f'* strong gaits (PyBullet fitness >= {STRONG:.0f}): {engine} / PyBullet '
                     + ', '.join(f'{r:.3f}' for r in values))
    write_text(lines, out / 'summary.txt')
    print(f'wrote {out}/calibration.csv and summary.txt')


def main(argv: Sequence[str] | None = None) -> None:
    """Run every engine and print the table."""
    args = study_parser(__doc__.split('\n')[0], out='results/engine_calibration').parse_args(argv)
    report(run_jobs(jobs(), workers=args.workers), args.out)


if __name__ == '__main__':
    main()
