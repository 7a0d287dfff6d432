"""``analyze``: figures, strategies and a report of a recorded trial, a genome or a run.

``analyze BAG_DIR`` analyses a recorded trial (a cut-off one as far as it goes);
``analyze RUN_DIR`` or ``analyze EXPERIMENT_DIR`` the statistics and best-of-run genomes of an
evolution; ``analyze --genome G.json`` a genome, simulated now. Everything lands in ``--out``:
PNG figures, rendered snapshots, an animated GIF, ``summary.json`` and ``report.md``, and
``analysis.json``, the mark that lets a later analysis replace them; a folder holding anything
else is refused. ``analyze --urdf FILE`` only writes the robot description to a new FILE (with
``--genome``, the frames of the genome's range finders).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from snakebot_ros.analysis.output import claim_output, output_problem
from snakebot_ros.cli.common import (UsageError, perturb_set_help, run_cli, scene_help,
                                     with_engine)
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import DEFAULT_SET

PROG = 'analyze'


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``analyze``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Plot and summarise a recorded trial (bag), an evolution run or '
                               'experiment, or a genome (simulated).')
    parser.add_argument('path', nargs='?', metavar='BAG_DIR|RUN_DIR|EXPERIMENT_DIR',
                        help='a rosbag2 trial bag, a run folder or an experiment folder')
    parser.add_argument('--genome', metavar='G.json',
                        help='simulate this genome and analyse the trial; with a bag, the '
                             'genome for the sensor-use ablation when the bag lacks it')
    parser.add_argument('--out', metavar='DIR',
                        help='output folder, new or empty, or an earlier analysis (whose files '
                             'are replaced) (default: BAG_DIR_analysis, RUN_DIR/analysis, or '
                             'analysis_GENOME for --genome)')
    parser.add_argument('--scene', default=None,
                        help=f'scene of a simulated trial: {scene_help()}; or the file of a '
                             "bag's scene when it is not shipped")
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help='length of simulated trials (default: 20 s, or what the run used)')
    parser.add_argument('--engine', default=None, metavar='NAME',
                        help='physics engine of a simulated trial: pybullet (default), mujoco or '
                             'ode; a bag or a run is replayed on the engine it recorded')
    parser.add_argument('--transfer', metavar='G.json',
                        help='transfer report of a genome: nominal, perturbed (--worlds) and '
                             'blind, on every engine, with a verdict per row')
    parser.add_argument('--worlds', type=int, default=8, metavar='N',
                        help='perturbed worlds of --transfer (default 8)')
    parser.add_argument('--perturb-set', default=DEFAULT_SET, metavar='FILE',
                        help=f'perturbation set of --transfer: {perturb_set_help()}')
    parser.add_argument('--seed', type=int, default=0, help='seed of the --transfer worlds')
    parser.add_argument('--workers', type=int, default=None,
                        help='parallel trials of --transfer (default: the number of CPUs)')
    parser.add_argument('--ros', action='store_true',
                        help='--transfer: also run the first perturbed world through sim_node '
                             '+ controller in real time (20 ms latency, 2 %% lost; takes the '
                             "trial's length in wall time per engine)")
    parser.add_argument('--urdf', metavar='FILE',
                        help='write the robot description (the URDF sim_node publishes on '
                             '/robot_description) to FILE, a new file, and stop; with --genome, '
                             "it carries the frames of the genome's range finders")
    parser.add_argument('--no-render', action='store_true',
                        help='skip the rendered snapshots and the GIF')
    parser.add_argument('--no-ablation', action='store_true',
                        help='skip the sensor-use ablation of a single trial')
    parser.add_argument('--gif-every', type=int, default=4, metavar='N',
                        help='one GIF frame every N control periods (default 4)')
    return parser


def _periods(duration: float | None, period_s: float) -> int | None:
    if duration is None:
        return None
    if not 0 < duration <= 3600:
        raise UsageError(f'--duration: expected 0 < seconds <= 3600, got {duration}')
    return max(2, round(duration / period_s))


def _print_trial(summary: dict[str, Any], out: Path) -> None:
    by_side = summary['wall_contacts_by_side']
    line = (f'fitness {summary["fitness"]:.2f}, distance {summary["distance_cm"]:.1f} cm, '
            f'reached end {"yes" if summary["reached_end"] else "no"}, wall contacts left '
            f'{by_side["left"]} right {by_side["right"]}')
    use = summary.get('sensor_use')
    if use:
        line += (f', lrf held at 0: {use["ablated_fitness"]:.2f} ({summary["strategy"]})')
    print(line)
    for note in summary.get('notes', []):
        print(f'note: {note}')
    print(f'report: {out / "report.md"}')


def _output(name: str) -> Path:
    """The ``--out`` folder, refused before any work if it holds what analyze did not write."""
    out = Path(name)
    problem = output_problem(out)
    if problem:
        raise UsageError(problem)
    return out


def _transfer(args: argparse.Namespace) -> int:
    """``analyze --transfer G.json``."""
    import os

    from snakebot_ros.analysis.transfer import transfer_report
    from snakebot_ros.evolution.executors import ProcessExecutor
    from snakebot_ros.perturb import load_perturbation_set

    if args.path is not None or args.genome is not None:
        raise UsageError('--transfer takes the genome itself; no BAG_DIR, RUN_DIR or --genome')
    if not 1 <= args.worlds <= 1000:
        raise UsageError(f'--worlds: expected 1 to 1000, got {args.worlds}')
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers {args.workers}: at least 1 worker is needed')
    defaults = TrialConfig()
    genome = load_genome(args.transfer, max_range_cm=defaults.robot.length_m * 100)
    config = replace(defaults, scene=args.scene or defaults.scene,
                     periods=_periods(args.duration, defaults.period_s) or defaults.periods)
    perturbations = load_perturbation_set(args.perturb_set)
    out = _output(args.out or f'transfer_{Path(args.transfer).stem}')
    claim_output(out, kind='transfer', source=f'genome {args.transfer}')
    with ProcessExecutor(args.workers or os.cpu_count() or 1) as executor:
        summary = transfer_report(genome, config, perturbations, worlds=args.worlds,
                                  seed=args.seed, executor=executor, out=out,
                                  ros_genome_path=Path(args.transfer) if args.ros else None)
    for row in summary['rows']:
        values = row['fitness']
        print(f'{row["engine"]:<9} {row["row"]:<34} {row.get("median", values[0]):8.2f}  '
              f'{row["verdict"]}')
    print(f'robust success: {"yes" if summary["robust_success"] else "no"} '
          f'({summary["robust_success_rule"]})')
    print(f'report: {out / "transfer.md"}')
    return 0


def _urdf(args: argparse.Namespace) -> int:
    """``analyze --urdf FILE [--genome G.json]``."""
    from snakebot_ros.description import robot_urdf

    if args.path is not None or args.transfer is not None:
        raise UsageError('--urdf writes the robot description; no BAG_DIR, RUN_DIR or '
                         '--transfer with it')
    robot = TrialConfig().robot
    orientation_deg = None
    if args.genome is not None:
        genome = load_genome(args.genome, max_range_cm=robot.length_m * 100)
        orientation_deg = genome.lrf.orientation_deg
    text = robot_urdf(robot, orientation_deg)
    path = Path(args.urdf)
    try:
        # 'x': an existing file is never replaced, even one that appears meanwhile.
        with open(path, 'x', encoding='utf-8') as stream:
            stream.write(text)
    except FileExistsError:
        raise UsageError(f'--urdf {path}: the file exists; give a new file name') from None
    except OSError as error:
        raise UsageError(f'--urdf {path}: {error.strerror or error}') from None
    frames = '' if orientation_deg is None else f', LRF frames at {orientation_deg:g} deg'
    print(f'robot description: {path} ({robot.n_segments} segments, '
          f'{2 * robot.n_joints} joints{frames})')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``analyze`` executable."""
    args = build_parser().parse_args(argv)

    def body() -> int:
        # Imported here so that ``analyze --help`` stays quick (matplotlib, PyBullet, rosbags).
        from snakebot_ros.analysis import inputs, pipeline
        from snakebot_ros.analysis.runs import AnalysisInputError, load_experiment

        if args.urdf is not None:
            return _urdf(args)
        if args.transfer is not None:
            return _transfer(args)
        if args.gif_every < 1:
            raise UsageError(f'--gif-every: expected a positive number, got {args.gif_every}')
        options = pipeline.Options(render=not args.no_render, gif_every=args.gif_every,
                                   ablate=not args.no_ablation)
        defaults = TrialConfig()
        periods = _periods(args.duration, defaults.period_s)
        genome: Genome | None = None
        if args.genome is not None:
            genome = load_genome(args.genome, max_range_cm=defaults.robot.length_m * 100)
        try:
            if args.path is None:
                if genome is None:
                    raise UsageError('give a BAG_DIR, RUN_DIR or EXPERIMENT_DIR, or --genome '
                                     'G.json')
                config = with_engine(replace(defaults, scene=args.scene or defaults.scene,
                                             periods=periods or defaults.periods),
                                     args.engine or defaults.physics.engine)
                out = _output(args.out or f'analysis_{Path(args.genome).stem}')
                source = inputs.simulate(genome, config, origin=f'genome {args.genome}')
                claim_output(out, kind='trial', source=source.origin)
                _print_trial(pipeline.analyze_trial(source, out, options), out)
                return 0
            if args.engine is not None:
                raise UsageError('--engine applies to a simulated trial (--genome); a bag or '
                                 'a run is replayed on the engine it recorded')
            path = Path(args.path)
            kind = inputs.detect(path)
            if kind == 'bag':
                if periods is not None:
                    raise UsageError('--duration: a bag is analysed as recorded')
                out = _output(args.out or f'{path.as_posix().rstrip("/")}_analysis')
                source = inputs.load_bag(path, scene_arg=args.scene, genome=genome)
                claim_output(out, kind='trial', source=source.origin)
                _print_trial(pipeline.analyze_trial(source, out, options), out)
                return 0
            if genome is not None or args.scene is not None:
                raise UsageError(f'{path}: --genome and --scene apply to a bag or a simulated '
                                 'trial; a run is replayed with its own settings')
            out = _output(args.out or str(path / 'analysis'))
            experiment = load_experiment(path)
            for warning in experiment.warnings:  # now, not after minutes of replays
                print(f'{PROG}: warning: {warning}', file=sys.stderr)
            claim_output(out, kind=kind, source=str(path))
            summary = pipeline.analyze_experiment(experiment, out, options, periods=periods)
        except AnalysisInputError as error:
            raise UsageError(str(error)) from None
        print(f'{summary["successes"]} of {summary["runs"]} runs reached the end; '
              'strategies: ' + (', '.join(f'{label} {count}' for label, count in
                                          summary['strategies'].items()) or 'none'))
        for note in summary['notes']:
            if note not in experiment.warnings:
                print(f'note: {note}')
        print(f'report: {out / "report.md"}')
        return 0

    return run_cli(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
