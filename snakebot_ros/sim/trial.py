"""One trial of a genome: the offline evaluator shared by evolution, ``evaluate`` and tests.

The loop of a control period k (time t = k × 40 ms) is the same as through ROS: read the body's
state, cast the 15 sensor rays, sample-and-hold by the evolved threshold, evaluate the two
expressions, command the 28 servos, step the physics one period. The full trace is returned so
that bags, plots and analyses can be made from it without re-simulating.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from snakebot_ros.config import TrialConfig, WorldVariation
from snakebot_ros.genome import Genome
from snakebot_ros.gp.evaluate import GaitProgram
from snakebot_ros.perturb import world_to_dict
from snakebot_ros.physics.engine import PhysicsEngine, make_engine
from snakebot_ros.sim.rate_limit import RateLimiter
from snakebot_ros.scene import SIDES, Scene, load_scene, with_width_scale
from snakebot_ros.sensing.lrf import (LrfMounting, ReadingNoise, SampleAndHold, proximity,
                                      read_sensors)
from snakebot_ros.sim.fitness import REACHED_FITNESS, displacement_m, fitness
from snakebot_ros.sim.watchdog import MAX_EXCURSION_M, WALL_REASON, Watchdog

@dataclass
class Trace:
    """Everything recorded per control period (index k, before the period's step)."""

    time_s: np.ndarray
    """(K,) trial time at the start of each period. Seconds."""
    com: np.ndarray
    """(K + 1, 3) centre of mass; the last row is after the final period. Metres."""
    positions: np.ndarray
    """(K, n_segments, 3) sphere centres. Metres."""
    joint_angles: np.ndarray
    """(K, 28) actual actuator angles (horizontal 1..14, then vertical 1..14). Radians."""
    commands: np.ndarray
    """(K, 28) commanded angles, same order: the controller's output (with an actuation delay
    the servos get each one later; a stuck servo ignores its own). Radians."""
    raw_lrf: np.ndarray
    """(K, n_segments) raw readings, metres from the sensor, ``inf`` for nothing."""
    held_lrf: np.ndarray
    """(K, n_segments) held readings, same units."""
    fired: np.ndarray
    """(K, n_segments) bool: which sensors fired in the period."""
    contacts: np.ndarray
    """(K, n_segments, 3) bool: segment touching a wall of side left, right, back."""

    def truncated(self, periods: int) -> Trace:
        """The first ``periods`` periods (what a blown-up trial did before it blew up)."""
        return Trace(self.time_s[:periods], self.com[:periods + 1], self.positions[:periods],
                     self.joint_angles[:periods], self.commands[:periods],
                     self.raw_lrf[:periods], self.held_lrf[:periods], self.fired[:periods],
                     self.contacts[:periods])


@dataclass
class TrialResult:
    """Outcome of one trial."""

    fitness: float
    distance_cm: float
    """Displacement of the centre of mass (along +X, or planar on the open plane). cm."""
    reached_end: bool
    wall_contacts: dict[str, int]
    """Contact events per side: periods in which a side is touched after not being touched."""
    periods: int
    """Control periods simulated."""
    duration_s: float = 0.0
    """Simulated time. Seconds."""
    blew_up: bool = False
    blow_up_reason: str = ''
    scene: str = ''
    engine: str = ''
    """Physics engine that ran the trial."""
    world: WorldVariation = field(default_factory=WorldVariation)
    """How the trial's world differed from the nominal one."""
    trace: Trace | None = field(default=None, repr=False)

    @property
    def speed_cm_s(self) -> float:
        """Mean speed over the periods run. cm/s."""
        return self.distance_cm / max(self.duration_s, 1e-9)

    def summary(self) -> dict[str, object]:
        """JSON-ready summary (what ``evaluate --json`` prints)."""
        return {
            'fitness': round(self.fitness, 6),
            'distance_cm': round(self.distance_cm, 4),
            'reached_end': self.reached_end,
            'wall_contacts': sum(self.wall_contacts.get(s, 0) for s in ('left', 'right')),
            'wall_contacts_by_side': dict(self.wall_contacts),
            'speed_cm_s': round(self.speed_cm_s, 4),
            'periods': self.periods,
            'blew_up': self.blew_up,
            'blow_up_reason': self.blow_up_reason,
            'scene': self.scene,
            'engine': self.engine,
            **({} if self.world.nominal else {'world': world_to_dict(self.world)}),
        }


def contact_events(contacts: np.ndarray) -> dict[str, int]:
    """Count, per side, the periods in which that side's walls get touched anew."""
    touched = np.asarray(contacts.any(axis=1))  # (K, sides)
    before = np.vstack([np.zeros((1, touched.shape[1]), dtype=bool), touched[:-1]])
    onsets = (touched & ~before).sum(axis=0)
    return {side: int(onsets[j]) for j, side in enumerate(SIDES)}


def run_trial(genome: Genome, config: TrialConfig = TrialConfig(), *,
              engine: PhysicsEngine | None = None, scene: Scene | None = None,
              ablate_lrf: bool = False, full_trace: bool = True) -> TrialResult:
    """Simulate ``genome`` for ``config.periods`` control periods and score it.

    ``engine`` lets a worker reuse one physics client across trials (the world is rebuilt from
    scratch each time, so trials stay independent and deterministic); ``scene`` skips re-reading
    the scene file. ``ablate_lrf`` holds the ``lrf`` terminal at 0, for measuring sensor use.
    ``full_trace=False`` is evolution's fast loop: it reads only the sensors that fire (a held
    reading is all the controller ever uses), none at all for a genome that ignores them, and no
    wall contacts, so the trace's ``raw_lrf`` is NaN where nothing was read, its contacts are
    all False and ``wall_contacts`` is empty; the motion and the fitness are those of the full
    trace, bit for bit.
    """
    robot = config.robot
    if scene is None:
        scene = load_scene(config.scene, length_m=robot.length_m)
    own_engine = engine is None
    if engine is None:
        engine = make_engine(config.physics.engine)
    scene = with_width_scale(scene, config.world.corridor_width_scale)
    try:
        engine.build(robot, config.physics, scene, config.period_s, config.world)
        return _simulate(genome, config, engine, scene, ablate_lrf, full_trace)
    finally:
        if own_engine:
            engine.close()


def _simulate(genome: Genome, config: TrialConfig, engine: PhysicsEngine, scene: Scene,
              ablate_lrf: bool, full_trace: bool) -> TrialResult:
    robot = config.robot
    n, nj, periods = robot.n_segments, robot.n_joints, config.periods
    mounting = LrfMounting.from_genes(genome.lrf.orientation_deg, genome.lrf.range_cm,
                                      robot.radius_m)
    sampler = SampleAndHold(n, math.radians(genome.lrf.threshold_deg))
    program = GaitProgram(genome.horizontal, genome.vertical, n_joints=nj,
                          period_ns=config.period_ns, periods=periods,
                          limit_rad=robot.joint_limit_rad, time_unit=genome.time_unit)
    trace = Trace(
        time_s=np.arange(periods) * config.period_ns / 1e9, com=np.zeros((periods + 1, 3)),
        positions=np.zeros((periods, n, 3)), joint_angles=np.zeros((periods, 2 * nj)),
        commands=np.zeros((periods, 2 * nj)), raw_lrf=np.zeros((periods, n)),
        held_lrf=np.zeros((periods, n)), fired=np.zeros((periods, n), dtype=bool),
        contacts=np.zeros((periods, n, len(SIDES)), dtype=bool))
    zeros = np.zeros(nj)
    state = engine.read_state()
    watchdog = Watchdog(scene, config.period_s, state.positions)
    reason = ''
    k = 0
    # The fast loop skips sensing altogether for a genome whose commands ignore it.
    sensing = full_trace or program.uses_lrf
    no_fire = np.zeros(n, dtype=bool)
    if not full_trace:
        trace.raw_lrf[:] = np.nan
    world = config.world
    # An imperfect range finder: noise and dropouts drawn for all sensors every period in
    # both loops, so that the fast loop senses exactly what the full one does.
    noise = ReadingNoise(n, world)
    # Commands reach the servos ``delay_periods`` later; stuck servos hold 0 rad.
    pending = [np.zeros(2 * nj)] * world.delay_periods
    stuck = np.array(world.stuck_actuators, dtype=int)
    limiter = None if genome.max_rate_deg_s is None else RateLimiter(2 * nj,
                                                                     genome.max_rate_deg_s)
    for k in range(periods):
        noise.draw()
        if full_trace:
            raw, _ = read_sensors(engine, state.positions, state.rotations, mounting, noise)
            fired = sampler.update(raw, state.joint_angles[:nj])
            trace.raw_lrf[k] = raw
            trace.contacts[k] = engine.wall_contacts()
        elif not sensing:
            fired = no_fire
        else:
            fired = sampler.fire(state.joint_angles[:nj])
            if fired.any():
                raw, _ = read_sensors(engine, state.positions, state.rotations, mounting,
                                      noise, fired)
                sampler.hold(fired, raw)
                trace.raw_lrf[k, fired] = raw
        lrf = zeros if ablate_lrf or not sensing else proximity(sampler.held_m,
                                                                 mounting.range_m)[1:]
        command = trace.commands[k]
        command[:nj], command[nj:] = program.commands(k, lrf)
        if limiter is not None:
            command[:] = limiter.limit(command, config.period_s)
        applied = command
        if pending:
            pending.append(command.copy())
            applied = pending.pop(0)
        if stuck.size:
            applied = applied.copy()
            applied[stuck] = 0.0
        engine.apply_commands(applied)
        trace.positions[k] = state.positions
        trace.joint_angles[k] = state.joint_angles
        trace.held_lrf[k] = sampler.held_m
        trace.fired[k] = fired
        engine.step_period()
        state = engine.read_state()
        # Only a runaway or non-finite state stops the loop at once (one reduction); the
        # watchdog's other tests run over the whole trace afterwards, with the same outcome.
        if not np.abs(state.positions).max() <= MAX_EXCURSION_M:
            break
    done = k + 1
    # States after each period are trace.positions[1:done] and, last, the final state.
    after = np.concatenate([trace.positions[1:done], state.positions[None]])
    failed, reason = watchdog.first_failure(after)
    if failed >= 0:
        done = failed + 1
    escaped = watchdog.first_beyond_walls(after)
    if escaped >= 0 and (not reason or escaped + 1 < done):
        reason, done = WALL_REASON, escaped + 1
    if done < len(after):  # the state after the blow-up's period is the last one kept
        state = replace(state, positions=after[done - 1])
    # Centre of mass of the (equal) spheres, after the loop: one vectorised mean.
    trace.com[:periods] = trace.positions.mean(axis=1)
    # The two ends, which the fitness uses, exactly as the ROS simulation node computes them.
    trace.com[0] = trace.positions[0].mean(axis=0)
    trace.com[done] = state.positions.mean(axis=0)
    if reason:
        # Keep what happened before the blow-up; the score is 0 and says why.
        trace = trace.truncated(done - 1)
        return TrialResult(fitness=0.0, distance_cm=0.0, reached_end=False,
                           wall_contacts=contact_events(trace.contacts) if full_trace else {},
                           periods=done,
                           duration_s=done * config.period_s, blew_up=True,
                           blow_up_reason=f'{reason} at t = {done * config.period_s:.2f} s',
                           scene=scene.name, engine=config.physics.engine, world=config.world,
                       trace=trace)
    score = fitness(trace.com[0], trace.com[-1], goal_distance_m=scene.goal_distance_m,
                    planar=scene.planar_fitness)
    dist = displacement_m(trace.com[0], trace.com[-1], planar=scene.planar_fitness)
    return TrialResult(fitness=score, distance_cm=100.0 * dist,
                       reached_end=score >= REACHED_FITNESS,
                       wall_contacts=contact_events(trace.contacts) if full_trace else {},
                       periods=done, duration_s=done * config.period_s,
                       scene=scene.name, engine=config.physics.engine, world=config.world,
                       trace=trace)
