"""Cross-engine calibration: the same gaits in PyBullet (the reference), MuJoCo and ODE.

The reference gaits of ``physics_convergence.py`` and the shipped ``genomes/sidewinder.json``,
on the open plane and in the corridor, scored in every engine with its chosen settings:
fitness, distance, heading of the centre of mass's displacement (degrees from +X) and the
MuJoCo / PyBullet and ODE / PyBullet ratios. Strong gaits (PyBullet fitness >= 90) are the
ones the calibration is judged on: a freely sidewinding body, where chaos barely matters; the
others are marginal and flip on a change of one part in a billion in any engine. Run:

    .venv/bin/python studies/engine_calibration.py [--out results/engine_calibration]

It writes ``calibration.csv`` and ``summary.txt`` there.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from physics_convergence import STRONG, reference_genomes  # noqa: E402

from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.genome import Genome, load_genome  # noqa: E402
from snakebot_ros.sim.trial import run_trial  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def genomes() -> dict[str, Genome]:
    """The convergence study's gaits and the shipped sidewinder."""
    return {**reference_genomes(),
            'sidewinder.json': load_genome(REPO / 'genomes' / 'sidewinder.json')}


def one(job: tuple[str, str, str]) -> dict[str, object]:
    """Score one gait in one scene on one engine."""
    gait, scene, engine = job
    result = run_trial(genomes()[gait], TrialConfig(scene=scene,
                                                    physics=PhysicsConfig(engine=engine)))
    assert result.trace is not None
    start, end = result.trace.com[0], result.trace.com[min(result.periods, len(
        result.trace.com) - 1)]
    heading = math.degrees(math.atan2(end[1] - start[1], end[0] - start[0]))
    return {'gait': gait, 'scene': scene, 'engine': engine, 'fitness': result.fitness,
            'distance_cm': result.distance_cm, 'heading_deg': heading,
            'wall_contacts': sum(result.wall_contacts.get(s, 0) for s in ('left', 'right')),
            'blew_up': result.blew_up}


def main() -> None:
    """Run every engine and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default='results/engine_calibration')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(g, s, e) for g in genomes() for s in ('open', 'corridor') for e in ENGINES]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs))
    with open(out / 'calibration.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    by = {(r['gait'], r['scene'], r['engine']): r for r in rows}
    lines = [f'{"gait":<16}{"scene":<10}{"PyBullet":>10}{"MuJoCo":>9}{"ODE":>9}{"MJ/PB":>8}'
             f'{"ODE/PB":>8}{"heading PB":>12}{"MJ":>7}{"ODE":>7}{"contacts PB/MJ/ODE":>20}']
    strong: dict[str, list[float]] = {'mujoco': [], 'ode': []}
    for gait in genomes():
        for scene in ('open', 'corridor'):
            found = {e: by[(gait, scene, e)] for e in ENGINES}
            fit = {e: float(found[e]['fitness']) for e in ENGINES}  # type: ignore[arg-type]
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
                         + ''.join(f'{float(found[e]["heading_deg"]):>{w}.1f}'  # type: ignore
                                   for e, w in zip(ENGINES, (12, 7, 7), strict=True))
                         + f'{contacts:>20}{mark}')
    for engine, values in strong.items():
        lines.append(f'* strong gaits (PyBullet fitness >= {STRONG:.0f}): {engine} / PyBullet '
                     + ', '.join(f'{r:.3f}' for r in values))
    text = '\n'.join(lines)
    print(text)
    (out / 'summary.txt').write_text(text + '\n', encoding='utf-8')
    print(f'wrote {out}/calibration.csv and summary.txt')


if __name__ == '__main__':
    main()
