"""``evolver``: co-evolve the LRF and the two gait expressions (SPEC sections 6 and 7), or, with
``--method cmaes``, search a parametric gait family with CMA-ES over the same trials and into
the same run folders.

Everything the user can get wrong is checked before anything is written or started, and is
reported as one line with exit status 2; a previous experiment is never overwritten.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import shlex
import sys
from pathlib import Path
from typing import Any, NoReturn

from snakebot_ros.cli.common import (UsageError, check_imported_copy, fail, genome_trial,
                                     load_controller_file, perturb_set_help, run_cli,
                                     scene_help)
from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.config import METHODS, PRESETS, ConfigError
from snakebot_ros.evolution.executors import Executor, ExecutorError, make_executor
from snakebot_ros.evolution.families import DEFAULT_FAMILY, searched_families
from snakebot_ros.evolution.progress import PlainProgress, RichProgress
from snakebot_ros.evolution.run import (CHECKPOINT_FILE, Experiment, ExperimentError,
                                        adapted_population, plan_experiment, run_experiment)
from snakebot_ros.evolution.stats import BEST_FILE, RUN_FOLDER_GLOB
from snakebot_ros.genome import Genome, GenomeError
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.scene import load_scene

PROG = 'evolver'


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line, like every other user error of the package."""

    def error(self, message: str) -> NoReturn:
        fail(self.prog, message)


def _actuators(text: str) -> list[int]:
    try:
        return sorted({int(part) for part in text.split(',') if part.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected actuator numbers like 3,17, got {text!r}') \
            from None


def _engines(text: str) -> list[str]:
    return [part.strip() for part in text.split(',') if part.strip()]


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``evolver``."""
    parser = _Parser(
        prog=PROG, description='Co-evolve the laser range finders and the gait of the Snakebot '
        'in the corridor (genetic algorithm + strongly typed GP with an ADF), or search a '
        'parametric gait family with CMA-ES (--method cmaes).')
    parser.add_argument('--preset', default=None, metavar='NAME',
                        help=f'starting configuration: {", ".join(PRESETS)} (default quick: '
                             'about a minute on 2 cores; paper: Table 1, 20 runs; paper_steps: '
                             'the same with time in 40 ms steps; paper_path: the same scored by '
                             'the path reading; paper_walls: the same with the wall '
                             'terminals; improved: the same budget with a better '
                             'search, see README)')
    parser.add_argument('--method', default=None, metavar='NAME',
                        help=f'optimiser: {" or ".join(METHODS)} (default gp: the co-evolution '
                             'of the LRF and the two trees; cmaes: CMA-ES over the numbers of '
                             'a parametric gait family, --family)')
    parser.add_argument('--runs', type=int, help='independent runs (seeds SEED, SEED+1, ...)')
    parser.add_argument('--seed', type=int, help='seed of the first run (default 0)')
    parser.add_argument('--population', type=int,
                        help="individuals per generation (--method cmaes: CMA's population "
                             "size, default CMA's own for the family's number of numbers)")
    parser.add_argument('--generations', type=int,
                        help='most generations per run, the initial one included')
    cmaes = parser.add_argument_group('--method cmaes')
    cmaes.add_argument('--family', default=None, metavar='NAME',
                       help='gait family searched: '
                            + '; '.join(f'{name} ({family.dimension} numbers)'
                                        for name, family in searched_families().items())
                            + f' (default {DEFAULT_FAMILY}; see docs/evolution-and-presets.md)')
    cmaes.add_argument('--start-from', default=None, metavar='STEERED.json',
                       help='--family steered: the steered gait file (snakebot-steered/1) whose '
                            'range finders, IMU segment and wall estimator every candidate '
                            'keeps and whose 16 numbers are the first mean (default: those of '
                            'results/wall_estimator/steered.json, a random mean)')
    cmaes.add_argument('--sigma0', type=float, default=None, metavar='S',
                       help="CMA's initial step size in the family's unit box (default 0.25)")
    cmaes.add_argument('--budget', type=int, default=None, metavar='N',
                       help='candidates per run, each one trial (K with --robust K) (default: '
                            'the most genomes a GP run of the same preset scores, 7844 for '
                            'paper)')
    parser.add_argument('--trial-periods', type=int, metavar='N',
                        help="control periods per trial (default 500 = 20 s, the paper's); "
                             'shorter trials are for tests and smoke runs only')
    parser.add_argument('--engine', default=None, metavar='NAME',
                        help='physics engine of the trials: mujoco (default, fast), pybullet '
                             "(the reference) or ode (the paper's); each run's best is "
                             're-scored on the others')
    parser.add_argument('--robust', type=int, default=None, metavar='K',
                        help='robust mode: score every genome in K perturbed worlds, fresh '
                             'each generation, fitness their mean (default 0: one nominal '
                             "trial, the paper's)")
    parser.add_argument('--robust-fixed', action='store_true',
                        help="--robust with one fixed set of K worlds for the whole run "
                             "(generation 0's) instead of fresh worlds every generation")
    parser.add_argument('--robust-engines', type=_engines, default=None, metavar='A,B',
                        help='--robust across engines: world j of K runs on the j-th of these '
                             'in turn (mujoco,pybullet: every gait scored under both servo '
                             'models; default: all on --engine)')
    parser.add_argument('--robust-statistic', default=None, metavar='NAME',
                        help="--robust: a genome's fitness is the mean of its worlds (default), "
                             "the min (its worst world) or engine_min (its worse engine's "
                             'mean, with --robust-engines)')
    parser.add_argument('--holdout', type=int, default=0, metavar='V',
                        help="choose each run's answer (selected.json) among its generations' "
                             'bests by their median over V worlds no selection used (see '
                             'README); also on --resume of a finished experiment')
    parser.add_argument('--holdout-set', default=None, metavar='SET',
                        help='perturbation set of the --holdout worlds: '
                             f"{perturb_set_help(None)} (default: the experiment's own "
                             '--perturb-set)')
    parser.add_argument('--wave-seeds', type=float, default=None, metavar='SHARE',
                        help='share of generation 0 drawn as travelling waves (the sidewinding '
                             'family) instead of random trees (default 0, as in Table 1)')
    parser.add_argument('--max-rate', type=float, default=None, metavar='DEG_S',
                        help="rate-limit every genome's commands to DEG_S deg/s (kept in the "
                             'genome file; 0: no limit, as in Table 1)')
    parser.add_argument('--perturb-set', default=None, metavar='FILE',
                        help=f'perturbation set of --robust: {perturb_set_help()}')
    readings = parser.add_argument_group(
        "readings of the paper's open points (defaults: SPEC 3 and 6, the paper preset's)")
    readings.add_argument('--time-unit', default=None, metavar='UNIT',
                          help='what the time terminal counts: second (default) or step (40 ms '
                               'control periods; written in every genome file)')
    readings.add_argument('--fitness', default=None, metavar='READING',
                          help="what a trial scores: displacement (default, SPEC 5: 150 x the "
                               "centre of mass's displacement / 7 L) or path (150 x the planar "
                               'length of its path / 7 L; written in every genome file)')
    readings.add_argument('--mutation-per', default=None, metavar='UNIT',
                          help='the mutation ratio is per offspring (default) or per node')
    readings.add_argument('--selection', default=None, metavar='READING',
                          help='the selection ratio 0.1 is the share of copies (copy, '
                               'default), a mating pool of the best 10 %% (mating_pool) or a '
                               'generation gap replacing the worst 10 %% (generation_gap)')
    readings.add_argument('--open-stage', type=int, default=None, metavar='G',
                          help='incremental evolution: the first G generations on the open '
                               'plane, then the rest in the scene (default 0: one stage)')
    parser.add_argument('--wall-terminals', action='store_true',
                        help='two more GP terminals, wall_offset (10 cm) and wall_heading '
                             "(0.3 rad): the wall estimator's offset from the corridor's "
                             "centre line and heading, from the genome's own range finders "
                             'read every period, the joint angles and an IMU (written in every '
                             'genome file; --preset paper_walls is paper with them)')
    parser.add_argument('--scene', default=None,
                        help=f'scene of the trials: {scene_help()}')
    parser.add_argument('--limp', type=_actuators, default=None, metavar='A,B',
                        help='damage: these actuators (0-13 horizontal of joints 1-14, 14-27 '
                             'vertical) give no torque')
    parser.add_argument('--stuck', type=_actuators, default=None, metavar='A,B',
                        help='damage: these actuators hold 0 rad whatever they are commanded')
    parser.add_argument('--resume-from', default=None, metavar='RUN_DIR',
                        help="adaptation: start from that run's last population, re-scored in "
                             'this scene and damage (--method cmaes: start the search at the '
                             "best point of that CMA-ES run, or of its best.json file; with "
                             '--family steered, its range finders, IMU and estimator too)')
    parser.add_argument('--workers', type=int,
                        help='parallel trials (default: the number of CPUs, or the Ray '
                             "cluster's CPUs)")
    parser.add_argument('--executor', default='process', metavar='KIND',
                        help='process (local processes, default) or ray')
    parser.add_argument('--ray-address', default=None, metavar='ADDR',
                        help='Ray cluster to use (HOST:PORT, ray://HOST:PORT or auto); '
                             'default: a local Ray')
    parser.add_argument('--out', required=True, type=Path, metavar='DIR',
                        help='experiment directory (must be new or empty unless --resume)')
    parser.add_argument('--resume', action='store_true',
                        help='continue the experiment in --out from its checkpoints')
    return parser


def plan_from_args(args: argparse.Namespace) -> tuple[Experiment, Executor]:
    """The experiment and the executor that parsed options ask for (shared with the evolver
    node); bad or contradictory options raise :class:`UsageError` before anything is written."""
    check_imported_copy()
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers {args.workers}: at least 1 worker is needed')
    if args.holdout < 0:
        raise UsageError(f'--holdout {args.holdout}: the number of holdout worlds cannot be '
                         'negative')
    if args.executor not in ('process', 'ray'):
        raise UsageError(f'--executor: unknown executor {args.executor!r}; choose process '
                         'or ray')
    options = experiment_options(args)
    told = ''
    if args.resume_from is not None and not args.resume:
        options, told = _as_the_source_records(args, options)
    try:
        experiment = plan_experiment(args.out, options, resume=args.resume)
        if experiment.config.robust_worlds:
            load_perturbation_set(experiment.config.perturbation_set)  # refused here if bad
        if experiment.config.start_from and experiment.config.method == 'gp':
            adapted_population(experiment.config)  # refused here if unusable
        if args.holdout_set is not None:
            load_perturbation_set(args.holdout_set)  # refused here if bad
        load_scene(experiment.config.trial.scene,
                   length_m=experiment.config.trial.robot.length_m)
        executor = make_executor(args.executor, args.workers, address=args.ray_address)
    except (ConfigError, ExecutorError) as error:
        raise UsageError(str(error)) from None
    if told:
        print(told, file=sys.stderr)
    return experiment, executor


def _as_the_source_records(args: argparse.Namespace,
                           options: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """``options`` of an adaptation (``--resume-from``) completed, where no option is given,
    with what the source run's best genome records (the one rule of every reader of a genome,
    :func:`~snakebot_ros.cli.common.genome_trial`): its engine, scene, damage and fitness
    reading, and the line that says so (for stderr once the options are checked). A source
    without ``best.json`` is left to the planner, which refuses it."""
    source = Path(args.resume_from)
    best = source if source.is_file() else source / BEST_FILE
    if not best.is_file():
        return options, ''
    try:
        genome = load_controller_file(str(best), max_range_cm=TrialConfig().robot.length_m * 100)
    except GenomeError as error:
        raise UsageError(f'--resume-from {args.resume_from}: {error}') from None
    if not isinstance(genome, Genome):
        # The steered family searches its rate limit: the source's is only where it starts.
        genome = dataclasses.replace(genome, max_rate_deg_s=None)
    trial, told = genome_trial(PROG, genome, TrialConfig(), source=str(best),
                               engine=args.engine, scene=args.scene, fitness=args.fitness)
    recorded = genome.provenance or {}
    options = dict(options)
    if args.engine is None and 'engine' in recorded:
        options['engine'] = trial.physics.engine
    if args.scene is None and 'scene' in recorded:
        options['scene'] = trial.scene
    if args.limp is None and args.stuck is None:
        # Damage is one option: either flag replaces the source's whole damage.
        for name, field in (('limp', 'limp_actuators'), ('stuck', 'stuck_actuators')):
            if getattr(trial.world, field):
                options[name] = list(getattr(trial.world, field))
    if args.fitness is None and genome.fitness_reading != 'displacement':
        options['fitness_reading'] = genome.fitness_reading
    return options, told.replace('as the genome records',
                                 f'as the best genome of {args.resume_from} records')


def experiment_options(args: argparse.Namespace) -> dict[str, Any]:
    """The experiment's options from the command line (None where not given), as
    ``experiment.json`` records them."""
    return {'preset': args.preset, 'runs': args.runs, 'seed': args.seed,
            'population': args.population, 'generations': args.generations,
            'trial_periods': args.trial_periods, 'engine': args.engine,
            'robust_worlds': args.robust, 'perturbation_set': args.perturb_set,
            'scene': args.scene, 'limp': args.limp, 'stuck': args.stuck,
            'start_from': args.resume_from,
            'robust_fresh': False if args.robust_fixed else None,
            'wave_seeds': args.wave_seeds, 'max_rate': args.max_rate,
            'robust_engines': args.robust_engines,
            'robust_statistic': args.robust_statistic, 'time_unit': args.time_unit,
            'mutation_per': args.mutation_per, 'selection': args.selection,
            'open_stage': args.open_stage, 'method': args.method, 'family': args.family,
            'sigma0': args.sigma0, 'budget': args.budget, 'fitness_reading': args.fitness,
            'steered_start': args.start_from,
            'wall_terminals': True if args.wall_terminals else None}


def next_step_hint(config: Any, best_path: Path) -> str:
    """What to look at or try after an experiment in which no run reached the goal."""
    paper = PRESETS['paper']
    if config.cmaes is None:
        small = config.population * config.generations < paper.population * paper.generations
        size = f'{paper.population} x {paper.generations}'
    else:
        small = config.cmaes.budget < paper.genomes_per_run()
        size = f'{paper.genomes_per_run()} candidates'
    return (f'{PROG}: next: watch the best bot with `analyze --genome {best_path} --out DIR`'
            + (f"; this experiment is far smaller than the paper's (--preset paper: "
               f'{paper.runs} runs of {size}, hours on 2 cores)' if small else '')
            + "; what the presets and the paper's open readings give: "
              'docs/evolution-and-presets.md')


RESUMED_AS_GIVEN = (('workers', '--workers'), ('executor', '--executor'),
                    ('ray_address', '--ray-address'), ('holdout', '--holdout'),
                    ('holdout_set', '--holdout-set'))
"""Options the experiment does not record, given again on ``--resume`` as they were."""


def resume_command(args: argparse.Namespace) -> str:
    """The command that continues the experiment of ``args`` where it stopped: this program
    (as it was started), ``--out DIR --resume``, and the options the experiment does not
    record (workers, executor, holdout); the recorded ones come from ``experiment.json``."""
    started = Path(sys.argv[0])
    program = ([sys.argv[0]] if started.name == PROG else
               [sys.executable, '-m', 'snakebot_ros.cli.evolver'])
    words = [*program, '--out', str(args.out), '--resume']
    defaults = build_parser().parse_args(['--out', str(args.out)])
    for name, flag in RESUMED_AS_GIVEN:
        value = getattr(args, name)
        if value != getattr(defaults, name):
            words += [flag, str(value)]
    return shlex.join(words)


def interrupted_hint(args: argparse.Namespace) -> str:
    """What Ctrl-C leaves: the command that resumes the experiment, or, before its first
    checkpoint, that there is nothing to resume."""
    if any(args.out.glob(f'{RUN_FOLDER_GLOB}/{CHECKPOINT_FILE}')):
        return (f'{PROG}: interrupted; the generations written are kept. Resume with:\n'
                f'  {resume_command(args)}')
    return (f'{PROG}: interrupted before the first generation was written: nothing to resume; '
            f'remove {args.out} and start again')


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``evolver`` executable."""
    args = build_parser().parse_args(argv)

    def body() -> int:
        experiment, executor = plan_from_args(args)
        logging.basicConfig(level=logging.WARNING, format=f'{PROG}: %(message)s')
        config = experiment.config
        interactive = sys.stdout.isatty() and os.environ.get('TERM') != 'dumb'
        progress = RichProgress() if interactive else PlainProgress()
        size = (f'of population {config.population}, up to {config.generations} generations'
                if config.cmaes is None else
                f'of CMA-ES over the {config.cmaes.family} gait family, population '
                f'{config.population}, {config.cmaes.budget} candidates each')
        print(f'{PROG}: {"resuming" if experiment.resume else "starting"} {config.runs} run(s) '
              f'{size}, {config.trial.duration_s:g} s trials on {config.trial.physics.engine}, '
              f'on {executor.workers} {args.executor} '
              f'worker(s), into {args.out}', flush=True)
        try:
            summary = run_experiment(experiment, executor, progress=progress,
                                     holdout_worlds=args.holdout,
                                     holdout_set=args.holdout_set,
                                     announce=lambda text: progress.note(f'{PROG}: {text}'))
        except KeyboardInterrupt:
            if isinstance(progress, RichProgress):
                progress.close()
            print(interrupted_hint(args), file=sys.stderr, flush=True)
            return 130
        except ExperimentError as error:
            print(f'{PROG}: error: {error}', file=sys.stderr)
            return 1
        except ConfigError as error:  # a run folder damaged while the experiment ran
            raise UsageError(str(error)) from None
        finally:
            if isinstance(progress, RichProgress):
                progress.close()
            executor.close()
        best = summary['best']
        print(f'{PROG}: {summary["successes"]} of {summary["runs"]} run(s) reached '
              f'{config.success_fitness:g}; best fitness {best["fitness"]:.2f} '
              + ('' if config.fitness_reading == 'displacement'
                 else f'by the {config.fitness_reading} reading ')
              + f'(run '
              f'{best["run"]}, generation {best["generation"]}): {args.out / best["genome"]}',
              flush=True)
        if not summary['successes']:
            print(next_step_hint(config, args.out / best['genome']), flush=True)
        for chosen in summary.get('holdout', []):
            checks = chosen['checks']
            print(f'{PROG}: run {chosen["run"]:02d} selected on {args.holdout} holdout worlds: '
                  f'generation {chosen["generation"]} (holdout score '
                  f'{chosen["holdout_score"]:.1f}; nominal {checks["nominal"]:.1f}, perturbed '
                  f'median {checks["perturbed_median"]:.1f}, {checks["other_engine"]} '
                  f'{checks["other_nominal"]:.1f}): {args.out / chosen["genome"]}'
                  + (f'; {chosen["failed"]} trials could not be run, --resume scores them '
                     'again' if chosen['failed'] else ''), flush=True)
        return 0

    return run_cli(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
