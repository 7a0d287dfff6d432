"""The world's half of a control period: the simulated Snakebot of one trial.

This is the one place outside ``physics/`` that steps an engine. A world holds the engine, the
scene and the trial's perturbation (imperfect range finders and IMU, actuation delay, stuck
servos); it gives the body's state, the raw readings and one segment's IMU reading, takes 28
servo commands, steps one control period, guards against blow-ups and scores the trial. The
offline trial (:func:`snakebot_ros.sim.trial.run_trial`) and the ROS simulation node both drive
it, with a controller (:class:`snakebot_ros.sim.controllers.base.Controller`) in between.
"""
from __future__ import annotations

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.physics.engine import BodyState, PhysicsEngine, make_engine
from snakebot_ros.scene import SIDES, Scene, with_bend_scale, with_width_scale
from snakebot_ros.sensing.imu import Imu, ImuReading
from snakebot_ros.sensing.lrf import LrfMounting, ReadingNoise, read_sensors
from snakebot_ros.sim.fitness import (REACHED_FITNESS, centres_of_mass, displacement_m, fitness,
                                      path_fitness, path_length_m)
from snakebot_ros.sim.result import TrialResult, contact_events
from snakebot_ros.sim.watchdog import MAX_EXCURSION_M, WALL_REASON, Watchdog


class SimWorld:
    """The simulated Snakebot of one trial, advanced one period per command.

    A *live* world (the default; the ROS simulation node) checks every new state as it comes
    and counts wall contacts as it goes; ``config.periods`` ends a trial (0: it never ends by
    itself). A *recording* world (``record=True``; the offline trial, ``config.periods > 0``)
    keeps every state in :attr:`positions` and only stops at once for a runaway or
    non-finite state; :meth:`result` runs the watchdog's other tests over the whole trace, with
    the same outcome. ``contacts=False`` reads no wall contacts (evolution's fast loop). Either
    way a physics blow-up ends the trial and scores 0. ``imu_segment`` names the segment whose
    IMU :meth:`imu` reads (None: the world keeps no IMU, as for a controller that reads none).
    """

    def __init__(self, config: TrialConfig, mounting: LrfMounting, scene: Scene,
                 engine: PhysicsEngine | None = None, *, record: bool = False,
                 contacts: bool = True, imu_segment: int | None = None) -> None:
        if record and config.periods <= 0:
            raise ValueError('a recording world needs config.periods > 0')
        self.config = config
        self.mounting = mounting
        variation = config.world
        widened = with_width_scale(with_width_scale(scene, variation.corridor_width_scale),
                                   variation.passage_width_scale, from_pair=1)
        self.scene = with_bend_scale(widened, variation.corridor_bend_scale)
        if engine is None:
            engine = make_engine(config.physics.engine)
        self.engine = engine
        self.record = record
        self.read_contacts = contacts
        self.imu_segment = imu_segment
        self.k = 0
        self.done = False
        self._reason = ''
        self.reset()

    def reset(self) -> None:
        """Rebuild the world from scratch and start a new trial at time 0."""
        config = self.config
        robot, world = config.robot, config.world
        self.engine.build(robot, config.physics, self.scene, config.period_s, world)
        self.k = 0
        self.done = False
        self._reason = ''
        self.state: BodyState = self.engine.read_state()
        self._watchdog = Watchdog(self.scene, config.period_s, self.state.positions)
        self._com_start = self.state.positions.mean(axis=0)
        self._com = self._com_start
        # A live world's centre-of-mass samples, one per state (the path reading's input).
        self._com_path: list[np.ndarray] = [centres_of_mass(self.state.positions)]
        self._touched: np.ndarray = np.zeros(len(SIDES), dtype=bool)
        self._onsets = np.zeros(len(SIDES), dtype=int)
        n = robot.n_segments
        if self.record:
            self.positions = np.zeros((config.periods + 1, n, 3))
            """States: row k before period k's step, the last after the final one. Metres."""
            self.positions[0] = self.state.positions
            self.contacts = np.zeros((config.periods, n, len(SIDES)), dtype=bool)
            """Per period: segment touching a wall of side left, right, back."""
        self._raw: np.ndarray | None = None
        # The world's imperfect range finders draw their noise once per period, read or not,
        # so that every loop senses alike; commands reach the servos ``delay_periods`` later.
        self._noise = ReadingNoise(n, world)
        self._noise.draw()
        self._pending = [np.zeros(2 * robot.n_joints)] * world.delay_periods
        self._stuck = np.array(world.stuck_actuators, dtype=int)
        self._last_command = np.zeros(2 * robot.n_joints)
        self._imu: Imu | None = None
        if self.imu_segment is not None:
            self._imu = Imu(self.imu_segment, config.period_s, config.physics.gravity_m_s2,
                            world)
            self._imu.start(self.state.positions, self.state.rotations)

    @property
    def time_ns(self) -> int:
        """Trial time of the current state. Integer nanoseconds."""
        return self.k * self.config.period_ns

    def readings(self, which: np.ndarray | None = None) -> np.ndarray:
        """Raw readings of the current state: metres from the sensor, ``+inf`` for none; of
        all 15 sensors, or of those in the mask ``which`` (in segment order)."""
        state = self.state
        if which is not None:
            return read_sensors(self.engine, state.positions, state.rotations, self.mounting,
                                self._noise, which)[0]
        if self._raw is None:
            self._raw = read_sensors(self.engine, state.positions, state.rotations,
                                     self.mounting, self._noise)[0]
        return self._raw

    def imu(self) -> ImuReading:
        """The IMU reading of the current state (of segment :attr:`imu_segment`)."""
        if self._imu is None:
            raise RuntimeError('this world keeps no IMU: give imu_segment')
        return self._imu.read()

    def step(self, command: np.ndarray | None) -> None:
        """Apply ``command`` (28 targets; None keeps the servos' targets) and run one period."""
        if self.done:
            raise RuntimeError('the trial is over: reset() first')
        if command is not None:
            self._last_command = command
        if self._pending or self._stuck.size:
            # The world's actuation delay and stuck servos (which hold 0 rad).
            applied = self._last_command
            if self._pending:
                self._pending.append(np.array(self._last_command, dtype=float))
                applied = self._pending.pop(0)
            if self._stuck.size:
                applied = np.array(applied, dtype=float)
                applied[self._stuck] = 0.0
            self.engine.apply_commands(applied)
        elif command is not None:
            self.engine.apply_commands(command)
        if self.read_contacts:
            touched = self.engine.wall_contacts()
            if self.record:
                self.contacts[self.k] = touched
        self.engine.step_period()
        self.state = self.engine.read_state()
        self._raw = None
        self.k += 1
        self._noise.draw()
        if self._imu is not None:
            self._imu.advance(self.state.positions, self.state.rotations)
        if self.record:
            self.positions[self.k] = self.state.positions
            # Only a runaway or non-finite state stops the loop at once (one reduction), and
            # at once it must: MuJoCo aborts the process a few steps into a non-finite state.
            self.done = (self.k >= self.config.periods
                         or not np.abs(self.state.positions).max() <= MAX_EXCURSION_M)
            return
        self._reason = (self._watchdog.check(self.state.positions)
                        or self._watchdog.check_walls(self.state.positions))
        if self._reason:
            # The period that blew up counts no contact; the score is 0.
            self.done = True
            return
        if self.read_contacts:
            side_touched = np.asarray(touched.any(axis=0), dtype=bool)
            self._onsets += side_touched & ~self._touched
            self._touched = side_touched
        self._com = self._watchdog.com
        self._com_path.append(self._com)
        if self.config.periods and self.k >= self.config.periods:
            self.done = True

    def _judge_recording(self) -> tuple[int, str, np.ndarray]:
        """A recording world's periods kept, blow-up reason and final centre of mass."""
        after = self.positions[1:self.k + 1]  # the state after each period
        failed, reason = self._watchdog.first_failure(after)
        done = self.k if failed < 0 else failed + 1
        escaped = self._watchdog.first_beyond_walls(after)
        if escaped >= 0 and (not reason or escaped + 1 < done):
            reason, done = WALL_REASON, escaped + 1
        return done, reason, after[done - 1].mean(axis=0)

    def result(self) -> TrialResult:
        """The trial's outcome so far, scored as a trial is scored: a blow-up scores 0, and
        keeps what happened before it (``periods`` is the period that blew up)."""
        config, scene = self.config, self.scene
        period_s = config.period_s
        if self.record:
            periods, reason, com = self._judge_recording()
            contacts = (contact_events(self.contacts[:periods - 1 if reason else periods])
                        if self.read_contacts else {})
        else:
            periods, reason, com = self.k, self._reason, self._com
            contacts = ({side: int(self._onsets[j]) for j, side in enumerate(SIDES)}
                        if self.read_contacts else {})
        if reason:
            return TrialResult(fitness=0.0, distance_cm=0.0, reached_end=False,
                               wall_contacts=contacts, periods=periods,
                               duration_s=periods * period_s, blew_up=True,
                               blow_up_reason=f'{reason} at t = {periods * period_s:.2f} s',
                               scene=scene.name, engine=config.physics.engine,
                               world=config.world, fitness_displacement=0.0, fitness_path=0.0,
                               fitness_reading=config.fitness_reading)
        planar = scene.planar_fitness
        score = fitness(self._com_start, com, goal_distance_m=scene.goal_distance_m,
                        planar=planar)
        distance = displacement_m(self._com_start, com, planar=planar)
        # The path reading: the same samples, and the same function, live or recorded.
        samples = (centres_of_mass(self.positions[:periods + 1]) if self.record
                   else np.array(self._com_path))
        along = path_fitness(samples, goal_distance_m=scene.goal_distance_m)
        return TrialResult(fitness=along if config.fitness_reading == 'path' else score,
                           distance_cm=100.0 * distance,
                           reached_end=score >= REACHED_FITNESS, wall_contacts=contacts,
                           periods=periods, duration_s=periods * period_s, scene=scene.name,
                           engine=config.physics.engine, world=config.world,
                           fitness_displacement=score, fitness_path=along,
                           path_cm=100.0 * path_length_m(samples),
                           fitness_reading=config.fitness_reading)

    def close(self) -> None:
        """Release the physics engine."""
        self.engine.close()
