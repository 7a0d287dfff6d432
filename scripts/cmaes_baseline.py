#!/usr/bin/env python3
"""Baselines: CMA-ES over a parametric sidewinding gait family.

The gait is written as two ordinary genome expressions (no ``lrf`` terminal), for joint i
(``segment_id``, 1..14) at time t:

    horizontal = A_h(i) * cos(w t + k i + phi) + c_h      (lifts the body: vertical plane)
    vertical   = A_v(i) * sin(w t + k i) + c_v             (bends the body: horizontal plane)

with amplitudes that change linearly along the body, A(i) = a0 + a1 i. CMA-ES searches nine
numbers; each coordinate of its box [0, 1]^9 maps linearly to a physical range (PARAMETERS):
the two amplitudes at the head joint (i = 1) and at the tail joint (i = 14), which fix a0 and a1
and keep every joint in between within the 0.96 rad (55 deg) stops; w, k, phi; the two
offsets. Fitness is the trial's fitness (CMA minimises its negative).

Budget and determinism. ``--trials N`` is the number of trials per run (seed). A generation
costs ``--popsize`` trials; when fewer remain, the last generation evaluates only that many of
its candidates and is not told to CMA. When CMA stops by its own criteria before the budget is
spent, it restarts from a new mean with the same population size. Restart r of seed s uses CMA's
own seed option ``1000 s + r + 1`` (CMA reads 0 as "seed from the clock") and the initial mean
``numpy.random.default_rng([s, r])``, so a run is a pure function of its options and seed,
whatever ``--workers``, and the run with budget N is the first N trials of the run with any
larger budget. The result files hold no wall times (those are in the progress lines).

``--max-rate R`` rate-limits the gait's commands to R deg/s (kept in every genome file, see
``snakebot_ros/sim/rate_limit.py``). ``--robust K`` scores every candidate in K worlds of the
default perturbation set, fresh each generation (seeded as the evolver's robust mode), its
fitness their mean: a candidate then costs K trials, and ``--trials`` counts candidates.
``--robust-engines mujoco,pybullet`` runs world j of the K on the j-th engine in turn (the
evolver's option of the same name), so that a candidate is scored under both servo models.

``--family sensing`` closes the loop: the bending wave of joint i gets ``g * lrf`` added, g
searched in [-1, 1] rad, ``lrf`` the proximity its segment's range finder last held (0: nothing
in range, 1: touching), and the LRF chromosome (orientation, range, firing angle) is searched
with the waves: 13 numbers, the paper's co-evolution of sensing and gait in a form CMA-ES can
tune. ``--family sensing_on`` fixes the firing angle at the lifting wave's centre c_h, which
the wave crosses every cycle, so that the search cannot switch the sensors off by their firing
angle (12 numbers). ``--family sensing_amp`` (12 numbers, firing as ``sensing_on``) puts the
proximity into the bending amplitude instead, A_v(i) = a_v0 + a_v1 i + g * lrf: a segment that
sees something changes its stride, which turns a sidewinder rather than bending it. ``--family
sensing_arc`` (12 numbers, firing as ``sensing_on``) bends joint i by ``g * lrf * (i - 7.5) /
6.5``: a bending offset, the lever that turns a heading-holding gait alike on both engines
(``scripts/steering_levers.py``), with opposite signs at the two ends, so that a wall seen by
the head turns the body one way and a wall seen by the tail the other. ``--family open`` (the
default) is the nine-number open-loop family above.

``--start-from BEST.json`` starts the first CMA of every run at another baseline run's best
point, or at a gait of ``scripts/steering_oracle.py`` (the unit-box point kept in its
provenance; same family), so that a gait found in one
setting (the open plane, one engine) can be refined in another (the corridor, both engines);
``--sigma0`` then sets how far the search strays from it. Restarts start from random points as
before. The point is recorded as the option ``x0``. An ``open`` point may also start a sensing
family, whose numbers begin with the open family's: the added numbers start at the middle of
their ranges, a gain of 0, so the search starts from the open-loop gait itself.

Layout of ``--out DIR``::

    baseline.json               options, parameter ranges, gait templates
    seed_<s>/checkpoint.json    every completed generation: candidates and fitness (resume)
    seed_<s>/generations.csv    one row per generation: best so far, best, mean, median, sigma
    seed_<s>/trials.csv         one row per trial: fitness and the nine physical parameters
    seed_<s>/best.json          best genome (snakebot-genome/1, fitness and provenance)
    seed_<s>/robust.json        best genome over 8 perturbed worlds and in the other engine
    summary.json, summary.csv   one entry per finished run, and an aggregate
    best_vs_trials.png          best fitness so far against trials, all runs

``--resume`` continues DIR: each run replays its checkpoint through CMA (no trial is repeated;
the candidates must come out identical, or resuming is refused) and goes on from there; with a
larger ``--trials`` it extends every run to the new budget (the checkpoints are plain JSON).

Example: ``.venv/bin/python scripts/cmaes_baseline.py --scene corridor --seeds 0 1 2
--trials 1000 --workers 1 --out results/baselines/corridor_1000``
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig
from snakebot_ros.evolution.executors import score_over_worlds
from snakebot_ros.files import code_version, write_json, write_text
from snakebot_ros.genome import MAX_RATE_LIMITS_DEG_S, Genome, LrfGenes, save_genome
from snakebot_ros.gp.tree import parse
from snakebot_ros.scene import SceneError, load_scene
from snakebot_ros.sim.fitness import REACHED_FITNESS

PROG = 'cmaes_baseline'
BASELINE_FORMAT = 'snakebot-cmaes-baseline/1'
CHECKPOINT_FORMAT = 'snakebot-cmaes-checkpoint/1'
SUMMARY_FORMAT = 'snakebot-cmaes-summary/1'
BASELINE_FILE = 'baseline.json'
CHECKPOINT_FILE = 'checkpoint.json'
ROBUST_FILE = 'robust.json'
PLOT_FILE = 'best_vs_trials.png'
PAPER_BUDGET = 200 + 39 * 196
"""Most trials of one run of the paper preset's GP (200, then 196 per generation for 39 more
generations, the 4 elites not re-simulated): the default budget, for a like-for-like baseline."""
WORLDS = 8
"""Perturbed worlds the best genome of a run is re-scored in (SPEC section 8)."""
PERTURBATION_SET = 'default'
SIGMA0 = 0.25
"""Initial step size in the unit box."""
TOLX = 1e-4
"""CMA stops (and restarts) once its steps are below this share of every range."""
STOP_JOINT_RAD = 0.96
"""Largest amplitude: the servos' +-55 deg stops."""
LRF = LrfGenes(orientation_deg=0.0, range_cm=30.0, threshold_deg=0.0)
"""LRF chromosome of every genome; the gait never reads the sensors, so it plays no part."""
FIRST_JOINT, LAST_JOINT = 1, 14


@dataclass(frozen=True)
class Parameter:
    """One searched number: its name, physical range and unit, and what it is."""

    name: str
    low: float
    high: float
    unit: str
    meaning: str

    def value(self, unit_value: float) -> float:
        """The physical value of a coordinate of the unit box, rounded to 6 decimals."""
        clipped = min(max(float(unit_value), 0.0), 1.0)
        return round(self.low + (self.high - self.low) * clipped, 6)


PARAMETERS = (
    Parameter('amp_h_head', 0.0, STOP_JOINT_RAD, 'rad', 'lifting amplitude A_h at joint 1'),
    Parameter('amp_h_tail', 0.0, STOP_JOINT_RAD, 'rad', 'lifting amplitude A_h at joint 14'),
    Parameter('amp_v_head', 0.0, STOP_JOINT_RAD, 'rad', 'bending amplitude A_v at joint 1'),
    Parameter('amp_v_tail', 0.0, STOP_JOINT_RAD, 'rad', 'bending amplitude A_v at joint 14'),
    Parameter('omega', 1.0, 8.0, 'rad/s', 'temporal frequency w of both waves'),
    Parameter('k', 0.0, 1.5, 'rad', 'phase step k per segment of both waves'),
    Parameter('phi', -math.pi, math.pi, 'rad', 'phase of the lifting wave after the bending one'),
    Parameter('offset_h', -0.4, 0.4, 'rad', 'constant c_h added to the lifting angle'),
    Parameter('offset_v', -0.4, 0.4, 'rad', 'constant c_v added to the bending angle (an arc)'),
)
DIMENSION = len(PARAMETERS)
HORIZONTAL_TEMPLATE = ('(+ (* (+ {a_h0} (* {a_h1} segment_id)) '
                       '(cos (+ (+ (* {omega} time) (* {k} segment_id)) {phi}))) {offset_h})')
VERTICAL_TEMPLATE = ('(+ (* (+ {a_v0} (* {a_v1} segment_id)) '
                     '(sin (+ (* {omega} time) (* {k} segment_id)))) {offset_v})')
SENSING_PARAMETERS = (
    Parameter('lrf_gain', -1.0, 1.0, 'rad', 'bending added per unit of proximity (lrf)'),
    Parameter('lrf_orientation_deg', -180.0, 180.0, 'deg', 'LRF direction about the segment'),
    Parameter('lrf_range_cm', 5.0, 69.0, 'cm', 'LRF range'),
    Parameter('lrf_threshold_deg', -55.0, 55.0, 'deg', 'lifting angle whose rise fires the LRF'),
)
SENSING_VERTICAL_TEMPLATE = ('(+ (+ (* (+ {a_v0} (* {a_v1} segment_id)) '
                             '(sin (+ (* {omega} time) (* {k} segment_id)))) {offset_v}) '
                             '(* {lrf_gain} lrf))')
SIGNED_SENSING_VERTICAL_TEMPLATE = ('(+ (+ (* (+ {a_v0} (* {a_v1} segment_id)) '
                                    '(sin (+ (* {omega} time) (* {k} segment_id)))) {offset_v}) '
                                    '(* {lrf_gain} (* lrf (/ (- segment_id 7.5) 6.5))))')
AMPLITUDE_SENSING_VERTICAL_TEMPLATE = ('(+ (* (+ (+ {a_v0} (* {a_v1} segment_id)) '
                                       '(* {lrf_gain} lrf)) '
                                       '(sin (+ (* {omega} time) (* {k} segment_id)))) '
                                       '{offset_v})')


@dataclass(frozen=True)
class Family:
    """A gait family: the searched numbers and the two expression templates."""

    name: str
    parameters: tuple[Parameter, ...]
    horizontal: str
    vertical: str
    description: str

    @property
    def dimension(self) -> int:
        return len(self.parameters)

    @property
    def default_popsize(self) -> int:
        """CMA's default population size for this many numbers."""
        return 4 + int(3 * math.log(self.dimension))

    def lrf(self, params: dict[str, float]) -> LrfGenes:
        """The LRF chromosome of a point (fixed and unread in the open-loop family). Without
        a searched firing angle, the sensors fire as the lifting wave rises through its own
        centre, c_h, which it crosses every cycle: they cannot be switched off that way."""
        if 'lrf_range_cm' not in params:
            return LRF
        threshold = params.get('lrf_threshold_deg',
                               round(max(-55.0, min(55.0, math.degrees(params['offset_h']))), 6))
        return LrfGenes(orientation_deg=params['lrf_orientation_deg'],
                        range_cm=params['lrf_range_cm'], threshold_deg=threshold)


FAMILIES = {
    'open': Family('open', PARAMETERS, HORIZONTAL_TEMPLATE, VERTICAL_TEMPLATE,
                   'open-loop sidewinding: two amplitude-graded travelling waves (9 numbers)'),
    'sensing': Family('sensing', PARAMETERS + SENSING_PARAMETERS, HORIZONTAL_TEMPLATE,
                      SENSING_VERTICAL_TEMPLATE,
                      "the same waves, each joint bending by a gain times its segment's LRF "
                      'proximity, with the LRF chromosome searched too (13 numbers)'),
}
FAMILIES['sensing_on'] = Family(
    'sensing_on', PARAMETERS + SENSING_PARAMETERS[:3], HORIZONTAL_TEMPLATE,
    SENSING_VERTICAL_TEMPLATE,
    "the sensing family with the firing angle fixed at the lifting wave's centre, so that "
    'every sensor fires once a cycle (12 numbers)')
FAMILIES['sensing_amp'] = Family(
    'sensing_amp', PARAMETERS + SENSING_PARAMETERS[:3], HORIZONTAL_TEMPLATE,
    AMPLITUDE_SENSING_VERTICAL_TEMPLATE,
    "the open-loop waves with each joint's bending amplitude changed by a gain times its "
    "segment's LRF proximity, every sensor firing once a cycle (12 numbers)")
FAMILIES['sensing_arc'] = Family(
    'sensing_arc', PARAMETERS + SENSING_PARAMETERS[:3], HORIZONTAL_TEMPLATE,
    SIGNED_SENSING_VERTICAL_TEMPLATE,
    "the open-loop waves with each joint bending by a gain times its segment's LRF proximity "
    'times its place along the body, -1 at the head to +1 at the tail, every sensor firing '
    'once a cycle (12 numbers)')
"""The gait families ``--family`` chooses from."""
DEFAULT_POPSIZE = FAMILIES['open'].default_popsize
"""CMA's default population size for nine numbers (10)."""
RESULT_OPTIONS = ('scene', 'engine', 'trials', 'popsize', 'duration_s', 'sigma0',
                  'max_rate_deg_s', 'robust_worlds', 'robust_set', 'robust_engines',
                  'robust_statistic', 'family', 'x0')
"""Options that decide a run's result (what --resume must not change, but for a larger
--trials)."""


class UsageError(Exception):
    """A refused command line or output directory: one line on stderr, exit status 2."""


# -- the gait family ------------------------------------------------------------------------------
def physical(x: Sequence[float], family: Family = FAMILIES['open']) -> dict[str, float]:
    """The named physical parameters of a point of the family's unit box."""
    return {p.name: p.value(v) for p, v in zip(family.parameters, x, strict=True)}


def coefficients(params: dict[str, float]) -> dict[str, float]:
    """The constants of the two expressions: A(i) = a0 + a1 i through the head and tail values."""
    span = LAST_JOINT - FIRST_JOINT
    values = dict(params)
    for wave in ('h', 'v'):
        head, tail = params[f'amp_{wave}_head'], params[f'amp_{wave}_tail']
        slope = (tail - head) / span
        values[f'a_{wave}1'] = round(slope, 9)
        values[f'a_{wave}0'] = round(head - slope * FIRST_JOINT, 9)
    return values


def gait_genome(x: Sequence[float], max_rate_deg_s: float = 0.0,
                family: Family = FAMILIES['open'], **metadata: Any) -> Genome:
    """The genome of a point of the family's unit box, its commands rate-limited to
    ``max_rate_deg_s`` (0: no limit; ``metadata``: fitness, provenance)."""
    params = physical(x, family)
    values = {name: repr(float(value)) for name, value in coefficients(params).items()}
    return Genome(lrf=family.lrf(params),
                  horizontal=parse(family.horizontal.format(**values), field='horizontal',
                                   allow_adf=False),
                  vertical=parse(family.vertical.format(**values), field='vertical',
                                 allow_adf=True),
                  max_rate_deg_s=max_rate_deg_s or None, **metadata)


# -- options -------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description='CMA-ES over a parametric open-loop sidewinding gait '
        '(an amplitude-graded travelling wave in each plane; 9 numbers), as a baseline for '
        'the evolved controllers.')
    parser.add_argument('--scene', help='corridor (default), open, or a scene JSON file')
    parser.add_argument('--engine', choices=ENGINES, help='physics engine (default mujoco)')
    parser.add_argument('--seeds', type=int, nargs='+', metavar='S',
                        help='one run per seed (default 0)')
    parser.add_argument('--trials', type=int, metavar='N',
                        help=f'trials per run (default {PAPER_BUDGET}, the paper GP budget)')
    parser.add_argument('--family', choices=tuple(FAMILIES),
                        help='gait family: open (default; open-loop, 9 numbers), sensing '
                             "(the same waves steered by each segment's LRF, 13 numbers) or "
                             'sensing_on (sensing, every sensor firing once a cycle, 12) or '
                             "sensing_amp (the LRF changes each joint's bending amplitude "
                             'instead of its offset, 12) or sensing_arc (the offset, with '
                             'opposite signs at the head and the tail, 12)')
    parser.add_argument('--popsize', type=int, metavar='P',
                        help="CMA population size (default CMA's for the family: 10 for "
                             'open, 11 for sensing)')
    parser.add_argument('--sigma0', type=float,
                        help=f'initial step size in the unit box (default {SIGMA0})')
    parser.add_argument('--duration', type=float, metavar='SECONDS',
                        help='trial length (default 20)')
    parser.add_argument('--max-rate', type=float, metavar='DEG_S',
                        help="rate-limit the gait's commands to DEG_S deg/s (default 0: none)")
    parser.add_argument('--robust', type=int, metavar='K',
                        help='score every candidate in K perturbed worlds of the default set, '
                             'fresh each generation, its fitness their mean (default 0: one '
                             'nominal trial)')
    parser.add_argument('--perturb-set', metavar='SET',
                        help="perturbation set of --robust: 'default', 'model' or a JSON file "
                             "(the final check of every best always uses 'default')")
    parser.add_argument('--robust-engines', metavar='A,B',
                        type=lambda text: [p.strip() for p in text.split(',') if p.strip()],
                        help='--robust across engines: world j of K on the j-th of these in '
                             'turn (default: all on --engine)')
    parser.add_argument('--robust-statistic', choices=('mean', 'min', 'engine_min'),
                        help="--robust: a candidate's fitness is the mean of its worlds "
                             "(default), the min (its worst world) or engine_min (its worse "
                             "engine's mean, with --robust-engines)")
    parser.add_argument('--start-from', type=Path, metavar='BEST_JSON',
                        help="start each run's first CMA at this baseline genome's point "
                             '(a best.json written by this script or a gait of '
                             'steering_oracle.py; same --family and --max-rate)')
    parser.add_argument('--workers', type=int, default=None,
                        help='parallel trial processes (default: CPU count)')
    parser.add_argument('--out', required=True, type=Path, help='new output directory')
    parser.add_argument('--resume', action='store_true',
                        help='continue the experiment in --out with its recorded options')
    return parser


def resolve_options(args: argparse.Namespace) -> dict[str, Any]:
    """The result-deciding options, defaults filled in and checked, and the seeds."""
    options: dict[str, Any] = {
        'scene': args.scene if args.scene is not None else 'corridor',
        'engine': args.engine if args.engine is not None else 'mujoco',
        'trials': args.trials if args.trials is not None else PAPER_BUDGET,
        'popsize': (args.popsize if args.popsize is not None
                    else FAMILIES[args.family or 'open'].default_popsize),
        'duration_s': float(args.duration) if args.duration is not None else 20.0,
        'sigma0': float(args.sigma0) if args.sigma0 is not None else SIGMA0,
        'max_rate_deg_s': float(args.max_rate) if args.max_rate is not None else 0.0,
        'robust_worlds': args.robust if args.robust is not None else 0,
        'robust_set': args.perturb_set if args.perturb_set is not None else PERTURBATION_SET,
        'robust_engines': args.robust_engines if args.robust_engines is not None else [],
        'robust_statistic': args.robust_statistic or 'mean',
        'family': args.family or 'open',
        # On --resume the recorded family decides (prepare_out checks the point).
        'x0': None,
    }
    if not args.resume:
        options['x0'] = start_point(args.start_from, options['family'],
                                    options['max_rate_deg_s'])
    seeds = list(args.seeds) if args.seeds is not None else [0]
    if options['trials'] < 1:
        raise UsageError(f'--trials {options["trials"]}: at least 1 trial per run')
    if options['popsize'] < 2:
        raise UsageError(f'--popsize {options["popsize"]}: CMA-ES needs at least 2')
    if not 0 < options['duration_s'] <= 3600:
        raise UsageError(f'--duration {options["duration_s"]}: expected 0 < seconds <= 3600')
    if not 0 < options['sigma0'] <= 1:
        raise UsageError(f'--sigma0 {options["sigma0"]}: expected 0 < sigma0 <= 1')
    low, high = MAX_RATE_LIMITS_DEG_S
    if options['max_rate_deg_s'] != 0 and not low <= options['max_rate_deg_s'] <= high:
        raise UsageError(f'--max-rate {options["max_rate_deg_s"]:g}: expected 0 (none) or '
                         f'{low:g} to {high:g} deg/s')
    if not 0 <= options['robust_worlds'] <= 64:
        raise UsageError(f'--robust {options["robust_worlds"]}: expected 0 (off) to 64 worlds')
    from snakebot_ros.evolution.config import robust_engines_problem
    problem = robust_engines_problem(options['robust_engines'], options['robust_worlds'])
    if problem:
        raise UsageError(problem)
    from snakebot_ros.perturb import PerturbationError, load_perturbation_set
    try:
        load_perturbation_set(options['robust_set'])
    except PerturbationError as error:
        raise UsageError(f'--perturb-set: {error}') from None
    if any(seed < 0 or seed >= 4_000_000 for seed in seeds):
        raise UsageError('--seeds: seeds are integers from 0 to 3999999')
    if len(set(seeds)) != len(seeds):
        raise UsageError('--seeds: a seed is given twice')
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers {args.workers}: at least 1 worker is needed')
    return {**options, 'seeds': seeds}


def start_point(path: Path | None, family: str,
                max_rate_deg_s: float | None = None) -> list[float] | None:
    """The unit-box point of a baseline genome (``--start-from``), checked against ``family``
    and, when given, against the run's rate limit (0: none): a rate-limited gait started
    without its limit would be another gait."""
    if path is None:
        return None
    from snakebot_ros.genome import GenomeError, load_genome
    try:
        genome = load_genome(path)
    except (OSError, GenomeError) as error:
        raise UsageError(f'--start-from {path}: {error}') from None
    provenance = genome.provenance or {}
    point, origin = provenance.get('unit_box'), provenance.get('origin')
    if not isinstance(point, list) or not isinstance(origin, str) or \
            not origin.startswith((PROG, 'steering_oracle')):
        raise UsageError(f'--start-from {path}: not a best.json of {PROG} or a gait of '
                         'steering_oracle (no unit_box in its provenance)')
    # Genomes written before the family was recorded name it in their origin ("over the
    # sensing sidewinding gait family"); the first ones had only the open-loop family.
    recorded = provenance.get('family') or next(
        (name for name in FAMILIES if f' over the {name} ' in origin), 'open')
    source, target = FAMILIES.get(recorded), FAMILIES[family]
    # The same family, or the open-loop one into a family that extends it. Families with the
    # same numbers but other templates (sensing_on, sensing_amp) are different gaits.
    extends = recorded == 'open' and target.parameters[:len(PARAMETERS)] == PARAMETERS
    if source is None or len(point) != source.dimension or \
            not (recorded == family or extends):
        raise UsageError(f'--start-from {path}: a point of the {recorded} family '
                         f'({len(point)} numbers), not of --family {family} or of the '
                         'open-loop family it extends')
    rate = genome.max_rate_deg_s or 0.0
    if max_rate_deg_s is not None and rate != max_rate_deg_s:
        raise UsageError(f'--start-from {path}: its gait is rate-limited to {rate:g} deg/s '
                         f'(0: none), this run to {max_rate_deg_s:g}; give --max-rate {rate:g}')
    if not all(isinstance(v, (int, float)) and 0.0 <= v <= 1.0 for v in point):
        raise UsageError(f'--start-from {path}: unit_box values must lie in [0, 1]')
    # Numbers the source family lacks start at the middle of their ranges (a gain of 0).
    return [float(v) for v in point] + [0.5] * (target.dimension - source.dimension)


def trial_config(options: dict[str, Any], engine: str | None = None) -> TrialConfig:
    """The trial every candidate of the experiment runs (in ``engine``, if given)."""
    base = TrialConfig()
    return TrialConfig(scene=options['scene'],
                       periods=max(1, round(options['duration_s'] / base.period_s)),
                       physics=PhysicsConfig(engine=engine or options['engine']))


def generation_worlds(trial: TrialConfig, seed: int, generation: int, count: int,
                      perturbation_set: str = PERTURBATION_SET,
                      engines: Sequence[str] = ()) -> list[TrialConfig]:
    """The perturbed worlds every candidate of one generation is scored in (``--robust``),
    seeded and spread over ``engines`` as the evolver's robust mode does."""
    from snakebot_ros.evolution.run import generation_world_seeds, on_engines
    from snakebot_ros.perturb import load_perturbation_set
    from snakebot_ros.sim.robust import perturbed_trials
    return on_engines(perturbed_trials(trial, load_perturbation_set(perturbation_set),
                                       generation_world_seeds(seed, generation, count)),
                      engines)


def recorded_options(record: dict[str, Any]) -> dict[str, Any]:
    """A ``baseline.json`` record's options, with the defaults of options added since: records
    older than an option ran without it."""
    return {'max_rate_deg_s': 0.0, 'robust_worlds': 0, 'robust_set': PERTURBATION_SET,
            'robust_engines': [], 'robust_statistic': 'mean', 'family': 'open', 'x0': None,
            **record['options']}


def replay_best(best_path: Path) -> float:
    """A run's ``best.json`` scored again as its run scored it (the nominal world, or its
    generation's perturbed worlds with ``--robust``): its recorded fitness, for this code's
    physics, since every trial is deterministic."""
    from snakebot_ros.evolution.executors import ROBUST_STATISTICS
    from snakebot_ros.genome import load_genome
    from snakebot_ros.sim.trial import run_trial
    options = recorded_options(json.loads((best_path.parent.parent / BASELINE_FILE).read_text(
        encoding='utf-8')))
    genome = load_genome(best_path)
    provenance = genome.provenance or {}
    trial = trial_config(options)
    worlds = (generation_worlds(trial, int(provenance['seed']), int(provenance['generation']),
                                options['robust_worlds'], options['robust_set'],
                                options['robust_engines'])
              if options['robust_worlds'] else [trial])
    fitness = [run_trial(genome, world, full_trace=False).fitness for world in worlds]
    return ROBUST_STATISTICS[options['robust_statistic']](
        fitness, [world.physics.engine for world in worlds])


def other_engine(name: str) -> str:
    """The engine a result is checked on: the one it was not made with."""
    return next(engine for engine in ENGINES if engine != name)


def baseline_record(options: dict[str, Any]) -> dict[str, Any]:
    import cma
    family = FAMILIES[options['family']]
    return {'format': BASELINE_FORMAT,
            'options': options, 'code': [code_version()],
            'trial_periods': trial_config(options).periods,
            'perturbation_set': PERTURBATION_SET, 'worlds': WORLDS,
            'cma_version': cma.__version__, 'tolx': TOLX,
            'family': family.description,
            'parameters': [dataclasses.asdict(p) for p in family.parameters],
            'horizontal': family.horizontal, 'vertical': family.vertical,
            'amplitude': 'A(i) = a0 + a1 * i, a1 = (A_tail - A_head) / 13, a0 = A_head - a1'}


def prepare_out(args: argparse.Namespace, options: dict[str, Any]) -> dict[str, Any]:
    """Refuse an unusable ``--out``; on ``--resume`` return the recorded options."""
    out: Path = args.out
    if not args.resume:
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise UsageError(f'--out {out} exists and is not empty; give a new directory '
                             'or --resume to continue it')
        return options
    record_path = out / BASELINE_FILE
    try:
        record = json.loads(record_path.read_text(encoding='utf-8'))
        if record.get('format') != BASELINE_FORMAT:
            raise ValueError(f'not a {BASELINE_FORMAT} record')
        stored = recorded_options(record)
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise UsageError(f'--resume: cannot read {record_path} ({error})') from None
    given = {'scene': args.scene, 'engine': args.engine, 'trials': args.trials,
             'popsize': args.popsize,
             'duration_s': None if args.duration is None else float(args.duration),
             'sigma0': None if args.sigma0 is None else float(args.sigma0),
             'max_rate_deg_s': None if args.max_rate is None else float(args.max_rate),
             'robust_worlds': args.robust, 'robust_set': args.perturb_set,
             'robust_engines': args.robust_engines,
             'robust_statistic': args.robust_statistic, 'family': args.family,
             'x0': (start_point(args.start_from, args.family or stored['family'],
                                stored['max_rate_deg_s'])
                    if args.start_from is not None else None)}
    if given['trials'] is not None and given['trials'] > stored['trials']:
        stored = {**stored, 'trials': given['trials']}  # a larger budget continues every run
    for name in RESULT_OPTIONS:
        if given[name] is not None and given[name] != stored[name]:
            raise UsageError(f'--resume: {name} {given[name]} differs from the recorded '
                             f'{stored[name]}; leave it out to continue {out}')
    seeds = list(stored['seeds'])
    seeds += [seed for seed in (args.seeds or []) if seed not in seeds]
    return {**{name: stored[name] for name in RESULT_OPTIONS}, 'seeds': seeds,
            'run_seeds': list(args.seeds) if args.seeds else list(stored['seeds'])}


# -- one run ----------------------------------------------------------------------------------
@dataclass
class Generation:
    """One completed generation: its candidates (unit box) and their outcomes."""

    generation: int
    restart: int
    x: list[list[float]]
    fitness: list[float]
    blew_up: list[bool]
    failed: list[bool]
    told: bool
    sigma: float = 0.0
    stop: str = ''

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class RunState:
    """A run after its last completed generation."""

    seed: int
    generations: list[Generation] = field(default_factory=list)

    @property
    def fitness(self) -> list[float]:
        return [f for g in self.generations for f in g.fitness]

    @property
    def trials(self) -> int:
        return sum(len(g.fitness) for g in self.generations)

    def best(self) -> tuple[float, int, Generation, int]:
        """(fitness, 1-based trial, generation, index in it) of the first best trial."""
        best: tuple[float, int, Generation, int] | None = None
        count = 0
        for gen in self.generations:
            for index, value in enumerate(gen.fitness):
                count += 1
                if best is None or value > best[0]:
                    best = (value, count, gen, index)
        assert best is not None
        return best


def new_strategy(seed: int, restart: int, options: dict[str, Any]) -> Any:
    import cma
    dimension = FAMILIES[options['family']].dimension
    x0 = np.random.default_rng([seed, restart]).uniform(0.1, 0.9, dimension)
    if restart == 0 and options.get('x0') is not None:
        x0 = np.array(options['x0'], dtype=float)
    return cma.CMAEvolutionStrategy(list(x0), options['sigma0'], {
        'seed': 1000 * seed + restart + 1, 'popsize': options['popsize'], 'bounds': [0, 1],
        'tolx': TOLX, 'verbose': -9, 'verb_disp': 0, 'verb_log': 0, 'maxiter': math.inf,
        'maxfevals': math.inf})


def load_checkpoint(directory: Path, seed: int) -> list[Generation]:
    path = directory / CHECKPOINT_FILE
    if not path.exists():
        return []
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        if data.get('format') != CHECKPOINT_FORMAT or data.get('seed') != seed:
            raise ValueError(f'not a {CHECKPOINT_FORMAT} checkpoint of seed {seed}')
        return [Generation(**item) for item in data['generations']]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise UsageError(f'--resume: cannot read {path} ({error})') from None


def csv_text(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator='\n')
    writer.writerow(header)
    writer.writerows(rows)
    return stream.getvalue()


def number(value: float, digits: int = 6) -> str:
    return f'{value:.{digits}f}'


def write_run_files(directory: Path, state: RunState, family: Family) -> None:
    """Rewrite the run's CSVs, then its checkpoint (the commit point), from ``state``."""
    names = [p.name for p in family.parameters]
    rows, trial_rows, used, best = [], [], 0, -math.inf
    for gen in state.generations:
        for index, value in enumerate(gen.fitness):
            used += 1
            trial_rows.append([used, gen.generation, gen.restart, number(value),
                               int(gen.blew_up[index]), int(gen.failed[index]),
                               *physical(gen.x[index], family).values()])
        best = max(best, *gen.fitness)
        rows.append([gen.generation, gen.restart, used, number(best), number(max(gen.fitness)),
                     number(float(np.mean(gen.fitness))), number(float(np.median(gen.fitness))),
                     number(gen.sigma, 8), sum(gen.blew_up), sum(gen.failed), int(gen.told),
                     gen.stop])
    write_text(directory / 'generations.csv', csv_text(
        ['generation', 'restart', 'trials', 'best', 'gen_best', 'mean', 'median', 'sigma',
         'blew_up', 'failed', 'told', 'stop'], rows))
    write_text(directory / 'trials.csv', csv_text(
        ['trial', 'generation', 'restart', 'fitness', 'blew_up', 'failed', *names], trial_rows))
    write_json(directory / CHECKPOINT_FILE, {
        'format': CHECKPOINT_FORMAT, 'seed': state.seed,
        'generations': [g.to_dict() for g in state.generations]})


def run_cmaes(seed: int, options: dict[str, Any], directory: Path, executor: Any) -> RunState:
    """Run (or replay and continue) the CMA-ES of one seed up to the trial budget."""
    directory.mkdir(parents=True, exist_ok=True)
    stored = load_checkpoint(directory, seed)
    trial = trial_config(options)
    family = FAMILIES[options['family']]
    budget, popsize = options['trials'], options['popsize']
    state = RunState(seed)
    restart = 0
    strategy = new_strategy(seed, restart, options)
    if stored:
        print(f'seed {seed}: replaying {len(stored)} generations from {directory}', flush=True)
    while state.trials < budget:
        number_of_generation = len(state.generations)
        count = min(popsize, budget - state.trials)
        candidates = strategy.ask()
        x = [[float(v) for v in c] for c in candidates[:count]]
        sigma = float(strategy.sigma)
        started = time.perf_counter()
        fitness, blew_up, failed, fresh = [], [], [], x
        if number_of_generation < len(stored):
            old = stored[number_of_generation]
            done = len(old.x)
            # A partial last generation is continued when the budget has grown since.
            if (old.restart != restart or done > count
                    or not np.array_equal(np.array(old.x), np.array(x[:done]))):
                raise UsageError(f'--resume: generation {number_of_generation} of seed {seed} '
                                 'does not replay identically (another cma version?); '
                                 'start a new --out')
            fitness, blew_up, failed = list(old.fitness), list(old.blew_up), list(old.failed)
            fresh = x[done:]
        if fresh:
            genomes = [gait_genome(v, options['max_rate_deg_s'], family) for v in fresh]
            if options['robust_worlds']:
                outcomes = score_over_worlds(executor, genomes, generation_worlds(
                    trial, seed, number_of_generation, options['robust_worlds'],
                    options['robust_set'], options['robust_engines']),
                    statistic=options['robust_statistic'])
            else:
                outcomes = executor.map(genomes, trial)
            fitness += [float(o.fitness) for o in outcomes]
            blew_up += [bool(o.blew_up) for o in outcomes]
            failed += [bool(o.failed) for o in outcomes]
        told = count == len(candidates)
        stop = ''
        if told:
            strategy.tell(candidates, [-f for f in fitness])
            reasons = strategy.stop()
            if reasons:
                stop = ';'.join(sorted(str(key) for key in reasons))
        state.generations.append(Generation(number_of_generation, restart, x, fitness, blew_up,
                                            failed, told, sigma, stop))
        if fresh:
            write_run_files(directory, state, family)
            print(f'seed {seed} gen {number_of_generation:4d} restart {restart} trials '
                  f'{state.trials}/{budget} best {max(state.fitness):7.2f} gen-best '
                  f'{max(fitness):7.2f} mean {np.mean(fitness):7.2f} sigma {sigma:.4f} '
                  f'({time.perf_counter() - started:.1f} s)'
                  f'{f"; CMA stopped ({stop}), restarting" if stop else ""}', flush=True)
        if stop:
            restart += 1
            strategy = new_strategy(seed, restart, options)
    if len(stored) > len(state.generations):
        raise UsageError(f'--resume: the checkpoint of seed {seed} holds more trials than '
                         f'--trials {budget}')
    write_run_files(directory, state, family)
    return state


def best_genome(state: RunState, options: dict[str, Any]) -> Genome:
    value, trial_number, gen, index = state.best()
    family = FAMILIES[options['family']]
    params = physical(gen.x[index], family)
    import cma
    provenance = {
        'origin': f'cmaes_baseline: CMA-ES over the {family.name} sidewinding gait family',
        'family': family.name, 'seed': state.seed, 'trials': state.trials,
        'trial_of_best': trial_number,
        'generation': gen.generation, 'restart': gen.restart,
        'engine': options['engine'], 'scene': options['scene'],
        'duration_s': options['duration_s'], 'popsize': options['popsize'],
        'sigma0': options['sigma0'], 'cma_version': cma.__version__,
        'parameters': params,
        'coefficients': {k: v for k, v in coefficients(params).items() if k.startswith('a_')},
        'unit_box': gen.x[index],
    }
    return gait_genome(gen.x[index], options['max_rate_deg_s'], family, fitness=value,
                       provenance=provenance)


def rescore(genome: Genome, state: RunState, options: dict[str, Any], directory: Path,
            executor: Any) -> dict[str, Any]:
    """The best genome over perturbed worlds and in the other engine (kept in robust.json; a
    record with a trial that could not be run is scored again by --resume)."""
    path = directory / ROBUST_FILE
    if path.exists():
        try:
            record: dict[str, Any] = json.loads(path.read_text(encoding='utf-8'))
            if record.get('genome_fitness') == genome.fitness and record.get('failed') == 0:
                return record
        except (OSError, ValueError):
            pass  # unreadable: score again
    from snakebot_ros.perturb import load_perturbation_set, world_seeds
    from snakebot_ros.sim.robust import RobustScore, perturbed_trials
    trial = trial_config(options)
    perturbations = load_perturbation_set(PERTURBATION_SET)
    seeds = world_seeds(state.seed, WORLDS)
    engine = other_engine(options['engine'])
    # The perturbed worlds (as sim.robust.robust_score runs them) and the other engine's
    # nominal world in one batch, so that failed trials can be told from blown-up ones.
    outcomes = executor.map([genome] * (WORLDS + 1),
                            [*perturbed_trials(trial, perturbations, seeds),
                             trial_config(options, engine)])
    worlds, outcome = outcomes[:WORLDS], outcomes[WORLDS]
    score = RobustScore(fitness=tuple(o.fitness for o in worlds), seeds=tuple(seeds),
                        blew_up=sum(o.blew_up or o.failed for o in worlds),
                        set_name=perturbations.name, engine=trial.physics.engine)
    record = {'seed': state.seed, 'genome': 'best.json', 'genome_fitness': genome.fitness,
              'failed': sum(o.failed for o in outcomes),
              'messages': sorted({o.message for o in outcomes if o.failed}),
              'perturbed': score.to_dict(),
              'other_engine': {'engine': engine, 'fitness': outcome.fitness,
                               'blew_up': outcome.blew_up, 'failed': outcome.failed,
                               'message': outcome.message},
              'robust_success': bool(score.median >= REACHED_FITNESS
                                     and outcome.fitness >= REACHED_FITNESS)}
    write_json(path, record)
    return record


def run_summary(state: RunState, genome: Genome, robust: dict[str, Any]) -> dict[str, Any]:
    value, trial_number, gen, _ = state.best()
    reached = [i + 1 for i, f in enumerate(state.fitness) if f >= REACHED_FITNESS]
    assert genome.provenance is not None
    return {'seed': state.seed, 'trials': state.trials, 'generations': len(state.generations),
            'restarts': state.generations[-1].restart, 'best_fitness': value,
            'blew_up': sum(sum(g.blew_up) for g in state.generations),
            'failed': sum(sum(g.failed) for g in state.generations),
            'trial_of_best': trial_number, 'generation_of_best': gen.generation,
            'first_trial_150': reached[0] if reached else None,
            'perturbed_median': robust['perturbed']['median'],
            'perturbed_p10': robust['perturbed']['p10'],
            'perturbed_reached_share': robust['perturbed']['reached_share'],
            'other_engine': robust['other_engine']['engine'],
            'other_engine_fitness': robust['other_engine']['fitness'],
            'robust_success': robust['robust_success'],
            'rescore_failed': robust['failed'],
            'parameters': dict(genome.provenance['parameters']),
            'genome': f'seed_{state.seed}/best.json'}


def write_summary(out: Path, options: dict[str, Any], runs: list[dict[str, Any]]) -> None:
    best = [r['best_fitness'] for r in runs]
    aggregate = {'runs': len(runs),
                 'reached_150': sum(b >= REACHED_FITNESS for b in best),
                 'robust_successes': sum(r['robust_success'] for r in runs),
                 'best': max(best) if best else None,
                 'median_best': float(np.median(best)) if best else None}
    write_json(out / 'summary.json', {'format': SUMMARY_FORMAT, 'options': options,
                                      'aggregate': aggregate, 'runs': runs})
    flat = [name for name in runs[0] if name not in ('parameters',)] if runs else []
    names = [p.name for p in FAMILIES[options['family']].parameters]
    rows = [[r[name] for name in flat] + [r['parameters'][n] for n in names] for r in runs]
    write_text(out / 'summary.csv', csv_text(flat + names, rows))


def plot(out: Path, options: dict[str, Any], states: list[RunState]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(7, 4.2))
    for state in states:
        best = np.maximum.accumulate(np.array(state.fitness))
        axes.step(np.arange(1, len(best) + 1), best, where='post', label=f'seed {state.seed}')
    axes.axhline(REACHED_FITNESS, color='grey', linestyle='--', linewidth=1,
                 label='150: reached the end')
    axes.set_xlabel('trials')
    axes.set_ylabel('best fitness so far')
    axes.set_title(f'CMA-ES {options["family"]} baseline: {options["scene"]}, '
                   f'{options["engine"]}, popsize {options["popsize"]}')
    axes.grid(alpha=0.3)
    axes.legend(loc='best', fontsize='small')
    figure.tight_layout()
    figure.savefig(out / PLOT_FILE, dpi=120, metadata={'Software': None})
    plt.close(figure)


# -- entry point ------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        options = resolve_options(args)
        options = prepare_out(args, options)
        try:
            load_scene(options['scene'], length_m=TrialConfig().robot.length_m)
        except SceneError as error:
            raise UsageError(f'--scene: {error}') from None
        run_seeds = options.pop('run_seeds', options['seeds'])
        out: Path = args.out
        out.mkdir(parents=True, exist_ok=True)
        record = baseline_record(options)
        if args.resume:  # every version of the code that ran part of the experiment
            before = json.loads((out / BASELINE_FILE).read_text(encoding='utf-8')).get('code', [])
            codes = [before] if isinstance(before, str) else list(before)
            record['code'] = codes + [c for c in record['code'] if c not in codes]
        write_json(out / BASELINE_FILE, record)
        from snakebot_ros.evolution.executors import ProcessExecutor
        workers = args.workers or os.cpu_count() or 1
        summaries: dict[int, dict[str, Any]] = {}
        states: dict[int, RunState] = {}
        # Runs already finished and not asked for again stay in the summary.
        for seed in options['seeds']:
            directory = out / f'seed_{seed}'
            if seed not in run_seeds and (directory / ROBUST_FILE).exists():
                run_seeds = [*run_seeds, seed]
        with ProcessExecutor(min(workers, max(options['popsize'], WORLDS))) as executor:
            for seed in [s for s in options['seeds'] if s in run_seeds]:
                directory = out / f'seed_{seed}'
                started = time.perf_counter()
                state = run_cmaes(seed, options, directory, executor)
                genome = best_genome(state, options)
                save_genome(genome, directory / 'best.json')
                robust = rescore(genome, state, options, directory, executor)
                states[seed], summaries[seed] = state, run_summary(state, genome, robust)
                ordered = [s for s in options['seeds'] if s in summaries]
                write_summary(out, options, [summaries[s] for s in ordered])
                plot(out, options, [states[s] for s in ordered])
                r = summaries[seed]
                print(f'seed {seed} done: best {r["best_fitness"]:.2f} at trial '
                      f'{r["trial_of_best"]}/{r["trials"]}; {WORLDS} perturbed worlds: median '
                      f'{r["perturbed_median"]:.2f}, p10 {r["perturbed_p10"]:.2f}, '
                      f'{100 * r["perturbed_reached_share"]:.0f} % reached 150; '
                      f'{r["other_engine"]} {r["other_engine_fitness"]:.2f} '
                      f'({time.perf_counter() - started:.0f} s)'
                      + (f'; RE-SCORE INCOMPLETE: {r["rescore_failed"]} trials could not be '
                         'run, --resume scores them again' if r['rescore_failed'] else ''),
                      flush=True)
        print(f'summary: {out / "summary.json"}', flush=True)
        return 0
    except UsageError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted; continue with --resume --out {args.out}', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
