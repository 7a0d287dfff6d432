"""``analyze``: figures, strategies and a report of a recorded trial, a genome or a run.

``analyze BAG_DIR`` analyses a recorded trial (a cut-off one as far as it goes);
``analyze RUN_DIR`` or ``analyze EXPERIMENT_DIR`` the statistics and best-of-run genomes of an
evolution; ``analyze --genome G.json`` a genome, simulated now. Everything lands in ``--out``:
PNG figures, rendered snapshots, an animated GIF, ``summary.json`` and ``report.md``, and
``analysis.json``, the mark that lets a later analysis replace them; a folder holding anything
else is refused. ``analyze --urdf FILE`` only writes the robot description to a new FILE (with
``--genome``, the frames of the genome's range finders).

The other modes each replace the analysis: ``--transfer G.json`` (a genome on every engine),
and, for the evidence of evolution experiments, ``--diagnose DIR...`` and ``--ablation DIR...``
(run folders, or an experiment folder: its finished runs and a table of them in it), ``--table
EXPERIMENT_DIR`` (the results table, against ``--baseline`` folders), ``--transfer-table
DIR...``, ``--sensor-firing G.json...``, ``--paths G.json``, ``--screen SCREEN_DIR`` (the
readings screen of ``make screen``) and ``--compare DIR...`` (whole experiments of the same
seeds, seed for seed). What they write is described in
the option's help and its module under :mod:`snakebot_ros.analysis`.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from snakebot_ros.analysis.output import claimed_output, output_problem
from snakebot_ros.cli.common import (UsageError, genome_trial, load_controller_file,
                                     perturb_set_help, run_cli, scene_help)
from snakebot_ros.config import ENGINES, FITNESS_READINGS, TrialConfig
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import DEFAULT_SET
from snakebot_ros.sim.result import readings_text

if TYPE_CHECKING:
    from snakebot_ros.analysis.pipeline import Options
    from snakebot_ros.sim.controllers.steered import SteeredGait

PROG = 'analyze'


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``analyze``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Plot and summarise a recorded trial (bag), an evolution run or '
                               'experiment, or a genome (simulated).')
    parser.add_argument('path', nargs='?', metavar='BAG_DIR|RUN_DIR|EXPERIMENT_DIR',
                        help='a rosbag2 trial bag, a run folder or an experiment folder')
    parser.add_argument('--genome', metavar='G.json',
                        help='simulate this controller (a GP genome or a steered gait) and '
                             'analyse the trial; with a bag, the controller for the sensor-use '
                             'ablation when the bag lacks it')
    parser.add_argument('--out', metavar='DIR',
                        help='output folder, new or empty, or an earlier analysis (whose files '
                             'are replaced) (default: BAG_DIR_analysis, RUN_DIR/analysis, or '
                             'out/analysis_GENOME for --genome)')
    parser.add_argument('--scene', default=None,
                        help=f'scene of a simulated trial: {scene_help(None)} (default: the '
                             "scene the genome's provenance records, else corridor); or the "
                             "file of a bag's scene when it is not shipped")
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help='length of simulated trials (default: 20 s, or what the run used)')
    parser.add_argument('--engine', default=None, metavar='NAME',
                        help='physics engine of a simulated trial: pybullet, mujoco or ode '
                             "(default: the engine the genome's provenance records, else "
                             "pybullet; --sensor-firing: else mujoco, the evolver's); a bag or a "
                             'run is replayed on the engine it recorded')
    parser.add_argument('--fitness', default=None, metavar='READING',
                        help=f'score a simulated genome (--genome, --transfer, --paths, '
                             f'--sensor-firing) by {" or ".join(FITNESS_READINGS)} (default: '
                             'the reading the genome records); a bag or a run keeps its own; '
                             'both are shown')
    parser.add_argument('--transfer', metavar='G.json',
                        help='transfer report of a genome: nominal, perturbed (--worlds) and '
                             'blind, on every engine, with a verdict per row, in the scene the '
                             'genome records unless --scene (--out default out/transfer_G)')
    parser.add_argument('--worlds', type=int, default=8, metavar='N',
                        help='perturbed worlds of --transfer and --paths (default 8)')
    parser.add_argument('--perturb-set', default=DEFAULT_SET, metavar='FILE',
                        help=f'perturbation set of --transfer and --paths: {perturb_set_help()}')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the --transfer and --paths worlds (world i: seed * 1000 + '
                             'i)')
    parser.add_argument('--workers', type=int, default=None,
                        help='parallel trials of --transfer, --ablation, --sensor-firing and '
                             '--paths (default: the number of CPUs)')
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
    evidence = parser.add_argument_group(
        'evidence of evolution experiments',
        'Each of these replaces the analysis. For --diagnose and --ablation, DIR is a run '
        'folder or an experiment folder; of an experiment, the runs that have finished (whose '
        'robust.json the evolver has written) are taken, and the table of them is written '
        'into the experiment folder.')
    evidence.add_argument('--diagnose', nargs='+', metavar='DIR',
                          help='why runs do or do not clear the corridor (new offspring, '
                               'operators, tree sizes, servo speed and rate limit, sensors, '
                               'contacts): diagnostics.json and diagnostics.png in each run '
                               'folder (or in --out, for one run folder); an experiment also '
                               'gets diagnostics.md and diagnostics.json')
    evidence.add_argument('--ablation', nargs='+', metavar='DIR',
                          help="each finished run's best with and without its sensors in the "
                               'worlds of its robust.json: ablation_ENGINE.json in the run '
                               'folder; an experiment also gets ablation.md and ablation.json')
    evidence.add_argument('--table', metavar='EXPERIMENT_DIR',
                          help='the results table of an experiment (seed, end, best, other '
                               'engine, perturbed median, the counts): printed, written to '
                               'table.md and between the <!-- table --> and <!-- /table --> '
                               'lines of its README.md, when it has them')
    evidence.add_argument('--baseline', action='append', default=[], metavar='DIR',
                          help='--table: compare the finished runs with this CMA-ES baseline '
                               'folder, run for run (repeatable)')
    evidence.add_argument('--transfer-table', nargs='+', metavar='DIR',
                          help='how the bests of evolver or baseline experiments transfer: '
                               'nominal, perturbed median and other engine, as shares of '
                               'nominal, one row per finished run, printed')
    evidence.add_argument('--selected', action='store_true',
                          help="--transfer-table: each run's holdout choice (selected.json, "
                               'evolver --holdout) instead of best.json')
    evidence.add_argument('--sensor-firing', nargs='+', metavar='G.json',
                          help="whether genomes' range finders ever fire in the nominal world "
                               "(--scene, default: the genomes', else corridor): "
                               'sensor_firing.md and .json in '
                               '--out (default out/sensor_firing)')
    evidence.add_argument('--paths', metavar='G.json',
                          help="a genome's centre-of-mass paths in the nominal and --worlds "
                               "perturbed worlds (--scene, default: the genome's, else "
                               'corridor), one panel per engine, seen from above: a PNG at '
                               '--out (a new file, default out/paths_G.png) and the fitness and '
                               'heading of each trial in the JSON file of the same name')
    evidence.add_argument('--screen', metavar='SCREEN_DIR',
                          help="the screen of the paper's open readings (make screen): one "
                               'experiment folder per arm, faithful/ among them; counts, median '
                               'best with its 95 %% interval and the seed-for-seed comparison '
                               'with faithful: printed, and screen.md, screen.json and '
                               'screen.png written into SCREEN_DIR')
    evidence.add_argument('--compare', nargs='+', metavar='DIR',
                          help='whole experiments of the same seeds, the first one the '
                               'reference (for example results/evolution/paper and '
                               'results/evolution/paper_ode): the --screen table and figure, '
                               'printed, and comparison.md, .json and .png in --out (default '
                               'out/comparison)')
    evidence.add_argument('--readings', nargs='+', metavar='DIR',
                          help='finished runs (or experiments) by both fitness readings '
                               '(displacement and path, SPEC 10): each best replayed, whether '
                               'it reached the end and when, path / displacement, strategy, '
                               'sensors, robust scores by both; readings.md, readings.json and '
                               'readings_paths.png into each experiment folder, or one table '
                               'of them all into --out')
    evidence.add_argument('--levers', metavar='S.json',
                          help="a steered gait's levers, each alone with the feedback held at "
                               '-1, 0 and +1: the turn each push gives, its cost in speed, and '
                               'whether the lever steers alike in every world (the nominal one '
                               'and --worlds N of --perturb-set, --seed) on every engine; on the '
                               'open plane for 10 s unless --scene, --duration; levers.md, '
                               '.json and .png into --out (default out/levers_NAME)')
    evidence.add_argument('--lever', action='append', default=[], metavar='NAME=VALUE',
                          help='--levers: measure this lever at this value instead of the '
                               "gait's own levers (repeatable)")
    evidence.add_argument('--engines', metavar='A,B',
                          help='--paths and --levers: the engines (default: every engine '
                               'that runs here)')
    return parser


MODES = {'urdf': '--urdf', 'transfer': '--transfer', 'diagnose': '--diagnose',
         'ablation': '--ablation', 'table': '--table', 'transfer_table': '--transfer-table',
         'sensor_firing': '--sensor-firing', 'paths': '--paths', 'screen': '--screen',
         'compare': '--compare', 'readings': '--readings', 'levers': '--levers'}
"""The options that replace the analysis of a bag, a run or a genome, one at a time."""
EVIDENCE_MODES = ('diagnose', 'ablation', 'table', 'transfer_table', 'sensor_firing', 'paths',
                  'screen', 'compare', 'readings', 'levers')
NEEDS = {'baseline': 'table', 'selected': 'transfer_table', 'lever': 'levers'}
"""Options that belong to one mode."""
WRITES_INTO_INPUT = ('ablation', 'table', 'transfer_table', 'screen')
"""Modes that write beside what they read, or only print: no --out."""


def _periods(duration: float | None, period_s: float) -> int | None:
    if duration is None:
        return None
    if not 0 < duration <= 3600:
        raise UsageError(f'--duration: expected 0 < seconds <= 3600, got {duration}')
    return max(2, round(duration / period_s))


def _announce_trial(options: Options, first: str) -> None:
    """One line before the wait of a trial's analysis (tens of seconds), saying what it does."""
    drawn = ['its figures', *(['the snapshots and the GIF'] if options.render else [])]
    print(f'{PROG}: {first}, then drawing {", ".join(drawn)}'
          + (', and two more trials (the lrf held at 0, the chaos floor)' if options.ablate
             else '') + ': tens of seconds', file=sys.stderr, flush=True)


def _print_trial(summary: dict[str, Any], out: Path) -> None:
    by_side = summary['wall_contacts_by_side']
    scored = (readings_text(summary['fitness_reading'], summary['fitness_displacement'],
                            summary['fitness_path']) if 'fitness_path' in summary
              else f'{summary["fitness"]:.2f}')
    line = (f'fitness {scored}, distance {summary["distance_cm"]:.1f} cm, '
            f'{summary.get("reached_label", "reached end")} '
            f'{"yes" if summary["reached_end"] else "no"}'
            + (f', wall contacts left {by_side["left"]} right {by_side["right"]}'
               if summary.get('walls', True) else ''))
    use = summary.get('sensor_use')
    if use:
        blinded = ('range finders blinded' if (summary.get('genome') or {}).get('kind')
                   == 'steered' else 'lrf held at 0')
        line += f', {blinded}: {use["ablated_fitness"]:.2f} ({summary["strategy"]})'
    print(line)
    for note in summary.get('notes', []):
        print(f'note: {note}')
    print(f'report: {out / "report.md"}')


DEFAULT_OUT = Path('out')
"""Where an analysis of a genome (or of several experiments) goes without ``--out``: ``out/``
of the working folder, which the checkout's ``.gitignore`` keeps out of git, as ``make run``'s
experiments; never the working folder itself."""


def _default_out(name: str) -> str:
    """``out/NAME``, the default output of an analysis that reads no folder of its own."""
    return str(DEFAULT_OUT / name)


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
    from snakebot_ros.physics.engine import engine_problem

    if args.path is not None or args.genome is not None:
        raise UsageError('--transfer takes the genome itself; no BAG_DIR, RUN_DIR or --genome')
    if not 1 <= args.worlds <= 1000:
        raise UsageError(f'--worlds: expected 1 to 1000, got {args.worlds}')
    if args.engine is not None:
        raise UsageError('--engine: --transfer scores the genome on every engine')
    defaults = TrialConfig()
    genome = load_controller_file(args.transfer, max_range_cm=defaults.robot.length_m * 100)
    config, told = genome_trial(
        PROG, genome, replace(defaults, periods=_periods(args.duration, defaults.period_s)
                              or defaults.periods),
        source=args.transfer, scene=args.scene, fitness=args.fitness, flags={'engine': ''})
    perturbations = load_perturbation_set(args.perturb_set)
    out = _output(args.out or _default_out(f'transfer_{Path(args.transfer).stem}'))
    if told:
        print(told, file=sys.stderr)
    engines = [engine for engine in ENGINES if not engine_problem(engine)]
    for engine in ENGINES:
        if engine not in engines:
            problem = engine_problem(engine).split('; choose another engine')[0]
            print(f'{PROG}: --transfer: not scored on {engine}, which cannot run here '
                  f'({problem})', file=sys.stderr)
    print(f'{PROG}: --transfer: {len(engines) * (args.worlds + 2)} trials on '
          f'{", ".join(engines)} (nominal, {args.worlds} perturbed '
          f'world{"s" if args.worlds != 1 else ""}, the lrf held at 0)',
          file=sys.stderr, flush=True)
    with claimed_output(out, kind='transfer', source=f'genome {args.transfer}'), \
            ProcessExecutor(args.workers or os.cpu_count() or 1) as executor:
        summary = transfer_report(genome, config, perturbations, worlds=args.worlds,
                                  seed=args.seed, executor=executor, out=out,
                                  ros_genome_path=Path(args.transfer) if args.ros else None,
                                  engines=engines)
    for row in summary['rows']:
        values = row['fitness']
        print(f'{row["engine"]:<9} {row["row"]:<34} {row.get("median", values[0]):8.2f}  '
              f'{row["verdict"]}')
    print(f'fitness by the {config.fitness_reading} reading'
          + (' (the one the genome records)' if args.fitness is None and
             config.fitness_reading != 'displacement' else '')
          + f'; 150 = {summary["goal"]} in scene {config.scene}')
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
        orientation_deg = load_controller_file(
            args.genome, max_range_cm=robot.length_m * 100).lrf.orientation_deg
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


def _check_mode(args: argparse.Namespace) -> str | None:
    """The mode asked for (a key of :data:`MODES`, None for the analysis), refused when two are
    given or an option does not go with it."""
    chosen = [mode for mode in MODES if getattr(args, mode) is not None]
    if len(chosen) > 1:
        raise UsageError(f'{MODES[chosen[0]]} and {MODES[chosen[1]]}: give one of them')
    mode = chosen[0] if chosen else None
    for option, owner in NEEDS.items():
        if getattr(args, option) not in (None, False, []) and mode != owner:
            raise UsageError(f'--{option.replace("_", "-")} goes with {MODES[owner]}')
    if args.engines is not None and mode not in ('paths', 'levers'):
        raise UsageError('--engines goes with --paths or --levers')
    if mode in EVIDENCE_MODES:
        if args.path is not None or args.genome is not None:
            raise UsageError(f'{MODES[mode]} takes its folders or genomes itself; no BAG_DIR, '
                             'RUN_DIR or --genome')
        if mode in WRITES_INTO_INPUT and args.out is not None:
            raise UsageError(f'--out: {MODES[mode]} writes into the folders it reads, or only '
                             'prints')
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers {args.workers}: at least 1 worker is needed')
    if args.seed < 0:
        raise UsageError(f'--seed {args.seed}: expected 0 or more (world i of seed S is drawn '
                         'by S * 1000 + i)')
    return mode


def _folders(names: list[str]) -> list[Path]:
    """Each folder once, in the order given; one that is not a directory is refused."""
    folders = list(dict.fromkeys(Path(name) for name in names))
    for folder in folders:
        if not folder.is_dir():
            raise UsageError(f'{folder}: no such directory')
    return folders


def _runs_of(folder: Path) -> tuple[Path | None, list[Path]]:
    """An experiment folder and its runs that have finished (the others named on stderr), or
    (None, [folder]) for a run folder."""
    from snakebot_ros.analysis.runs import robustness_checked, run_folders

    runs = run_folders(folder)
    if not runs:
        return None, [folder]
    finished = [run for run in runs if robustness_checked(run)]
    for run in runs:
        if run not in finished:
            print(f'{PROG}: {run}: not finished (no robust.json), left out', file=sys.stderr)
    return folder, finished


def _diagnose(args: argparse.Namespace, command: str) -> int:
    """``analyze --diagnose DIR... [--out DIR]``."""
    from snakebot_ros.analysis import diagnostics
    from snakebot_ros.files import write_report

    plan = [_runs_of(folder) for folder in _folders(args.diagnose)]
    for experiment, members in plan:
        if experiment is not None and not members:
            raise UsageError(f'{experiment}: no run has finished yet (none has robust.json)')
    runs = list(dict.fromkeys(run for _, found in plan for run in found))
    out = None
    if args.out is not None:
        if len(plan) > 1 or plan[0][0] is not None:
            raise UsageError('--out takes one run folder; the runs of an experiment, or several '
                             'runs, are written into their own folders')
        out = _output(args.out)
    for run in runs:
        diagnostics.check_run(run)
    # Every run is diagnosed before anything is written: a damaged file stops it all.
    found = [diagnostics.diagnose(run) for run in runs]
    with (nullcontext() if out is None else
          claimed_output(out, kind='diagnostics', source=str(runs[0]))):
        for run, diagnosis in zip(runs, found, strict=True):
            diagnostics.write_run(diagnosis, out or run)
            print(json.dumps({key: value for key, value in diagnosis.report.items()
                              if key not in ('new_offspring_share', 'best_tree_sizes')}))
    reports = {str(run): diagnosis.report for run, diagnosis in zip(runs, found, strict=True)}
    for experiment, members in plan:
        if experiment is not None:
            rows = [reports[str(run)] for run in members]
            write_report(experiment, diagnostics.TABLE_FILE,
                         diagnostics.table_lines(rows, command), diagnostics.JSON_FILE,
                         {'command': command, 'runs': rows})
            print(f'table: {experiment / diagnostics.TABLE_FILE}')
    return 0


def _ablation(args: argparse.Namespace, command: str) -> int:
    """``analyze --ablation DIR... [--workers N]``."""
    import os

    from snakebot_ros.analysis import ablation
    from snakebot_ros.analysis.runs import robustness_checked
    from snakebot_ros.files import write_report

    plan: list[tuple[Path | None, list[ablation.FinishedRun]]] = []
    for folder in _folders(args.ablation):
        experiment, candidates = _runs_of(folder)
        finished = []
        for run in candidates:
            if robustness_checked(run):
                finished.append(ablation.finished_run(run))
            elif ablation.is_run_folder(run):
                print(f'{PROG}: {run}: not finished (no robust.json), left out', file=sys.stderr)
            else:
                raise UsageError(f'{run}: not a run folder (no generations.csv, config.json or '
                                 'robust.json)')
        plan.append((experiment, finished))
    runs = list({run.directory: run for _, found in plan for run in found}.values())
    if not runs:
        raise UsageError('no finished run folder given (a finished run has robust.json)')
    records = ablation.ablate(runs, workers=args.workers or os.cpu_count() or 1,
                              command=command)
    by_run = {record['run']: record for record in records}
    for experiment, members in plan:
        if experiment is not None and members:
            rows = [by_run[str(run.directory)] for run in members]
            write_report(experiment, ablation.TABLE_FILE, ablation.table_lines(rows, command),
                         ablation.JSON_FILE, {'command': command, 'runs': rows})
    print('\n'.join(ablation.table_lines(records, command)))
    return 0


def _table(args: argparse.Namespace) -> int:
    """``analyze --table EXPERIMENT_DIR [--baseline DIR]...``."""
    from snakebot_ros.analysis.experiment_table import baseline_problem, write_table

    experiment = _folders([args.table])[0]
    baselines = list(dict.fromkeys(Path(name) for name in args.baseline))
    for baseline in baselines:
        problem = baseline_problem(baseline)
        if problem:
            raise UsageError(f'--baseline {problem}')
    text, written = write_table(experiment, baselines)
    print(text, end='')
    print('table: ' + ', '.join(map(str, written)))
    return 0


def _screen(args: argparse.Namespace, command: str) -> int:
    """``analyze --screen SCREEN_DIR``."""
    from snakebot_ros.analysis import screen
    from snakebot_ros.files import write_report

    directory = _folders([args.screen])[0]
    arms = screen.read_screen(directory)
    rows = screen.summarise(arms)
    lines = screen.table_lines(rows, command)
    write_report(directory, screen.TABLE_FILE, lines, screen.JSON_FILE,
                 {'command': command, 'arms': rows})
    screen.plot(rows, directory / screen.FIGURE_FILE, screen.screen_title(arms))
    print('\n'.join(lines[2:]))
    print(f'screen: {directory / screen.TABLE_FILE}, {directory / screen.JSON_FILE}, '
          f'{directory / screen.FIGURE_FILE}')
    return 0


def _compare(args: argparse.Namespace, command: str) -> int:
    """``analyze --compare REFERENCE DIR... [--out DIR]``."""
    from snakebot_ros.analysis import screen
    from snakebot_ros.files import write_report

    folders = _folders(args.compare)
    if len(folders) < 2:
        raise UsageError('--compare: give the reference experiment and at least one other')
    arms = screen.read_experiments(folders)
    out = _output(args.out or _default_out('comparison'))
    rows = screen.summarise(arms, describe=screen.setup)
    paper = screen.against_the_paper(rows, arms)
    lines = [*screen.table_lines(rows, command, noun='experiment'),
             *screen.against_the_paper_lines(rows, paper)]
    table, data, figure = (out / name for name in screen.COMPARISON_FILES)
    with claimed_output(out, kind='comparison', source=', '.join(map(str, folders))):
        write_report(out, table.name, lines, data.name, {
            'command': command, 'experiments': rows,
            'paper_reached': list(screen.PAPER_REACHED), 'against_the_paper_fisher_p': paper})
        screen.plot(rows, figure, screen.comparison_title(arms))
    print('\n'.join(lines[2:]))
    print(f'comparison: {table}, {data}, {figure}')
    return 0


def _readings(args: argparse.Namespace, command: str) -> int:
    """``analyze --readings DIR... [--out DIR] [--workers N]``: one table per experiment folder
    given, written into it; with ``--out``, one table of every run given, written there."""
    import os

    from snakebot_ros.analysis import readings
    from snakebot_ros.files import write_report

    plan = [_runs_of(folder) for folder in _folders(args.readings)]
    for experiment, members in plan:
        if experiment is not None and not members:
            raise UsageError(f'{experiment}: no run has finished yet (none has robust.json)')
    runs = list(dict.fromkeys(run for _, found in plan for run in found))
    if args.out is None and any(experiment is None for experiment, _ in plan):
        raise UsageError('--readings of run folders: give --out DIR for the table')
    out = None if args.out is None else _output(args.out)
    rows = readings.rows_of(runs, workers=args.workers or os.cpu_count() or 1)
    by_run = {row['run']: row for row in rows}
    def write(folder: Path, members: list[Path]) -> None:
        chosen = [by_run[str(run)] for run in members]
        lines = readings.table_lines(chosen, command)
        write_report(folder, readings.TABLE_FILE, lines, readings.JSON_FILE,
                     {'command': command, 'runs': [readings.without_path(row)
                                                   for row in chosen]})
        drawn = readings.draw_paths(chosen, folder / readings.FIGURE_FILE)
        print('\n'.join(lines[-2:]))
        print(f'readings: {folder / readings.TABLE_FILE}' + (f', {drawn}' if drawn else ''))

    if out is not None:
        with claimed_output(out, kind='readings',
                            source=', '.join(map(str, _folders(args.readings)))):
            write(out, runs)
        return 0
    for experiment, members in plan:
        if experiment is not None:
            write(experiment, members)
    return 0


def _transfer_table(args: argparse.Namespace) -> int:
    """``analyze --transfer-table DIR... [--selected]``."""
    from snakebot_ros.analysis.transfer_table import table_lines

    print('\n'.join(table_lines(_folders(args.transfer_table), selected=args.selected)))
    return 0


def _evidence_trial(duration: float | None) -> tuple[float, int]:
    """The trial length of ``--sensor-firing`` and ``--paths`` (default 20 s) and its periods."""
    seconds = 20.0 if duration is None else duration
    periods = _periods(seconds, TrialConfig().period_s)
    assert periods is not None  # a length was given
    return seconds, periods


def _sensor_firing(args: argparse.Namespace, command: str) -> int:
    """``analyze --sensor-firing G.json... [--out DIR]``."""
    from snakebot_ros.analysis.sensor_firing import TABLE_FILE, sensor_firing
    from snakebot_ros.scene import load_scene

    duration, periods = _evidence_trial(args.duration)
    genomes = [(name, load_genome(name)) for name in args.sensor_firing]
    # One trial for all: each genome's record must agree with the others' where no option
    # says otherwise, and the evolver's engine (MuJoCo) and the corridor hold where none
    # records one.
    base = replace(TrialConfig(), scene='corridor', periods=periods)
    base = replace(base, physics=replace(base.physics, engine='mujoco'))
    found = [genome_trial(PROG, genome, base, source=name, engine=args.engine,
                          scene=args.scene, fitness=args.fitness) for name, genome in genomes]
    settings = {(config.physics.engine, config.scene, config.world) for config, _ in found}
    if len(settings) > 1:
        raise UsageError('--sensor-firing: the genomes record different engines, scenes or '
                         'damage; give --engine and --scene, or analyse them apart')
    config = found[0][0]
    load_scene(config.scene, length_m=config.robot.length_m)
    out = _output(args.out or _default_out('sensor_firing'))
    told = {line for _, line in found if line}
    if len(told) == 1:
        print(told.pop(), file=sys.stderr)
    with claimed_output(out, kind='sensor-firing', source=', '.join(args.sensor_firing)):
        lines = sensor_firing(genomes, config, duration_s=duration, workers=args.workers,
                              out=out, command=command, fitness_reading=args.fitness)
    print('\n'.join(lines))
    print(f'report: {out / TABLE_FILE}')
    return 0


def _engines(text: str | None) -> list[str]:
    """The engines of ``--engines`` (default: every engine that runs here), each checked."""
    from snakebot_ros.config import ENGINES
    from snakebot_ros.physics.engine import engine_problem

    if text is None:
        return [engine for engine in ENGINES if not engine_problem(engine)]
    names = list(dict.fromkeys(part.strip() for part in text.split(',') if part.strip()))
    unknown = [name for name in names if name not in ENGINES]
    if unknown or not names:
        raise UsageError(f'--engines {text}: expected some of {", ".join(ENGINES)}, comma '
                         'separated')
    for name in names:
        problem = engine_problem(name)
        if problem:
            raise UsageError(problem)
    return names


def _worlds_and_engines(args: argparse.Namespace, per_engine: str) -> list[str]:
    """``--worlds``, ``--seed`` and ``--engines`` of a mode that runs every world on several
    engines (``--paths``, ``--levers``), checked; ``--engine`` refused. The engines."""
    if not 0 <= args.worlds <= 1000:
        raise UsageError(f'--worlds {args.worlds}: expected 0 to 1000')
    if args.seed < 0:
        raise UsageError(f'--seed {args.seed}: expected 0 or more')
    if args.engine is not None:
        raise UsageError(f'--engine: {MODES[_check_mode(args) or ""]} {per_engine}; give '
                         '--engines A,B')
    return _engines(args.engines)


def _paths(args: argparse.Namespace) -> int:
    """``analyze --paths G.json [--out F.png]``."""
    from snakebot_ros.analysis import world_paths
    from snakebot_ros.perturb import load_perturbation_set, world_seeds
    from snakebot_ros.scene import load_scene

    engines = _worlds_and_engines(args, 'draws one panel per engine')
    duration, periods = _evidence_trial(args.duration)
    genome = load_genome(args.paths)
    base, told = genome_trial(PROG, genome, replace(TrialConfig(), periods=periods),
                              source=args.paths, scene=args.scene, fitness=args.fitness,
                              flags={'engine': ''})
    scene = load_scene(base.scene, length_m=base.robot.length_m)
    perturbations = load_perturbation_set(args.perturb_set)
    png = Path(args.out or _default_out(f'paths_{Path(args.paths).stem}.png'))
    if png.suffix != '.png':
        raise UsageError(f'--out {png}: --paths writes a PNG file; give a name ending in .png')
    for path in (png, png.with_suffix('.json')):
        if path.exists() or path.is_symlink():
            raise UsageError(f'--out {png}: {path} exists; give a new file')
    if told:
        print(told, file=sys.stderr)
    seeds = world_seeds(args.seed, args.worlds)
    found = world_paths.paths(genome, base, engines, perturbations, seeds, args.workers)
    png.parent.mkdir(parents=True, exist_ok=True)
    record = world_paths.write_paths(found, scene, png, genome_path=args.paths,
                                     scene_name=base.scene, duration_s=duration,
                                     perturbations=perturbations, seed=args.seed, seeds=seeds)
    for engine, trials in found.items():
        values = [t['fitness'] for t in trials]
        headings = [t['heading_deg'] for t in trials]
        print(f'{engine}: nominal {values[0]:.1f}'
              + ('' if base.fitness_reading == 'displacement' else ' (by path)')
              + '; perturbed '
              + ', '.join(f'{v:.1f}' for v in values[1:])
              + f'; heading {min(headings):.0f} to {max(headings):.0f} deg')
    print(f'figure: {png} (numbers: {record})')
    return 0


def _lever_values(items: list[str]) -> dict[str, float]:
    """``--lever NAME=VALUE ...`` as a mapping, each name and value checked."""
    from snakebot_ros.sim.controllers.steered import LEVERS

    values: dict[str, float] = {}
    for item in items:
        name, _, text = item.partition('=')
        if name not in LEVERS:
            raise UsageError(f'--lever {item}: expected NAME=VALUE with NAME one of '
                             f'{", ".join(LEVERS)}')
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f'--lever {item}: {text!r} is not a number') from None
        bound = LEVERS[name]
        if not bound.low <= value <= bound.high:
            raise UsageError(f'--lever {item}: {name} lies in [{bound.low:g}, {bound.high:g}]')
        values[name] = value
    return values


def _levers(args: argparse.Namespace, command: str) -> int:
    """``analyze --levers S.json [--lever NAME=VALUE ...] [--out DIR]``."""
    from snakebot_ros.analysis import levers
    from snakebot_ros.files import write_report
    from snakebot_ros.perturb import load_perturbation_set, world_seeds
    from snakebot_ros.sim.controllers.steered import SteeredGait

    engines = _worlds_and_engines(args, 'measures on every engine')
    seconds = 10.0 if args.duration is None else args.duration
    periods = _periods(seconds, TrialConfig().period_s)
    assert periods is not None
    gait = load_controller_file(args.levers, max_range_cm=TrialConfig().robot.length_m * 100)
    if not isinstance(gait, SteeredGait):
        raise UsageError(f"{args.levers}: --levers measures a steered gait's levers; this is a "
                         'GP genome')
    chosen = levers.levers_used(gait, _lever_values(args.lever))
    if not chosen:
        raise UsageError(f'{args.levers}: the gait moves no lever; name some with --lever '
                         'NAME=VALUE')
    base = replace(TrialConfig(), periods=periods, scene=args.scene or 'open')
    perturbations = load_perturbation_set(args.perturb_set)
    seeds = world_seeds(args.seed, args.worlds)
    out = _output(args.out or _default_out(f'levers_{Path(args.levers).stem}'))
    print(f'{PROG}: {len(chosen)} lever(s) x 3 pushes x {len(seeds) + 1} worlds x '
          f'{len(engines)} engine(s) of {seconds:g} s in {base.scene}', file=sys.stderr,
          flush=True)
    with claimed_output(out, kind='levers', source=args.levers):
        found = levers.measure(gait, base, engines, perturbations, seeds, chosen,
                               args.workers)
        summed = levers.summary(found, chosen)
        lines = levers.table_lines(summed, command, seconds)
        write_report(out, levers.TABLE_FILE, lines, levers.JSON_FILE,
                     {'command': command, 'gait': args.levers, 'scene': base.scene,
                      'seconds': seconds, 'perturbation_set': perturbations.name,
                      'seed': args.seed, 'seeds': seeds, 'levers': summed, 'worlds': found})
        png = levers.draw(found, out / levers.FIGURE_FILE,
                          f'{args.levers}: each lever alone, u held at -1 and +1, {base.scene}')
    print('\n'.join(lines[2:]))
    print(f'levers: {out / levers.TABLE_FILE}, {png}')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``analyze`` executable."""
    args = build_parser().parse_args(argv)
    command = ' '.join([PROG, *(sys.argv[1:] if argv is None else argv)])

    def body() -> int:
        # Imported here so that ``analyze --help`` stays quick (matplotlib, PyBullet, rosbags).
        from snakebot_ros.analysis import inputs, pipeline
        from snakebot_ros.analysis.runs import AnalysisInputError, load_experiment

        mode = _check_mode(args)
        if mode == 'urdf':
            return _urdf(args)
        if mode == 'transfer':
            return _transfer(args)
        try:
            if mode == 'diagnose':
                return _diagnose(args, command)
            if mode == 'ablation':
                return _ablation(args, command)
            if mode == 'table':
                return _table(args)
            if mode == 'transfer_table':
                return _transfer_table(args)
            if mode == 'sensor_firing':
                return _sensor_firing(args, command)
            if mode == 'paths':
                return _paths(args)
            if mode == 'screen':
                return _screen(args, command)
            if mode == 'compare':
                return _compare(args, command)
            if mode == 'readings':
                return _readings(args, command)
            if mode == 'levers':
                return _levers(args, command)
        except AnalysisInputError as error:
            raise UsageError(str(error)) from None
        if args.gif_every < 1:
            raise UsageError(f'--gif-every: expected a positive number, got {args.gif_every}')
        if not args.no_render and importlib.util.find_spec('pybullet') is None:
            raise UsageError("the snapshots and the GIF are drawn by PyBullet's renderer, and "
                             'the pybullet package is not installed here: give --no-render')
        options = pipeline.Options(render=not args.no_render, gif_every=args.gif_every,
                                   ablate=not args.no_ablation)
        defaults = TrialConfig()
        periods = _periods(args.duration, defaults.period_s)
        genome: Genome | SteeredGait | None = None
        if args.genome is not None:
            genome = load_controller_file(args.genome,
                                          max_range_cm=defaults.robot.length_m * 100)
        try:
            if args.path is None:
                if genome is None:
                    raise UsageError('give a BAG_DIR, RUN_DIR or EXPERIMENT_DIR, or --genome '
                                     'G.json')
                config, told = genome_trial(
                    PROG, genome, replace(defaults, periods=periods or defaults.periods),
                    source=args.genome, engine=args.engine, scene=args.scene,
                    fitness=args.fitness)
                out = _output(args.out or _default_out(f'analysis_{Path(args.genome).stem}'))
                if told:
                    print(told, file=sys.stderr)
                _announce_trial(options, 'simulating the trial')
                source = inputs.simulate(genome, config, origin=f'genome {args.genome}')
                with claimed_output(out, kind='trial', source=source.origin):
                    summary = pipeline.analyze_trial(source, out, options)
                _print_trial(summary, out)
                return 0
            if args.engine is not None:
                raise UsageError('--engine applies to a simulated trial (--genome); a bag or '
                                 'a run is replayed on the engine it recorded')
            if args.fitness is not None:
                raise UsageError('--fitness applies to a simulated trial (--genome); a bag or '
                                 'a run is scored by the reading it recorded')
            path = Path(args.path)
            kind = inputs.detect(path)
            if kind == 'bag':
                if periods is not None:
                    raise UsageError('--duration: a bag is analysed as recorded')
                out = _output(args.out or f'{path.as_posix().rstrip("/")}_analysis')
                source = inputs.load_bag(path, scene_arg=args.scene, genome=genome)
                _announce_trial(options, 'bag read')
                with claimed_output(out, kind='trial', source=source.origin):
                    summary = pipeline.analyze_trial(source, out, options)
                _print_trial(summary, out)
                return 0
            if genome is not None or args.scene is not None:
                raise UsageError(f'{path}: --genome and --scene apply to a bag or a simulated '
                                 'trial; a run is replayed with its own settings')
            out = _output(args.out or str(path / 'analysis'))
            experiment = load_experiment(path)
            for warning in experiment.warnings:  # now, not after minutes of replays
                print(f'{PROG}: warning: {warning}', file=sys.stderr)
            with claimed_output(out, kind=kind, source=str(path)):
                summary = pipeline.analyze_experiment(experiment, out, options,
                                                      periods=periods)
        except AnalysisInputError as error:
            raise UsageError(str(error)) from None
        print(f'{summary["successes"]} of {summary["runs"]} runs reached '
              f'{summary.get("goal", "the end of the corridor")}; '
              'strategies: ' + (', '.join(f'{label} {count}' for label, count in
                                          summary['strategies'].items()) or 'none'))
        for note in summary['notes']:
            if note not in experiment.warnings:
                print(f'note: {note}')
        for step in summary['next_steps']:
            print(f'next: {step}')
        print(f'report: {out / "report.md"}')
        return 0

    return run_cli(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
