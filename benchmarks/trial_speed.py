"""Cost of a trial against bare PyBullet stepping of the same model, measured in one run.

Prints the wall time of a 20 s trial of a genome (sensing, expression evaluation, sample-and-hold
and trace bookkeeping included) and of bare stepping of the same model for the same number of
sub-steps: the same servo commands replayed (so the body makes the same motions and contacts)
with nothing else done. Their ratio is the overhead of everything but physics. Each figure is the
best of ``--repeat`` runs, to keep other load on the machine out of it. Run:

    .venv/bin/python benchmarks/trial_speed.py [--genome G.json] [--scene corridor] [--repeat 5]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.physics.pybullet_engine import PyBulletEngine
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.trial import run_trial

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--genome', default=str(REPO / 'genomes' / 'sidewinder.json'))
    parser.add_argument('--scene', default='corridor')
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args()
    config = TrialConfig(scene=args.scene)
    genome = load_genome(args.genome)
    scene = load_scene(args.scene, length_m=config.robot.length_m)
    trial_s, bare_s = [], []
    with PyBulletEngine() as engine:
        for _ in range(args.repeat):
            start = time.perf_counter()
            result = run_trial(genome, config, engine=engine, scene=scene)
            trial_s.append(time.perf_counter() - start)
            assert result.trace is not None
            commands = result.trace.commands
            engine.build(config.robot, config.physics, scene, config.period_s)
            start = time.perf_counter()
            for command in commands:
                engine.apply_commands(command)
                engine.step_period()
            bare_s.append(time.perf_counter() - start)
    steps = config.periods * config.physics.substeps
    trial, bare = min(trial_s), min(bare_s)
    print(f'genome {args.genome}, scene {args.scene}, {config.periods} periods x '
          f'{config.physics.substeps} sub-steps = {steps} physics steps '
          f'({config.physics.solver} solver)')
    per_period = 1e6 * trial / config.periods
    print(f'full trial            {trial:8.3f} s  ({per_period:7.1f} us/period)')
    print(f'bare stepping         {bare:8.3f} s  ({1e6 * bare / steps:7.1f} us/physics step)')
    overhead = 100 * (trial / bare - 1)
    print(f'ratio trial / bare    {trial / bare:8.3f}  (overhead {overhead:.1f} %)')
    print(f'speed-up over real time: {config.duration_s / trial:.1f}x')


if __name__ == '__main__':
    main()
