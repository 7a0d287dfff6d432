"""Frozen configuration of an evolutionary experiment (SPEC section 6, the paper's Table 1).

``EvolutionConfig()`` is the paper's setting; ``PRESETS`` names it ``paper`` next to ``quick``, a
small experiment that shows evolution at work in about a minute on two cores. Everything
that changes a run's result lives here, so that a run is a pure function of this configuration
and its seed; the number of workers and the executor are deliberately not part of it.

The optimiser is a field too: ``method`` ``gp`` is the paper's co-evolution, ``cmaes`` is
CMA-ES over the numbers of a parametric gait family (``CmaesConfig``), on the same trials,
robust scoring, executors and run folders.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from collections.abc import Mapping, Sequence
from typing import Any

from snakebot_ros.config import ENGINES, FITNESS_READINGS, PhysicsConfig, TrialConfig
from snakebot_ros.genome import MAX_RATE_LIMITS_DEG_S, WallTerminals
from snakebot_ros.evolution.executors import ROBUST_STATISTICS
from snakebot_ros.evolution.families import (DEFAULT_FAMILY, FAMILY_NAMES, STEERED,
                                             STEERED_RANGES, default_steered_fixed,
                                             searched_family)
from snakebot_ros.gp.tree import MAX_DEPTH, MAX_NODES
from snakebot_ros.physics.engine import engine_problem


OPEN_STAGE_SCENE = 'open'
"""Scene of the first stage of incremental evolution."""
EVOLUTION_TRIAL = TrialConfig(physics=PhysicsConfig(engine='mujoco'))
"""Evolution's default trial: the paper's, on MuJoCo."""


MUTATION_UNITS = ('offspring', 'node')
"""Readings of the mutation ratio: per offspring (SPEC 6) or per node."""
SELECTIONS = ('copy', 'mating_pool', 'generation_gap')
"""Readings of the selection ratio: the share copied (SPEC 6), a mating pool, a generation
gap."""
TIME_UNITS = ('second', 'step')
"""Readings of the ``time`` terminal: seconds (SPEC 3) or 40 ms control steps."""
METHODS = ('gp', 'cmaes')
"""Optimisers of ``evolver --method``: the co-evolution by GP (SPEC 6) and CMA-ES over a gait
family."""
GP_OPTIONS = {'generations': '--generations', 'wave_seeds': '--wave-seeds',
              'mutation_per': '--mutation-per', 'selection': '--selection',
              'open_stage': '--open-stage', 'time_unit': '--time-unit',
              'wall_terminals': '--wall-terminals'}
"""Options that only the GP reads (name: flag)."""
CMAES_OPTIONS = {'family': '--family', 'sigma0': '--sigma0', 'budget': '--budget',
                 'steered_start': '--start-from'}
"""Options that only CMA-ES reads (name: flag)."""
MAX_CMAES_SEED = 3_999_999
"""Largest run seed of CMA-ES, whose restart r of seed s seeds CMA with 1000 s + r + 1 (below
2^32)."""


class ConfigError(ValueError):
    """A configuration that cannot run, with a message naming the option at fault."""


@dataclass(frozen=True)
class OperatorConfig:
    """Initialisation, selection and variation (paper section 2.2.3, settled in the README)."""

    tournament_size: int = 2
    """Individuals drawn (with replacement) per tournament: 2 is the paper's binary one."""
    crossover_fraction: float = 0.9
    """Probability that an offspring is made by crossover; otherwise it is a tournament
    winner's copy (the paper's reproduction ratio 0.9 and selection ratio 0.1)."""
    mutation_rate: float = 0.01
    """Probability that an offspring, once made, undergoes one mutation (the paper's 0.01)."""
    init_min_depth: int = 2
    """Smallest depth of the ramp of ramped half-and-half initialisation. Nodes on a path."""
    init_max_depth: int = 6
    """Largest depth of the ramp: a full binary tree of depth 6 has 63 nodes."""
    mutation_max_depth: int = 4
    """Largest depth of the subtree grown by a subtree mutation. Nodes on a path."""
    max_depth: int = 12
    """Deepest tree an operator may produce; a bigger offspring is refused (see operators)."""
    max_nodes: int = 128
    """Largest tree an operator may produce, in nodes. Two trees of this size, 256 nodes, bound
    a genome near the paper's reported complexity of about 200 nodes."""
    constant_low: float = 0.0
    """Lower end of the random constants' range (the paper's [0, 2])."""
    constant_high: float = 2.0
    """Upper end of the random constants' range."""
    constant_jitter: float = 0.0
    """Probability that an offspring's numeric constants (of one component drawn uniformly
    among its two trees) are each nudged by a Gaussian of 10 % of their size plus 0.05: fine
    tuning of amplitudes and frequencies, which subtree mutation cannot do. 0 in Table 1."""
    wave_seeds: float = 0.0
    """Share of generation 0 drawn as travelling waves (``operators.wave_genome``: the
    sidewinding family with random numbers) instead of random trees: domain knowledge the
    paper's evolution had to find alone. 0 in Table 1."""
    mutation_per: str = 'offspring'
    """What ``mutation_rate`` is the probability of (one of :data:`MUTATION_UNITS`): one
    mutation of an offspring (``offspring``, SPEC 6), or a mutation at each node of its trees
    and each allele of its chromosome independently (``node``: an offspring of 100 nodes gets
    one on average). A reading of the paper's "mutation ratio 0.01"."""
    selection: str = 'copy'
    """What the paper's "selection ratio 0.1" is (one of :data:`SELECTIONS`): the share of
    offspring that are tournament winners' copies (``copy``, SPEC 6); ``mating_pool``: parents
    are drawn by tournament among the best ``selection_ratio`` of the population only;
    ``generation_gap``: each generation replaces only the worst ``selection_ratio`` of the
    population by offspring and keeps the rest with their fitness."""
    selection_ratio: float = 0.1
    """The share ``selection`` speaks of (mating pool or generation gap)."""
    reject_duplicates: bool = False
    """Breed again (up to 20 times) an offspring identical to a genome of the parents or of
    the offspring so far: a converged population otherwise spends its trials on copies."""


@dataclass(frozen=True)
class CmaesConfig:
    """CMA-ES over a parametric gait family (``evolver --method cmaes``, ``evolution.cmaes``):
    each run searches the family's unit box from its own seed, restarting when CMA stops."""

    family: str = DEFAULT_FAMILY
    """The gait family searched, one of ``families.FAMILY_NAMES``."""
    sigma0: float = 0.25
    """Initial step size, in the unit box [0, 1]^n of the family's numbers."""
    budget: int = 200 + 39 * 196
    """Candidates per run (each one trial, or one per world in robust mode); when fewer remain
    than a generation's population, the last generation scores only that many and is not told
    to CMA. The default is the most a run of the paper preset's GP scores."""
    tolx: float = 1e-4
    """CMA stops, and restarts from a new random mean, once its steps are below this in every
    coordinate of the unit box."""
    x0: tuple[float, ...] | None = None
    """Mean of every run's first CMA, a point of the unit box (``--resume-from``: another run's
    best point; ``--start-from``: a steered gait's numbers); None: a random point, as after
    every restart."""
    steered_start: str = ''
    """``--start-from`` (the steered family only): the steered gait file whose range finders,
    IMU segment and estimator every candidate keeps and whose numbers are ``x0``; ''
    for none."""
    steered_fixed: Mapping[str, Any] | None = None
    """The steered family's fixed members (``families.STEERED_FIXED``) as its files hold them:
    the start file's (``--start-from`` or a steered ``--resume-from``), else
    ``families.default_steered_fixed``; None for the other families."""


@dataclass(frozen=True)
class EvolutionConfig:
    """One experiment: ``runs`` independent runs with seeds ``seed`` ... ``seed + runs - 1``."""

    population: int = 200
    """Individuals per generation."""
    generations: int = 40
    """Most generations evaluated per run, the random initial population being generation 0
    (the paper's "Generations > 40" termination read as: at most 40 generations)."""
    stagnation: int = 16
    """A run stops once its best fitness has not improved for this many generations."""
    elite: int = 4
    """Best individuals copied unchanged into the next generation, and not re-simulated."""
    runs: int = 20
    """Independent runs of the experiment."""
    seed: int = 0
    """Seed of run 0; run r uses seed ``seed + r``."""
    success_fitness: float = 150.0
    """A run succeeds when its best fitness reaches this (the end of the corridor in 20 s)."""
    success_generations: int = 40
    """... within this many generations (generations 0 ... success_generations - 1)."""
    robust_worlds: int = 0
    """Robust mode: every genome is scored in this many worlds drawn from the perturbation
    set, fresh worlds each generation (so the elite is re-scored, and a lucky trajectory in
    one exact world does not survive), its fitness the mean over them. 0: one trial in the
    nominal world, the paper's."""
    robust_fresh: bool = True
    """Robust mode draws fresh worlds every generation (True) or keeps generation 0's worlds for
    the whole run (False: a fixed set, elites not re-scored)."""
    perturbation_set: str = 'default'
    """Perturbation set of robust mode: ``default`` (shipped) or a JSON file."""
    robust_engines: tuple[str, ...] = ()
    """Robust mode across engines: world ``j`` of a genome's ``robust_worlds`` runs on
    ``robust_engines[j % len(robust_engines)]`` (the other settings of ``trial.physics``
    unchanged), so that a gait is scored under both servo models. Empty: every world on the
    trial's engine."""
    robust_statistic: str = 'mean'
    """How robust mode sums up a genome's worlds: ``mean``, ``min`` (its worst world) or
    ``engine_min`` (its worse engine's mean), one of ``executors.ROBUST_STATISTICS``."""
    max_rate_deg_s: float = 0.0
    """Command rate limit stamped on every genome of generation 0 (``Genome.max_rate_deg_s``,
    inherited by all offspring): the controller never asks a servo to move faster than this.
    0: no limit, Table 1's controller. Degrees per second."""
    start_from: str = ''
    """Adaptation: a run directory whose last population (its checkpoint) is generation 0,
    re-scored in this configuration's scene and world; '' for a random generation 0."""
    time_unit: str = 'second'
    """What the ``time`` terminal counts in every genome of the run (one of
    :data:`TIME_UNITS`, stamped on generation 0 and kept in every genome file): seconds since
    the trial's start (SPEC 3) or control periods. A reading of the paper."""
    walls: WallTerminals | None = None
    """The wall terminals option (``evolver --wall-terminals``), stamped on generation 0 and
    kept in every genome file as ``controller.walls``: the trees may also hold
    ``wall_offset`` and ``wall_heading``, the wall estimator's offset (10 cm) and heading
    (0.3 rad) of each period, and random trees and mutation draw them. None: the paper's
    grammar."""
    open_stage: int = 0
    """Incremental evolution: the first this many generations are scored on the open plane
    (planar displacement, :data:`OPEN_STAGE_SCENE`); the next generation is the last open one
    re-scored in the trial's scene, where the run goes on (its best and its stagnation count
    start afresh there). 0: one stage, the paper's reading."""
    method: str = 'gp'
    """The optimiser, one of :data:`METHODS`: the GP co-evolution of the LRF chromosome and
    the two trees (SPEC 6), or CMA-ES over a gait family's numbers (``cmaes``), its
    ``population`` CMA's population size and ``generations`` what its budget takes."""
    cmaes: CmaesConfig | None = None
    """CMA-ES's settings (``method`` ``cmaes`` only)."""
    operators: OperatorConfig = field(default_factory=OperatorConfig)
    trial: TrialConfig = field(default_factory=lambda: EVOLUTION_TRIAL)
    """The trial every genome gets: the corridor, 20 s, on the fast engine (MuJoCo) so that
    the paper's whole experiment fits in hours; each run's best is re-scored on the other.
    Its ``fitness_reading`` is the run's (``evolver --fitness``), stamped on every genome."""

    @property
    def fitness_reading(self) -> str:
        """What a genome's fitness is in this experiment: ``displacement`` (SPEC 5) or
        ``path`` (SPEC 10), the trial's reading."""
        return self.trial.fitness_reading

    @property
    def max_range_cm(self) -> float:
        """Longest LRF range, the robot's tip-to-tip length L. Centimetres."""
        return self.trial.robot.length_m * 100.0

    def run_seed(self, run: int) -> int:
        """Seed of run ``run`` (0-based)."""
        return self.seed + run

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form, nested dataclasses as objects."""
        return dataclasses.asdict(self)

    def check(self) -> None:
        """Refuse a configuration that cannot run, naming the option: ``ConfigError``."""
        ops = self.operators
        if self.method not in METHODS:
            raise ConfigError(f'--method: unknown method {self.method!r}; choose '
                              f'{" or ".join(METHODS)}')
        gp = self.method == 'gp'
        if gp and self.elite < 0:
            raise ConfigError(f'elite must be 0 or more, got {self.elite}')
        if gp and self.population <= self.elite:
            raise ConfigError(
                f'--population {self.population} must be larger than the elite of {self.elite}: '
                'every generation keeps the elite and breeds at least one offspring')
        if self.population < 2:
            raise ConfigError(f'--population {self.population}: '
                              + ('a tournament' if gp else 'CMA-ES') + ' needs at least 2')
        if gp and self.generations < 1:
            raise ConfigError(f'--generations {self.generations}: at least 1 generation (the '
                              'initial population) is needed')
        if self.runs < 1:
            raise ConfigError(f'--runs {self.runs}: at least 1 run is needed')
        if self.seed < 0:
            raise ConfigError(f'--seed {self.seed}: seeds are non-negative integers')
        if gp and self.stagnation < 1:
            raise ConfigError(f'stagnation must be at least 1 generation, got {self.stagnation}')
        problem = engine_problem(self.trial.physics.engine)
        if problem:
            raise ConfigError(problem)
        low, high = MAX_RATE_LIMITS_DEG_S
        if self.max_rate_deg_s != 0.0 and not low <= self.max_rate_deg_s <= high:
            raise ConfigError(f'--max-rate {self.max_rate_deg_s:g}: expected 0 (no limit) or '
                              f'{low:g} to {high:g} deg/s')
        if not 0 <= self.robust_worlds <= 64:
            raise ConfigError(f'--robust {self.robust_worlds}: expected 0 (off) to 64 worlds')
        if self.robust_statistic not in ROBUST_STATISTICS:
            raise ConfigError(f'--robust-statistic: expected one of '
                              f'{", ".join(ROBUST_STATISTICS)}, got {self.robust_statistic!r}')
        problem = robust_engines_problem(self.robust_engines, self.robust_worlds)
        if problem:
            raise ConfigError(problem)
        if self.trial.periods < 1:
            raise ConfigError(f'--trial-periods {self.trial.periods}: at least 1 control period')
        if not gp:
            self._check_cmaes()
            return
        if ops.tournament_size < 1:
            raise ConfigError(f'tournament_size must be at least 1, got {ops.tournament_size}')
        for name in ('crossover_fraction', 'mutation_rate'):
            value = getattr(ops, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f'{name} must be a probability in [0, 1], got {value}')
        if not 1 <= ops.init_min_depth <= ops.init_max_depth <= ops.max_depth:
            raise ConfigError('depths must satisfy 1 <= init_min_depth <= init_max_depth <= '
                              f'max_depth, got {ops.init_min_depth}, {ops.init_max_depth}, '
                              f'{ops.max_depth}')
        if ops.max_depth > MAX_DEPTH or not 1 <= ops.max_nodes <= MAX_NODES:
            raise ConfigError(f'tree limits must stay within the genome format: depth <= '
                              f'{MAX_DEPTH}, nodes <= {MAX_NODES}')
        if 2 ** ops.init_max_depth - 1 > ops.max_nodes:
            raise ConfigError(f'init_max_depth {ops.init_max_depth} can grow trees larger than '
                              f'max_nodes {ops.max_nodes}')
        if not 1 <= ops.mutation_max_depth <= ops.max_depth:
            raise ConfigError(f'mutation_max_depth must be in [1, max_depth], got '
                              f'{ops.mutation_max_depth}')
        if not ops.constant_low <= ops.constant_high:
            raise ConfigError('constant_low must not exceed constant_high')
        for flag, value, allowed in (('--mutation-per', ops.mutation_per, MUTATION_UNITS),
                                     ('--selection', ops.selection, SELECTIONS),
                                     ('--time-unit', self.time_unit, TIME_UNITS)):
            if value not in allowed:
                raise ConfigError(f'{flag}: expected one of {", ".join(allowed)}, got '
                                  f'{value!r}')
        if not 0.0 < ops.selection_ratio < 1.0:
            raise ConfigError(f'selection_ratio must be in (0, 1), got {ops.selection_ratio}')
        if ops.selection == 'generation_gap' and \
                self.population - round(ops.selection_ratio * self.population) < self.elite:
            raise ConfigError('--selection generation_gap: the survivors must include the '
                              'elite')
        if not 0 <= self.open_stage < self.generations:
            raise ConfigError(f'--open-stage {self.open_stage}: expected 0 (one stage) to '
                              f'{self.generations - 1}, fewer than --generations')

    def _check_cmaes(self) -> None:
        """What ``check`` refuses in a CMA-ES configuration."""
        settings = self.cmaes
        if settings is None:
            raise ConfigError('--method cmaes: no CMA-ES settings')
        if settings.family not in FAMILY_NAMES:
            raise ConfigError(f'--family: unknown gait family {settings.family!r}; choose from '
                              f'{", ".join(FAMILY_NAMES)}')
        if settings.budget < 1:
            raise ConfigError(f'--budget {settings.budget}: at least 1 candidate per run')
        if not 0.0 < settings.sigma0 <= 1.0:
            raise ConfigError(f'--sigma0 {settings.sigma0:g}: expected 0 < sigma0 <= 1 (a step '
                              'in the unit box)')
        if self.seed + self.runs - 1 > MAX_CMAES_SEED:
            raise ConfigError(f'--seed {self.seed}: CMA-ES run seeds are integers from 0 to '
                              f'{MAX_CMAES_SEED}')
        if self.time_unit != 'second':
            raise ConfigError('--time-unit: the gait families count time in seconds')
        if self.open_stage:
            raise ConfigError('--open-stage: an option of --method gp')
        if self.walls is not None:
            raise ConfigError('--wall-terminals: an option of --method gp')
        steered = settings.family == STEERED
        if settings.steered_start and not steered:
            raise ConfigError(f'--start-from: an option of --family {STEERED} (a steered gait '
                              'file), not of --family ' + settings.family)
        if steered and self.max_rate_deg_s:
            low, high = STEERED_RANGES['max_rate_deg_s']
            raise ConfigError(f'--max-rate: the {STEERED} family searches its rate limit '
                              f'(controller.max_rate_deg_s, {low:g} to {high:g} deg/s); leave '
                              'it out')
        if steered != (settings.steered_fixed is not None):
            raise ConfigError(f'--family {settings.family}: the steered family, and only it, '
                              'holds fixed range finders, IMU and estimator')
        dimension = searched_family(settings.family, self.trial.robot).dimension
        if settings.x0 is not None and (len(settings.x0) != dimension
                                        or not all(0.0 <= v <= 1.0 for v in settings.x0)):
            raise ConfigError(f'--resume-from: the start point must be {dimension} numbers in '
                              f'[0, 1] (family {settings.family})')

    def genomes_per_run(self, generations: int | None = None) -> int:
        """Most genomes the GP scores in ``generations`` generations of a run (default: all):
        the elite is not scored again unless robust mode draws fresh worlds."""
        count = self.generations if generations is None else generations
        rescored = self.robust_worlds and self.robust_fresh
        bred = self.population if rescored else self.population - self.elite
        if self.operators.selection == 'generation_gap' and not rescored:
            bred = max(1, round(self.operators.selection_ratio * self.population))
        genomes = self.population + max(count - 1, 0) * bred if count else 0
        if self.open_stage and count > self.open_stage:
            genomes += self.population - bred  # the switch re-scores the whole population
        return genomes


def method_problem(options: dict[str, Any]) -> str:
    """What is wrong with giving these options (None: not given) to the method they name ('' if
    nothing): the GP's own options to CMA-ES, or CMA-ES's to the GP."""
    method = options.get('method') or 'gp'
    foreign = CMAES_OPTIONS if method == 'gp' else GP_OPTIONS if method == 'cmaes' else {}
    for name, flag in foreign.items():
        if options.get(name) is not None:
            other = 'cmaes' if method == 'gp' else 'gp'
            return f'{flag} is an option of --method {other}, not of --method {method}'
    return ''


def robust_engines_problem(engines: Sequence[str], worlds: int) -> str:
    """What is wrong with robust mode across ``engines`` in ``worlds`` worlds ('' if
    nothing), as a message naming the options (shared by the evolver and the baseline)."""
    if not engines:
        return ''
    flag = '--robust-engines ' + ','.join(engines)
    unknown = [name for name in engines if name not in ENGINES]
    if unknown:
        return f'{flag}: unknown engine {unknown[0]!r}; choose from {", ".join(ENGINES)}'
    if len(set(engines)) != len(engines):
        return f'{flag}: an engine is named twice'
    if worlds < len(engines):
        return (f'{flag} needs --robust {len(engines)} or more (got {worlds}): a world on '
                'every engine')
    return ''


PAPER = EvolutionConfig()
"""Table 1: population 200, at most 40 generations, 16 without improvement, 20 runs."""
QUICK = EvolutionConfig(population=40, generations=20, runs=1)
"""A demonstration: one run of 40 individuals over at most 20 generations of full 20 s trials,
at most 724 trials, of which about two thirds get simulated (known genomes are not): 45 s on
two busy cores with MuJoCo (about five minutes with PyBullet). Too small to clear the corridor;
the Table 1 operators are unchanged."""
IMPROVED = EvolutionConfig(
    robust_worlds=2, perturbation_set='model', max_rate_deg_s=60.0,
    operators=OperatorConfig(mutation_rate=0.3, constant_jitter=0.3, reject_duplicates=True,
                             wave_seeds=0.25))
"""Table 1's population and budget with a search that does not stall, does not reward luck and
does not lean on one engine's idealisations: every offspring mutated with probability 0.3 (not
0.01), constants fine-tuned, duplicates bred again, a quarter of generation 0 drawn as
travelling waves, commands rate-limited to 60 deg/s, and every genome scored in 2 worlds of the
``model`` perturbation set (the default set's differences and the MuJoCo model's own
uncertainty) drawn fresh each generation (elites re-scored), so that a lucky trajectory in one
exact world, or one exact servo model, does not survive (see README)."""
PAPER_STEPS = dataclasses.replace(PAPER, time_unit='step')
"""Table 1 as ``paper`` has it, with the ``time`` terminal counting 40 ms control periods instead
of seconds: the reading of the paper's open points whose runs held up best off their one world
in the readings screen (``results/evolution/screen_mujoco/``: every run's median over 8
perturbed worlds above its faithful twin's). Constants in [0, 2] times ``time`` then reach the
5-7 rad/s of the fast gaits, which they cannot in seconds."""
PAPER_PATH = dataclasses.replace(
    PAPER, trial=dataclasses.replace(PAPER.trial, fitness_reading='path'))
"""Table 1 as ``paper`` has it, every genome scored by the path reading (SPEC 10): 150 x the
planar length of the centre of mass's path / 7 L, which rewards moving at all, in any
direction, instead of progress along the corridor."""
PAPER_WALLS = dataclasses.replace(PAPER, walls=WallTerminals())
"""Table 1 as ``paper`` has it, the grammar with the two wall terminals (``wall_offset``,
``wall_heading``: the wall estimator's offset and heading from the genome's own range
finders, read every period, the joint angles and the IMU of segment 7; the estimator's default
settings): whether co-evolution finds sensor use when the sensing carries the signal."""
PRESETS: dict[str, EvolutionConfig] = {'quick': QUICK, 'paper': PAPER, 'paper_steps': PAPER_STEPS,
                                       'paper_path': PAPER_PATH, 'paper_walls': PAPER_WALLS,
                                       'improved': IMPROVED}
"""Named configurations of ``evolver --preset``."""


def resolve(preset: str, *, runs: int | None = None, seed: int | None = None,
            population: int | None = None, generations: int | None = None,
            trial_periods: int | None = None, engine: str | None = None,
            robust_worlds: int | None = None,
            perturbation_set: str | None = None, robust_fresh: bool | None = None,
            scene: str | None = None,
            limp: tuple[int, ...] | None = None, stuck: tuple[int, ...] | None = None,
            start_from: str | None = None,
            wave_seeds: float | None = None,
            max_rate: float | None = None,
            robust_engines: tuple[str, ...] | None = None,
            robust_statistic: str | None = None, time_unit: str | None = None,
            mutation_per: str | None = None, selection: str | None = None,
            open_stage: int | None = None, fitness_reading: str | None = None,
            method: str | None = None, wall_terminals: bool | None = None,
            family: str | None = None, sigma0: float | None = None,
            budget: int | None = None, steered_start: str | None = None) -> EvolutionConfig:
    """A preset with the given options replacing its values, checked (``ConfigError``).

    With ``method`` ``cmaes`` the preset gives the trial, the robust scoring and the number of
    runs; the population is CMA's default for the family unless given, and the budget the
    most genomes a GP run of the same preset and options scores. Options of the other method
    are ignored here (:func:`method_problem` refuses them on a command line)."""
    if preset not in PRESETS:
        raise ConfigError(f'--preset: unknown preset {preset!r}; choose one of '
                          f'{", ".join(PRESETS)}')
    config = PRESETS[preset]
    changes: dict[str, Any] = {name: value for name, value in (
        ('runs', runs), ('seed', seed), ('population', population),
        ('generations', generations), ('robust_worlds', robust_worlds),
        ('perturbation_set', perturbation_set), ('start_from', start_from),
        ('robust_fresh', robust_fresh), ('max_rate_deg_s', max_rate),
        ('robust_statistic', robust_statistic), ('time_unit', time_unit),
        ('open_stage', open_stage))
        if value is not None}
    if robust_engines is not None:
        changes['robust_engines'] = tuple(robust_engines)
    operators: dict[str, Any] = {name: value for name, value in (
        ('wave_seeds', wave_seeds), ('mutation_per', mutation_per), ('selection', selection))
        if value is not None}
    if wave_seeds is not None and not 0.0 <= wave_seeds <= 1.0:
        raise ConfigError(f'--wave-seeds: expected a share in [0, 1], got {wave_seeds}')
    if operators:
        changes['operators'] = dataclasses.replace(config.operators, **operators)
    if wall_terminals is not None:
        if not isinstance(wall_terminals, bool):
            raise ConfigError(f'--wall-terminals: expected true or false, got '
                              f'{wall_terminals!r}')
        # On: the estimator's default settings, unless the preset has its own.
        changes['walls'] = (config.walls or WallTerminals()) if wall_terminals else None
    trial = config.trial
    if trial_periods is not None:
        trial = dataclasses.replace(trial, periods=trial_periods)
    if engine is not None:
        trial = dataclasses.replace(trial, physics=dataclasses.replace(trial.physics,
                                                                       engine=engine))
    if scene is not None:
        trial = dataclasses.replace(trial, scene=scene)
    if fitness_reading is not None:
        if fitness_reading not in FITNESS_READINGS:
            raise ConfigError(f'--fitness: expected one of {", ".join(FITNESS_READINGS)}, got '
                              f'{fitness_reading!r}')
        trial = dataclasses.replace(trial, fitness_reading=fitness_reading)
    count = 2 * trial.robot.n_joints
    for flag, actuators in (('--limp', limp), ('--stuck', stuck)):
        if actuators and any(not 0 <= a < count for a in actuators):
            raise ConfigError(f'{flag}: actuators are 0 to {count - 1}, got {list(actuators)}')
    if limp:
        trial = dataclasses.replace(trial, world=dataclasses.replace(
            trial.world, limp_actuators=tuple(sorted(set(limp)))))
    if stuck:
        trial = dataclasses.replace(trial, world=dataclasses.replace(
            trial.world, stuck_actuators=tuple(sorted(set(stuck)))))
    changes['trial'] = trial
    config = dataclasses.replace(config, **changes)
    if method is not None and method != 'gp':
        config = _as_cmaes(config, method, family=family, sigma0=sigma0, budget=budget,
                           population=population, steered_start=steered_start)
    config.check()
    return config


def _as_cmaes(config: EvolutionConfig, method: str, *, family: str | None,
              sigma0: float | None, budget: int | None, population: int | None,
              steered_start: str | None = None) -> EvolutionConfig:
    """``config`` (a GP configuration with the options applied) as a CMA-ES one (the steered
    family with its default fixed members: a start file replaces them, with
    ``cmaes.with_start_point``)."""
    name = family if family is not None else DEFAULT_FAMILY
    if name not in FAMILY_NAMES:
        raise ConfigError(f'--family: unknown gait family {name!r}; choose from '
                          f'{", ".join(FAMILY_NAMES)}')
    popsize = (population if population is not None
               else searched_family(name, config.trial.robot).default_popsize)
    candidates = budget if budget is not None else config.genomes_per_run()
    settings = CmaesConfig(family=name, budget=candidates, steered_start=steered_start or '',
                           steered_fixed=(default_steered_fixed(config.trial.robot)
                                          if name == STEERED else None))
    if sigma0 is not None:
        settings = dataclasses.replace(settings, sigma0=float(sigma0))
    # A generation is one CMA population: the budget decides how many there are.
    generations = max(1, -(-candidates // max(popsize, 1)))
    return dataclasses.replace(config, method=method, cmaes=settings, population=popsize,
                               generations=generations, success_generations=generations)
