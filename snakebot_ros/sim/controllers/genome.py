"""The first controller kind: an evolved GP genome turned into servo commands (SPEC 3).

In period k the controller takes the body's actual horizontal angles and the raw readings,
samples and holds them by the genome's firing threshold, turns the held readings into the
``lrf`` terminal's proximities, evaluates the two expressions and applies the genome's command
rate limit, if it has one. A genome with the wall terminals option (``controller.walls``,
:mod:`snakebot_ros.genome`) whose trees hold ``wall_offset`` or ``wall_heading`` also reads
the IMU of its ``imu_segment``, and each period gives its wall estimator
(:class:`~snakebot_ros.sensing.walls.WallEstimator`, the steered kind's) the joint angles, the
raw readings of its own range finders (all of them, or with ``held`` sampling only those its
threshold takes) and the IMU's attitude; the terminals are the estimate's offset / 10 cm and
heading / 0.3 rad. Ablated, the estimator sees nothing and both terminals are 0.
:func:`snakebot_ros.sim.trial.run_trial` drives it through the
controller seam (:class:`snakebot_ros.sim.controllers.base.Controller`: :meth:`lrf_wanted`,
then :meth:`step`), the ROS controller node through :meth:`command`; the world's half is
:class:`snakebot_ros.sim.world.SimWorld`.
"""
from __future__ import annotations

import math

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.gp.evaluate import GaitProgram
from snakebot_ros.sensing.lrf import LrfMounting, SampleAndHold, gate_range, proximity
from snakebot_ros.sensing.walls import WallEstimate, WallEstimator
from snakebot_ros.sim.controllers.base import Observation
from snakebot_ros.sim.controllers.steered import HEADING_SCALE_RAD, OFFSET_SCALE_M
from snakebot_ros.sim.rate_limit import RateLimiter


class GenomeController:
    """The controller's half of a control period for one genome.

    Three ways in, all giving the same floats for the same inputs:

    - :meth:`lrf_wanted`, then :meth:`step` (the controller seam): the offline trial, which
      reads only the sensors that fire when it keeps no full trace, and the ROS controller
      node, in lockstep (period k's time: the precomputed tables) and in real time (any time
      in seconds: the plain interpreter); :meth:`update` or :meth:`fire` + :meth:`hold`, then
      :meth:`commands`, are the same steps one by one;
    - :meth:`command` (period index k) and :meth:`command_at` (any time in seconds): the same
      floats from one call a period, raw readings and angles in.

    ``ablate_lrf`` holds the ``lrf`` terminal at 0, and blinds the wall estimator (both wall
    terminals 0), for measuring sensor use.
    """

    kind = 'genome'

    def __init__(self, genome: Genome, config: TrialConfig = TrialConfig(), *,
                 ablate_lrf: bool = False) -> None:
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
        self.ablate_lrf = ablate_lrf
        walls = genome.walls
        if self.program.uses_walls and walls is None:
            raise ValueError('the trees hold wall terminals but the genome has no '
                             'controller.walls')
        self.estimator: WallEstimator | None = None
        """The wall estimator behind the wall terminals (None: the trees hold none, or the
        range finders are ablated)."""
        self.imu_segment: int | None = None
        """The segment whose IMU the controller reads (None: none)."""
        self._every_period = False
        if walls is not None and self.program.uses_walls and not ablate_lrf:
            self.estimator = WallEstimator(walls.estimator, self.mounting, robot,
                                           walls.imu_segment, config.period_s)
            self.imu_segment = walls.imu_segment
            self._every_period = walls.sampling == 'every_period'
        self.estimate: WallEstimate | None = None
        """The wall estimator's output of the last step (None before one, or without one)."""
        self._walls = (0.0, 0.0)
        self._zeros = np.zeros(robot.n_joints)
        self._last_time_s: float | None = None
        # The lrf terminal's values change only when a reading is held: kept until then.
        self._proximity: np.ndarray | None = None
        # The sensors that fire this period, once lrf_wanted has asked (step holds them).
        self._wanted: np.ndarray | None = None
        self.fired = np.zeros(robot.n_segments, dtype=bool)
        """Which sensors the last :meth:`step` held a reading of."""

    @property
    def reads(self) -> frozenset[str]:
        """``{'lrf'}`` when the expressions read the sensors (an ablated genome still senses,
        only its terminal is held at 0), with ``'imu'`` too when its wall estimator runs, else
        nothing: a blind genome's loop casts no ray."""
        if self.estimator is not None:
            return frozenset({'lrf', 'imu'})
        return frozenset({'lrf'}) if self.program.uses_lrf else frozenset()

    @property
    def walls(self) -> tuple[float, float]:
        """The wall terminals' values of the last step: (``wall_offset``, ``wall_heading``),
        the estimate's offset in 10 cm and heading in 0.3 rad; (0, 0) without an estimator."""
        return self._walls

    @property
    def held_lrf(self) -> np.ndarray:
        """The 15 held readings (:attr:`held_m`). Metres, ``+inf`` for nothing."""
        return self.sampler.held_m

    @property
    def uses_lrf(self) -> bool:
        """Whether the commands depend on the readings at all (ablated: they do not)."""
        return self.program.uses_lrf and not self.ablate_lrf

    @property
    def held_m(self) -> np.ndarray:
        """The 15 held readings. Metres, ``+inf`` for nothing."""
        return self.sampler.held_m

    def reset(self) -> None:
        """Start a new trial: forget the angle history, the held readings and the last
        command (the rate limit starts from the rest pose)."""
        self.sampler.reset()
        if self.limiter is not None:
            self.limiter.reset()
        self._last_time_s = None
        self._proximity = None
        self._wanted = None
        self.fired = np.zeros(len(self.fired), dtype=bool)
        if self.estimator is not None:
            self.estimator.reset()
        self.estimate = None
        self._walls = (0.0, 0.0)

    # The controller seam (``sim.controllers.base.Controller``).

    def lrf_wanted(self, joint_angles_rad: np.ndarray) -> np.ndarray | None:
        """The sensors whose readings this period's :meth:`step` holds: those that fire, from
        the angles alone (sample-and-hold, SPEC 2), so that a loop reads only those; all
        (None) when the wall estimator reads every ray every period."""
        self._wanted = self.sampler.fire(joint_angles_rad[:self.n_joints])
        return None if self._every_period else self._wanted

    def step(self, obs: Observation, out: np.ndarray | None = None) -> np.ndarray:
        """The 28 commands of period ``obs.k`` (see :meth:`commands`), holding the readings of
        the sensors :meth:`lrf_wanted` said fire (none when it was not asked: a blind genome's
        fast loop). At any other time than period k's own, one period after the last step (a
        real-time loop's), the commands at ``obs.time_s`` (see :meth:`command_at`). Radians."""
        fired, self._wanted = self._wanted, None
        if fired is None:
            self.fired = np.zeros(len(self.fired), dtype=bool)
        else:
            self.fired = fired
            if fired.any():
                self.hold(fired, obs.raw_lrf[fired])
        if self.estimator is not None:
            self._estimate(self.estimator, obs)
        period_ns, last = self.program.period_ns, self._last_time_s
        # Period k's own time, one period after the last command (or the first): the tables,
        # rate-limited over one period; any other time is a real-time loop's.
        if obs.time_s == obs.k * period_ns / 1e9 and (
                last is None or last == (obs.k - 1) * period_ns / 1e9):
            self._last_time_s = obs.time_s
            return self.commands(obs.k, out)
        command = self._rate_limited_at(obs.time_s, np.concatenate(
            self.program.commands_at(obs.time_s, self.lrf(), self._walls)))
        if out is None:
            return command
        out[:] = command
        return out

    def _estimate(self, estimator: WallEstimator, obs: Observation) -> None:
        """Give the wall estimator this period's measurements; set the wall terminals."""
        if obs.imu is None:
            raise ValueError('a genome with wall terminals needs the IMU reading of its '
                             'segment')
        raw = gate_range(obs.raw_lrf, self.mounting.range_m)
        new = raw if self._every_period else np.where(self.fired, raw, np.nan)
        estimate = estimator.update(obs.k, obs.joint_angles, new, obs.imu.orientation)
        self.estimate = estimate
        self._walls = (estimate.offset_m / OFFSET_SCALE_M,
                       estimate.heading_rad / HEADING_SCALE_RAD)

    # The offline trial's steps.

    def update(self, raw_m: np.ndarray, joint_angles_rad: np.ndarray) -> np.ndarray:
        """Sample and hold the raw readings of all sensors; which fired."""
        fired = self.sampler.update(raw_m, joint_angles_rad[:self.n_joints])
        if fired.any():
            self._proximity = None
        return fired

    def fire(self, joint_angles_rad: np.ndarray) -> np.ndarray:
        """Which sensors fire in this period, from the angles alone (then :meth:`hold`)."""
        return self.sampler.fire(joint_angles_rad[:self.n_joints])

    def hold(self, fired: np.ndarray, raw_fired_m: np.ndarray) -> None:
        """Hold the readings of the sensors that fired."""
        self.sampler.hold(fired, raw_fired_m)
        self._proximity = None

    def lrf(self) -> np.ndarray:
        """The ``lrf`` terminal's values for joints 1..14 from the held readings."""
        if not self.uses_lrf:
            return self._zeros
        if self._proximity is None:
            self._proximity = proximity(self.sampler.held_m, self.mounting.range_m)[1:]
        return self._proximity

    def commands(self, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """The 28 commands of period ``k`` from the held readings (horizontal 1..14, then
        vertical), rate-limited over one period; written into ``out`` if given. Radians."""
        command = np.empty(2 * self.n_joints) if out is None else out
        command[:self.n_joints], command[self.n_joints:] = self.program.commands(
            k, self.lrf(), self._walls)
        if self.limiter is not None:
            command[:] = self.limiter.limit(command, self.period_s)
        return command

    # The ROS controller's steps.

    def _no_walls(self) -> None:
        # The ROS controller node's steps take no IMU reading yet.
        if self.program.uses_walls:
            raise ValueError('a genome with wall terminals runs through the controller seam '
                             '(step, with the IMU), not command or command_at')

    def sense(self, raw_m: np.ndarray, joint_angles_rad: np.ndarray) -> np.ndarray:
        """One period's ``lrf`` terminal values (joints 1..14) from raw readings and angles."""
        self._no_walls()
        # A robot's sensor may see farther than the evolved range: the genome's range applies.
        self.update(gate_range(raw_m, self.mounting.range_m), joint_angles_rad)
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
        return self._rate_limited_at(time_s, np.concatenate([horizontal, vertical]))

    def _rate_limited_at(self, time_s: float, command: np.ndarray) -> np.ndarray:
        """``command`` at ``time_s`` rate-limited over the time since the last one."""
        if self.limiter is None:
            return command
        # The first command of a trial is one period's move from rest, as in lockstep.
        dt = self.period_s if self._last_time_s is None else time_s - self._last_time_s
        self._last_time_s = time_s
        return self.limiter.limit(command, dt)
