"""Cross-engine calibration: the same gaits in PyBullet (the reference) and MuJoCo, side by side.

The reference gaits of ``physics_convergence.py`` and the shipped ``genomes/sidewinder.json``,
on the open plane and in the corridor, scored in both engines with their chosen settings:
fitness, distance, heading of the centre of mass's displacement (degrees from +X) and the
MuJoCo / PyBullet ratio. Strong gaits (PyBullet fitness >= 90) are the ones the calibration is
judged on: a freely sidewinding body, where chaos barely matters; the others are marginal and
flip on a change of one part in a billion in either engine. Run:

    .venv/bin/python benchmarks/engine_calibration.py [--out results/engine_calibration]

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
    """Run both engines and print the table."""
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
    lines = [f'{"gait":<16}{"scene":<10}{"PyBullet":>10}{"MuJoCo":>9}{"ratio":>8}'
             f'{"heading PB":>12}{"heading MJ":>12}{"contacts PB/MJ":>16}']
    strong_ratios = []
    for gait in genomes():
        for scene in ('open', 'corridor'):
            pb, mj = by[(gait, scene, 'pybullet')], by[(gait, scene, 'mujoco')]
            fp, fm = float(pb['fitness']), float(mj['fitness'])  # type: ignore[arg-type]
            ratio = fm / fp if abs(fp) > 1e-9 else float('nan')
            mark = ' *' if fp >= STRONG else ''
            if fp >= STRONG:
                strong_ratios.append(ratio)
            lines.append(f'{gait:<16}{scene:<10}{fp:>10.2f}{fm:>9.2f}{ratio:>8.3f}'
                         f'{float(pb["heading_deg"]):>12.1f}{float(mj["heading_deg"]):>12.1f}'
                         f'{pb["wall_contacts"]!s:>10}/{mj["wall_contacts"]!s:<5}{mark}')
    lines.append(f'* strong gaits (PyBullet fitness >= {STRONG:.0f}): MuJoCo / PyBullet '
                 + ', '.join(f'{r:.3f}' for r in strong_ratios))
    text = '\n'.join(lines)
    print(text)
    (out / 'summary.txt').write_text(text + '\n', encoding='utf-8')
    print(f'wrote {out}/calibration.csv and summary.txt')


if __name__ == '__main__':
    main()
