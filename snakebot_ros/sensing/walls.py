"""The wall estimator: where the body is between the corridor's walls, from what a robot knows.

A robot knows its own shape from its joint encoders (:func:`snakebot_ros.sensing.kinematics.
body_shape`), its attitude from one segment's IMU (:mod:`snakebot_ros.sensing.imu`), and how far
each range finder's ray went. That places every reading as a hit point beside the body. The
estimator works in the *corridor frame*: levelled by the IMU, with its X axis along the
corridor's direction as the robot measured it at its start (the IMU segment's horizontal-
actuator axis, which points along the corridor when the body lies across it, SPEC 4), its
origin at the IMU segment. Each period:

1. Every new reading (NaN: none this period; ``inf``: nothing within range) becomes a hit point
   ``centre + (radius + reading) x direction`` of its segment's ray (SPEC 2's mounting).
2. Hits on the floor (within ``floor_m`` of the lowest sphere's bottom), on the robot itself
   (within ``self_m`` of another sphere's surface) and of rays pointing less than ``facing``
   across the corridor (which see the back wall or a step's end face) are dropped.
3. The hits left (+Y) and right of the body's centre of mass place that side's wall at their
   median, relative to the centre of mass. A wall's last place is kept for ``memory_periods``.
4. The lateral offset of the centre of mass to the left of the centre line is minus the mean
   of the two walls' places, or, with one wall seen, half the width from it; with neither, the
   last offset stays (0 before any wall is seen). The width is the nominal one, or, with a
   ``width_gain`` above 0, learnt from the periods that see both walls: each such period moves
   it by ``width_gain`` of the way to the width measured between them, so that a corridor of
   another width than the nominal one is centred too.
5. The heading, the direction of motion relative to the walls (counterclockwise from the
   corridor's direction), is ``atan2(change of the offset over window_periods, speed_m_s x
   window)``, with the gait's forward speed taken as known; 0 for the first window.

The simulator's poses serve only to judge the estimate (``scripts/wall_estimator_accuracy.py``),
never as its input.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snakebot_ros.config import RobotConfig
from snakebot_ros.sensing.imu import DEFAULT_IMU_SEGMENT, matrix_from_quaternion, yaw_matrix
from snakebot_ros.sensing.kinematics import body_shape
from snakebot_ros.sensing.lrf import LrfMounting

SIDES = (1, -1)
"""The corridor frame's left (+Y) and right (-Y) sides."""


@dataclass(frozen=True)
class WallSettings:
    """The wall estimator's settings (the ``estimator`` object of a steered controller)."""

    memory_periods: int = 5
    """How many control periods a wall's last place is used after it was seen."""
    width_l: float = 0.9
    """The corridor's nominal width, in robot lengths L (SPEC 4: 0.9 L after the first
    pair): the centre line is half of it from the one wall seen."""
    speed_m_s: float = 0.2
    """The gait's forward speed, taken as known, from which the heading is estimated. m/s."""
    window_periods: int = 25
    """Control periods over which the offset's change gives the heading (25: one second)."""
    floor_m: float = 0.015
    """A hit lower than this above the lowest sphere's bottom is on the floor. Metres."""
    self_m: float = 0.01
    """A hit closer than this to another sphere's surface is on the robot itself. Metres."""
    width_gain: float = 0.0
    """How far each period that sees both walls moves the width toward the one measured
    between them (0: the nominal width always; 1: the last measured width)."""
    facing: float = 0.5
    """Least size of a ray direction's component across the corridor (0.5: within 60 degrees
    of the walls' normal, for a horizontal ray) for its hit to count."""


@dataclass(frozen=True)
class WallEstimate:
    """One period's estimate of where the body is between the walls."""

    offset_m: float
    """Lateral offset of the centre of mass to the left (+Y) of the corridor's centre line.
    Metres."""
    heading_rad: float
    """Direction of motion relative to the corridor's direction, counterclockwise. Radians."""
    yaw_rad: float
    """The IMU segment's horizontal-actuator axis relative to the corridor's direction,
    counterclockwise (the body's attitude, not its direction of motion). Radians."""
    walls_seen: int
    """How many walls (0, 1, 2) the offset was made from."""


class WallEstimator:
    """The estimator's state through one trial: the corridor's direction, each wall's last
    place, the offsets of the last window. :meth:`update` once a control period."""

    def __init__(self, settings: WallSettings, mounting: LrfMounting,
                 robot: RobotConfig = RobotConfig(), imu_segment: int = DEFAULT_IMU_SEGMENT,
                 period_s: float = 0.04) -> None:
        if not 0 <= imu_segment < robot.n_segments:
            raise ValueError(f'imu_segment: expected 0..{robot.n_segments - 1}, got '
                             f'{imu_segment}')
        self.settings = settings
        self.mounting = mounting
        self.robot = robot
        self.imu_segment = imu_segment
        self.period_s = period_s
        c, s = math.cos(mounting.orientation_rad), math.sin(mounting.orientation_rad)
        self._axes = np.array([c, 0.0, s])
        self.reset()

    def reset(self, corridor_yaw_rad: float | None = None) -> None:
        """Start a new trial. The corridor's direction is ``corridor_yaw_rad`` in the IMU's
        world frame (counterclockwise from its X axis) when it is known; None: the direction
        of the IMU segment's horizontal-actuator axis at the first :meth:`update`, what a
        robot measures when it starts across the corridor."""
        self._start_yaw: float | None = corridor_yaw_rad
        self._seen: dict[int, tuple[float, int]] = {}
        self._offsets: list[float] = []
        self.offset_m = 0.0
        self.half_width_m = self.settings.width_l * self.robot.length_m / 2
        """Half the corridor's width as the estimator takes it now (the nominal one until
        ``width_gain`` learns another). Metres."""
        self.points = np.full((self.robot.n_segments, 3), np.nan)
        """This period's kept hit points, relative to the centre of mass, in the corridor
        frame (NaN for none). Metres."""

    def update(self, k: int, joint_angles_rad: np.ndarray, readings_m: np.ndarray,
               orientation: np.ndarray) -> WallEstimate:
        """The estimate after period ``k``'s measurements: the 28 joint angles (radians), the
        15 new readings (metres from the sensor, ``inf`` for nothing, NaN for no new reading)
        and the IMU's orientation quaternion (w, x, y, z)."""
        settings, robot = self.settings, self.robot
        attitude = matrix_from_quaternion(orientation)
        axis = attitude[:, 0]
        yaw = math.atan2(axis[1], axis[0])
        if self._start_yaw is None:
            self._start_yaw = yaw
        frame = yaw_matrix(-self._start_yaw) @ attitude
        positions, rotations = body_shape(joint_angles_rad, robot, self.imu_segment)
        centres = positions @ frame.T
        directions = np.einsum('ij,njk,k->ni', frame, rotations, self._axes)
        raw = np.asarray(readings_m, dtype=float)
        radius = robot.radius_m
        with np.errstate(invalid='ignore'):
            hits = centres + (radius + raw)[:, None] * directions
            apart = np.linalg.norm(hits[:, None, :] - centres[None], axis=2)
            np.fill_diagonal(apart, np.inf)
            floor = centres[:, 2].min() - radius
            good = (np.isfinite(raw) & (hits[:, 2] - floor >= settings.floor_m)
                    & (apart.min(axis=1) >= radius + settings.self_m)
                    & (np.abs(directions[:, 1]) >= settings.facing))
        com = centres.mean(axis=0)
        self.points = np.where(good[:, None], hits - com, np.nan)
        across = self.points[good, 1]
        for side in SIDES:
            mine = across[side * across > 0]
            if mine.size:
                self._seen[side] = (float(np.median(mine)), k)
        fresh = {side: place for side, (place, when) in self._seen.items()
                 if k - when <= settings.memory_periods}
        if len(fresh) == 2:
            self.offset_m = -(fresh[1] + fresh[-1]) / 2
            if settings.width_gain and all(self._seen[side][1] == k for side in SIDES):
                self.half_width_m += settings.width_gain * (
                    (fresh[1] - fresh[-1]) / 2 - self.half_width_m)
        elif fresh:
            side, place = next(iter(fresh.items()))
            self.offset_m = side * self.half_width_m - place
        self._offsets.append(self.offset_m)
        window = settings.window_periods
        heading = 0.0
        if len(self._offsets) > window:
            change = self._offsets[-1] - self._offsets[-1 - window]
            heading = math.atan2(change, settings.speed_m_s * window * self.period_s)
            del self._offsets[0]
        yaw_axis = frame[:, 0]
        return WallEstimate(offset_m=self.offset_m, heading_rad=heading,
                            yaw_rad=math.atan2(yaw_axis[1], yaw_axis[0]),
                            walls_seen=len(fresh))
