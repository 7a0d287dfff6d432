"""One trial of a controller: the offline evaluator shared by evolution, ``evaluate`` and tests.

The loop of a control period k (time t = k × 40 ms) is the same as through ROS, and made of the
same two halves: the world (:class:`~snakebot_ros.sim.world.SimWorld`: the body's state, the
sensor rays, the IMU; the servos, one period's physics) and a controller of any kind through
the seam of :mod:`snakebot_ros.sim.controllers` (a GP genome: sample-and-hold by the evolved
threshold, the two expressions; a steered gait: the wall estimator and the feedback). The
loop gives the controller only what it declares it reads. The full trace is returned so that
bags, plots and analyses can be made from it without re-simulating.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from snakebot_ros.config import FITNESS_READINGS, TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.physics.engine import PhysicsEngine, make_engine
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.controllers.base import Controller, Observation, make_controller
from snakebot_ros.sim.result import TrialResult, contact_events
from snakebot_ros.sim.world import SimWorld

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.steered import SteeredGait

Observer = Callable[[Observation, Controller, SimWorld], None]
"""Called once a period after the controller's step, before the world's: what the controller
saw, the controller, and the world (whose true state an evaluation may read)."""

__all__ = ['Trace', 'TrialResult', 'contact_events', 'run_controller', 'run_trial',
           'scored_by']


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


def run_trial(genome: Genome | SteeredGait, config: TrialConfig = TrialConfig(), *,
              engine: PhysicsEngine | None = None, scene: Scene | None = None,
              ablate_lrf: bool = False, full_trace: bool = True,
              observe: Observer | None = None) -> TrialResult:
    """Simulate a controller (``genome``: a GP genome or a steered gait, see
    :func:`snakebot_ros.sim.controllers.read_controller`) for ``config.periods`` control
    periods and score it.

    ``engine`` lets a worker reuse one physics client across trials (the world is rebuilt from
    scratch each time, so trials stay independent and deterministic); ``scene`` skips re-reading
    the scene file. ``ablate_lrf`` blinds the range finders, for measuring sensor use (a
    genome's ``lrf`` terminal is held at 0; a steered gait's estimator sees nothing).
    ``full_trace=False`` is evolution's fast loop: it reads only the sensors the controller
    uses this period (for a held reading, those that fire), none at all for a controller that
    ignores them, and no wall contacts, so the trace's ``raw_lrf`` is NaN where nothing was
    read, its contacts are all False and ``wall_contacts`` is empty; the motion and the fitness
    are those of the full trace, bit for bit. ``observe`` is called once a period
    (:data:`Observer`).
    """
    return run_controller(make_controller(genome, config, ablate_lrf=ablate_lrf), config,
                          engine=engine, scene=scene, full_trace=full_trace, observe=observe)


def run_controller(controller: Controller, config: TrialConfig = TrialConfig(), *,
                   engine: PhysicsEngine | None = None, scene: Scene | None = None,
                   full_trace: bool = True, observe: Observer | None = None) -> TrialResult:
    """:func:`run_trial` of a controller already made for ``config`` (one that an analysis
    has set up in a way no controller file records, such as a steered gait's feedback held at
    a value). It must be fresh, or reset by the caller: the trial starts from its state."""
    if scene is None:
        scene = load_scene(config.scene, length_m=config.robot.length_m)
    own_engine = engine is None
    if engine is None:
        engine = make_engine(config.physics.engine)
    try:
        world = SimWorld(config, controller.mounting, scene, engine, record=True,
                         contacts=full_trace,
                         imu_segment=controller.imu_segment if 'imu' in controller.reads
                         else None)
        return _simulate(world, controller, full_trace, observe)
    finally:
        if own_engine:
            engine.close()


def scored_by(config: TrialConfig, genome: Genome | SteeredGait,
              fitness_reading: str | None = None) -> TrialConfig:
    """``config`` scoring by ``fitness_reading`` when given (a reader's ``--fitness``), else by
    the reading ``genome`` records: how every reader replays a genome to its own fitness.
    An unknown reading is a ``ValueError`` naming ``--fitness``."""
    reading = fitness_reading if fitness_reading is not None else genome.fitness_reading
    if reading not in FITNESS_READINGS:
        raise ValueError(f'--fitness: expected one of {", ".join(FITNESS_READINGS)}, got '
                         f'{reading!r}')
    if reading == config.fitness_reading:
        return config
    return dataclasses.replace(config, fitness_reading=reading)


def _simulate(world: SimWorld, controller: Controller, full_trace: bool,
              observe: Observer | None = None) -> TrialResult:
    """The period loop: the controller's commands from what the world lets a robot measure,
    one period each."""
    config = world.config
    n, periods = config.robot.n_segments, config.periods
    trace = Trace(
        time_s=np.arange(periods) * config.period_ns / 1e9, com=np.zeros((periods + 1, 3)),
        positions=world.positions[:periods],
        joint_angles=np.zeros((periods, 2 * config.robot.n_joints)),
        commands=np.zeros((periods, 2 * config.robot.n_joints)), raw_lrf=np.zeros((periods, n)),
        held_lrf=np.zeros((periods, n)), fired=np.zeros((periods, n), dtype=bool),
        contacts=world.contacts)
    # The fast loop senses only what the controller reads: no ray at all for a genome whose
    # expressions ignore the sensors (an ablated one still senses: only its ``lrf`` terminal
    # is held at 0), and for a held reading only the sensors that fire.
    sensing = full_trace or 'lrf' in controller.reads
    reads_imu = 'imu' in controller.reads
    unread = np.full(n, np.nan)
    if not full_trace:
        trace.raw_lrf[:] = np.nan
    for k in range(periods):
        angles = world.state.joint_angles
        raw = unread
        if sensing:
            wanted = controller.lrf_wanted(angles)
            if full_trace or wanted is None:
                raw = world.readings()
            elif wanted.any():
                raw = np.full(n, np.nan)
                raw[wanted] = world.readings(wanted)
            trace.raw_lrf[k] = raw
        obs = Observation(k=k, time_s=float(trace.time_s[k]), joint_angles=angles, raw_lrf=raw,
                          imu=world.imu() if reads_imu else None)
        command = controller.step(obs, out=trace.commands[k])
        trace.joint_angles[k] = angles
        trace.held_lrf[k] = controller.held_lrf
        trace.fired[k] = controller.fired
        if observe is not None:
            observe(obs, controller, world)
        world.step(command)
        if world.done:
            break
    result = world.result()
    # Centre of mass of the (equal) spheres, after the loop: one vectorised mean; the two
    # ends, which the fitness uses, are the world's.
    trace.com[:periods] = trace.positions.mean(axis=1)
    trace.com[0] = trace.positions[0].mean(axis=0)
    trace.com[result.periods] = world.positions[result.periods].mean(axis=0)
    # A blow-up keeps what happened before it.
    result.trace = trace.truncated(result.periods - 1) if result.blew_up else trace
    return result
