"""Reading what ``evolver`` wrote: a run folder or a whole experiment folder.

A run folder ``run_XX/`` holds ``generations.csv`` (one row per generation, the columns of
:data:`snakebot_ros.evolution.stats.GENERATION_COLUMNS`), ``best.json`` (the run's best genome with
provenance) and ``config.json`` (the run's configuration, trial settings included); an
experiment folder holds the run folders and ``experiment.json``, ``summary.csv`` and
``summary.json``. The names and ``generations.csv``'s reader are those of the format's one home,
:mod:`snakebot_ros.evolution.stats`. Everything read is checked; a file that is missing or
damaged (a ``generations.csv`` that lost its end included) is an :class:`AnalysisInputError`
naming it and the line or field, and the analysis stops; the only run folder an experiment's
analysis leaves out is one that has not written ``generations.csv`` yet.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import (MujocoSettings, OdeSettings, PhysicsConfig, RobotConfig,
                                 TrialConfig, WorldVariation)
from snakebot_ros.evolution.config import ConfigError
from snakebot_ros.evolution.run import read_run_record
from snakebot_ros.evolution.stats import (BEST_FILE, BEST_OF_GENERATION_GLOB, EXPERIMENT_FILE,
                                          GENERATIONS_FILE, OTHER_ENGINE_FILE, ROBUST_FILE,
                                          RUN_CONFIG_FILE, RUN_FOLDER_GLOB, SUMMARY_FILE,
                                          RunFileError)
from snakebot_ros.evolution.stats import read_generations as read_generations_table
from snakebot_ros.sim.fitness import REACHED_FITNESS


class AnalysisInputError(ValueError):
    """Input the analysis cannot use; the message starts with the path at fault."""


@dataclass(frozen=True)
class RunStatistics:
    """One run's per-generation statistics and where its best genome is."""

    name: str
    """Folder name, e.g. ``run_03``."""
    directory: Path
    generations: np.ndarray
    """Generation numbers, 0 being the random initial population."""
    best: np.ndarray
    """Best fitness of each generation."""
    mean: np.ndarray
    """Mean fitness of each generation (NaN when the file has no such column)."""
    best_genome: Path | None
    """``best.json`` of the run, when it exists."""
    config: dict[str, Any]
    """The run's ``config.json`` (empty when there is none)."""
    finished: bool = True
    """Whether the run has ended (see :func:`run_finished`); an unfinished run's best is its
    best so far."""
    warnings: tuple[str, ...] = ()
    """What the analysis should say about the run's files without stopping, each naming its
    file (none today: a damaged file stops the analysis)."""

    @property
    def best_fitness(self) -> float:
        """Best fitness of the run."""
        return float(self.best.max())

    def reached(self, success_fitness: float = REACHED_FITNESS,
                within_generations: int | None = None) -> bool:
        """Whether the run's best reached ``success_fitness`` (within the first generations)."""
        mask = np.ones(self.best.shape, dtype=bool)
        if within_generations is not None:
            mask = self.generations < within_generations
        return bool((self.best[mask] >= success_fitness).any())


def read_json(path: Path) -> Any:
    """The JSON in ``path``; a file that cannot be read or parsed is an
    :class:`AnalysisInputError` naming it."""
    try:
        return json.loads(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise AnalysisInputError(f'{path}: cannot read ({exc.strerror or exc})') from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise AnalysisInputError(f'{path}: not valid JSON ({exc})') from None


def read_generations(path: Path) -> tuple[dict[str, np.ndarray], str]:
    """The checked columns of a ``generations.csv``
    (:func:`snakebot_ros.evolution.stats.read_generations`), and '' (the place of a warning,
    for the callers that unpack one: damage, a file that lost its end included, is an
    :class:`AnalysisInputError` naming the file and the line)."""
    try:
        return read_generations_table(path), ''
    except RunFileError as error:
        raise AnalysisInputError(str(error)) from None


def is_run_directory(path: Path) -> bool:
    """Whether ``path`` looks like a run folder (has any of the files a run writes)."""
    return any((path / name).exists() for name in (GENERATIONS_FILE, BEST_FILE,
                                                   RUN_CONFIG_FILE)) or any(
        path.glob(BEST_OF_GENERATION_GLOB))


def run_folders(path: Path) -> list[Path]:
    """The ``run_*`` folders of an experiment folder, in order."""
    return sorted(p for p in path.glob(RUN_FOLDER_GLOB) if p.is_dir())


def run_finished(directory: Path) -> bool:
    """Whether a run folder holds a run that has ended: the evolver scores a run's best on the
    other engine once it ends (``other_engine.json``), its status (``run.json``, or the checkpoint
    of a folder written before there was one) names why it stopped, and
    an experiment's ``summary.json`` is written when all its runs have (older experiments
    wrote no ``other_engine.json``)."""
    if any(path.is_file() for path in (directory / OTHER_ENGINE_FILE,
                                       directory.parent / SUMMARY_FILE)):
        return True
    try:
        record = read_run_record(directory)
    except ConfigError:
        return False
    return bool(record and record.get('stop'))


def robustness_checked(directory: Path) -> bool:
    """Whether a run folder holds a run that has ended and been checked: the evolver writes its
    ``robust.json`` (the best genome over 8 perturbed worlds) last."""
    return (directory / ROBUST_FILE).is_file()


def load_run(directory: Path) -> RunStatistics:
    """Read one run folder, every file checked; without ``generations.csv`` it has no
    statistics: an error too."""
    table = directory / GENERATIONS_FILE
    if not table.is_file():
        raise AnalysisInputError(f'{directory}: run folder without statistics '
                                 f'({GENERATIONS_FILE} missing)')
    columns, _ = read_generations(table)
    config_path = directory / RUN_CONFIG_FILE
    config = read_json(config_path) if config_path.is_file() else {}
    if not isinstance(config, dict):
        raise AnalysisInputError(f'{config_path}: expected a JSON object')
    best = directory / BEST_FILE
    return RunStatistics(name=directory.name, directory=directory,
                         generations=columns['generation'].astype(int), best=columns['best'],
                         mean=columns['mean'], best_genome=best if best.is_file() else None,
                         config=config, finished=run_finished(directory))


@dataclass(frozen=True)
class Experiment:
    """The runs of an experiment folder (or of a single run folder) that have statistics."""

    directory: Path
    runs: tuple[RunStatistics, ...]
    skipped: tuple[str, ...]
    """Run folders left out, each with the reason (a run that has not written
    ``generations.csv`` yet)."""
    success_fitness: float
    success_generations: int | None
    summary: dict[str, Any]
    """``summary.json`` when the experiment has finished, else empty."""

    @property
    def warnings(self) -> tuple[str, ...]:
        """The warnings of all its runs (see :attr:`RunStatistics.warnings`)."""
        return tuple(warning for run in self.runs for warning in run.warnings)


def _success_rule(config: dict[str, Any]) -> tuple[float, int | None]:
    """The success rule of a run or experiment configuration: the fitness to reach, and within
    how many generations; never more than the run's own generations (the quick preset keeps
    the paper's 40 for a run of at most 20), so that the rule reads as what the run could do."""
    inner = config.get('config', config)
    if not isinstance(inner, dict):
        return REACHED_FITNESS, None
    fitness_value = inner.get('success_fitness', REACHED_FITNESS)
    within, generations = (value if isinstance(value, int) and not isinstance(value, bool)
                           else None for value in (inner.get('success_generations'),
                                                   inner.get('generations')))
    if within is not None and generations is not None:
        within = min(within, generations)
    return (float(fitness_value) if isinstance(fitness_value, (int, float)) else REACHED_FITNESS,
            within)


def load_experiment(directory: Path) -> Experiment:
    """Read a run folder (one run) or an experiment folder (its ``run_*`` folders).

    In an experiment still running, a run folder without statistics yet (no
    ``generations.csv``) is skipped and listed in :attr:`Experiment.skipped`; an experiment
    none of whose runs has statistics is an error, and so is any file of a run that is
    damaged (:func:`load_run`): it is not left out, the analysis stops.
    """
    folders = run_folders(directory)
    if not folders:
        single = load_run(directory)
        fitness_value, generations = _success_rule(single.config)
        return Experiment(directory, (single,), (), fitness_value, generations, {})
    runs: list[RunStatistics] = []
    skipped: list[str] = []
    for folder in folders:
        if not (folder / GENERATIONS_FILE).is_file():
            skipped.append(f'{folder.name}: run folder without statistics ({GENERATIONS_FILE} '
                           'missing)')
            continue
        runs.append(load_run(folder))
    if not runs:
        raise AnalysisInputError(f'{directory}: no run folder has statistics yet '
                                 f'({"; ".join(skipped)})')
    record_path = directory / EXPERIMENT_FILE
    record = read_json(record_path) if record_path.is_file() else runs[0].config
    fitness_value, generations = _success_rule(record if isinstance(record, dict) else {})
    summary_path = directory / SUMMARY_FILE
    summary = read_json(summary_path) if summary_path.is_file() else {}
    return Experiment(directory, tuple(runs), tuple(skipped), fitness_value, generations,
                      summary if isinstance(summary, dict) else {})


def _known(cls: type, data: Any) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(cls)}
    return {key: value for key, value in (data or {}).items() if key in names}


def trial_config(run: RunStatistics) -> TrialConfig:
    """The trial settings a run evaluated its genomes with (defaults where none are stored).

    Re-simulating a best genome with these settings reproduces the fitness the run recorded,
    because trials are deterministic.
    """
    inner = run.config.get('config', {})
    trial = inner.get('trial') if isinstance(inner, dict) else None
    if not isinstance(trial, dict):
        return TrialConfig()
    try:
        robot = RobotConfig(**_known(RobotConfig, trial.get('robot')))
        known_physics = _known(PhysicsConfig, trial.get('physics'))
        # Runs made before the MuJoCo engine stored no engine: they ran on PyBullet.
        known_physics['mujoco'] = MujocoSettings(**_known(MujocoSettings,
                                                          known_physics.get('mujoco')))
        known_physics['ode'] = OdeSettings(**_known(OdeSettings, known_physics.get('ode')))
        physics = PhysicsConfig(**known_physics)
        stored: dict[str, Any] = {key: tuple(value) if isinstance(value, list) else value
                                  for key, value in _known(WorldVariation,
                                                           trial.get('world')).items()}
        world = WorldVariation(**stored)
        plain = {key: value for key, value in _known(TrialConfig, trial).items()
                 if key not in ('robot', 'physics', 'world')}
        return TrialConfig(robot=robot, physics=physics, world=world, **plain)
    except (TypeError, ValueError) as exc:  # ValueError: an unknown fitness_reading
        raise AnalysisInputError(f'{run.directory / RUN_CONFIG_FILE}: trial settings unusable '
                                 f'({exc})') from None


@dataclass(frozen=True)
class ScoredAs:
    """How a run scored a genome: the trials (one per world) and the statistic over them."""

    trials: tuple[TrialConfig, ...]
    statistic: str
    """A name of :data:`snakebot_ros.evolution.executors.ROBUST_STATISTICS`."""
    seeds: tuple[int, ...] = ()
    """The perturbed worlds' seeds (none: the run's nominal world)."""
    perturbation_set: str = ''


def robust_worlds(run: RunStatistics) -> int:
    """How many perturbed worlds ``run`` scored each genome in (0: its nominal world)."""
    inner = run.config.get('config', {})
    worlds = inner.get('robust_worlds') if isinstance(inner, dict) else None
    try:
        return int(worlds or 0)
    except (TypeError, ValueError):
        raise AnalysisInputError(f'{run.directory / RUN_CONFIG_FILE}: robust_worlds must be '
                                 'an integer') from None


def scored_as(run: RunStatistics, generation: int) -> ScoredAs:
    """The trials in which ``run`` scored the genomes of ``generation``: its nominal world, or,
    in robust mode, the perturbed worlds of that generation (of generation 0 when they are
    fixed), on the engines it named, on the open plane during incremental evolution's first
    stage; a genome's recorded fitness is ``statistic`` over them."""
    from snakebot_ros.evolution.run import generation_world_seeds
    from snakebot_ros.perturb import PerturbationError, load_perturbation_set
    from snakebot_ros.sim.robust import on_engines, perturbed_trials
    from snakebot_ros.evolution.config import OPEN_STAGE_SCENE
    trial = trial_config(run)
    inner = run.config.get('config', {})
    inner = inner if isinstance(inner, dict) else {}
    path = run.directory / RUN_CONFIG_FILE
    open_stage = inner.get('open_stage', 0)
    if isinstance(open_stage, int) and generation < open_stage:
        trial = dataclasses.replace(trial, scene=OPEN_STAGE_SCENE)  # incremental: first stage
    worlds = robust_worlds(run)
    if not worlds:
        return ScoredAs(trials=(trial,), statistic='mean')
    seed = run.config.get('seed')  # the run's own seed, which its worlds are drawn by
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise AnalysisInputError(f'{path}: no integer seed of the run')
    seeds = generation_world_seeds(seed, generation if inner.get('robust_fresh', True) else 0,
                                   worlds)
    name = str(inner.get('perturbation_set', 'default'))
    try:
        perturbations = load_perturbation_set(name)
    except (OSError, PerturbationError) as error:
        raise AnalysisInputError(f'{path}: perturbation set {name!r} unusable ({error})') from None
    trials = on_engines(perturbed_trials(trial, perturbations, seeds),
                        list(inner.get('robust_engines') or []))
    return ScoredAs(trials=tuple(trials), statistic=str(inner.get('robust_statistic', 'mean')),
                    seeds=tuple(seeds), perturbation_set=name)


def replay_as_scored(run: RunStatistics, genome: Any, generation: int) -> float:
    """``genome``'s fitness as ``run`` scored it in ``generation`` (``scored_as``), simulated
    again here, one trial after another: equal to the recorded fitness for a run of this code's
    physics, since every trial is deterministic."""
    from snakebot_ros.evolution.executors import ROBUST_STATISTICS
    from snakebot_ros.sim.trial import run_trial
    how = scored_as(run, generation)
    fitness = [run_trial(genome, trial, full_trace=False).fitness for trial in how.trials]
    return ROBUST_STATISTICS[how.statistic](fitness, [t.physics.engine for t in how.trials])
