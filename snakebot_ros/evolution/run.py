"""The generational loop, its checkpoints, and an experiment of several runs on disk.

A run is a pure function of its configuration and seed. Generation g draws everything it needs
from its own generator, ``numpy.random.default_rng([seed, g])``, before any trial is dispatched,
and trials are deterministic, so neither the number of workers nor the executor nor an
interruption changes the result. After every generation the run's files are rewritten and the
checkpoint is replaced last, atomically: it is the commit point that ``--resume`` starts from.

The files of an experiment and its run folders, and their names, are those of
:mod:`snakebot_ros.evolution.stats`, the format's one home (the names are re-exported here
for the modules that have always imported them from this one).
"""
from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from snakebot_ros.config import ENGINES, TrialConfig
from snakebot_ros.evolution.cache import FitnessCache, TrialKey
from snakebot_ros.evolution.config import (OPEN_STAGE_SCENE, ConfigError, EvolutionConfig,
                                           method_problem, resolve)
from snakebot_ros.evolution.executors import Executor, TrialOutcome, score_over_worlds
from snakebot_ros.evolution.holdout import select_on_holdout
from snakebot_ros.evolution.operators import (breed, elite_indices, initial_population,
                                              with_rate_limit)
from snakebot_ros.evolution.stats import (
    ADAPTATION_FILE,
    ADAPTATION_PLOT_FILE,
    BEST_FILE,
    CHECKPOINT_FILE,
    EXPERIMENT_FILE,
    GENERATIONS_FILE,
    OTHER_ENGINE_FILE,
    ROBUST_FILE,
    RUN_CONFIG_FILE,
    RUN_FILE,
    RUN_FOLDER_GLOB,
    SELECTED_FILE,
    GenerationStats,
    RunSummary,
    best_of_generation_file,
    run_folder_name,
    write_generations,
    write_summary,
)
from snakebot_ros.files import code_version, read_json_object, write_json
from snakebot_ros.genome import Genome, genome_from_dict, save_genome
from snakebot_ros.perturb import DEFAULT_SET, load_perturbation_set, world_seeds
from snakebot_ros.physics.engine import engine_problem
from snakebot_ros.sim.robust import (ROBUST_SUCCESS_WORLDS, on_engines, perturbed_trials,
                                     robust_score)

if TYPE_CHECKING:
    from snakebot_ros.evolution.cmaes import CmaesState
    from snakebot_ros.sim.controllers.base import ControllerSpec

EXPERIMENT_FORMAT = 'snakebot-evolution/1'
CHECKPOINT_FORMAT = 'snakebot-evolution-checkpoint/1'
RUN_FORMAT = 'snakebot-run/1'
OPTION_NAMES = ('preset', 'runs', 'seed', 'population', 'generations', 'trial_periods',
                'engine', 'robust_worlds', 'perturbation_set', 'scene', 'limp', 'stuck',
                'start_from', 'robust_fresh', 'wave_seeds', 'max_rate', 'robust_engines',
                'robust_statistic', 'time_unit', 'mutation_per', 'selection', 'open_stage',
                'method', 'family', 'sigma0', 'budget', 'fitness_reading', 'steered_start',
                'wall_terminals')
"""The ``evolver`` options that decide an experiment's result (workers and executor do not)."""
OPTION_FLAGS = {'robust_worlds': '--robust', 'perturbation_set': '--perturb-set',
                'start_from': '--resume-from', 'robust_fresh': '--robust-fixed',
                'fitness_reading': '--fitness', 'steered_start': '--start-from'}
"""The command-line flags of the options whose name is not the flag's."""
UNSET_CMAES_OPTIONS = {'family': '', 'sigma0': 0.0, 'budget': 0, 'steered_start': ''}
"""What a GP experiment records for the options only CMA-ES reads."""


def generation_rng(seed: int, generation: int) -> np.random.Generator:
    """The generator of one generation of one run: a function of (seed, generation) only."""
    return np.random.default_rng([seed, generation])


def run_directory(out: Path, run: int) -> Path:
    """Directory of run ``run`` (0-based) of the experiment in ``out``."""
    return out / run_folder_name(run)


class Progress(Protocol):
    """What the loop tells whoever shows progress (a bar, log lines, or nobody)."""

    def generation_started(self, run: int, generation: int, trials: int,
                           known: Sequence[float], trials_after: int) -> None:
        """A generation dispatches ``trials`` trials; ``known`` fitness values need none;
        about ``trials_after`` more trials follow in the experiment (an upper bound)."""

    def trial_done(self, outcome: TrialOutcome) -> None:
        """One trial finished."""

    def generation_done(self, run: int, stats: GenerationStats, stop: str) -> None:
        """The generation is written; ``stop`` is why the run ends, or empty."""


class NoProgress:
    """Progress shown to nobody (library use and tests)."""

    def generation_started(self, run: int, generation: int, trials: int,
                           known: Sequence[float], trials_after: int) -> None:
        """Nothing."""

    def trial_done(self, outcome: TrialOutcome) -> None:
        """Nothing."""

    def generation_done(self, run: int, stats: GenerationStats, stop: str) -> None:
        """Nothing."""


@dataclass(frozen=True)
class RunState:
    """A run after its last completed generation: what the checkpoint holds."""

    run: int
    seed: int
    generation: int
    population: tuple[Genome, ...]
    """The generation's individuals, each with its fitness."""
    best: Genome
    """Best genome of the run so far, with fitness."""
    best_generation: int
    improved: int
    """Last generation in which the run's best fitness strictly improved."""
    rows: tuple[GenerationStats, ...]
    stop: str = ''
    """Why the run ended (``generations``, ``stagnation``), or empty while it goes on."""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form of the checkpoint."""
        return {
            'format': CHECKPOINT_FORMAT, 'run': self.run, 'seed': self.seed,
            'generation': self.generation, 'stop': self.stop,
            'best_generation': self.best_generation, 'improved': self.improved,
            'best': self.best.to_dict(),
            'population': [genome.to_dict() for genome in self.population],
            'rows': [row.to_dict() for row in self.rows],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str,
                  max_range_cm: float) -> RunState:
        """Inverse of ``to_dict``; genomes are checked like any genome file."""
        if data.get('format') != CHECKPOINT_FORMAT:
            raise ConfigError(f'{source}: not a checkpoint ({CHECKPOINT_FORMAT})')

        def genome(item: Any) -> Genome:
            loaded = genome_from_dict(item, source=source, max_range_cm=max_range_cm)
            if loaded.fitness is None:
                raise ConfigError(f'{source}: a checkpointed genome has no fitness')
            return loaded

        return cls(run=int(data['run']), seed=int(data['seed']),
                   generation=int(data['generation']),
                   population=tuple(genome(item) for item in data['population']),
                   best=genome(data['best']), best_generation=int(data['best_generation']),
                   improved=int(data['improved']),
                   rows=tuple(GenerationStats.from_dict(row) for row in data['rows']),
                   stop=str(data['stop']))

    def summary(self, config: EvolutionConfig) -> RunSummary:
        """The run's row of the experiment summary."""
        return RunSummary.of(run=self.run, seed=self.seed, stop=self.stop, best=self.best,
                             best_generation=self.best_generation, rows=self.rows,
                             success_fitness=config.success_fitness,
                             success_generations=config.success_generations)


def load_checkpoint(directory: Path, config: EvolutionConfig,
                    run: int) -> RunState | CmaesState | None:
    """The run's checkpoint, or None when it has none; ``ConfigError`` if it is not this run's.
    A CMA-ES run's is a :class:`~snakebot_ros.evolution.cmaes.CmaesState`."""
    if config.method == 'cmaes':
        from snakebot_ros.evolution.cmaes import load_state
        return load_state(directory, config, run)
    path = directory / CHECKPOINT_FILE
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        if not isinstance(data, dict):
            raise ValueError('not a JSON object')
        state = RunState.from_dict(data, source=str(path), max_range_cm=config.max_range_cm)
    except json.JSONDecodeError as error:
        # Checkpoints are replaced atomically: a file that is not JSON was damaged afterwards.
        raise ConfigError(f'{path}: damaged checkpoint, not valid JSON (line {error.lineno}, '
                          f'column {error.colno}: {error.msg}): it was cut off or changed after '
                          'the evolver wrote it') from None
    except KeyError as error:
        raise ConfigError(f'{path}: damaged checkpoint (no {error.args[0]!r} field)') from None
    except (OSError, ValueError, TypeError) as error:
        reason = str(error).removeprefix(f'{path}: ')
        raise ConfigError(f'{path}: unreadable checkpoint ({reason})') from None
    if state.run != run or state.seed != config.run_seed(run):
        raise ConfigError(f'{path}: checkpoint of run {state.run} seed {state.seed}, expected '
                          f'run {run} seed {config.run_seed(run)}')
    return state


def _gp_state(state: RunState | CmaesState | None) -> RunState | None:
    """A GP run's checkpoint as the GP loop needs it."""
    assert state is None or isinstance(state, RunState)
    return state


def trial_provenance(trial: TrialConfig) -> dict[str, Any]:
    """What a genome file records of the trial that scored it, beside its run (SPEC 9): the
    engine always, the scene and the damaged actuators when they are not the defaults (so
    that a corridor genome's file is as it always was). Every reader replays the genome so
    unless told otherwise (:func:`snakebot_ros.cli.common.genome_trial`)."""
    recorded: dict[str, Any] = {'engine': trial.physics.engine}
    if trial.scene != TrialConfig().scene:
        recorded['scene'] = trial.scene
    if trial.world.limp_actuators:
        recorded['limp'] = list(trial.world.limp_actuators)
    if trial.world.stuck_actuators:
        recorded['stuck'] = list(trial.world.stuck_actuators)
    return recorded


def _with_provenance(genome: Genome, run: int, generation: int, seed: int,
                     trial: TrialConfig) -> Genome:
    made = (genome.provenance or {}).get('operators')
    return dataclasses.replace(genome, provenance={
        'run': run, 'generation': generation, 'seed': seed, **trial_provenance(trial),
        **({'operators': made} if made else {})})


def _write_outputs(directory: Path, state: RunState, config: EvolutionConfig) -> None:
    """Rewrite the files derived from the state; the checkpoint goes last (the commit point)."""
    best_now = state.population[elite_indices(
        [float(genome.fitness or 0.0) for genome in state.population], 1)[0]]
    save_genome(_with_provenance(best_now, state.run, state.generation, state.seed,
                                 stage_trial(config, state.generation)),
                directory / best_of_generation_file(state.generation),
                max_range_cm=config.max_range_cm)
    save_genome(_with_provenance(state.best, state.run, state.best_generation, state.seed,
                                 stage_trial(config, state.best_generation)),
                directory / BEST_FILE, max_range_cm=config.max_range_cm)
    write_generations(directory / GENERATIONS_FILE, state.rows)
    write_json(directory / RUN_FILE, run_record(state))
    write_json(directory / CHECKPOINT_FILE, state.to_dict())


def run_record(state: RunState | CmaesState) -> dict[str, Any]:
    """What ``run.json`` holds: the run's status without its population."""
    return {'format': RUN_FORMAT, 'run': state.run, 'seed': state.seed,
            'generations': state.generation + 1, 'stop': state.stop,
            'best_fitness': state.best.fitness, 'best_generation': state.best_generation,
            'improved': state.improved,
            'evaluations': sum(row.evaluations for row in state.rows),
            'seconds': round(sum(row.seconds for row in state.rows), 3)}


def read_run_record(directory: Path) -> dict[str, Any] | None:
    """A run folder's status: its ``run.json``, or, for a folder written before there was one,
    the same fields taken from its checkpoint; None when it has neither. ``ConfigError``
    naming the file and the field when the one it has is damaged."""
    path = directory / RUN_FILE
    if path.is_file():
        try:
            data = json.loads(path.read_text(encoding='utf-8'))
        except (OSError, ValueError) as error:
            raise ConfigError(f'{path}: unreadable ({error})') from None
        if not isinstance(data, dict) or data.get('format') != RUN_FORMAT:
            raise ConfigError(f'{path}: not a {RUN_FORMAT} record')
        for name, kind in (('run', int), ('seed', int), ('generations', int), ('stop', str),
                           ('best_generation', int), ('evaluations', int)):
            if not isinstance(data.get(name), kind) or isinstance(data.get(name), bool):
                raise ConfigError(f'{path}: {name} must be {kind.__name__}, got '
                                  f'{data.get(name)!r}')
        if not isinstance(data.get('best_fitness'), (int, float)):
            raise ConfigError(f'{path}: best_fitness must be a number, got '
                              f'{data.get("best_fitness")!r}')
        return data
    checkpoint = directory / CHECKPOINT_FILE
    if not checkpoint.is_file():
        return None
    # Only the status fields are read: the population is the resume's business.
    try:
        data = json.loads(checkpoint.read_text(encoding='utf-8'))
        best = data.get('best') or {}
        rows = data.get('rows') or []
        return {'format': RUN_FORMAT, 'run': int(data.get('run', -1)),
                'seed': int(data['seed']), 'generations': int(data['generation']) + 1,
                'stop': str(data.get('stop') or ''),
                'best_fitness': float(best['fitness']),
                'best_generation': int(data.get('best_generation', -1)),
                'improved': int(data.get('improved', -1)),
                'evaluations': sum(int(row['evaluations']) for row in rows),
                'seconds': round(sum(float(row['seconds']) for row in rows), 3)}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise ConfigError(f'{checkpoint}: damaged checkpoint ({error!r})') from None


def trials_per_run(config: EvolutionConfig, generations: int | None = None) -> int:
    """Upper bound of the trials of ``generations`` generations of a run (default: all): the
    GP's genomes (``EvolutionConfig.genomes_per_run``) or CMA-ES's candidates, each one trial
    per robust world."""
    worlds = max(1, config.robust_worlds)
    if config.method == 'cmaes' and config.cmaes is not None:
        count = config.generations if generations is None else generations
        return min(config.cmaes.budget, count * config.population) * worlds
    return config.genomes_per_run(generations) * worlds


def stage_trial(config: EvolutionConfig, generation: int) -> TrialConfig:
    """The trial of a generation: the open plane during incremental evolution's first stage,
    the configuration's own otherwise."""
    if generation < config.open_stage:
        return dataclasses.replace(config.trial, scene=OPEN_STAGE_SCENE)
    return config.trial


def evolve_generation(state: RunState | None, config: EvolutionConfig, run: int,
                      executor: Executor, progress: Progress, trials_after: int,
                      cache: FitnessCache | None = None) -> RunState:
    """Make, evaluate and account for the next generation of a run (the first if no state).

    ``cache`` is the run's :class:`~snakebot_ros.evolution.cache.FitnessCache`, kept from one
    generation to the next by the caller: a genome whose trial was scored before (in this run,
    in the same trial configuration) is not simulated again. Without one, only the previous
    generation's scores are known.
    """
    started = time.perf_counter()
    seed = config.run_seed(run)
    generation = 0 if state is None else state.generation + 1
    rng = generation_rng(seed, generation)
    trial = stage_trial(config, generation)
    # The first generation of incremental evolution's second stage: the last open-plane
    # population as it is, to be scored anew in the scene.
    switch = state is not None and generation == config.open_stage
    # Fresh worlds every generation: nothing is known from another generation, elites included.
    fresh = bool(config.robust_worlds and config.robust_fresh)
    cache = FitnessCache() if cache is None or fresh else cache
    known = cache.table(trial)
    if state is None:
        candidates = (initial_population(rng, config) if not config.start_from
                      else adapted_population(config))
    elif switch:
        assert state is not None
        candidates = [dataclasses.replace(genome, fitness=None) for genome in state.population]
    else:
        parents = list(state.population)
        fitness = [float(genome.fitness or 0.0) for genome in parents]
        candidates = breed(parents, fitness, rng, config)
        if not fresh:
            # The parents' own scores (a resumed run's cache starts with them).
            for key, value in zip(cache.keys(parents, trial), fitness, strict=True):
                known.setdefault(key, value)
    keys = cache.keys(candidates, trial)
    dispatch: dict[TrialKey, int] = {}
    for index, key in enumerate(keys):
        if key not in known and key not in dispatch:
            dispatch[key] = index
    progress.generation_started(run, generation, len(dispatch) * max(1, config.robust_worlds),
                                [known[key] for key in keys if key in known], trials_after)
    unique = [candidates[index] for index in dispatch.values()]
    outcomes = score_genomes(unique, config, trial, seed, generation, executor, progress)
    check_failures(outcomes, run, generation)
    results: dict[TrialKey, TrialOutcome] = dict(zip(dispatch, outcomes, strict=True))
    population = tuple(
        dataclasses.replace(genome, fitness=known[key] if key in known else
                            results[key].fitness)
        for genome, key in zip(candidates, keys, strict=True))
    for key, outcome in results.items():
        if not outcome.failed:
            known[key] = outcome.fitness
    values = [float(genome.fitness or 0.0) for genome in population]
    best_now = population[elite_indices(values, 1)[0]]
    best, best_generation, improved = best_now, generation, generation
    if state is not None and not switch and \
            not float(best_now.fitness or 0.0) > float(state.best.fitness or 0.0):
        best, best_generation, improved = state.best, state.best_generation, state.improved
    stop = ''
    if generation + 1 >= config.generations:
        stop = 'generations'
    elif generation - improved >= config.stagnation:
        stop = 'stagnation'
    row = GenerationStats.of(
        generation, values, best_now.size, len(dispatch), time.perf_counter() - started,
        blew_up=sum(outcome.blew_up for outcome in outcomes),
        failed=sum(outcome.failed for outcome in outcomes))
    rows = (() if state is None else state.rows) + (row,)
    return RunState(run=run, seed=seed, generation=generation, population=population,
                    best=best, best_generation=best_generation, improved=improved, rows=rows,
                    stop=stop)


class ExperimentError(RuntimeError):
    """An experiment that cannot go on (most trials of a generation failed to run)."""


def adapted_population(config: EvolutionConfig) -> list[Genome]:
    """Generation 0 of an adaptation: the last population of ``config.start_from`` (its
    fitness forgotten: every genome is scored again in the new scene and world)."""
    path = Path(config.start_from) / CHECKPOINT_FILE
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        state = RunState.from_dict(data, source=str(path), max_range_cm=config.max_range_cm)
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ConfigError(f'--resume-from {config.start_from}: no usable checkpoint '
                          f'({error})') from None
    # A tree holding a wall terminal is valid only with the option it was evolved with.
    recorded = {genome.walls for genome in state.population} - {None}
    if recorded and recorded != {config.walls}:
        raise ConfigError(f'--resume-from {config.start_from}: its genomes have the wall '
                          'terminals (controller.walls) ' + (
                              'with other settings than this experiment'
                              if config.walls is not None else
                              'and this experiment has not: give --wall-terminals'))
    # Re-scored by this experiment's reading, whichever the population was evolved by.
    population = with_rate_limit([dataclasses.replace(genome, fitness=None,
                                                      fitness_reading=config.fitness_reading)
                                  for genome in state.population], config)
    if len(population) != config.population:
        raise ConfigError(f'--resume-from {config.start_from}: its population is '
                          f"{len(population)}, this experiment's {config.population}")
    return population


def generation_world_seeds(seed: int, generation: int, count: int) -> list[int]:
    """Seeds of the perturbed worlds of one generation of robust mode (run seed, generation)."""
    return [(seed * 1000 + generation) * 1000 + i for i in range(count)]


def generation_trials(config: EvolutionConfig, trial: TrialConfig, seed: int,
                      generation: int) -> list[TrialConfig]:
    """The trials in which generation ``generation`` of the run with seed ``seed`` scores each
    of its genomes: ``trial`` itself, or in robust mode the generation's perturbed worlds of it
    (generation 0's when they are fixed), spread over ``robust_engines``."""
    if not config.robust_worlds:
        return [trial]
    perturbations = load_perturbation_set(config.perturbation_set)
    seeds = generation_world_seeds(seed, generation if config.robust_fresh else 0,
                                   config.robust_worlds)
    return on_engines(perturbed_trials(trial, perturbations, seeds), config.robust_engines)


def score_genomes(genomes: Sequence[ControllerSpec], config: EvolutionConfig, trial: TrialConfig,
                  seed: int, generation: int, executor: Executor,
                  progress: Progress) -> list[TrialOutcome]:
    """Each genome's outcome as generation ``generation`` of the run with seed ``seed`` scores
    it (both methods score their genomes here): one trial of ``trial``, or in robust mode its
    fitness over the generation's worlds (:func:`generation_trials`) summed up by the robust
    statistic."""
    if not config.robust_worlds:
        return executor.map(list(genomes), trial,
                            on_done=lambda _, outcome: progress.trial_done(outcome))
    return _robust_outcomes(genomes, config, trial, seed, generation, executor, progress)


def _robust_outcomes(genomes: Sequence[ControllerSpec], config: EvolutionConfig,
                     trial: TrialConfig, seed: int, generation: int, executor: Executor,
                     progress: Progress) -> list[TrialOutcome]:
    """Each genome's fitness over the generation's perturbed worlds of ``trial``, summed up by
    the robust statistic, as one outcome."""
    return score_over_worlds(executor, genomes, generation_trials(config, trial, seed,
                                                                  generation),
                             statistic=config.robust_statistic,
                             on_done=lambda _, outcome: progress.trial_done(outcome))


def check_failures(outcomes: Sequence[TrialOutcome], run: int, generation: int) -> None:
    """Stop the experiment, resumable, when most trials of a generation could not run at all
    (:class:`ExperimentError`)."""
    failed = sum(outcome.failed for outcome in outcomes)
    if failed > max(2, len(outcomes) // 2):
        # Trials that cannot run at all (a broken install, workers on other code) would make
        # a run of zeros that looks like a result: stop, resumable, and say why.
        message = next(outcome.message for outcome in outcomes if outcome.failed)
        raise ExperimentError(f'run {run} generation {generation}: {failed} of {len(outcomes)} '
                              f'trials failed ({message}); fix the cause and --resume')


def write_run_config(directory: Path, config: EvolutionConfig, run: int) -> None:
    """A new run's ``config.json``: its configuration, index, seed and code."""
    write_json(directory / RUN_CONFIG_FILE, {'run': run, 'seed': config.run_seed(run),
                                             'code': code_version(),
                                             'config': config.to_dict()})


def record_resume(directory: Path, generation: int) -> None:
    """Add the code that goes on from ``generation`` to the run's ``config.json`` (whose
    ``code`` is the code it started with): trials are deterministic within one code, so a run
    resumed on another must say so."""
    path = directory / RUN_CONFIG_FILE
    record = read_json_object(path)
    if record is None:
        return
    record['resumed'] = [*record.get('resumed', []),
                         {'generation': generation, 'code': code_version()}]
    write_json(path, record)


def continue_run(config: EvolutionConfig, run: int, directory: Path, executor: Executor, *,
                 progress: Progress | None = None, trials_after: int = 0,
                 stop_after: int | None = None) -> RunState | CmaesState:
    """Run (or continue, from its checkpoint) run ``run`` of an experiment in ``directory`` by
    the configuration's method: :func:`run_evolution` for the GP,
    :func:`snakebot_ros.evolution.cmaes.run_cmaes` for CMA-ES (same arguments)."""
    if config.method == 'cmaes':
        from snakebot_ros.evolution.cmaes import run_cmaes
        return run_cmaes(config, run, directory, executor, progress=progress,
                         trials_after=trials_after, stop_after=stop_after)
    return run_evolution(config, run, directory, executor, progress=progress,
                         trials_after=trials_after, stop_after=stop_after)


def run_evolution(config: EvolutionConfig, run: int, directory: Path, executor: Executor, *,
                  progress: Progress | None = None, trials_after: int = 0,
                  stop_after: int | None = None) -> RunState:
    """Run (or continue, from its checkpoint) run ``run`` of a GP experiment in ``directory``.

    Returns the final state. ``trials_after`` (trials of later runs) only feeds the estimate of
    time left; ``stop_after`` ends the call after that many new generations, leaving the run
    resumable (for tests and benchmarks).
    """
    if config.method != 'gp':
        raise ConfigError(f'--method {config.method}: not a GP run (continue_run runs it)')
    progress = progress or NoProgress()
    directory.mkdir(parents=True, exist_ok=True)
    state = _gp_state(load_checkpoint(directory, config, run))
    if state is None:
        write_run_config(directory, config, run)
    else:
        # A kill after some files of the next generation were written leaves them newer than
        # the checkpoint: put back those derived from it (later best_gen files get rewritten).
        _write_outputs(directory, state, config)
        if not state.stop:
            record_resume(directory, state.generation + 1)
    done = 0
    cache = FitnessCache()
    while state is None or not state.stop:
        if stop_after is not None and done >= stop_after:
            break
        generation = 0 if state is None else state.generation + 1
        later = trials_per_run(config) - trials_per_run(config, generation + 1) + trials_after
        state = evolve_generation(state, config, run, executor, progress, later, cache)
        _write_outputs(directory, state, config)
        progress.generation_done(run, state.rows[-1], state.stop)
        done += 1
    assert state is not None
    return state


# -- an experiment on disk ----------------------------------------------------------------------
@dataclass(frozen=True)
class Experiment:
    """A checked experiment ready to run: its directory, options and configuration."""

    out: Path
    options: dict[str, Any]
    """All of OPTION_NAMES with their values."""
    config: EvolutionConfig
    resume: bool

    def record(self) -> dict[str, Any]:
        """What ``experiment.json`` holds."""
        record = {'format': EXPERIMENT_FORMAT, 'options': self.options,
                  'code': code_version(), 'config': self.config.to_dict()}
        if self.config.method == 'cmaes':
            import cma

            from snakebot_ros.evolution.cmaes import family_of_config
            record['family'] = family_of_config(self.config).describe()
            record['cma_version'] = cma.__version__
        return record


def _as_json(data: Any) -> Any:
    return json.loads(json.dumps(data))


def _recorded_in(recorded: Any, current: Any) -> bool:
    """Whether every setting ``recorded`` holds has the same value in ``current``. Settings a
    later version added are not in the record; the options resolve them to their defaults,
    which keep the behaviour the experiment was made with."""
    if isinstance(recorded, dict) and isinstance(current, dict):
        return all(key in current and _recorded_in(value, current[key])
                   for key, value in recorded.items())
    return bool(recorded == current)


def plan_experiment(out: Path, options: dict[str, Any], *, resume: bool) -> Experiment:
    """Check the options against ``out`` without writing anything (``ConfigError`` if wrong).

    ``options`` maps each of OPTION_NAMES to a value or None (not given). A new experiment
    needs ``out`` to be absent or empty. ``resume`` needs an experiment with at least one
    checkpoint in ``out``; options given must equal the experiment's, and today's defaults must
    still resolve them to the recorded configuration, or the result could not be identical.
    """
    record_path = out / EXPERIMENT_FILE
    if not resume:
        if out.exists() and not out.is_dir():
            raise ConfigError(f'--out {out} is a file, not a directory')
        if out.is_dir() and any(out.iterdir()):
            if record_path.exists():
                raise ConfigError(f'--out {out} already holds another experiment; pass '
                                  '--resume to continue it, or choose an empty or new '
                                  'directory')
            raise ConfigError(f'--out {out} already holds files that are not an experiment '
                              f'({EXPERIMENT_FILE} missing); choose an empty or new directory')
        problem = method_problem(options)
        if problem:
            raise ConfigError(problem)
        config = _with_start_point(resolve(options.get('preset') or 'quick', **{
            name: options.get(name) for name in OPTION_NAMES if name != 'preset'}))
        return Experiment(out, _filled(options.get('preset') or 'quick', config), config, False)
    if not record_path.exists():
        raise ConfigError(f'--resume: {out} holds no experiment ({EXPERIMENT_FILE} missing)')
    try:
        record = json.loads(record_path.read_text(encoding='utf-8'))
        stored = dict(record['options'])
        # Experiments recorded before the engine was an option ran on PyBullet.
        stored.setdefault('engine', 'pybullet')
        stored.setdefault('robust_worlds', 0)
        stored.setdefault('perturbation_set', 'default')
        for name, default in (('scene', 'corridor'), ('limp', []), ('stuck', []),
                              ('start_from', ''), ('robust_fresh', True), ('wave_seeds', 0.0),
                              ('max_rate', 0.0), ('robust_engines', []),
                              ('robust_statistic', 'mean'), ('time_unit', 'second'),
                              ('mutation_per', 'offspring'), ('selection', 'copy'),
                              ('open_stage', 0), ('method', 'gp'),
                              ('fitness_reading', 'displacement'), ('wall_terminals', False),
                              *UNSET_CMAES_OPTIONS.items()):
            stored.setdefault(name, default)
        if record.get('format') != EXPERIMENT_FORMAT or set(stored) != set(OPTION_NAMES):
            raise ValueError(f'not a {EXPERIMENT_FORMAT} record')
        if not isinstance(record.get('config'), dict):
            raise ValueError('no "config" object')
        # Each option of the type a new experiment records (a number may be an integer).
        for name, value in _filled('quick', resolve('quick')).items():
            kind = type(value)
            if isinstance(stored[name], bool) != (kind is bool) or not isinstance(
                    stored[name], (int, float) if kind is float else kind):
                raise ValueError(f'options.{name}: {stored[name]!r} is not '
                                 + {bool: 'true or false', int: 'an integer', float: 'a number',
                                    str: 'a string', list: 'a list'}[kind])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ConfigError(f'--resume: {record_path} is unreadable ({error})') from None
    if not any(path.is_file() for path in out.glob(f'{RUN_FOLDER_GLOB}/{CHECKPOINT_FILE}')):
        raise ConfigError(f'--resume: {out} holds no checkpoint yet; remove it and start '
                          'again, or choose another --out')
    for name in OPTION_NAMES:
        given = options.get(name)
        if given is not None and given != stored[name]:
            flag = OPTION_FLAGS.get(name, '--' + name.replace('_', '-'))
            raise ConfigError(f"--resume: {flag} {given} differs from the experiment's "
                              f'{stored[name]}; leave it out to continue the experiment')
    try:
        config = _with_start_point(resolve(stored['preset'], **{
            name: stored[name] for name in OPTION_NAMES if name != 'preset'}))
    except (ValueError, TypeError) as error:  # ConfigError among them
        raise ConfigError(f'--resume: the options recorded in {record_path} cannot run '
                          f'({error})') from None
    if not _recorded_in(record['config'], _as_json(config.to_dict())):
        raise ConfigError(f'--resume: the configuration recorded in {record_path} differs from '
                          'what its options give with this version; it cannot be continued '
                          'identically')
    for run in range(config.runs):
        load_checkpoint(run_directory(out, run), config, run)  # a damaged one is refused now
    return Experiment(out, dict(stored), config, True)


def _filled(preset: str, config: EvolutionConfig) -> dict[str, Any]:
    return {'preset': preset, 'runs': config.runs, 'seed': config.seed,
            'population': config.population, 'generations': config.generations,
            'trial_periods': config.trial.periods, 'engine': config.trial.physics.engine,
            'robust_worlds': config.robust_worlds, 'perturbation_set': config.perturbation_set,
            'scene': config.trial.scene, 'limp': list(config.trial.world.limp_actuators),
            'stuck': list(config.trial.world.stuck_actuators), 'start_from': config.start_from,
            'robust_fresh': config.robust_fresh, 'wave_seeds': config.operators.wave_seeds,
            'max_rate': config.max_rate_deg_s, 'robust_engines': list(config.robust_engines),
            'robust_statistic': config.robust_statistic, 'time_unit': config.time_unit,
            'mutation_per': config.operators.mutation_per,
            'selection': config.operators.selection, 'open_stage': config.open_stage,
            'method': config.method, 'fitness_reading': config.fitness_reading,
            'wall_terminals': config.walls is not None,
            **({'family': config.cmaes.family, 'sigma0': config.cmaes.sigma0,
                'budget': config.cmaes.budget, 'steered_start': config.cmaes.steered_start}
               if config.cmaes is not None
               else UNSET_CMAES_OPTIONS)}


def _with_start_point(config: EvolutionConfig) -> EvolutionConfig:
    """A CMA-ES configuration started at the point its ``start_from`` names; any other
    configuration as it is (a GP adaptation reads its population when it starts)."""
    if config.method != 'cmaes':
        return config
    from snakebot_ros.evolution.cmaes import with_start_point
    return with_start_point(config)


def run_experiment(experiment: Experiment, executor: Executor, *,
                   progress: Progress | None = None,
                   on_run_done: Callable[[RunState | CmaesState], None] | None = None,
                   holdout_worlds: int = 0, holdout_set: str | None = None,
                   announce: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run every run of the experiment not yet finished, then write the summary; return it.
    With ``holdout_worlds``, every finished run's answer is also chosen on that many holdout
    worlds (:mod:`snakebot_ros.evolution.holdout`) drawn from ``holdout_set`` (None: the
    experiment's own perturbation set), which does not change the runs. ``announce`` is told,
    one line each, what is scored after a run's last generation (its best on the other engines
    and in perturbed worlds), which takes a while and shows no generation's progress."""
    def told(run: int) -> Callable[[str], None] | None:
        if announce is None:
            return None
        say = announce
        return lambda text: say(f'run {run:02d}: {text}')

    config, out = experiment.config, experiment.out
    out.mkdir(parents=True, exist_ok=True)
    if not experiment.resume:
        write_json(out / EXPERIMENT_FILE, experiment.record())
    summaries: list[RunSummary] = []
    transfers: list[dict[str, Any]] = []
    robust: list[dict[str, Any]] = []
    holdouts: list[dict[str, Any]] = []
    for run in range(config.runs):
        directory = run_directory(out, run)
        state = load_checkpoint(directory, config, run)
        if state is None or not state.stop:
            later = trials_per_run(config) * (config.runs - run - 1)
            state = continue_run(config, run, directory, executor, progress=progress,
                                 trials_after=later)
        summaries.append(state.summary(config))
        transfers.append(rescore_in_other_engines(directory, state, config, executor,
                                                  announce=told(run)))
        robust.append(check_robustness(directory, state, config, executor, transfers[-1],
                                       announce=told(run)))
        if holdout_worlds:
            holdouts.append(select_on_holdout(
                directory, trial=config.trial, seed=state.seed, generations=len(state.rows),
                perturbation_set=holdout_set or config.perturbation_set,
                engines=config.robust_engines,
                other=other_engine(config.trial.physics.engine), worlds=holdout_worlds,
                executor=executor, max_range_cm=config.max_range_cm, announce=told(run)))
        if config.start_from and isinstance(state, RunState):
            write_adaptation(directory, state, config)
        if on_run_done is not None:
            on_run_done(state)
    return write_summary(out, summaries, config=config.to_dict(),
                         success_fitness=config.success_fitness,
                         success_generations=config.success_generations,
                         extra={'other_engine': transfers, 'robust': robust,
                                'robust_successes': sum(r['robust_success'] for r in robust),
                                'robust_success_rule': ROBUST_RULE,
                                **({'holdout': [_holdout_summary(run, record)
                                                for run, record in enumerate(holdouts)]}
                                   if holdouts else {})})


def _holdout_summary(run: int, record: dict[str, Any]) -> dict[str, Any]:
    """A run's holdout choice as the experiment summary lists it."""
    row = record['rows'][record['selected']]
    return {'run': run, 'genome': f'{run_directory(Path(), run).name}/{SELECTED_FILE}',
            'generation': record['selected_generation'], 'fitness': row['fitness'],
            'holdout_score': row['holdout_score'], 'failed': record.get('failed', 0),
            'checks': record['checks']}


def write_adaptation(directory: Path, state: RunState, config: EvolutionConfig) -> None:
    """How an adaptation run recovered: the source run's best fitness (in its own world), the
    best of generation 0 in the new scene or damage, the best at the end, and the share of the
    lost fitness won back (``adaptation.json`` and ``adaptation.png``)."""
    source = json.loads((Path(config.start_from) / BEST_FILE).read_text(encoding='utf-8'))
    before = float(source.get('fitness') or 0.0)
    bests = [row.best for row in state.rows]
    damaged, final = bests[0], float(state.best.fitness or 0.0)
    lost = before - damaged
    share = (final - damaged) / lost if lost > 0 else None
    record = {'source': config.start_from, 'source_best': before, 'generation_0_best': damaged,
              'final_best': final, 'generations': len(bests),
              'recovered_share': share,
              'scene': config.trial.scene,
              'limp': list(config.trial.world.limp_actuators),
              'stuck': list(config.trial.world.stuck_actuators)}
    write_json(directory / ADAPTATION_FILE, record)
    import matplotlib.pyplot as plt
    fig = adaptation_figure(bests, before, damaged, share)
    fig.savefig(directory / ADAPTATION_PLOT_FILE, dpi=110)
    plt.close(fig)


def adaptation_figure(bests: Sequence[float], before: float, damaged: float,
                      share: float | None) -> Any:
    """The best of every generation of an adaptation run against the source run's best
    (``before``) and generation 0's (``damaged``), whole generations on the axis: a matplotlib
    ``Figure``, not yet saved."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(range(len(bests)), bests, marker='o', ms=3, label='best of the generation')
    ax.axhline(before, color='green', ls='--', label='source run, before the change')
    ax.axhline(damaged, color='red', ls=':', label='generation 0 after the change')
    ax.set_xlabel('generation')
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel('fitness')
    ax.set_title('Adaptation' + (f': {100 * share:.0f} % of the loss recovered'
                                 if share is not None else ''))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


ROBUST_RULE = (f'median fitness over {ROBUST_SUCCESS_WORLDS} worlds of the default perturbation '
               'set >= 150 on the evolving engine, and >= 150 on every other engine')


def check_robustness(directory: Path, state: RunState | CmaesState, config: EvolutionConfig,
                     executor: Executor, other: dict[str, Any],
                     announce: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Score the run's best genome in 8 worlds of the default perturbation set (seeds
    ``seed * 1000 + i``) on every engine, once, next to it (``robust.json``): with the other
    engines' nominal scores (``other``, from :func:`rescore_in_other_engines`), whether it is a
    robust success (SPEC 8). The other engines' distributions over the same worlds
    (``other_engines_perturbed``) say whether one nominal score is typical of the gait there or
    one draw of a chaotic one; ``other_engine_perturbed`` is that of the engine with the lower
    nominal score, the one the rule turns on. ``announce`` hears one line before the trials,
    when they are run (not when the record is kept)."""
    path = directory / ROBUST_FILE
    others = other_engines(config.trial.physics.engine)
    if path.exists():
        try:
            record: dict[str, Any] = json.loads(path.read_text(encoding='utf-8'))
            if (record.get('genome_fitness') == state.best.fitness
                    and set(record.get('other_engines_perturbed', {})) == set(others)):
                return record
        except (OSError, ValueError):
            pass
    perturbations = load_perturbation_set(DEFAULT_SET)
    seeds = world_seeds(state.seed, ROBUST_SUCCESS_WORLDS)
    if announce is not None:
        engines = (config.trial.physics.engine, *others)
        announce(f'scoring the best in {len(seeds)} perturbed worlds of the {DEFAULT_SET!r} set '
                 f'on {", ".join(engines)} ({len(seeds) * len(engines)} trials)')
    score = robust_score(state.best, config.trial, perturbations, seeds, executor)
    elsewhere: dict[str, dict[str, Any]] = {}
    for engine in others:
        trial = dataclasses.replace(config.trial, physics=dataclasses.replace(
            config.trial.physics, engine=engine))
        elsewhere[engine] = {key: value for key, value in robust_score(
            state.best, trial, perturbations, seeds, executor).to_dict().items()
            if key not in ('perturbation_set', 'seeds')}
    worse = str(other.get('engine') or (others or ('',))[0])
    record = {'run': state.run, 'genome': BEST_FILE, 'genome_fitness': state.best.fitness,
              **score.to_dict(), 'other_engine': worse,
              'other_engine_fitness': other.get('fitness'),
              'other_engine_perturbed': elsewhere.get(worse, {}),
              'other_engines_perturbed': elsewhere,
              'robust_success': bool(score.median >= config.success_fitness
                                     and float(other.get('fitness') or 0.0)
                                     >= config.success_fitness)}
    write_json(path, record)
    return record


def _readings(config: EvolutionConfig, outcome: TrialOutcome) -> dict[str, float]:
    """Both readings of a re-scoring trial, recorded when the experiment's is not the default
    one (a displacement experiment's records stay as they were)."""
    if config.fitness_reading == 'displacement':
        return {}
    return {'fitness_displacement': outcome.fitness_displacement,
            'fitness_path': outcome.fitness_path}


def other_engines(name: str) -> tuple[str, ...]:
    """The engines a result is checked on: all but the one it was made with that can run here
    (:func:`engines_left_out` names the others), in :data:`ENGINES` order."""
    return tuple(engine for engine in ENGINES
                 if engine != name and not engine_problem(engine))


def engines_left_out(name: str) -> dict[str, str]:
    """The other engines than ``name`` that cannot run here, each with why (PyBullet without
    its package, as on Python 3.12; ODE without libode): a result is not checked on them."""
    problems = {engine: engine_problem(engine) for engine in ENGINES if engine != name}
    return {engine: problem.split('; choose another engine')[0]
            for engine, problem in problems.items() if problem}


def other_engine(name: str) -> str:
    """The first of :func:`other_engines`: the one a holdout choice is checked on."""
    return (other_engines(name) or tuple(engine for engine in ENGINES if engine != name))[0]


def rescore_in_other_engines(directory: Path, state: RunState | CmaesState,
                             config: EvolutionConfig, executor: Executor,
                             announce: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Score the run's best genome in each other engine, once, and keep the result next to it
    (``other_engine.json``): the first transfer check of an evolved gait. ``engines`` holds
    every engine's score; the top-level ``engine`` and ``fitness`` are those of the engine
    where the genome scores lowest, which decides whether it transfers. ``announce`` hears one
    line before the trials, when they are run."""
    path = directory / OTHER_ENGINE_FILE
    evolved = config.trial.physics.engine
    others = other_engines(evolved)
    if path.exists():
        try:
            record: dict[str, Any] = json.loads(path.read_text(encoding='utf-8'))
            if (record.get('genome_fitness') == state.best.fitness and not record.get('failed')
                    and set(record.get('engines', {})) == set(others)):
                return record
        except (OSError, ValueError):
            pass  # unreadable: score it again
    trials = [dataclasses.replace(config.trial, physics=dataclasses.replace(
        config.trial.physics, engine=engine)) for engine in others]
    left_out = engines_left_out(evolved)
    if announce is not None:
        for engine, problem in left_out.items():
            announce(f'the best is not scored on {engine}, which cannot run here ({problem})')
        if others:
            announce(f'scoring the best (fitness {float(state.best.fitness or 0.0):.2f} on '
                     f'{evolved}) on {" and ".join(others)}, one nominal trial each')
    outcomes = executor.map([state.best] * len(trials), trials) if trials else []
    scores = {engine: {'fitness': outcome.fitness, 'blew_up': outcome.blew_up,
                       'failed': outcome.failed, 'message': outcome.message,
                       'reached_end': outcome.fitness >= config.success_fitness,
                       # Robust mode across engines scored the gait in this engine's perturbed
                       # worlds during evolution: its nominal world is unseen, the engine is not.
                       'scored_in_evolution': engine in config.robust_engines,
                       **_readings(config, outcome)}
              for engine, outcome in zip(others, outcomes, strict=True)}
    fitness = {engine: outcome.fitness for engine, outcome in zip(others, outcomes, strict=True)}
    worst = min(others, key=fitness.__getitem__) if others else None
    record = {'run': state.run, 'genome': BEST_FILE, 'evolved_engine': evolved,
              'genome_fitness': state.best.fitness,
              **({} if config.fitness_reading == 'displacement'
                 else {'fitness_reading': config.fitness_reading}),
              'engine': worst, **(scores[worst] if worst else {'fitness': None}),
              'failed': any(score['failed'] for score in scores.values()),
              'engines': scores, **({'not_run': left_out} if left_out else {})}
    write_json(path, record)
    return record


__all__ = [
    'CHECKPOINT_FILE', 'EXPERIMENT_FILE', 'Experiment', 'NoProgress', 'OTHER_ENGINE_FILE',
    'ROBUST_FILE',
    'OPTION_NAMES', 'Progress', 'RUN_FILE', 'RunState', 'generation_rng', 'load_checkpoint',
    'read_run_record', 'run_record',
    'continue_run', 'plan_experiment', 'run_directory', 'run_evolution', 'run_experiment',
    'trials_per_run',
]
