"""The inertial unit of one named segment (SPEC 10): what a robot's IMU would report.

An IMU sits at the centre of one segment (:data:`DEFAULT_IMU_SEGMENT`, the middle one, unless a
controller names another) and reports, once a control period, the segment's orientation, its
angular velocity and its linear acceleration, as ``sensor_msgs/Imu`` carries them. The
simulated one derives them from the segment's poses at the starts of control periods, by
finite differences over the 40 ms period, so that no engine has to expose body velocities:

- orientation: the segment's frame in the world (columns: its horizontal-actuator,
  longitudinal and vertical-actuator axes), as a unit quaternion (w, x, y, z);
- angular velocity: the rotation from the previous period's frame to this one, divided by the
  period, in the segment's frame (the mean rate over the last period; 0 at the start). rad/s;
- linear acceleration: the specific force an accelerometer measures, in the segment's frame:
  the second difference of the centre's position over the last two periods (0 at the start)
  minus gravity, so a segment at rest reads +g along the world's up. m/s².

A perturbed world's IMU (``WorldVariation``'s ``imu_*`` fields) adds Gaussian noise to each
quantity, a constant bias per axis to the rates and accelerations, and a yaw drift: the
orientation turns about the world's vertical at a constant rate, as an integrated gyro's does.
The noise comes from the world's own stream (its noise seed), drawn once a period, and only
when there is noise: a perfect IMU draws nothing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from snakebot_ros.config import WorldVariation

DEFAULT_IMU_SEGMENT = 7
"""The segment whose IMU a controller reads unless it names another: the middle of the 15."""


@dataclass(frozen=True)
class ImuReading:
    """One IMU reading (``sensor_msgs/Imu``'s three quantities)."""

    orientation: np.ndarray
    """(4,) unit quaternion (w, x, y, z) turning the segment's frame into the world's (as
    measured: with the IMU's drift and noise)."""
    angular_velocity_rad_s: np.ndarray
    """(3,) angular velocity in the segment's frame. rad/s."""
    linear_acceleration_m_s2: np.ndarray
    """(3,) specific force (acceleration minus gravity) in the segment's frame. m/s²."""

    @property
    def rotation(self) -> np.ndarray:
        """The orientation as a (3, 3) rotation matrix (columns: the segment's axes)."""
        return matrix_from_quaternion(self.orientation)


def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation matrix."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def matrix_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """The (3, 3) rotation matrix of a quaternion (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(quaternion, dtype=float) / np.linalg.norm(quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, radians) of a (3, 3) rotation matrix."""
    q = quaternion_from_matrix(rotation)
    sine = float(np.linalg.norm(q[1:]))
    if sine < 1e-12:
        return 2.0 * q[1:]
    return q[1:] * (2.0 * math.atan2(sine, q[0]) / sine)


def matrix_from_rotation_vector(vector: np.ndarray) -> np.ndarray:
    """The (3, 3) rotation matrix of a rotation vector (radians), by Rodrigues' formula."""
    v = np.asarray(vector, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-15:
        return np.eye(3)
    x, y, z = v / angle
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def yaw_matrix(yaw_rad: float) -> np.ndarray:
    """The rotation by ``yaw_rad`` about the world's vertical (Z)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class ImuErrors:
    """A world's imperfect IMU: noise (drawn once a period from the world's own stream, only
    when the world has any), constant biases and the yaw drift's rate."""

    def __init__(self, world: WorldVariation) -> None:
        self.attitude_noise_rad = world.imu_attitude_noise_rad
        self.gyro_noise_rad_s = world.imu_gyro_noise_rad_s
        self.accel_noise_m_s2 = world.imu_accel_noise_m_s2
        self.yaw_drift_rad_s = world.imu_yaw_drift_rad_s
        self.gyro_bias_rad_s = np.array(world.imu_gyro_bias_rad_s or (0.0,) * 3, dtype=float)
        self.accel_bias_m_s2 = np.array(world.imu_accel_bias_m_s2 or (0.0,) * 3, dtype=float)
        self.noisy = (self.attitude_noise_rad > 0.0 or self.gyro_noise_rad_s > 0.0
                      or self.accel_noise_m_s2 > 0.0)
        # A stream of its own: the range finders' noise is drawn as it always was.
        self._rng = np.random.default_rng([world.noise_seed, 0x1A0])
        self.attitude = np.zeros(3)
        self.gyro = np.zeros(3)
        self.accel = np.zeros(3)

    def draw(self) -> None:
        """This period's noise (nothing is drawn for a noiseless IMU)."""
        if self.noisy:
            self.attitude = self._rng.normal(0.0, 1.0, 3) * self.attitude_noise_rad
            self.gyro = self._rng.normal(0.0, 1.0, 3) * self.gyro_noise_rad_s
            self.accel = self._rng.normal(0.0, 1.0, 3) * self.accel_noise_m_s2


class Imu:
    """The IMU of segment ``segment`` through one trial, fed the body's poses once a period
    (:meth:`start`, then :meth:`advance` after each period) and read by :meth:`read`."""

    def __init__(self, segment: int, period_s: float, gravity_m_s2: float,
                 world: WorldVariation) -> None:
        self.segment = segment
        self.period_s = period_s
        self.gravity_m_s2 = gravity_m_s2
        self.errors = ImuErrors(world)
        self.k = 0
        self._rotation = np.eye(3)
        self._position = np.zeros(3)
        self._velocity = np.zeros(3)
        self._acceleration = np.zeros(3)
        self._rate = np.zeros(3)

    def start(self, positions: np.ndarray, rotations: np.ndarray) -> None:
        """The trial's first state (the body at rest: no rate, no acceleration)."""
        self.k = 0
        self._rotation = np.array(rotations[self.segment], dtype=float)
        self._position = np.array(positions[self.segment], dtype=float)
        self._velocity = np.zeros(3)
        self._acceleration = np.zeros(3)
        self._rate = np.zeros(3)
        self.errors.draw()

    def advance(self, positions: np.ndarray, rotations: np.ndarray) -> None:
        """The state after one more control period."""
        rotation = np.array(rotations[self.segment], dtype=float)
        position = np.array(positions[self.segment], dtype=float)
        dt = self.period_s
        velocity = (position - self._position) / dt
        self._acceleration = (velocity - self._velocity) / dt
        self._rate = rotation_vector(self._rotation.T @ rotation) / dt
        self._rotation, self._position, self._velocity = rotation, position, velocity
        self.k += 1
        self.errors.draw()

    def read(self) -> ImuReading:
        """The reading of the current state, with the world's IMU errors."""
        errors = self.errors
        rotation = self._rotation
        if errors.yaw_drift_rad_s:
            rotation = yaw_matrix(errors.yaw_drift_rad_s * self.k * self.period_s) @ rotation
        if errors.attitude_noise_rad:
            rotation = rotation @ matrix_from_rotation_vector(errors.attitude)
        force = self._rotation.T @ (self._acceleration + np.array([0.0, 0.0, self.gravity_m_s2]))
        return ImuReading(
            orientation=quaternion_from_matrix(rotation),
            angular_velocity_rad_s=self._rate + errors.gyro_bias_rad_s + errors.gyro,
            linear_acceleration_m_s2=force + errors.accel_bias_m_s2 + errors.accel)
