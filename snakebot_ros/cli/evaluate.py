"""``evaluate``: one trial of a genome, no ROS graph needed (SPEC section 7)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace

from snakebot_ros.cli.common import UsageError, add_engine_option, run_cli, with_engine
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.trial import TrialResult, run_trial

PROG = 'evaluate'


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``evaluate``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Run one trial of a genome and print its score.')
    parser.add_argument('--genome', required=True, help='genome JSON file (snakebot-genome/1)')
    parser.add_argument('--scene', default='corridor',
                        help="'corridor' (default), 'open', or a scene JSON file")
    add_engine_option(parser, 'pybullet')
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help="trial length in seconds (default 20, the paper's)")
    parser.add_argument('--ablate-lrf', action='store_true',
                        help='hold the lrf terminal at 0 (measures how much the bot uses its '
                             'sensors)')
    parser.add_argument('--record', metavar='BAG_DIR',
                        help='also write the trial as a rosbag2 bag (MCAP) in the new '
                             'directory BAG_DIR (refused if it exists)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    return parser


def format_summary(result: TrialResult, genome_path: str) -> str:
    """A short human-readable report of one trial."""
    lines = [
        f'genome        {genome_path}',
        f'scene         {result.scene} ({result.engine})',
        f'fitness       {result.fitness:.2f}  (150 = end of the corridor in 20 s)',
        f'distance      {result.distance_cm:.1f} cm in {result.duration_s:.2f} s '
        f'({result.speed_cm_s:.1f} cm/s)',
        f'reached end   {"yes" if result.reached_end else "no"}',
        'wall contacts ' + ', '.join(f'{side} {count}'
                                     for side, count in result.wall_contacts.items()),
    ]
    if result.blew_up:
        lines.append(f'PHYSICS BLEW UP: {result.blow_up_reason}; scored 0')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``evaluate`` executable."""
    args = build_parser().parse_args(argv)

    def body() -> int:
        config = with_engine(TrialConfig(scene=args.scene), args.engine)
        if args.duration is not None:
            if not 0 < args.duration <= 3600:
                raise UsageError(f'--duration: expected 0 < seconds <= 3600, got {args.duration}')
            config = replace(config, periods=max(1, round(args.duration / config.period_s)))
        if args.record is not None and os.path.lexists(args.record):
            # A bag is a record: never overwrite one, and fail before the trial, not after.
            raise UsageError(f'--record: {args.record} exists; give a new directory')
        genome = load_genome(args.genome, max_range_cm=config.robot.length_m * 100)
        scene = load_scene(args.scene, length_m=config.robot.length_m)
        result = run_trial(genome, config, scene=scene, ablate_lrf=args.ablate_lrf)
        if args.record is not None:
            # Imported here: rosbags is needed only by those who record.
            from rosbags.rosbag2 import WriterError

            from snakebot_ros.bags import write_trial_bag
            try:
                write_trial_bag(args.record, result, genome=genome, config=config)
            except WriterError as error:
                raise UsageError(f'--record: {error}') from None
        if args.json:
            print(json.dumps(result.summary()))
        else:
            print(format_summary(result, args.genome))
        return 0

    return run_cli(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
