"""The per-period work of the two nodes, free of ROS: the offline trial loop cut in two halves.

:func:`snakebot_ros.sim.trial.run_trial` does, in period k: read the body's state, cast the
sensor rays, sample-and-hold the readings on the actual horizontal angles, turn the held readings
into proximities, evaluate the two expressions at period k, command the servos, step. Here
:class:`SimWorld` is the world's half (state, rays, raw readings; command, step, score) and
:class:`ControllerCore` the controller's (sample-and-hold, proximity, expressions), each calling
the same shared functions in the same order, so that the two nodes in lockstep reproduce the
trial.
"""
from __future__ import annotations

import math

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.gp.evaluate import GaitProgram
from snakebot_ros.physics.engine import BodyState, PhysicsEngine, make_engine
from snakebot_ros.scene import SIDES, Scene, with_width_scale
from snakebot_ros.sensing.lrf import (LrfMounting, ReadingNoise, SampleAndHold, gate_range,
                                      proximity, read_sensors)
from snakebot_ros.sim.fitness import REACHED_FITNESS, displacement_m, fitness
from snakebot_ros.sim.rate_limit import RateLimiter
from snakebot_ros.sim.trial import TrialResult
from snakebot_ros.sim.watchdog import Watchdog


class ControllerCore:
    """The controller's half of a control period for one genome.

    :meth:`command` is the lockstep path (period index k, the trial's precomputed tables, so the
    floats are those of the offline trial); :meth:`command_at` is the real-time path (any time in
    seconds, the plain interpreter). Both first apply the genome's range to the raw readings and
    sample-and-hold them on the actual angles of the horizontal actuators, and last its command
    rate limit, if it has one (over one period in lockstep, over the time since the previous
    command in real time).
    """

    def __init__(self, genome: Genome, config: TrialConfig = TrialConfig()) -> None:
        robot = config.robot
        self.n_joints = robot.n_joints
        self.mounting = LrfMounting.from_genes(genome.lrf.orientation_deg, genome.lrf.range_cm,
                                               robot.radius_m)
        self.sampler = SampleAndHold(robot.n_segments, math.radians(genome.lrf.threshold_deg))
        self.program = GaitProgram(genome.horizontal, genome.vertical, n_joints=robot.n_joints,
                                   period_ns=config.period_ns, periods=config.periods,
                                   limit_rad=robot.joint_limit_rad,
                                   time_unit=genome.time_unit)
        self.period_s = config.period_s
        self.limiter = (None if genome.max_rate_deg_s is None else
                        RateLimiter(2 * robot.n_joints, genome.max_rate_deg_s))
        self._last_time_s: float | None = None

    def reset(self) -> None:
        """Start a new trial: forget the angle history, the held readings and the last
        command (the rate limit starts from the rest pose)."""
        self.sampler.reset()
        if self.limiter is not None:
            self.limiter.reset()
        self._last_time_s = None

    def sense(self, raw_m: np.ndarray, joint_angles_rad: np.ndarray) -> np.ndarray:
        """One period's ``lrf`` terminal values (joints 1..14) from raw readings and angles."""
        # A robot's sensor may see farther than the evolved range: the genome's range applies.
        gated = gate_range(raw_m, self.mounting.range_m)
        self.sampler.update(gated, joint_angles_rad[:self.n_joints])
        return proximity(self.sampler.held_m, self.mounting.range_m)[1:]

    def command(self, k: int, raw_m: np.ndarray, joint_angles_rad: np.ndarray) -> np.ndarray:
        """The 28 commands of control period ``k`` (horizontal 1..14, then vertical). Radians."""
        horizontal, vertical = self.program.commands(k, self.sense(raw_m, joint_angles_rad))
        command = np.concatenate([horizontal, vertical])
        if self.limiter is None:
            return command
        return self.limiter.limit(command, self.period_s)

    def command_at(self, time_s: float, raw_m: np.ndarray,
                   joint_angles_rad: np.ndarray) -> np.ndarray:
        """The 28 commands at ``time_s`` seconds since the trial started. Radians."""
        horizontal, vertical = self.program.commands_at(time_s,
                                                        self.sense(raw_m, joint_angles_rad))
        command = np.concatenate([horizontal, vertical])
        if self.limiter is None:
            return command
        # The first command of a trial is one period's move from rest, as in lockstep.
        dt = self.period_s if self._last_time_s is None else time_s - self._last_time_s
        self._last_time_s = time_s
        return self.limiter.limit(command, dt)


class SimWorld:
    """The world's half: the simulated Snakebot of one trial, advanced one period per command.

    ``config.periods`` ends a trial (0: it never ends by itself); a physics blow-up ends it
    too and scores 0, as in the offline trial. Contact events and the fitness are counted the
    way the offline trial counts them, without keeping the whole trace.
    """

    def __init__(self, config: TrialConfig, mounting: LrfMounting, scene: Scene,
                 engine: PhysicsEngine | None = None) -> None:
        self.config = config
        self.mounting = mounting
        self.scene = with_width_scale(scene, config.world.corridor_width_scale)
        if engine is None:
            engine = make_engine(config.physics.engine)
        self.engine = engine
        self.k = 0
        self.done = False
        self._reason = ''
        self.reset()

    def reset(self) -> None:
        """Rebuild the world from scratch and start a new trial at time 0."""
        self.engine.build(self.config.robot, self.config.physics, self.scene,
                          self.config.period_s, self.config.world)
        self.k = 0
        self.done = False
        self._reason = ''
        self.state: BodyState = self.engine.read_state()
        # The offline trial's blow-up test, so both paths end a trial on the same condition.
        self._watchdog = Watchdog(self.scene, self.config.period_s, self.state.positions)
        self._com_start = self.state.positions.mean(axis=0)
        self._com = self._com_start
        self._touched: np.ndarray = np.zeros(len(SIDES), dtype=bool)
        self._onsets = np.zeros(len(SIDES), dtype=int)
        self._raw: np.ndarray | None = None
        world = self.config.world
        # The world's imperfect sensors and servos, drawn as the offline trial draws them, so
        # that a perturbed trial through ROS in lockstep is the offline one.
        self._noise = ReadingNoise(self.config.robot.n_segments, world)
        self._pending = [np.zeros(2 * self.config.robot.n_joints)] * world.delay_periods
        self._last_command = np.zeros(2 * self.config.robot.n_joints)

    @property
    def time_ns(self) -> int:
        """Trial time of the current state. Integer nanoseconds."""
        return self.k * self.config.period_ns

    def readings(self) -> np.ndarray:
        """The 15 raw readings of the current state: metres from the sensor, ``+inf`` for none."""
        if self._raw is None:
            self._noise.draw()
            self._raw, _ = read_sensors(self.engine, self.state.positions,
                                        self.state.rotations, self.mounting, self._noise)
        return self._raw

    def step(self, command: np.ndarray | None) -> None:
        """Apply ``command`` (28 targets; None keeps the servos' targets) and run one period."""
        if self.done:
            raise RuntimeError('the trial is over: reset() first')
        world = self.config.world
        if command is not None:
            self._last_command = np.asarray(command, dtype=float)
        if self._pending or world.stuck_actuators:
            # The world's actuation delay and stuck servos, as in the offline trial.
            applied = self._last_command
            if self._pending:
                self._pending.append(self._last_command.copy())
                applied = self._pending.pop(0)
            if world.stuck_actuators:
                applied = applied.copy()
                applied[list(world.stuck_actuators)] = 0.0
            self.engine.apply_commands(applied)
        elif command is not None:
            self.engine.apply_commands(command)
        touched = np.asarray(self.engine.wall_contacts().any(axis=0), dtype=bool)
        self.engine.step_period()
        self.state = self.engine.read_state()
        self._raw = None
        self.k += 1
        self._reason = (self._watchdog.check(self.state.positions)
                        or self._watchdog.check_walls(self.state.positions))
        if self._reason:
            # Like the offline trial: the period that blew up counts no contact, the score is 0.
            self.done = True
            return
        self._onsets += touched & ~self._touched
        self._touched = touched
        self._com = self._watchdog.com
        if self.config.periods and self.k >= self.config.periods:
            self.done = True

    def result(self) -> TrialResult:
        """The trial's outcome so far, scored as the offline trial scores it."""
        period_s = self.config.period_s
        contacts = {side: int(self._onsets[j]) for j, side in enumerate(SIDES)}
        if self._reason:
            return TrialResult(fitness=0.0, distance_cm=0.0, reached_end=False,
                               wall_contacts=contacts, periods=self.k,
                               duration_s=self.k * period_s, blew_up=True,
                               blow_up_reason=f'{self._reason} at t = {self.k * period_s:.2f} s',
                               scene=self.scene.name, engine=self.config.physics.engine,
                               world=self.config.world)
        planar = self.scene.planar_fitness
        score = fitness(self._com_start, self._com, goal_distance_m=self.scene.goal_distance_m,
                        planar=planar)
        distance = displacement_m(self._com_start, self._com, planar=planar)
        return TrialResult(fitness=score, distance_cm=100.0 * distance,
                           reached_end=score >= REACHED_FITNESS, wall_contacts=contacts,
                           periods=self.k, duration_s=self.k * period_s, scene=self.scene.name,
                           engine=self.config.physics.engine, world=self.config.world)

    def close(self) -> None:
        """Release the physics engine."""
        self.engine.close()
