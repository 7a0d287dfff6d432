#!/usr/bin/env python3
"""A controller file through the two ROS nodes: offline, in lockstep and in real time.

One trial of ``--genome`` (a steered gait by default: ``results/wall_estimator/steered.json``;
a GP genome runs too) three ways, in the nominal world: offline (``sim.trial.run_trial``, what
``evaluate`` prints), through ``sim_node`` + ``controller`` in lockstep on sim time (the same
trial to the last digit), and through them in real time with ``--latency-ms`` of latency and
``--drop-rate`` of the states, scans and IMU messages lost (the defaults are
``analyze --transfer --ros``'s). Real time passes when its fitness is within ``--tolerance``
(20 %) of the lockstep one.

    .venv/bin/python scripts/ros_steered.py --engine mujoco --out results/ros_steered/steered.json

Writes the three summaries, the ratio and the verdict, the command, the code's version and the
wall time to ``--out`` (JSON) and prints one line. Exit status 2 for bad options or files.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from snakebot_ros.analysis.ros_trial import RosConditions, lockstep_trial, realtime_trial
from snakebot_ros.cli.common import (UsageError, genome_trial, load_controller_file, run_cli,
                                     scene_help)
from snakebot_ros.config import TrialConfig
from snakebot_ros.files import code_version, script_command, write_json
from snakebot_ros.sim.trial import run_trial

PROG = 'ros_steered'
REPO = Path(__file__).resolve().parent.parent
DEFAULT_CONTROLLER = REPO / 'results' / 'wall_estimator' / 'steered.json'
KEPT = ('fitness', 'fitness_reading', 'fitness_displacement', 'fitness_path', 'distance_cm',
        'periods', 'blew_up', 'engine', 'scene')
"""What each row keeps of a trial's summary."""


def build_parser() -> argparse.ArgumentParser:
    defaults = RosConditions()
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('--genome', type=Path, default=DEFAULT_CONTROLLER, metavar='FILE',
                        help='controller file: a steered gait or a GP genome (default: '
                             'results/wall_estimator/steered.json)')
    parser.add_argument('--engine', default=None, metavar='NAME',
                        help="physics engine (default: the file's record, else pybullet)")
    parser.add_argument('--scene', default=None,
                        help=f"scene: {scene_help(None)} (default: the file's record, else "
                             'corridor)')
    parser.add_argument('--duration', type=float, default=20.0, metavar='SECONDS',
                        help='trial length (default 20)')
    parser.add_argument('--latency-ms', type=float, default=defaults.latency_ms, metavar='MS',
                        help="real time: latency of the sim's messages (default "
                             f'{defaults.latency_ms:g})')
    parser.add_argument('--drop-rate', type=float, default=defaults.drop_rate, metavar='P',
                        help="real time: share of the sim's messages lost (default "
                             f'{defaults.drop_rate:g})')
    parser.add_argument('--tolerance', type=float, default=0.2,
                        help='largest relative difference of real time from lockstep that '
                             'passes (default 0.2)')
    parser.add_argument('--out', type=Path, required=True, metavar='FILE',
                        help='the JSON record to write')
    return parser


def _kept(summary: dict[str, Any]) -> dict[str, Any]:
    return {key: summary[key] for key in (*KEPT, 'wall_time_s') if key in summary}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0.0 < args.duration <= 600.0:
        raise UsageError(f'--duration: expected 0 < seconds <= 600, got {args.duration}')
    base = replace(TrialConfig(), periods=round(args.duration / TrialConfig().period_s))
    spec = load_controller_file(str(args.genome), max_range_cm=base.robot.length_m * 100.0)
    config, note = genome_trial(PROG, spec, base, source=str(args.genome), engine=args.engine,
                                scene=args.scene)
    if note:
        print(note, file=sys.stderr)
    started = time.monotonic()
    offline = run_trial(spec, config).summary()
    trial = dict(engine=config.physics.engine, scene=config.scene, duration_s=args.duration,
                 world_seed=None, perturbation_set='default')
    lockstep = lockstep_trial(args.genome, **trial)
    conditions = RosConditions(latency_ms=args.latency_ms, drop_rate=args.drop_rate)
    realtime = realtime_trial(args.genome, conditions=conditions, **trial)
    ratio = (realtime['fitness'] / lockstep['fitness'] if lockstep['fitness'] else None)
    passed = ratio is not None and abs(ratio - 1.0) <= args.tolerance
    record = {
        'genome': str(args.genome.resolve().relative_to(REPO) if args.genome.resolve()
                      .is_relative_to(REPO) else args.genome),
        'controller': type(spec).__name__,
        'offline': _kept(offline), 'lockstep': _kept(lockstep),
        'lockstep_is_offline': all(lockstep[key] == offline[key] for key in KEPT),
        'realtime': {**_kept(realtime), 'latency_ms': args.latency_ms,
                     'drop_rate': args.drop_rate},
        'realtime_over_lockstep': None if ratio is None else round(ratio, 4),
        'tolerance': args.tolerance, 'within_tolerance': passed,
        'command': script_command(PROG, argv), 'code': code_version(),
        'wall_time_s': round(time.monotonic() - started, 1),
    }
    write_json(args.out, record)
    print(f'{PROG}: offline {offline["fitness"]}, lockstep {lockstep["fitness"]} '
          f'({"the same" if record["lockstep_is_offline"] else "DIFFERENT"}), real time '
          f'{realtime["fitness"]} ({args.latency_ms:g} ms, {100 * args.drop_rate:g} % lost): '
          f'{record["realtime_over_lockstep"]} of lockstep, '
          f'{"within" if passed else "NOT within"} {100 * args.tolerance:g} %')
    return 0


if __name__ == '__main__':
    sys.exit(run_cli(PROG, main))
