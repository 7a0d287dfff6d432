"""``evaluate``: one trial of a controller file of either kind (a GP genome or a steered gait,
SPEC 10), no ROS graph needed (SPEC section 7)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.cli.common import (NOMINAL_WORLD_SEED, UsageError, add_engine_option,
                                     check_port, check_world_seed,
                                     genome_trial, load_controller_file, perturb_set_help,
                                     run_cli, scene_help, with_recorded_damage, world_words)
from snakebot_ros.config import FITNESS_READINGS, TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.perturb import DEFAULT_SET, PerturbationSet, load_perturbation_set, world_seeds
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.result import readings_text
from snakebot_ros.sim.trial import TrialResult, run_trial
from snakebot_ros.topics import FOXGLOVE_PORT

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.steered import SteeredGait

PROG = 'evaluate'


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``evaluate``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Run one trial of a genome and print its score.')
    parser.add_argument('--genome', required=True,
                        help='controller JSON file: a GP genome (snakebot-genome/1) or a '
                             'steered gait (snakebot-steered/1)')
    parser.add_argument('--scene', default=None,
                        help=f"scene: {scene_help(None)} (default: the scene the genome's "
                             'provenance records, else corridor)')
    add_engine_option(parser, None, "the engine the genome's provenance records, else "
                      'pybullet')
    parser.add_argument('--fitness', default=None, metavar='READING',
                        help=f'score by this reading: {" or ".join(FITNESS_READINGS)} (default: '
                             'the reading the genome records, else displacement); both are '
                             'printed')
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help="trial length in seconds (default 20, the paper's)")
    parser.add_argument('--ablate-lrf', action='store_true',
                        help="blind the range finders (a genome's lrf terminal held at 0, a "
                             "steered gait's wall estimator sees nothing): measures how much "
                             'the bot uses its sensors')
    parser.add_argument('--perturb', type=int, metavar='N', default=None,
                        help='score the genome in N worlds drawn from the perturbation set '
                             '(in parallel) and print the distribution')
    parser.add_argument('--perturb-set', default=None, metavar='FILE',
                        help=f'perturbation set of --perturb and --world: {perturb_set_help()}')
    parser.add_argument('--seed', type=int, default=None,
                        help='seed of the perturbed worlds (world i of seed S is drawn by '
                             'S * 1000 + i; default 0)')
    parser.add_argument('--world', type=int, default=None, metavar='SEED',
                        help='one trial in the world this seed draws from the perturbation set '
                             '(to look at one world of --perturb: S * 1000 + i; -1: the nominal '
                             'world, as for sim_node)')
    parser.add_argument('--workers', type=int, default=None,
                        help='parallel trials of --perturb (default: the number of CPUs)')
    parser.add_argument('--record', metavar='BAG_DIR',
                        help='also write the trial as a rosbag2 bag (MCAP) in the new '
                             'directory BAG_DIR (refused if it exists)')
    parser.add_argument('--foxglove', type=int, nargs='?', const=FOXGLOVE_PORT, default=None,
                        metavar='PORT', help='then play the trial in 3-D in real time over the '
                        'Foxglove WebSocket protocol on 127.0.0.1:PORT (default '
                        f'{FOXGLOVE_PORT}; 0: any free port), when a Foxglove client connects')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    return parser


def format_summary(result: TrialResult, genome_path: str,
                   max_rate_deg_s: float | None = None, *, scene: Scene | None = None,
                   config: TrialConfig = TrialConfig(), world: str = '') -> str:
    """A short human-readable report of one trial in ``scene`` (the corridor when None) with
    the trial settings ``config``, in the ``world`` :func:`world_words` gives ('' for the
    nominal one, not named); the wall contacts only where the scene has walls."""
    goal, reached = (scene.goal_words(config.robot.length_m, result.fitness_reading)
                     if scene is not None else ('end of the corridor', 'reached end'))
    if scene is None and result.fitness_reading == 'path':
        goal = 'a path of 7 L'
    scored = readings_text(result.fitness_reading, result.fitness_displacement,
                           result.fitness_path)
    lines = [
        f'genome        {genome_path}' + (f' (commands rate-limited to {max_rate_deg_s:g} deg/s)'
                                          if max_rate_deg_s is not None else ''),
        f'scene         {result.scene} ({result.engine})',
        *([f'world         {world}'] if world else []),
        f'fitness       {scored}  (150 = {goal} in {config.duration_s:g} s)',
        f'distance      {result.distance_cm:.1f} cm in {result.duration_s:.2f} s '
        f'({result.speed_cm_s:.1f} cm/s); path {result.path_cm:.1f} cm',
        f'{reached:<13} {"yes" if result.reached_end else "no"}',
    ]
    if scene is None or scene.boxes:  # no walls, nothing to touch
        lines.append('wall contacts ' + ', '.join(f'{side} {count}'
                                                  for side, count in result.wall_contacts.items()))
    if result.blew_up:
        lines.append(f'PHYSICS BLEW UP: {result.blow_up_reason}; scored 0')
    return '\n'.join(lines)


def _perturbed(args: argparse.Namespace, genome: Genome | SteeredGait, config: TrialConfig,
               perturbations: PerturbationSet) -> int:
    """``--perturb N``: the nominal trial and N perturbed ones, and their distribution (every
    one with the range finders blinded, with ``--ablate-lrf``)."""
    from snakebot_ros.evolution.executors import ProcessExecutor, simulate, simulate_blinded
    from snakebot_ros.sim.robust import robust_score

    if not 1 <= args.perturb <= 10000:
        raise UsageError(f'--perturb: expected 1 to 10000 worlds, got {args.perturb}')
    seed = 0 if args.seed is None else args.seed
    if seed < 0:
        raise UsageError(f'--seed {seed}: seeds are non-negative integers')
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers {args.workers}: at least 1 worker is needed')
    workers = min(args.perturb + 1, args.workers or os.cpu_count() or 1)
    trial_function = simulate_blinded if args.ablate_lrf else simulate
    with ProcessExecutor(workers, trial_function=trial_function) as executor:
        nominal = executor.map([genome], config)[0]
        score = robust_score(genome, config, perturbations,
                             world_seeds(seed, args.perturb), executor)
    summary = {'genome': args.genome, 'scene': config.scene, 'ablate_lrf': args.ablate_lrf,
               'nominal_fitness': nominal.fitness,
               'nominal_fitness_displacement': nominal.fitness_displacement,
               'nominal_fitness_path': nominal.fitness_path, **score.to_dict(),
               **score.readings(), 'blew_up_at_start': list(score.blew_up_at_start),
               **{f'{name}_actuators': list(actuators) for name, actuators in (
                   ('limp', config.world.limp_actuators), ('stuck', config.world.stuck_actuators))
                  if actuators}}
    if args.json:
        print(json.dumps(summary))
        return 0
    share = 100 * score.reached_share
    other = 'path' if config.fitness_reading == 'displacement' else 'displacement'
    other_median = float(np.median(score.fitness_path if other == 'path'
                                   else score.fitness_displacement))
    nominal_text = readings_text(config.fitness_reading, nominal.fitness_displacement,
                                 nominal.fitness_path)
    damage = world_words(config)
    print(f'genome        {args.genome}\n'
          f'scene         {config.scene} ({config.physics.engine})\n'
          + (f'damage        {damage}, in every world\n' if damage else '') +
          f'nominal       {nominal_text}\n'
          f'perturbed     {score.median:.2f} median ({config.fitness_reading}; {other} median '
          f'{other_median:.2f}), {float(np.mean(score.fitness)):.2f} mean, '
          f'{score.p10:.2f} 10th percentile over '
          f'{len(score.fitness)} worlds of set {perturbations.name!r} (seed {seed})'
          f'{", range finders blinded" if args.ablate_lrf else ""}; '
          f'{share:.0f} % reached 150; {score.blew_up} blew up\n'
          f'per world     ' + ' '.join(f'{f:.1f}' for f in score.fitness))
    if score.blew_up_at_start:
        print(start_blow_ups_text(config, perturbations, score.blew_up_at_start))
    return 0


def start_blow_ups_text(config: TrialConfig, perturbations: PerturbationSet,
                        seeds: tuple[int, ...]) -> str:
    """The worlds that blew up in their first period, and how narrow each one's start pair is:
    a body lying across a pair narrower than itself starts pressed into both walls."""
    from snakebot_ros.sim.robust import perturbed_world

    widths = ', '.join(
        f'{seed} (start pair '
        f'{perturbed_world(config, perturbations, seed).world.corridor_width_scale:.3f} L)'
        for seed in seeds)
    return (f'at the start  {len(seeds)} world(s) blew up in their first period, before a servo '
            f'could turn by more than a few degrees: {widths}. The body, L long, starts lying '
            f'across the start pair, pressed into its walls, and {config.physics.engine} throws '
            f'it out; what the controller commands hardly matters there')


def _foxglove_module() -> Any:
    """:mod:`snakebot_ros.foxglove_view`, or a :class:`UsageError` saying what to install."""
    try:
        # Imported here: foxglove-sdk is needed only by those who watch.
        from snakebot_ros import foxglove_view
    except ImportError as error:
        raise UsageError(f'--foxglove needs the foxglove-sdk package ({error})') from None
    return foxglove_view


def _watch(result: TrialResult, genome: Genome | SteeredGait, scene: Scene,
           config: TrialConfig, port: int) -> None:
    """``--foxglove``: the finished trial in 3-D, played to the first Foxglove client."""
    stream_trial = _foxglove_module().stream_trial
    assert result.trace is not None  # run_trial keeps the whole trace
    try:
        stream_trial(result.trace, genome=genome, scene=scene, config=config, port=port,
                     announce=lambda text: print(f'{PROG}: {text}', file=sys.stderr,
                                                 flush=True))
    except OSError as error:
        raise UsageError(f'--foxglove: {error}') from None


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``evaluate`` executable."""
    args = build_parser().parse_args(argv)

    def body() -> int:
        if args.duration is not None and not 0 < args.duration <= 3600:
            raise UsageError(f'--duration: expected 0 < seconds <= 3600, got {args.duration}')
        if args.world is not None:
            check_world_seed('--world', args.world)
        if args.perturb is not None and args.world is not None:
            raise UsageError('--perturb and --world: --perturb N scores N worlds of --seed, '
                             '--world SEED one world; give one of them')
        if args.perturb is None:
            for given, option in ((args.seed, '--seed'), (args.workers, '--workers')):
                if given is not None:
                    raise UsageError(f'{option} goes with --perturb N (one trial takes no '
                                     f'{option}; --world SEED picks one perturbed world)')
            if args.perturb_set is not None and args.world is None:
                raise UsageError('--perturb-set goes with --perturb N or --world SEED')
        if args.foxglove is not None:
            check_port('--foxglove', args.foxglove)
            _foxglove_module()
        if args.record is not None and os.path.lexists(args.record):
            # A bag is a record: never overwrite one, and fail before the trial, not after.
            raise UsageError(f'--record: {args.record} exists; give a new directory')
        defaults = TrialConfig()
        genome = load_controller_file(args.genome, max_range_cm=defaults.robot.length_m * 100)
        config, told = genome_trial(PROG, genome, defaults, source=args.genome,
                                    engine=args.engine, scene=args.scene,
                                    fitness=args.fitness)
        if args.duration is not None:
            config = replace(config, periods=max(1, round(args.duration / config.period_s)))
        scene = load_scene(config.scene, length_m=config.robot.length_m)
        if args.perturb is not None or args.world is not None:
            perturbations = load_perturbation_set(args.perturb_set or DEFAULT_SET)
        if args.perturb is not None and (args.record is not None or args.foxglove is not None):
            raise UsageError('--perturb: give --world SEED to record or watch one world')
        if told and not args.json:
            # Once every option is checked: a refusal stays one line.
            print(told, file=sys.stderr)
        if args.ablate_lrf:
            blinded = ("the expressions' lrf terminal is held at 0"
                       if isinstance(genome, Genome) else 'the wall estimator sees no range '
                       'reading')
            where = 'in every world' if args.perturb is not None else 'in this trial'
            print(f'{PROG}: --ablate-lrf: {blinded} {where} (the sensors still fire and '
                  'are recorded)', file=sys.stderr, flush=True)
        if args.perturb is not None:
            return _perturbed(args, genome, config, perturbations)
        if args.world is not None and args.world != NOMINAL_WORLD_SEED:
            config = replace(config, world=with_recorded_damage(
                config, perturbations.draw(args.world, config.robot)))
        result = run_trial(genome, config, scene=scene, ablate_lrf=args.ablate_lrf)
        if args.record is not None:
            # Imported here: rosbags is needed only by those who record.
            from rosbags.rosbag2 import WriterError

            from snakebot_ros.bags import write_trial_bag
            try:
                write_trial_bag(args.record, result, genome=genome, config=config, scene=scene)
            except WriterError as error:
                raise UsageError(f'--record: {error}') from None
            print(f'{PROG}: trial recorded in the bag {args.record} (rosbag2, MCAP): '
                  f'`analyze {args.record}` draws it', file=sys.stderr, flush=True)
        if args.json:
            print(json.dumps(result.summary()), flush=True)
        else:
            drawn = args.world is not None and args.world != NOMINAL_WORLD_SEED
            world = (world_words(config, args.world, perturbations.name) if drawn
                     else world_words(config))
            print(format_summary(result, args.genome, genome.max_rate_deg_s, scene=scene,
                                 config=config, world=world), flush=True)
        if args.foxglove is not None:
            _watch(result, genome, scene, config, args.foxglove)
        return 0

    return run_cli(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
