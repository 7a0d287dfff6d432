"""Wall time of one 20 s trial through ``sim_node`` + ``controller`` in lockstep against the
offline trial of the same genome, measured in one run (goal: at most 1.5 times).

Two ratios are printed, each from repeats that alternate the two paths (so that other load on
the machine weighs on both alike):
- loop: the sim's own figure from its first step to its last (``wall_time_s`` of its summary)
  against ``run_trial`` timed in-process: what each control period costs through ROS;
- process: from starting both nodes to the sim's exit, against an ``evaluate`` process from
  start to exit: what a user waits for, start-up and discovery included.

Usage: python benchmarks/ros_lockstep.py [--genome G.json] [--engine pybullet|mujoco]
       [--repeats N]
"""
from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.genome import load_genome  # noqa: E402
from snakebot_ros.sim.trial import run_trial  # noqa: E402


def _env(domain_id: int, log_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'ROS_LOG_DIR': str(log_dir),
                'PYTHONPATH': os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')])})
    return env


def ros_trial(genome: Path, engine: str, work: Path,
              domain_id: int) -> tuple[float, float, dict[str, object]]:
    """(loop seconds, process seconds, summary) of one lockstep trial through the nodes."""
    summary = work / f'summary_{time.monotonic_ns()}.json'
    env = _env(domain_id, work)
    started = time.perf_counter()
    sim = subprocess.Popen([sys.executable, '-m', 'snakebot_ros.ros.sim_node', '--genome',
                            str(genome), '--engine', engine, '--mode', 'lockstep',
                            '--duration', '20', '--summary', str(summary), '--exit-when-done'],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    controller = subprocess.Popen([sys.executable, '-m', 'snakebot_ros.ros.controller_node',
                                   '--genome', str(genome), '--ros-args', '-p',
                                   'use_sim_time:=true'], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        if sim.wait(timeout=300) != 0:
            raise SystemExit('sim_node failed')
        process_s = time.perf_counter() - started
    finally:
        controller.terminate()
        controller.wait(timeout=30)
    result = json.loads(summary.read_text())
    return float(result['wall_time_s']), process_s, result


def offline_trial(genome: Path, engine: str) -> tuple[float, float, dict[str, object]]:
    """(run_trial seconds, evaluate process seconds, summary) of the same trial offline."""
    loaded = load_genome(genome)
    config = TrialConfig(physics=PhysicsConfig(engine=engine))
    started = time.perf_counter()
    result = run_trial(loaded, config)
    loop_s = time.perf_counter() - started
    started = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
                           str(genome), '--engine', engine, '--json'], capture_output=True,
                          text=True, check=True, env=_env(0, Path(tempfile.gettempdir())))
    process_s = time.perf_counter() - started
    assert json.loads(done.stdout)['fitness'] == result.summary()['fitness']
    return loop_s, process_s, result.summary()


def main() -> None:
    """Measure and print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--genome', type=Path, default=REPO / 'genomes' / 'sidewinder.json')
    parser.add_argument('--engine', choices=ENGINES, default='pybullet')
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    domain_id = random.SystemRandom().randint(1, 100)
    offline, ros = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            offline.append(offline_trial(args.genome, args.engine))
            ros.append(ros_trial(args.genome, args.engine, Path(tmp), domain_id))
    same = all(r[2]['fitness'] == offline[0][2]['fitness'] for r in ros)
    loop_off = statistics.median(o[0] for o in offline)
    proc_off = statistics.median(o[1] for o in offline)
    loop_ros = statistics.median(r[0] for r in ros)
    proc_ros = statistics.median(r[1] for r in ros)
    print(f'genome {args.genome.name}, engine {args.engine}, 500 periods (20 s), median of '
          f'{args.repeats}; fitness {offline[0][2]["fitness"]} offline, identical through ROS: '
          f'{same}')
    print(f'loop:    ROS lockstep {loop_ros:.3f} s  offline run_trial {loop_off:.3f} s  '
          f'ratio {loop_ros / loop_off:.2f}  ({1000 * (loop_ros - loop_off) / 500:.2f} ms '
          'of ROS per period)')
    print(f'process: ROS lockstep {proc_ros:.3f} s  evaluate {proc_off:.3f} s  '
          f'ratio {proc_ros / proc_off:.2f}')


if __name__ == '__main__':
    main()
