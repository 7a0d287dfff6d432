"""The analyses ``analyze`` runs: one trial, or the runs of an experiment.

:func:`analyze_trial` writes a trial's figures, rendered snapshots, GIF, ``summary.json`` and
``report.md``; :func:`analyze_experiment` writes the convergence figure, the strategy table of
the best-of-run genomes, ``summary.json`` and ``report.md``, and analyses the best genome of all
as a trial in ``best/``. Both return the JSON object they wrote.
"""
from __future__ import annotations

import csv
import io
import json
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from snakebot_ros.analysis import figures, report
from snakebot_ros.analysis.inputs import TrialSource
from snakebot_ros.analysis.runs import (AnalysisInputError, Experiment, replay_as_scored,
                                        robust_worlds, trial_config)
from snakebot_ros.analysis.metrics import (MAX_COM_HEIGHT_M, MAX_COM_SPEED_M_S, json_ready,
                                           principal_instants, trial_summary)
from snakebot_ros.analysis.strategies import (CHAOS_MARGIN, CONTACTLESS_MAX_EVENTS,
                                              IMPLAUSIBLE, LABELS,
                                              LEFT_SHARE_MIN, SENSOR_USE_MIN_DROP, Strategy,
                                              assess)
from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.config import PAPER
from snakebot_ros.files import write_json, write_text
from snakebot_ros.genome import Genome, GenomeError
from snakebot_ros.gp.tree import to_sexpr
from snakebot_ros.perturb import world_to_dict
from snakebot_ros.scene import Scene, SceneError, load_scene
from snakebot_ros.sim.fitness import REACHED_FITNESS

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

SUMMARY_FILE = 'summary.json'
REPORT_FILE = 'report.md'
REPLAY_TOLERANCE = 1e-6
"""Largest difference between a recorded and a re-simulated fitness still called equal: trials
are deterministic, so anything more means different settings or a different build."""


@dataclass(frozen=True)
class Options:
    """What to produce, besides the figures and the summary."""

    render: bool = True
    """Rendered snapshots and the animated GIF (the slowest part)."""
    gif_every: int = 4
    """One GIF frame every this many control periods."""
    ablate: bool = True
    """Measure sensor use (one more trial; two for a bag, whose trial is replayed first)."""


def genome_record(genome: ControllerSpec) -> dict[str, Any]:
    """The controller as the summary shows it: a genome's mounting and trees, or a steered
    gait's file (``kind`` says which)."""
    if not isinstance(genome, Genome):
        data = genome.to_dict()
        return {'kind': 'steered', 'lrf': data['lrf'],
                **{key: data[key] for key in ('gait', 'imu', 'estimator', 'feedback', 'levers')},
                'max_rate_deg_s': genome.max_rate_deg_s, 'recorded_fitness': genome.fitness,
                'provenance': dict(genome.provenance) if genome.provenance else None}
    return {'lrf': genome.lrf.to_dict(), 'horizontal': to_sexpr(genome.horizontal),
            'vertical': to_sexpr(genome.vertical), 'size': genome.size,
            'recorded_fitness': genome.fitness,
            'provenance': dict(genome.provenance) if genome.provenance else None}


def thresholds() -> dict[str, Any]:
    """The strategy thresholds, for the summary and the report."""
    return {'max_com_speed_m_s': MAX_COM_SPEED_M_S, 'max_com_height_m': MAX_COM_HEIGHT_M,
            'contactless_max_events': CONTACTLESS_MAX_EVENTS,
            'left_share_min': LEFT_SHARE_MIN, 'sensor_use_min_drop': SENSOR_USE_MIN_DROP,
            'chaos_margin': CHAOS_MARGIN}


def analyze_trial(source: TrialSource, out: Path, options: Options = Options(), *,
                  strategy: Strategy | None = None, title: str = '') -> dict[str, Any]:
    """Figures, renders, sensor use, summary and report of one trial, written to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    trace, period_s = source.trace, source.config.period_s
    if len(trace.time_s) == 0:
        raise AnalysisInputError(f'{source.origin}: the trial has no periods to analyse')
    instants = principal_instants(trace, period_s)
    summary = trial_summary(trace, source.scene, period_s=period_s, complete=source.complete,
                            fitness_reading=source.config.fitness_reading)
    goal, reached = source.scene.goal_words(source.config.robot.length_m,
                                            source.config.fitness_reading)
    summary['goal'] = f'{goal} in {source.config.duration_s:g} s'
    # Which trial this is, so that a report is never taken for another engine's or scene's.
    summary['engine'] = source.config.physics.engine
    summary['scene'] = source.config.scene
    summary['world'] = ('nominal' if source.config.world.nominal
                        else world_to_dict(source.config.world))
    summary['reached_label'] = reached
    summary['walls'] = bool(source.scene.boxes)
    if source.result is not None and source.result.blew_up:
        # The trial's score is 0 when its physics blew up; the path's own figure is kept apart.
        summary['fitness_of_path'] = summary['fitness']
        summary['fitness'] = 0.0
        summary['fitness_displacement'] = summary['fitness_path'] = 0.0
        summary['reached_end'] = False
    summary['blew_up'] = bool(source.result is not None and source.result.blew_up)
    notes = list(source.notes)
    if not summary['physics']['plausible']:
        notes.append('not believable locomotion: ' + '; '.join(summary['physics']['reasons']))
    if source.result is not None:
        summary['recorded'] = source.result.summary()
    written = {
        'trajectory': figures.plot_trajectory(trace, source.scene, instants,
                                              out / 'trajectory.png',
                                              radius_m=source.config.robot.radius_m),
        'lrf': figures.plot_lrf(trace, instants, out / 'lrf.png',
                                range_cm=source.genome.lrf.range_cm if source.genome
                                else source.config.robot.length_m * 100.0),
        'angles': figures.plot_angles(trace, instants, out / 'angles.png'),
    }
    if options.render:
        # Imported here: the renderer is PyBullet's, which a machine without it (Python 3.12)
        # does without, with --no-render.
        from snakebot_ros.analysis import render
        written['snapshots'] = render.render_snapshots(
            trace, source.scene, instants, out / 'snapshots.png',
            radius_m=source.config.robot.radius_m)
        written['gif'] = render.render_gif(trace, source.scene, out / 'trial.gif',
                                           every=options.gif_every, period_s=period_s,
                                           radius_m=source.config.robot.radius_m)
    if source.genome is not None:
        summary['genome'] = genome_record(source.genome)
    if strategy is None and options.ablate and source.genome is not None:
        # A bag's trial is replayed too, so that both sides of the ablation are simulated the
        # same way; the replay is compared with the recording.
        intact = None if source.from_bag else source.result
        strategy, replayed, _ = assess(source.genome, source.config, scene=source.scene,
                                       intact=intact)
        if intact is None:
            summary['replayed_fitness'] = replayed.fitness
            summary['replay_matches'] = abs(replayed.fitness - summary['fitness']) <= \
                REPLAY_TOLERANCE
            if not summary['replay_matches']:
                notes.append(f'replaying the genome scored {replayed.fitness:.4f}, the '
                             f'recording {summary["fitness"]:.4f}: the recording was made '
                             'with other settings (or through ROS, with its timing)')
    if strategy is not None:
        summary['sensor_use'] = strategy.to_dict()
        summary['strategy'] = strategy.label
        summary['thresholds'] = thresholds()
        if not source.complete or len(trace.time_s) < TrialConfig().periods:
            notes.append("the trial is shorter than the paper's 20 s: the strategy label judges "
                         'a shortened trial')
    elif source.genome is None:
        summary['sensor_use'] = None
    summary['notes'] = notes
    summary['origin'] = source.origin
    summary['figures'] = {name: path.name for name, path in written.items()}
    summary = json_ready(summary)
    write_json(out / SUMMARY_FILE, summary)
    write_text(out / REPORT_FILE, report.trial_report(summary, title=title))
    return summary


def _load_best(path: Path, max_range_cm: float) -> ControllerSpec:
    from snakebot_ros.sim.controllers.base import read_controller
    try:
        return read_controller(path, max_range_cm=max_range_cm)
    except GenomeError as error:
        raise AnalysisInputError(str(error)) from None


def strategies_csv(rows: list[dict[str, Any]]) -> str:
    """The strategy table as CSV (one row per run)."""
    columns = ('run', 'seed', 'best_fitness', 'reached', 'replayed_fitness', 'ablated_fitness',
               'sensor_effect', 'chaos_floor', 'left_contacts', 'right_contacts',
               'uses_lrf_terminal', 'label')
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow(columns)
    for row in rows:
        writer.writerow(['' if row.get(c) is None else
                         f'{row[c]:.6f}' if isinstance(row.get(c), float) else row[c]
                         for c in columns])
    return buffer.getvalue()


PAPER_SCALE = (PAPER.population, PAPER.generations)
"""The paper's population and generations (its Table 1), the ``paper`` preset's."""


def next_steps(experiment: Experiment, best_genome: str | None, best_reached: bool,
               walled: bool) -> list[str]:
    """What a user could run next, from what this experiment did: the paper's scale if its
    finished runs did not all reach the end at a smaller one, the best genome off its one
    world, and on the open plane if it stopped short of the corridor's end."""
    steps = []
    finished = [run for run in experiment.runs if run.finished]
    short = [run for run in finished
             if not run.reached(experiment.success_fitness, experiment.success_generations)]
    budgets = []
    for run in short:
        config = run.config.get('config', {})
        if not isinstance(config, dict) or config.get('method', 'gp') != 'gp':
            continue  # CMA-ES counts its budget in candidates, not in the paper's generations
        population, generations = config.get('population'), config.get('generations')
        if isinstance(population, int) and isinstance(generations, int) and \
                population * generations < PAPER_SCALE[0] * PAPER_SCALE[1]:
            trial = config.get('trial')
            physics = trial.get('physics') if isinstance(trial, dict) else None
            engine = physics.get('engine') if isinstance(physics, dict) else None
            budgets.append((population * generations, population, generations, engine))
    if budgets:
        _, population, generations, engine = min(budgets)
        on = f' --engine {engine}' if isinstance(engine, str) else ''
        steps.append(f'{len(short)} of {len(finished)} finished runs stopped short, evolving '
                     f"{population} bots for up to {generations} generations; the paper's "
                     f'scale is {PAPER_SCALE[0]} for {PAPER_SCALE[1]}: '
                     f'`evolver --preset paper{on} --runs 1 --out DIR` is one such run (the paper '
                     "ran 20; hours on a few cores; the README's Results say how the "
                     'full-scale presets came out).')
    if best_genome is not None:
        steps.append(f'Whether the best bot holds off its one exact world, on every engine: '
                     f'`analyze --transfer {best_genome} --out DIR`.')
        if walled and not best_reached:
            steps.append(f'Its gait where no wall stops it: `evaluate --genome {best_genome} '
                         '--scene open`.')
    return steps


def _goal(scene: Scene, config: TrialConfig, success_fitness: float) -> str:
    """What a run of ``config`` in ``scene`` reaches at ``success_fitness``: at 150, the end of
    a corridor scored along it by displacement, else 150 and what it stands for there
    (``150 (7 L of planar displacement)``); another success fitness is only its number."""
    if success_fitness != REACHED_FITNESS:
        return f'{success_fitness:g}'
    words, _ = scene.goal_words(config.robot.length_m, config.fitness_reading)
    if words == 'end of the corridor':
        return 'the end of the corridor'
    return f'150 ({words})'


def analyze_experiment(experiment: Experiment, out: Path, options: Options = Options(), *,
                       periods: int | None = None) -> dict[str, Any]:
    """Convergence, success count and strategy table of an experiment (or one run).

    Each best-of-run genome is simulated intact and with ``lrf`` held at 0, with the trial
    settings its run used (``periods`` shortens them, for a quick look); the best genome of all
    is then analysed as a trial in ``out/best``.
    """
    out.mkdir(parents=True, exist_ok=True)
    runs = experiment.runs
    rows: list[dict[str, Any]] = []
    goals: set[tuple[str, bool]] = set()
    notes = [*experiment.warnings, *(f'{item} (skipped)' for item in experiment.skipped)]
    best_source: TrialSource | None = None
    best_strategy: Strategy | None = None
    best_key, best_run = float('-inf'), ''
    best_genome: str | None = None
    best_walled = best_reached = False
    robust_runs: list[str] = []
    for run in runs:
        reached = run.reached(experiment.success_fitness, experiment.success_generations)
        row: dict[str, Any] = {'run': run.name, 'seed': run.config.get('seed'),
                               'best_fitness': run.best_fitness, 'reached': reached,
                               'generations': int(run.generations.size),
                               'finished': run.finished}
        if run.best_genome is None:
            row['label'] = 'no best.json'
            notes.append(f'{run.name}: no best.json, strategy not assessed')
            rows.append(row)
            continue
        config = trial_config(run)
        if periods is not None:
            config = replace(config, periods=periods)
        genome = _load_best(run.best_genome, config.robot.length_m * 100.0)
        try:
            scene = load_scene(config.scene, length_m=config.robot.length_m)
        except SceneError as error:
            raise AnalysisInputError(f'{run.directory}: {error}') from None
        goals.add((_goal(scene, config, experiment.success_fitness),
                   bool(scene.boxes)))
        strategy, intact, _ = assess(genome, config, scene=scene)
        row.update({'replayed_fitness': intact.fitness, **strategy.to_dict()})
        row.update({'engine': config.physics.engine, 'scene': config.scene})
        row['genome'] = str(run.best_genome)
        worlds = robust_worlds(run)
        if worlds:
            # Recorded as a mean over perturbed worlds: the nominal replay differs by design,
            # and the replay in those worlds must give the recorded fitness.
            robust_runs.append(f'{run.name} ({worlds})')
            generation = (genome.provenance or {}).get('generation')
            if periods is None and genome.fitness is not None and isinstance(generation, int):
                again = replay_as_scored(run, genome, generation)
                if abs(again - genome.fitness) > REPLAY_TOLERANCE:
                    notes.append(f'{run.name}: replaying best.json in the worlds of its '
                                 f'generation {generation} scored {again:.4f}, the run '
                                 f'recorded {genome.fitness:.4f}')
        elif periods is None and genome.fitness is not None and \
                abs(intact.fitness - genome.fitness) > REPLAY_TOLERANCE:
            notes.append(f'{run.name}: replaying best.json scored {intact.fitness:.4f}, the run '
                         f'recorded {genome.fitness:.4f}')
        rows.append(row)
        if intact.fitness > best_key:
            assert intact.trace is not None  # run_trial always records the trace
            best_key, best_run = intact.fitness, run.name
            best_genome, best_walled = str(run.best_genome), bool(scene.corridor)
            best_reached = bool(reached)
            best_strategy = strategy
            best_source = TrialSource(
                origin=f'genome {run.best_genome}', trace=intact.trace, scene=scene,
                config=config, genome=genome, complete=True, result=intact,
                notes=(f'best-of-run genome of {run.name}, the best of the experiment',))
    if robust_runs:
        notes.append('runs scored in perturbed worlds (robust mode; worlds per genome in '
                     'brackets): their best fitness sums up those worlds of its generation '
                     "(their mean, or the run's robust statistic), and its replay in the "
                     'nominal world ("replayed") differs from it by design: '
                     + ', '.join(robust_runs))
    # Words for what the runs reached: their scene's when they share one (the corridor's
    # when no run could be replayed), else the number alone.
    if len(goals) == 1:
        goal, walls = goals.pop()
    else:
        goal = (f'{experiment.success_fitness:g}' if goals or
                experiment.success_fitness != REACHED_FITNESS else 'the end of the corridor')
        walls = not goals or any(walled for _, walled in goals)
    figure = figures.plot_convergence(runs, out / 'convergence.png',
                                      success_fitness=experiment.success_fitness,
                                      goal=goal)
    assessed = [row for row in rows if 'label' in row and row['label'] in LABELS]
    counted = sum(bool(row['reached']) for row in rows)
    if 'successes' in experiment.summary and experiment.summary['successes'] != counted:
        notes.append(f'the evolver\'s summary.json counts {experiment.summary["successes"]} '
                     f'successes, the generations tables {counted}')
    summary: dict[str, Any] = {
        'origin': f'{"experiment" if len(runs) > 1 or experiment.skipped else "run"} '
                  f'{experiment.directory}',
        'runs': len(runs),
        'unfinished': [run.name for run in runs if not run.finished],
        'successes': counted,
        'goal': goal,
        'walls': walls,
        'plausible_successes': sum(bool(row['reached']) and row.get('label') != IMPLAUSIBLE
                                   for row in rows),
        'success_rule': f'best fitness >= {experiment.success_fitness:g}' + (
            f' within {experiment.success_generations} generations'
            if experiment.success_generations is not None else ''),
        'strategies': dict(Counter(row['label'] for row in assessed)),
        'thresholds': thresholds(),
        'trial_periods': periods,
        'trials': sorted({f'scene {row["scene"]} on engine {row["engine"]}' for row in rows
                          if 'engine' in row}),
        'per_run': rows,
        'notes': notes,
        'figures': {'convergence': figure.name},
        'next_steps': next_steps(experiment, best_genome, best_reached, best_walled),
    }
    write_text(out / 'strategies.csv', strategies_csv(rows))
    if best_source is not None:
        best = analyze_trial(best_source, out / 'best', options, strategy=best_strategy,
                             title='Best genome of the experiment')
        summary['best'] = {'run': best_run, 'fitness': best['fitness'],
                           'strategy': best.get('strategy'), 'report': 'best/report.md'}
    summary = json_ready(summary)
    write_json(out / SUMMARY_FILE, summary)
    write_text(out / REPORT_FILE, report.experiment_report(summary, best_summary=(
        json.loads((out / 'best' / SUMMARY_FILE).read_text(encoding='utf-8'))
        if best_source is not None else None)))
    return summary
