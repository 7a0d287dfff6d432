"""CMA-ES over a parametric gait family: the evolver's second method (``--method cmaes``).

A run searches the unit box of one family (:mod:`snakebot_ros.evolution.families`) with CMA-ES
(the ``cma`` package), scoring every candidate with the evolver's own machinery: its executor,
its trial and robust scoring (perturbed worlds drawn fresh each generation, spread over
``robust_engines``, summed up by ``robust_statistic``), its progress, and its run folder, so
that the re-scoring on the other engines, the robustness check, ``--holdout``, ``analyze`` and
the result tables read a CMA-ES run like a GP one. A generation is one CMA population.

Budget and determinism. A run scores ``budget`` candidates. When fewer remain than the
population, the last generation scores only that many and is not told to CMA. When CMA stops by
its own criteria first, it restarts from a new mean with the same population. Restart r of run
seed s uses CMA's seed ``1000 s + r + 1`` (CMA reads 0 as "seed from the clock") and the mean
``numpy.random.default_rng([s, r])`` in [0.1, 0.9]^n (the first one the configuration's ``x0``
when given), so a run is a pure function of its configuration and seed, whatever the
executor, and the run with budget N is the first N candidates of the run with any larger one.

CMA's state is not written: the checkpoint holds every generation's candidates and their
fitness, and ``--resume`` replays them through CMA (no trial is run again). The candidates must
come out identical, or resuming is refused. Besides the files of every run folder
(:mod:`snakebot_ros.evolution.run`), a CMA-ES run writes ``trials.csv``: one row per candidate
with its fitness and its family's numbers.

The steered family (``--family steered``). Its candidates are steered gaits: the wall
estimator is in the loop of every trial, so no candidate shares another's trial unless its file
is the same. The members it does not search (range finders, IMU segment, estimator) are the
configuration's ``cmaes.steered_fixed``: those of the start file (``--start-from
STEERED.json``, or a steered run's best with ``--resume-from``), whose numbers are ``x0``
(exactly its recorded ``unit_box`` for a file the family wrote), else the family's defaults
with a random mean. The rate limit is one of its numbers, so the configuration's own
(``--max-rate``) must be 0. Its ``best.json``, ``best_gen_NNN.json`` and ``selected.json``
are steered gait files carrying ``fitness`` and ``provenance`` as genomes do.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.evolution.config import CmaesConfig, ConfigError, EvolutionConfig
from snakebot_ros.evolution.executors import Executor
from snakebot_ros.evolution.families import (FAMILY_NAMES, STEERED, FamilyError, GaitFamily,
                                             SearchedNumbers, SteeredFamily, extends,
                                             family_of, gait_family, searched_family)
from snakebot_ros.evolution.run import (NoProgress, Progress, check_failures, record_resume,
                                        run_record, score_genomes, trial_provenance,
                                        write_run_config)
from snakebot_ros.evolution.stats import (BEST_FILE, CHECKPOINT_FILE, GENERATIONS_FILE, RUN_FILE,
                                          TRIALS_FILE, GenerationStats, RunSummary,
                                          best_of_generation_file, write_generations)
from snakebot_ros.files import write_json, write_text
from snakebot_ros.genome import GenomeError, load_genome
from snakebot_ros.sim.controllers.base import read_controller, save_controller
from snakebot_ros.sim.controllers.steered import SteeredGait

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

CHECKPOINT_FORMAT = 'snakebot-cmaes-run-checkpoint/1'
STOP = 'budget'
"""Why a CMA-ES run ends: it has scored its budget of candidates."""
START_FLAG = '--resume-from'


@dataclass(frozen=True)
class CmaesGeneration:
    """One completed generation: its candidates (points of the unit box) and their outcomes."""

    generation: int
    restart: int
    """How many times CMA had restarted before this generation."""
    x: tuple[tuple[float, ...], ...]
    fitness: tuple[float, ...]
    blew_up: tuple[bool, ...]
    failed: tuple[bool, ...]
    told: bool
    """Whether CMA was told the fitness (False for a last generation cut short by the budget)."""
    sigma: float
    """CMA's step size when it proposed the candidates, in the unit box."""
    stop: str = ''
    """CMA's own reasons to stop after this generation (it then restarts), or empty."""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form (for the checkpoint)."""
        return {'generation': self.generation, 'restart': self.restart,
                'x': [list(point) for point in self.x], 'fitness': list(self.fitness),
                'blew_up': list(self.blew_up), 'failed': list(self.failed), 'told': self.told,
                'sigma': self.sigma, 'stop': self.stop}


@dataclass(frozen=True)
class CmaesState:
    """A CMA-ES run after its last completed generation: what its checkpoint holds."""

    run: int
    seed: int
    history: tuple[CmaesGeneration, ...]
    rows: tuple[GenerationStats, ...]
    best: ControllerSpec
    """Best candidate of the run so far (the first of the best fitness), with provenance: a
    genome, or a steered gait for the steered family."""
    best_generation: int
    stop: str = ''
    """``budget`` once the run has scored its budget, else empty."""

    @property
    def generation(self) -> int:
        """The last completed generation."""
        return len(self.history) - 1

    @property
    def improved(self) -> int:
        """Last generation in which the run's best fitness strictly improved."""
        return self.best_generation

    @property
    def trials(self) -> int:
        """Candidates scored so far."""
        return sum(len(generation.x) for generation in self.history)

    def to_dict(self, family: str) -> dict[str, Any]:
        """Plain JSON form of the checkpoint."""
        import cma
        return {'format': CHECKPOINT_FORMAT, 'run': self.run, 'seed': self.seed,
                'family': family, 'cma_version': cma.__version__, 'stop': self.stop,
                'generations': [generation.to_dict() for generation in self.history],
                'rows': [row.to_dict() for row in self.rows]}

    def summary(self, config: EvolutionConfig) -> RunSummary:
        """The run's row of the experiment summary (a success at any generation: a CMA-ES
        run's budget is counted in trials)."""
        return RunSummary.of(run=self.run, seed=self.seed, stop=self.stop, best=self.best,
                             best_generation=self.best_generation, rows=self.rows,
                             success_fitness=config.success_fitness)


def settings_of(config: EvolutionConfig) -> CmaesConfig:
    """The CMA-ES settings of a configuration (``ConfigError`` for a GP one)."""
    if config.method != 'cmaes' or config.cmaes is None:
        raise ConfigError(f'--method {config.method}: not a CMA-ES configuration')
    return config.cmaes


def family_of_config(config: EvolutionConfig) -> GaitFamily | SteeredFamily:
    """The gait family a CMA-ES configuration searches, for its robot."""
    return searched_family(settings_of(config).family, config.trial.robot)


def new_strategy(config: EvolutionConfig, seed: int, restart: int) -> Any:
    """CMA after ``restart`` restarts of the run with seed ``seed`` (see the module's notes)."""
    import cma
    settings = settings_of(config)
    dimension = family_of_config(config).dimension
    x0 = np.random.default_rng([seed, restart]).uniform(0.1, 0.9, dimension)
    if restart == 0 and settings.x0 is not None:
        x0 = np.array(settings.x0, dtype=float)
    return cma.CMAEvolutionStrategy(list(x0), settings.sigma0, {
        'seed': 1000 * seed + restart + 1, 'popsize': config.population, 'bounds': [0, 1],
        'tolx': settings.tolx, 'verbose': -9, 'verb_disp': 0, 'verb_log': 0,
        'maxiter': math.inf, 'maxfevals': math.inf})


def candidate_genome(config: EvolutionConfig, x: Sequence[float],
                     **metadata: Any) -> ControllerSpec:
    """The controller a candidate point stands for, with the run's fitness reading: a genome
    with the run's command rate limit, or, for the steered family, a steered gait with the
    run's fixed range finders, IMU and estimator (its rate limit is one of its numbers)."""
    if config.fitness_reading != 'displacement':
        metadata['fitness_reading'] = config.fitness_reading
    family = family_of_config(config)
    if isinstance(family, SteeredFamily):
        fixed = settings_of(config).steered_fixed
        assert fixed is not None  # EvolutionConfig.check refuses a steered family without
        return family.controller(x, fixed, **metadata)
    return family.genome(x, max_rate_deg_s=config.max_rate_deg_s, **metadata)


def _best_of(history: Sequence[CmaesGeneration]) -> tuple[int, int, int]:
    """(generation, index in it, 1-based trial) of the first candidate of the best fitness."""
    best: tuple[float, int, int, int] | None = None
    trial = 0
    for generation in history:
        for index, value in enumerate(generation.fitness):
            trial += 1
            if best is None or value > best[0]:
                best = (value, generation.generation, index, trial)
    assert best is not None
    return best[1], best[2], best[3]


def _genome_at(config: EvolutionConfig, run: int, history: Sequence[CmaesGeneration],
               generation: int, index: int, trial: int) -> ControllerSpec:
    """Candidate ``index`` of ``generation`` with its fitness and provenance."""
    family = family_of_config(config)
    found = history[generation]
    x = found.x[index]
    return candidate_genome(config, x, fitness=found.fitness[index], provenance={
        'run': run, 'generation': generation, 'seed': config.run_seed(run),
        **trial_provenance(config.trial), 'method': 'cmaes', 'family': family.name,
        'restart': found.restart, 'trial': trial, 'unit_box': list(x),
        'parameters': family.physical(x)})


def _state(config: EvolutionConfig, run: int, history: Sequence[CmaesGeneration],
           rows: Sequence[GenerationStats]) -> CmaesState:
    generation, index, trial = _best_of(history)
    used = sum(len(g.x) for g in history)
    return CmaesState(run=run, seed=config.run_seed(run), history=tuple(history),
                      rows=tuple(rows),
                      best=_genome_at(config, run, history, generation, index, trial),
                      best_generation=generation,
                      stop=STOP if used >= settings_of(config).budget else '')


def _field(path: Path, where: str, value: Any, kind: type | tuple[type, ...]) -> Any:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise ConfigError(f'{path}: damaged checkpoint ({where} is {value!r})')
    return value


def _generation_from(path: Path, number: int, data: Any, dimension: int) -> CmaesGeneration:
    where = f'generations[{number}]'
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: damaged checkpoint ({where} is not an object)')
    try:
        x = tuple(tuple(float(_field(path, f'{where}.x', v, (int, float))) for v in point)
                  for point in _field(path, f'{where}.x', data['x'], list))
        fitness = tuple(float(_field(path, f'{where}.fitness', v, (int, float)))
                        for v in _field(path, f'{where}.fitness', data['fitness'], list))
        flags = {name: tuple(_field(path, f'{where}.{name}', v, bool)
                             for v in _field(path, f'{where}.{name}', data[name], list))
                 for name in ('blew_up', 'failed')}
        generation = CmaesGeneration(
            generation=_field(path, f'{where}.generation', data['generation'], int),
            restart=_field(path, f'{where}.restart', data['restart'], int), x=x,
            fitness=fitness, blew_up=flags['blew_up'], failed=flags['failed'],
            told=_field(path, f'{where}.told', data['told'], bool),
            sigma=float(_field(path, f'{where}.sigma', data['sigma'], (int, float))),
            stop=_field(path, f'{where}.stop', data['stop'], str))
    except KeyError as error:
        raise ConfigError(f'{path}: damaged checkpoint (no {error.args[0]!r} in {where})') \
            from None
    if generation.generation != number or not x or any(len(p) != dimension for p in x) or \
            not len(fitness) == len(x) == len(flags['blew_up']) == len(flags['failed']):
        raise ConfigError(f'{path}: damaged checkpoint ({where}: not generation {number} of '
                          f'{dimension}-number candidates with one outcome each)')
    return generation


def load_state(directory: Path, config: EvolutionConfig, run: int) -> CmaesState | None:
    """The run's checkpoint, or None when it has none; ``ConfigError`` naming the file and the
    field if it is damaged, not this run's, or does not replay through CMA identically."""
    return _load(directory, config, run)[0]


def _replay(path: Path, config: EvolutionConfig, seed: int,
            history: Sequence[CmaesGeneration]) -> tuple[Any, int]:
    """CMA after the stored generations (asked for the same candidates and told the same
    fitness; none is simulated again) and its restarts so far; ``ConfigError`` unless every
    generation comes out as stored."""
    import cma
    settings = settings_of(config)
    restart, strategy = 0, new_strategy(config, seed, 0)
    used = 0
    for generation in history:
        if used >= settings.budget:
            raise ConfigError(f'{path}: holds {len(history)} generations, more than a budget '
                              f'of {settings.budget} candidates gives')
        count = min(config.population, settings.budget - used)
        candidates = strategy.ask()
        x = tuple(tuple(float(v) for v in point) for point in candidates[:count])
        told = count == len(candidates)
        stop = ''
        if generation.restart == restart and generation.x == x and generation.told == told \
                and told:
            strategy.tell(candidates, [-value for value in generation.fitness])
            reasons = strategy.stop()
            stop = ';'.join(sorted(str(key) for key in reasons)) if reasons else ''
        if generation.restart != restart or generation.x != x or generation.told != told or \
                generation.stop != stop:
            raise ConfigError(f'{path}: generation {generation.generation} does not replay '
                              f'identically with cma {cma.__version__} (another cma version, '
                              'or a changed file?); start a new --out')
        used += count
        if stop:
            restart += 1
            strategy = new_strategy(config, seed, restart)
    return strategy, restart


def _load(directory: Path, config: EvolutionConfig,
          run: int) -> tuple[CmaesState | None, Any, int]:
    """The run's checkpoint (None without one), and CMA replayed to where it stands."""
    path = directory / CHECKPOINT_FILE
    if not path.exists():
        return None, new_strategy(config, config.run_seed(run), 0), 0
    family = family_of_config(config)
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except json.JSONDecodeError as error:
        raise ConfigError(f'{path}: damaged checkpoint, not valid JSON (line {error.lineno}, '
                          f'column {error.colno}: {error.msg}): it was cut off or changed after '
                          'the evolver wrote it') from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f'{path}: unreadable checkpoint ({error})') from None
    if not isinstance(data, dict) or data.get('format') != CHECKPOINT_FORMAT:
        raise ConfigError(f'{path}: not a CMA-ES checkpoint ({CHECKPOINT_FORMAT})')
    for name, kind in (('run', int), ('seed', int), ('family', str), ('generations', list),
                       ('rows', list)):
        if name not in data:
            raise ConfigError(f'{path}: damaged checkpoint (no {name!r} field)')
        _field(path, name, data[name], kind)
    if data['run'] != run or data['seed'] != config.run_seed(run) or \
            data['family'] != family.name:
        raise ConfigError(f'{path}: checkpoint of run {data["run"]} seed {data["seed"]} '
                          f'family {data["family"]}, expected run {run} seed '
                          f'{config.run_seed(run)} family {family.name}')
    history = [_generation_from(path, number, item, family.dimension)
               for number, item in enumerate(data['generations'])]
    try:
        rows = [GenerationStats.from_dict(row) for row in data['rows']]
    except (KeyError, TypeError, ValueError) as error:
        raise ConfigError(f'{path}: damaged checkpoint (rows: {error!r})') from None
    if not history or len(rows) != len(history):
        raise ConfigError(f'{path}: damaged checkpoint ({len(history)} generations, '
                          f'{len(rows)} rows)')
    strategy, restart = _replay(path, config, config.run_seed(run), history)
    return _state(config, run, history, rows), strategy, restart


def _trials_csv(state: CmaesState, family: SearchedNumbers) -> str:
    lines = [','.join(('trial', 'generation', 'restart', 'fitness', 'blew_up', 'failed',
                       *family.names))]
    trial = 0
    for generation in state.history:
        for index, x in enumerate(generation.x):
            trial += 1
            lines.append(','.join((
                str(trial), str(generation.generation), str(generation.restart),
                f'{generation.fitness[index]:.6f}', str(int(generation.blew_up[index])),
                str(int(generation.failed[index])),
                *(repr(value) for value in family.physical(x).values()))))
    return '\n'.join(lines) + '\n'


def write_outputs(directory: Path, state: CmaesState, config: EvolutionConfig) -> None:
    """Rewrite the files derived from the state; the checkpoint goes last (the commit point)."""
    family = family_of_config(config)
    last = state.history[-1]
    index = int(np.argmax(last.fitness))  # the first of the generation's best fitness
    trial = state.trials - len(last.x) + index + 1
    save_controller(_genome_at(config, state.run, state.history, last.generation, index, trial),
                    directory / best_of_generation_file(last.generation),
                    max_range_cm=config.max_range_cm)
    save_controller(state.best, directory / BEST_FILE, max_range_cm=config.max_range_cm)
    write_generations(directory / GENERATIONS_FILE, state.rows)
    write_text(directory / TRIALS_FILE, _trials_csv(state, family))
    write_json(directory / RUN_FILE, run_record(state))
    write_json(directory / CHECKPOINT_FILE, state.to_dict(family.name))


def run_cmaes(config: EvolutionConfig, run: int, directory: Path, executor: Executor, *,
              progress: Progress | None = None, trials_after: int = 0,
              stop_after: int | None = None) -> CmaesState:
    """Run (or replay from its checkpoint and continue) run ``run`` of a CMA-ES experiment in
    ``directory`` up to its budget; return the final state. ``trials_after`` (trials of later
    runs) only feeds the estimate of time left; ``stop_after`` ends the call after that many new
    generations, leaving the run resumable (for tests)."""
    progress = progress or NoProgress()
    settings = settings_of(config)
    directory.mkdir(parents=True, exist_ok=True)
    state, strategy, restart = _load(directory, config, run)
    if state is None:
        write_run_config(directory, config, run)
    else:
        write_outputs(directory, state, config)  # put back what a kill left newer than it
        if not state.stop:
            record_resume(directory, len(state.rows))
    history = list(state.history) if state is not None else []
    rows = list(state.rows) if state is not None else []
    seed = config.run_seed(run)
    worlds = max(1, config.robust_worlds)
    used = sum(len(generation.x) for generation in history)
    done = 0
    while used < settings.budget and (stop_after is None or done < stop_after):
        started = time.perf_counter()
        number = len(history)
        count = min(config.population, settings.budget - used)
        candidates = strategy.ask()
        x = tuple(tuple(float(v) for v in point) for point in candidates[:count])
        told = count == len(candidates)
        sigma = float(strategy.sigma)  # the step size the candidates were drawn with
        later = (settings.budget - used - count) * worlds + trials_after
        progress.generation_started(run, number, count * worlds, [], later)
        genomes = [candidate_genome(config, point) for point in x]
        outcomes = score_genomes(genomes, config, config.trial, seed, number, executor,
                                 progress)
        check_failures(outcomes, run, number)
        fitness = tuple(float(outcome.fitness) for outcome in outcomes)
        stop = ''
        if told:
            strategy.tell(candidates, [-value for value in fitness])
            reasons = strategy.stop()
            stop = ';'.join(sorted(str(key) for key in reasons)) if reasons else ''
        history.append(CmaesGeneration(
            number, restart, x, fitness, tuple(bool(o.blew_up) for o in outcomes),
            tuple(bool(o.failed) for o in outcomes), told, sigma, stop))
        used += count
        rows.append(GenerationStats.of(
            number, fitness, genomes[int(np.argmax(fitness))].size, count,
            time.perf_counter() - started, blew_up=sum(o.blew_up for o in outcomes),
            failed=sum(o.failed for o in outcomes)))
        state = _state(config, run, history, rows)
        write_outputs(directory, state, config)
        progress.generation_done(run, rows[-1], state.stop)
        done += 1
        if stop:
            restart += 1
            strategy = new_strategy(config, seed, restart)
    if state is None:
        raise ConfigError(f'{directory}: stopped before its first generation')
    return state


def start_point(source: Path, config: EvolutionConfig) -> tuple[float, ...]:
    """The unit-box point ``--resume-from`` names (a CMA-ES run folder or a genome file it
    wrote, ``best.json``), checked: its provenance names a family and a point, its trees are
    that family's at that point, the family is the configuration's or the open-loop one it
    extends (the added numbers then start at the middle of their ranges, a gain of 0), and its
    rate limit is the configuration's (a gait started without its limit would be another)."""
    path = source / BEST_FILE if source.is_dir() else source
    try:
        genome = load_genome(path, max_range_cm=config.max_range_cm)
    except (OSError, GenomeError) as error:
        raise ConfigError(f'{START_FLAG} {source}: {error}') from None
    provenance = genome.provenance or {}
    point, name = provenance.get('unit_box'), family_of(provenance)
    if not isinstance(point, list) or name is None:
        raise ConfigError(f'{START_FLAG} {source}: not the best of a CMA-ES run (its provenance '
                          'names no family and unit_box)')
    if name not in FAMILY_NAMES:
        raise ConfigError(f'{START_FLAG} {source}: unknown gait family {name!r}')
    origin = gait_family(name, config.trial.robot)
    target = family_of_config(config)
    if len(point) != origin.dimension or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0
            for v in point):
        raise ConfigError(f'{START_FLAG} {source}: unit_box must be {origin.dimension} numbers '
                          f'in [0, 1] (the {name} family)')
    rate = genome.max_rate_deg_s or 0.0
    rebuilt = origin.genome(point, max_rate_deg_s=rate)
    # Only the point matters here: a start point evolved by another reading is one too.
    if rebuilt != dataclasses.replace(genome, fitness=None, provenance=None,
                                      fitness_reading='displacement'):
        raise ConfigError(f'{START_FLAG} {source}: its trees are not the {name} family at its '
                          'unit_box')
    if not isinstance(target, GaitFamily) or not extends(origin, target):
        raise ConfigError(f'{START_FLAG} {source}: a point of the {name} family, not of '
                          f'--family {target.name} or of the open family it extends')
    if rate != config.max_rate_deg_s:
        raise ConfigError(f'{START_FLAG} {source}: its gait is rate-limited to {rate:g} deg/s '
                          f'(0: none), this experiment to {config.max_rate_deg_s:g}; give '
                          f'--max-rate {rate:g}')
    return tuple(float(v) for v in point) + (0.5,) * (target.dimension - origin.dimension)


def steered_start(source: Path, flag: str, config: EvolutionConfig
                  ) -> tuple[dict[str, Any], tuple[float, ...]]:
    """The fixed members and the unit-box point of the steered gait file ``source`` (or of a
    run folder's ``best.json``) that ``flag`` names, checked: a steered gait's file whose
    numbers lie in the steered family's ranges (a ``ConfigError`` naming the file and the
    field). A file the steered family wrote (its provenance names the family and a point that
    rebuilds it) starts at that point exactly; any other at its numbers."""
    path = source / BEST_FILE if source.is_dir() else source
    family = family_of_config(config)
    assert isinstance(family, SteeredFamily)
    try:
        gait = read_controller(path, max_range_cm=config.max_range_cm)
        if not isinstance(gait, SteeredGait):
            raise ConfigError(f'{flag} {source}: format: a GP genome (snakebot-genome/1), not '
                              'the steered gait (snakebot-steered/1) --family steered starts '
                              'from')
        point = family.point_of(gait)
    except (OSError, GenomeError, FamilyError) as error:
        raise ConfigError(f'{flag} {source}: {error}') from None
    fixed = family.fixed_of(gait)
    provenance = gait.provenance or {}
    recorded = provenance.get('unit_box')
    if family_of(provenance) == STEERED and isinstance(recorded, list) and \
            len(recorded) == family.dimension and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0
                for v in recorded):
        # Only the point matters: a start evolved by another reading is one too.
        bare = dataclasses.replace(gait, fitness=None, provenance=None,
                                   fitness_reading='displacement')
        if family.controller(recorded, fixed) == bare:
            point = tuple(float(v) for v in recorded)
    return fixed, point


def with_start_point(config: EvolutionConfig) -> EvolutionConfig:
    """A CMA-ES configuration with ``x0`` read from its ``start_from`` (unchanged without);
    for the steered family, ``x0`` and the fixed members from its ``steered_start`` or its
    ``start_from`` (one of them)."""
    settings = settings_of(config)
    if settings.family == STEERED and (settings.steered_start or config.start_from):
        if settings.steered_start and config.start_from:
            raise ConfigError(f'--start-from and {START_FLAG}: give one (each starts the '
                              'steered search at a steered gait file)')
        flag, where = (('--start-from', settings.steered_start) if settings.steered_start
                       else (START_FLAG, config.start_from))
        fixed, x0 = steered_start(Path(where), flag, config)
        return dataclasses.replace(config, cmaes=dataclasses.replace(
            settings, x0=x0, steered_fixed=fixed))
    if not config.start_from:
        return config
    x0 = start_point(Path(config.start_from), config)
    return dataclasses.replace(config, cmaes=dataclasses.replace(settings, x0=x0))


__all__ = ['CHECKPOINT_FORMAT', 'TRIALS_FILE', 'CmaesGeneration', 'CmaesState',
           'candidate_genome', 'load_state', 'new_strategy', 'run_cmaes', 'start_point',
           'steered_start', 'with_start_point']
