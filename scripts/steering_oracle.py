#!/usr/bin/env python3
"""Would steering clear the corridor? An oracle that steers by the body's true state.

Every open-loop gait tried so far turns by tens of degrees when the world changes by percents
(docs/transfer-and-steering.md, "A gait that holds its heading"), and the corridor leaves a
window of about 7 degrees.
Before building steering on the LRFs, this asks whether *any* steering of the sidewinding
family can make the corridor robust, with the best signal there is: the simulator's own state.

The controller is the open-loop family of ``scripts/cmaes_baseline.py`` (two amplitude-graded
travelling waves) plus a feedback ``u = tanh(k_e e / 10 cm + k_psi psi / 0.3 rad)``, where ``e``
is the centre of mass's distance to the left of the corridor's centre line and ``psi`` the
direction it moved in over the last second. ``u`` acts through levers (``--levers``; by
default the first two): ``taper`` adds ``u T (i - 7.5) / 6.5`` to joint i's bending amplitude
(conical sidewinding turns the body), ``arc`` adds ``u A`` to every bending angle,
``lift_taper`` grades the lifting amplitude as ``taper`` does the bending one, and ``phase``
shifts the lifting wave against the bending wave by ``u P``. A real robot has no such signal;
if even this oracle cannot keep a gait robust in the corridor, no LRF law of the family can.

CMA-ES (``cma``) searches the 9 gait numbers, the 2 gains (``k_e``, ``k_psi``) and one number
per lever (``T``, ``A``, ...), each candidate scored like ``cmaes_baseline.py --robust 4
--perturb-set model --robust-engines mujoco,pybullet --robust-statistic engine_min``: in 4
worlds drawn fresh each generation, 2 per engine, as the worse engine's mean. Two answers
are then re-scored in the nominal world and 8 worlds of ``--check-set`` on each engine, which
is SPEC 8's robust-success test: the best candidate (the highest of many noisy scores) and
CMA's final mean.

    .venv/bin/python scripts/steering_oracle.py --start-from results/baselines/corridor_2500/\\
        seed_0/best.json --seed 0 --candidates 300 --out results/steering_oracle/seed_0

Writes ``result.json`` (both answers with their values and checks), ``generations.csv`` and
each answer's gait without its feedback (``best_gait.json``, ``mean_gait.json``) in ``--out``;
progress on stdout. Exit status 2 for a bad start point or an existing ``--out``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cmaes_baseline as baseline  # noqa: E402

from snakebot_ros.config import PhysicsConfig, RobotConfig, TrialConfig  # noqa: E402
from snakebot_ros.files import script_command, write_json  # noqa: E402
from snakebot_ros.genome import GenomeError, load_genome, save_genome  # noqa: E402
from snakebot_ros.perturb import load_perturbation_set, world_seeds  # noqa: E402
from snakebot_ros.physics.engine import make_engine  # noqa: E402
from snakebot_ros.scene import load_scene, with_width_scale  # noqa: E402
from snakebot_ros.gp.evaluate import clip_command  # noqa: E402
from snakebot_ros.sensing.lrf import (RAY_START_OFFSET_M, LrfMounting,  # noqa: E402
                                      ReadingNoise, SampleAndHold, proximity, read_sensors,
                                      readings_from_fractions)
from snakebot_ros.sim.fitness import REACHED_FITNESS, fitness  # noqa: E402
from snakebot_ros.sim.rate_limit import RateLimiter  # noqa: E402
from snakebot_ros.sim.robust import perturbed_trials  # noqa: E402
from snakebot_ros.sim.watchdog import MAX_EXCURSION_M, Watchdog  # noqa: E402

PROG = 'steering_oracle'
GAINS = (
    baseline.Parameter('k_e', -3.0, 3.0, '1/(10 cm)', 'gain on the lateral offset'),
    baseline.Parameter('k_psi', -3.0, 3.0, '1/(0.3 rad)', 'gain on the direction of motion'),
)
LEVERS = {p.name: p for p in (
    baseline.Parameter('taper', -0.4, 0.4, 'rad', 'bending amplitude taper at u = 1'),
    baseline.Parameter('arc', -0.4, 0.4, 'rad', 'bending offset at u = 1'),
    baseline.Parameter('lift_taper', -0.4, 0.4, 'rad', 'lifting amplitude taper at u = 1'),
    baseline.Parameter('phase', -1.0, 1.0, 'rad',
                       'shift of the lifting wave against the bending wave at u = 1'),
)}
DEFAULT_LEVERS = ('taper', 'arc')
"""The levers searched unless ``--levers`` names others (those of the committed oracle runs)."""
FEEDBACK = GAINS + tuple(LEVERS[name] for name in DEFAULT_LEVERS)
PARAMETERS = baseline.PARAMETERS + FEEDBACK
ENGINES = ('mujoco', 'pybullet')
WINDOW_PERIODS = 25
"""The direction of motion is measured over the last second (25 periods; the first window, at
period 24, spans 24, as the start is also the first period's position)."""
CORRIDOR = json.loads((Path(baseline.__file__).resolve().parents[1] / 'snakebot_ros' / 'data' /
                       'scenes' / 'corridor.json').read_text())


LAYOUTS = ('radial', 'radial_raw', 'ends')


@dataclass(frozen=True)
class Sensing:
    """Range finders: by default on every segment, as SPEC 2's three genes place and fire
    them (``radial``). Two layouts outside SPEC 2 measure what it costs: ``radial_raw``, the
    same rays read every period instead of held; ``ends``, one ray from each end segment
    along the body's axis (outward from its neighbour), read every period (the other
    segments read nothing; orientation and firing angle unused)."""
    orientation_deg: float
    range_cm: float
    threshold_deg: float
    layout: str = 'radial'


@dataclass(frozen=True)
class Estimator:
    """The lateral offset read from the range finders: ``bias + weights . lrf``, where
    ``lrf`` is every segment's proximity (``1 - d / range``, 0 for nothing; held or read
    every period as the layout has it), head first."""
    sensing: Sensing
    weights: tuple[float, ...]
    bias: float
    window: int = 1
    """``lrf`` is the mean of the proximities of the last ``window`` periods (1: the
    current ones): over a gait cycle, it averages out where in the wave each segment is."""


@dataclass(frozen=True)
class WallEstimator:
    """The lateral offset from where the rays hit the side walls: a state estimator, where
    ``Estimator`` is a read-out. Each period the new hits on either side of the centre of mass
    (``hit_points``: the body's shape and attitude, which joint encoders and an inertial unit
    give a robot, and the readings; for held rays, those that fired) place that wall at their
    median. The offset is minus the mean of the two walls' places, or half the nominal width
    from the one wall seen, using a wall's last place for ``memory`` periods; with neither, the
    last offset stays (0 before any wall is seen). The nominal width is 0.9 L, so in the first
    pair (1.0 L wide) one wall alone misplaces the centre line by 0.05 L (3.45 cm)."""
    sensing: Sensing
    memory: int = 25
    width_m: float = 0.9 * RobotConfig().length_m
    """The corridor's nominal width (SPEC 4: 0.9 L after the first pair)."""
    speed_m_s: float | None = None
    """Estimate the direction of motion too, as ``atan2(change of the estimated offset over
    the last second, speed_m_s x 1 s)``, from period 25 (0 before): the robot's forward speed
    taken as known. None: the true direction (the oracle's)."""


class WallTracker:
    """``WallEstimator``'s running state: each wall's last place and when it was seen."""

    def __init__(self, estimator: WallEstimator) -> None:
        self.estimator = estimator
        self.seen: dict[int, tuple[float, int]] = {}
        self.offset_m = 0.0

    def update(self, points: np.ndarray, period: int) -> float:
        """The offset after this period's hit points (segments, 3; NaN for none)."""
        across = points[:, 1][np.isfinite(points[:, 1])]
        for side in (1, -1):
            mine = across[side * across > 0]
            if mine.size:
                self.seen[side] = (float(np.median(mine)), period)
        fresh = {side: place for side, (place, when) in self.seen.items()
                 if period - when <= self.estimator.memory}
        half = self.estimator.width_m / 2
        if len(fresh) == 2:
            self.offset_m = -(fresh[1] + fresh[-1]) / 2
        elif fresh:
            side, place = next(iter(fresh.items()))
            self.offset_m = side * half - place
        return self.offset_m


@dataclass(frozen=True)
class Job:
    values: dict[str, float]
    trial: TrialConfig
    constant_u: float | None = None
    """Hold ``u`` at this value instead of the feedback (to measure what a lever does)."""
    max_rate_deg_s: float | None = None
    """The start genome's rate limit on the commands (None: none), applied as a trial does."""
    estimator: Estimator | WallEstimator | None = None
    """Steer by this estimate of the offset instead of the true one (a sensor controller)."""
    record: tuple[Sensing, ...] = ()
    """Range finders whose held proximities are recorded every period (they steer nothing)."""
    band_m: float | None = None
    """End the trial at the first period that starts with the centre of mass farther than
    this from the centre line (a corridor without walls, for a scene without them); it scores
    where it stopped."""


@dataclass(frozen=True)
class Outcome:
    fitness: float
    """0 for a blow-up."""
    body_turn_deg: float
    """How far the body's axis (the first sphere to the last) turned over the trial,
    unwrapped: a body that spins once counterclockwise turned 360."""
    held: np.ndarray | None = None
    """(sensings, periods, segments): the proximities at each period's start (held, or read
    then, as each layout has it), for the estimator's range finders (first) and those
    recorded. None for a trial scored 0 by the blow-up or wall tests."""
    offsets: np.ndarray | None = None
    """(periods,): the true offset at each period's start (with ``held``)."""
    estimates: np.ndarray | None = None
    """(periods,): the estimator's offset at each period's start (with an estimator)."""
    points: np.ndarray | None = None
    """(sensings, periods, segments, 3): each period's new hit points with ``held``
    (``Sensors.points``)."""


def centre_y(x_m: float, length_m: float) -> float:
    """The corridor's centre line at ``x_m`` (its pairs' offsets, SPEC 4)."""
    for pair in CORRIDOR['pairs']:
        if x_m <= pair['x_end'] * length_m:
            return pair['offset'] * length_m
    return CORRIDOR['pairs'][-1]['offset'] * length_m


def steered_trial(job: Job) -> float:
    """Fitness of the steered gait in the job's world (0 for a blow-up)."""
    return simulate(job).fitness


def feedback(values: dict[str, float], offset_m: float, psi_rad: float) -> float:
    """``u`` for a centre of mass ``offset_m`` to the left of the centre line, moving at
    ``psi_rad`` from +X (counterclockwise positive)."""
    return math.tanh(values['k_e'] * offset_m / 0.1 + values['k_psi'] * psi_rad / 0.3)


def robust_success(checks: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """SPEC 8's rule per engine: its median over the 8 perturbed worlds at least 150 and the
    other engine's nominal trial at least 150."""
    return {engine: checks[engine]['median'] >= REACHED_FITNESS
            and checks[other]['nominal'] >= REACHED_FITNESS
            for engine, other in (ENGINES, ENGINES[::-1])}


def body_angle(positions: np.ndarray) -> float:
    axis = positions[-1, :2] - positions[0, :2]
    return math.atan2(axis[1], axis[0])


def windowed(readings: np.ndarray, window: int) -> np.ndarray:
    """The mean of the last ``window`` rows of ``readings`` (periods, segments); fewer at
    the start."""
    return readings[max(0, len(readings) - window):].mean(axis=0)


class Sensors:
    """Range finders read every period as a trial's full loop reads them: the world's noise
    and dropouts (drawn as there, one draw per period shared by all the sets), sampled and
    held at each set's firing angle."""

    def __init__(self, sensings: list[Sensing], robot: Any, trial: TrialConfig) -> None:
        self.mountings = [LrfMounting.from_genes(s.orientation_deg, s.range_cm, robot.radius_m)
                          for s in sensings]
        self.samplers = [SampleAndHold(robot.n_segments, math.radians(s.threshold_deg))
                         for s in sensings]
        self.layouts = [s.layout for s in sensings]
        unknown = set(self.layouts) - set(LAYOUTS)
        if unknown:
            raise ValueError(f'range finder layout {unknown.pop()!r}: expected one of '
                             + ', '.join(LAYOUTS))
        self.n, self.nj = robot.n_segments, robot.n_joints
        self.noise = ReadingNoise(self.n, trial.world)
        self.radius_m = robot.radius_m
        self.points = [np.full((self.n, 3), np.nan) for _ in sensings]
        """Per set, each segment's hit point of this period's reading relative to the centre
        of mass (``hit_points``): every ray for a layout read every period, only the rays that
        fired for a held one (NaN for the others, and for none)."""

    def read(self, engine: Any, state: Any) -> np.ndarray:
        """(sets, segments): every set's held proximities after this period's reading."""
        self.noise.draw()
        found = np.zeros((len(self.mountings), self.n))
        for j, (mounting, sampler, layout) in enumerate(zip(self.mountings, self.samplers,
                                                            self.layouts, strict=True)):
            if layout == 'ends':
                ends_of = [(0, 1), (self.n - 1, self.n - 2)]
                toward = np.array([state.positions[a] - state.positions[b] for a, b in ends_of])
                toward /= np.linalg.norm(toward, axis=1, keepdims=True)
                centres = state.positions[[0, self.n - 1]]
                starts = centres + (mounting.radius_m + RAY_START_OFFSET_M) * toward
                stops = centres + (mounting.radius_m + mounting.range_m) * toward
                hits = engine.cast_rays(starts, stops)
                raw = np.full(self.n, np.inf)
                raw[[0, self.n - 1]] = readings_from_fractions(hits.fractions, hits.hit,
                                                               mounting)
                raw = self.noise.corrupt(raw, mounting.range_m)
                origins, directions = np.full((2, self.n, 3), np.nan)
                origins[[0, self.n - 1]], directions[[0, self.n - 1]] = centres, toward
            else:
                raw, directions = read_sensors(engine, state.positions, state.rotations,
                                               mounting, self.noise)
                origins = state.positions
            points = hit_points(origins, directions, raw, self.radius_m, state.positions)
            if layout == 'radial':
                fired = sampler.update(raw, state.joint_angles[:self.nj])
                self.points[j] = np.where(fired[:, None], points, np.nan)
                found[j] = proximity(sampler.held_m, mounting.range_m)
            else:
                self.points[j] = points
                found[j] = proximity(raw, mounting.range_m)
        return found


FLOOR_M = 0.002
"""A hit lower than this is on the floor."""
SELF_M = 0.01
"""A hit closer than this to another segment's sphere is on the robot itself (PyBullet's rays
stop up to 5 mm outside a sphere, its collision margin)."""
WALL_FACING = 0.5
"""A ray sees a side wall's face only if it points this much across the corridor (its
direction's world Y component in size; for a horizontal ray, within 60 degrees of the walls'
normal): others see the back wall or a step's end face, which tell nothing of the offset."""


def hit_points(origins: np.ndarray, directions: np.ndarray, raw_m: np.ndarray,
               radius_m: float, positions: np.ndarray) -> np.ndarray:
    """(n, 3) where each ray hit, relative to the centre of mass, from its sphere's centre,
    direction and reading (from the surface): what the robot's joint angles and an inertial
    unit give it. Ray i starts on sphere i. NaN for no reading, the floor, another of the
    robot's spheres, or a ray that does not face a side wall (``WALL_FACING``)."""
    with np.errstate(invalid='ignore'):
        points = origins + (radius_m + raw_m)[:, None] * directions
        apart = np.linalg.norm(points[:, None, :] - positions[None], axis=2)
        np.fill_diagonal(apart, np.inf)
        near = apart.min(axis=1)
        good = np.isfinite(raw_m) & (points[:, 2] >= FLOOR_M) \
            & (near >= radius_m + SELF_M) & (np.abs(directions[:, 1]) >= WALL_FACING)
    return np.where(good[:, None], points - positions.mean(axis=0), np.nan)


def simulate(job: Job) -> Outcome:
    """The steered gait in the job's world."""
    v, trial = job.values, job.trial
    c = baseline.coefficients(v)
    robot = trial.robot
    scene = with_width_scale(load_scene(trial.scene, length_m=robot.length_m),
                             trial.world.corridor_width_scale)
    engine = make_engine(trial.physics.engine)
    try:
        engine.build(robot, trial.physics, scene, trial.period_s, trial.world)
        joints = np.arange(1, robot.n_joints + 1)
        lift_amp = c['a_h0'] + c['a_h1'] * joints
        bend_amp = c['a_v0'] + c['a_v1'] * joints
        taper = (joints - 7.5) / 6.5
        state = engine.read_state()
        start = state.positions.mean(axis=0)
        watchdog = Watchdog(scene, trial.period_s, state.positions)
        after = []
        path = [start[:2]]
        angles = [body_angle(state.positions)]
        pending = [np.zeros(2 * robot.n_joints)] * trial.world.delay_periods
        limiter = None if job.max_rate_deg_s is None else RateLimiter(2 * robot.n_joints,
                                                                       job.max_rate_deg_s)
        stuck = np.array(trial.world.stuck_actuators, dtype=int)
        sensings = ([job.estimator.sensing] if job.estimator else []) + list(job.record)
        sensors = Sensors(sensings, robot, trial)
        held = np.zeros((len(sensings), trial.periods, robot.n_segments))
        points = np.full((len(sensings), trial.periods, robot.n_segments, 3), np.nan)
        offsets = np.zeros(trial.periods)
        estimates = np.zeros(trial.periods)
        walls = isinstance(job.estimator, WallEstimator)
        tracker = WallTracker(job.estimator) if walls else None
        speed = job.estimator.speed_m_s if walls else None
        for k in range(trial.periods):
            com = state.positions.mean(axis=0)
            path.append(com[:2])
            offset = offsets[k] = com[1] - centre_y(com[0], robot.length_m)
            if job.band_m is not None and abs(offset) > job.band_m:
                break
            if sensings:
                held[:, k] = sensors.read(engine, state)
                points[:, k] = sensors.points
                if tracker is not None:
                    offset = estimates[k] = tracker.update(sensors.points[0], k)
                elif job.estimator is not None:
                    offset = estimates[k] = job.estimator.bias + float(np.dot(
                        job.estimator.weights, windowed(held[0, :k + 1], job.estimator.window)))
            psi = 0.0
            if speed is not None:
                if k >= WINDOW_PERIODS:
                    psi = math.atan2(estimates[k] - estimates[k - WINDOW_PERIODS],
                                     speed * WINDOW_PERIODS * trial.period_s)
            elif len(path) > WINDOW_PERIODS:
                step = path[-1] - path[-1 - WINDOW_PERIODS]
                psi = math.atan2(step[1], step[0]) if np.hypot(*step) > 0.01 else 0.0
            u = feedback(v, offset, psi) if job.constant_u is None else job.constant_u
            # The genome's own arithmetic, operation for operation: with no feedback this is
            # the start gait's trial bit for bit.
            phase = c['omega'] * (k * trial.period_ns / 1e9) + c['k'] * joints
            lift = (lift_amp + v['lift_taper'] * u * taper) \
                * np.cos(phase + c['phi'] + v['phase'] * u) + c['offset_h']
            bend = (bend_amp + v['taper'] * u * taper) * np.sin(phase) + c['offset_v'] \
                + v['arc'] * u
            command = clip_command(np.concatenate([lift, bend]), robot.joint_limit_rad)
            if limiter is not None:
                command = limiter.limit(command, trial.period_s)
            if pending:
                pending.append(command)
                command = pending.pop(0)
            if stuck.size:
                command = command.copy()
                command[stuck] = 0.0
            engine.apply_commands(command)
            engine.step_period()
            state = engine.read_state()
            after.append(state.positions)
            if not np.abs(state.positions).max() <= MAX_EXCURSION_M:
                break
            angles.append(body_angle(state.positions))
        # The trial's own blow-up tests (``snakebot_ros.sim.trial``): scored 0, as there.
        states = np.array(after)
        if watchdog.first_failure(states)[1] or watchdog.first_beyond_walls(states) >= 0:
            return Outcome(0.0, math.nan)
        turned = np.unwrap(np.array(angles))
        return Outcome(float(fitness(start, state.positions.mean(axis=0),
                                     goal_distance_m=scene.goal_distance_m,
                                     planar=scene.planar_fitness)),
                       float(np.degrees(turned[-1] - turned[0])),
                       held if sensings else None, offsets if sensings else None,
                       estimates if job.estimator is not None else None,
                       points if sensings else None)
    finally:
        engine.close()


def feedback_parameters(levers: tuple[str, ...] = DEFAULT_LEVERS) -> tuple[Any, ...]:
    """The searched feedback numbers: the two gains, then the given levers."""
    return GAINS + tuple(LEVERS[name] for name in levers)


def values_of(x: np.ndarray, levers: tuple[str, ...] = DEFAULT_LEVERS) -> dict[str, float]:
    """A point of the unit box (the gait, the gains, the given levers) as values; every
    lever not searched is 0."""
    values = {name: 0.0 for name in LEVERS}
    values.update({p.name: p.value(u) for p, u in
                   zip(baseline.PARAMETERS + feedback_parameters(levers), x, strict=True)})
    return values


def corridor(engine: str, periods: int, scene: str = 'corridor') -> TrialConfig:
    return TrialConfig(scene=scene, periods=periods, physics=PhysicsConfig(engine=engine))


MAX_SEARCH_WORLDS = 5
"""Worlds per engine and generation at most (a generation's seeds span 10)."""


def worlds(seed: int, generation: int, perturbations: Any, periods: int,
           per_engine: int = 2, scene: str = 'corridor') -> list[TrialConfig]:
    """A generation's fresh worlds, ``per_engine`` on each engine in turn (seeds no check
    uses)."""
    found = []
    for index, engine in enumerate(ENGINES):
        base = corridor(engine, periods, scene)
        first = 10_000_000 + seed * 100_000 + generation * 10 + per_engine * index
        found += perturbed_trials(base, perturbations, range(first, first + per_engine))
    return found


def search_objective(scores: np.ndarray, candidates: int) -> np.ndarray:
    """Each candidate's worse engine mean, from the scores of its jobs in order: candidate
    by candidate, each first on MuJoCo's worlds, then on PyBullet's (``worlds``)."""
    return scores.reshape(candidates, len(ENGINES), -1).mean(axis=2).min(axis=1)


def parse_feedback(items: list[str], parameters: tuple[Any, ...]) -> dict[str, float]:
    """``--feedback`` items ``NAME=VALUE`` of the given feedback numbers, checked against their
    ranges (ValueError naming the item): their physical values."""
    found = {}
    for item in items:
        name, _, text = item.partition('=')
        parameter = next((p for p in parameters if p.name == name), None)
        if parameter is None or not text:
            raise ValueError(f'--feedback {item}: expected NAME=VALUE with NAME one of '
                             + ', '.join(p.name for p in parameters))
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f'--feedback {item}: {text!r} is not a number') from None
        if not parameter.low <= value <= parameter.high:
            raise ValueError(f'--feedback {item}: {name} must lie in '
                             f'[{parameter.low:g}, {parameter.high:g}]')
        found[name] = value
    return found


def add_common(parser: argparse.ArgumentParser, duration_s: float) -> None:
    """The options every steering script has: trial length, workers, output directory."""
    parser.add_argument('--duration', type=float, default=duration_s, metavar='SECONDS',
                        help=f'trial length (default {duration_s:g})')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                        help='parallel trials (default: CPU count)')
    parser.add_argument('--out', type=Path, required=True, help='new output directory')


def check_common(args: argparse.Namespace) -> int:
    """Refuse an existing ``--out``, a bad ``--duration`` or ``--workers`` (ValueError); the
    periods of a trial."""
    if args.out.exists():
        raise ValueError(f'--out {args.out}: exists; give a new directory')
    if not 0 < args.duration <= 3600:
        raise ValueError(f'--duration {args.duration}: expected 0 < seconds <= 3600')
    if args.workers < 1:
        raise ValueError(f'--workers {args.workers}: at least 1 worker is needed')
    return max(1, round(args.duration / TrialConfig().period_s))


def read_start(path: Path) -> tuple[list[float], float | None]:
    """The unit-box point of an open-family baseline genome and its commands' rate limit."""
    try:
        genome = load_genome(path)
        box = [float(u) for u in (genome.provenance or {})['unit_box']]
    except (GenomeError, KeyError, TypeError, ValueError) as error:
        raise ValueError(f'{path}: no provenance.unit_box of a baseline genome '
                         f'({error})') from error
    if len(box) != len(baseline.PARAMETERS):
        raise ValueError(f'{path}: provenance.unit_box: expected {len(baseline.PARAMETERS)} '
                         'numbers of the open family')
    return box, genome.max_rate_deg_s


def write_gait(path: Path, name: str, point: list[float], out: Path,
               max_rate_deg_s: float | None = None,
               levers: tuple[str, ...] = DEFAULT_LEVERS) -> None:
    """The gait of an answer without its feedback, as an open-family genome file: ``evaluate``
    runs it open-loop, and ``cmaes_baseline.py --start-from`` starts a family from it."""
    box = point[:len(baseline.PARAMETERS)]
    values = values_of(np.asarray(point), levers)
    save_genome(baseline.gait_genome(box, max_rate_deg_s or 0.0, provenance={
        'origin': f'{PROG}: the gait of the {name} answer in {out}, its feedback dropped',
        'family': 'open',
        'feedback': {f.name: values[f.name] for f in feedback_parameters(levers)},
        'unit_box': box}), path)


def parse_walls(items: list[str] | None, memory: int, speed_m_s: float | None
                ) -> WallEstimator | None:
    """``--walls LAYOUT ORIENTATION RANGE FIRING`` and its two options as a wall estimator
    (None without ``--walls``), checked against SPEC 2's ranges (ValueError naming the item)."""
    if items is None:
        if memory != 25 or speed_m_s is not None:
            raise ValueError('--wall-memory and --wall-speed need --walls')
        return None
    layout, *numbers = items
    if layout not in LAYOUTS:
        raise ValueError(f'--walls {layout}: expected a layout, one of ' + ', '.join(LAYOUTS))
    try:
        orientation, range_cm, firing = (float(n) for n in numbers)
    except ValueError:
        raise ValueError(f'--walls {" ".join(numbers)}: expected three numbers') from None
    if not (-180 <= orientation <= 180 and 5 <= range_cm <= 69 and -55 <= firing <= 55):
        raise ValueError(f'--walls {" ".join(numbers)}: orientation lies in [-180, 180], '
                         'range in [5, 69] cm, firing angle in [-55, 55] degrees (SPEC 2)')
    if memory < 1:
        raise ValueError(f'--wall-memory {memory}: at least 1 period')
    if speed_m_s is not None and not 0 < speed_m_s <= 2:
        raise ValueError(f'--wall-speed {speed_m_s}: expected 0 < m/s <= 2')
    return WallEstimator(Sensing(orientation, range_cm, firing, layout), memory,
                         speed_m_s=speed_m_s)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('--start-from', type=Path, required=True,
                        help="an open-family baseline genome (its provenance's unit_box)")
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--candidates', type=int, default=300,
                        help='candidates to score (0: only check the start point)')
    parser.add_argument('--sigma0', type=float, default=0.15)
    parser.add_argument('--check-set', default='default')
    parser.add_argument('--search-worlds', type=int, default=2, metavar='N',
                        help='fresh model worlds per engine for each generation (default 2)')
    parser.add_argument('--search-scene', default='corridor',
                        help='the scene candidates are scored in (default corridor; the checks '
                             'are always in the corridor), e.g. open_x with --band')
    parser.add_argument('--band', type=float, default=None, metavar='L',
                        help='in the search, end a trial when the centre of mass strays this '
                             "many robot lengths from the corridor's centre line")
    add_common(parser, 20.0)
    parser.add_argument('--levers', nargs='+', choices=list(LEVERS), default=DEFAULT_LEVERS,
                        help='the levers u acts through (default: ' + ' '.join(DEFAULT_LEVERS)
                        + ')')
    parser.add_argument('--feedback', nargs='*', default=[], metavar='NAME=VALUE',
                        help='start feedback values (default: all 0, the start gait itself), '
                             'e.g. k_e=-3 arc=0.08')
    parser.add_argument('--walls', nargs=4, default=None,
                        metavar=('LAYOUT', 'ORIENTATION', 'RANGE', 'FIRING'),
                        help='steer by the wall estimator on these range finders instead of '
                             'the true offset (degrees, cm, degrees), e.g. radial_raw 0 69 0')
    parser.add_argument('--wall-memory', type=int, default=25, metavar='PERIODS',
                        help="with --walls: how long a wall's last place is used (default 25)")
    parser.add_argument('--wall-speed', type=float, default=None, metavar='M_S',
                        help='with --walls: estimate the direction of motion too, taking this '
                             'forward speed as known (default: the true direction)')
    args = parser.parse_args(argv)
    try:
        periods = check_common(args)
        start, rate = read_start(args.start_from)
        estimator = parse_walls(args.walls, args.wall_memory, args.wall_speed)
        if args.candidates < 0:
            raise ValueError(f'--candidates {args.candidates}: expected 0 or more')
        if not 0 < args.sigma0 <= 1:
            raise ValueError(f'--sigma0 {args.sigma0}: expected 0 < step <= 1 (the unit box)')
        if args.seed < 0:
            raise ValueError(f'--seed {args.seed}: expected 0 or more')
        if args.band is not None and not 0 < args.band <= 1:
            raise ValueError(f'--band {args.band}: expected 0 < robot lengths <= 1')
        load_scene(args.search_scene, length_m=TrialConfig().robot.length_m)
        if not 1 <= args.search_worlds <= MAX_SEARCH_WORLDS:
            raise ValueError(f'--search-worlds {args.search_worlds}: expected 1 to '
                             f'{MAX_SEARCH_WORLDS}')
        levers = tuple(dict.fromkeys(args.levers))
        searched = feedback_parameters(levers)
        given = parse_feedback(args.feedback, searched)
        feedback = {p.name: (given[p.name] - p.low) / (p.high - p.low) if p.name in given
                    else 0.5 for p in searched}
        model = load_perturbation_set('model')
        check = load_perturbation_set(args.check_set)
    except (OSError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    import cma
    band = None if args.band is None else args.band * TrialConfig().robot.length_m
    x0 = start + [feedback[p.name] for p in searched]
    strategy = cma.CMAEvolutionStrategy(x0, args.sigma0, {
        'bounds': [0.0, 1.0], 'seed': args.seed + 1, 'verbose': -9})
    args.out.mkdir(parents=True)
    rows, best = [], (-math.inf, None, -1)
    began = time.monotonic()
    with ProcessPoolExecutor(args.workers) as pool:
        generation, used = 0, 0
        while used < args.candidates:
            xs = strategy.ask()
            trials = worlds(args.seed, generation, model, periods, args.search_worlds,
                            args.search_scene)
            jobs = [Job(values_of(np.asarray(x), levers), t, max_rate_deg_s=rate, band_m=band,
                        estimator=estimator) for x in xs for t in trials]
            objective = search_objective(np.array(list(pool.map(steered_trial, jobs))),
                                         len(xs))
            strategy.tell(xs, list(-objective))
            top = int(np.argmax(objective))
            if objective[top] > best[0]:
                best = (float(objective[top]), [float(u) for u in xs[top]], generation)
            used += len(xs)
            rows.append((generation, used, float(objective[top]), float(np.median(objective)),
                         round(time.monotonic() - began, 1)))
            print(f'{PROG}: generation {generation}: {used} candidates, best {objective[top]:.1f}'
                  f' (so far {best[0]:.1f}), median {np.median(objective):.1f}', flush=True)
            generation += 1
        # The best candidate is the highest of many noisy scores (a winner's curse); CMA's
        # mean is the search's own estimate. Both are checked.
        choices: dict[str, Any] = {}
        answers = [('best', best[1]), ('mean', [float(u) for u in strategy.result.xfavorite])] \
            if used else [('start', [float(u) for u in x0])]  # --candidates 0: check the start
        for name, point in answers:
            values = values_of(np.asarray(point), levers)
            checks: dict[str, Any] = {}
            for engine in ENGINES:
                base = corridor(engine, periods)
                trials = [base, *perturbed_trials(base, check, world_seeds(0, 8))]
                found = list(pool.map(steered_trial, [
                    Job(values, t, max_rate_deg_s=rate, estimator=estimator) for t in trials]))
                checks[engine] = {'nominal': found[0], 'perturbed': found[1:],
                                  'median': float(np.median(found[1:]))}
                print(f'{PROG}: {name}: {engine}: nominal {found[0]:.1f}, {args.check_set} '
                      'worlds 0-7 ' + ', '.join(f'{f:.1f}' for f in found[1:]), flush=True)
            robust = robust_success(checks)
            choices[name] = {'unit_box': point, 'values': values, 'checks': checks,
                             'robust_success': robust}
            write_gait(args.out / f'{name}_gait.json', name, point, args.out, rate, levers)
            rule = 'SPEC 8' if args.check_set == 'default' else \
                f'SPEC 8 rule, {args.check_set} set'
            print(f'{PROG}: {name}: robust success ({rule}) on '
                  + (', '.join(e for e, ok in robust.items() if ok) or 'neither engine'),
                  flush=True)
    (args.out / 'generations.csv').write_text(
        'generation,candidates,best,median,seconds\n'
        + ''.join(','.join(str(v) for v in row) + '\n' for row in rows))
    write_json(args.out / 'result.json', {
        'command': script_command(PROG, argv),
        'start_from': str(args.start_from), 'seed': args.seed, 'candidates': used,
        'sigma0': args.sigma0, 'start_feedback': args.feedback, 'levers': list(levers),
        'objective': f'worse engine mean over {2 * args.search_worlds} fresh model worlds',
        'search_worlds_per_engine': args.search_worlds, 'search_scene': args.search_scene,
        'band_robot_lengths': args.band,
        'walls': None if estimator is None else {
            'sensing': vars(estimator.sensing), 'memory_periods': estimator.memory,
            'width_m': estimator.width_m, 'speed_m_s': estimator.speed_m_s},
        'best_objective': best[0] if used else None, 'best_generation': best[2],
        'check_set': args.check_set,
        'choices': choices, 'seconds': round(time.monotonic() - began, 1)})
    return 0


if __name__ == '__main__':
    sys.exit(main())
