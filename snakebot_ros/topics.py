"""The ROS topic contract of SPEC section 7, and the checks a message must pass to be used.

Topic and service names, message types, the 28 joint names in their order, the LaserScan's
frame and the stamp arithmetic. It sits below the node layer and imports no rclpy: the bag
writer and reader, the analysis and the nodes all name the same topics and joints from here, and
the checks are pure functions of a message's fields, testable without a ROS graph.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from snakebot_ros.config import N_JOINTS, N_SEGMENTS
from snakebot_ros.sensing.imu import ImuReading

NAMESPACE = '/snakebot'
JOINT_STATES_TOPIC = f'{NAMESPACE}/joint_states'
"""sensor_msgs/JointState, 28 actual angles and speeds: sim (or robot) to controller."""
LRF_TOPIC = f'{NAMESPACE}/lrf'
"""sensor_msgs/LaserScan, ``ranges`` = 15 raw readings head to tail, metres, ``+inf`` for none."""
COMMANDS_TOPIC = f'{NAMESPACE}/joint_commands'
"""std_msgs/Float64MultiArray, 28 desired angles in radians: controller to sim (or robot)."""
IMU_TOPIC = f'{NAMESPACE}/imu'
"""sensor_msgs/Imu of one named segment (the middle one, ``segment_07``), each period: its
orientation in the world, angular velocity and linear acceleration in its own frame (SPEC 10):
sim (or robot) to controller."""
CLOCK_TOPIC = '/clock'
"""rosgraph_msgs/Clock, published by the sim: the trial's time."""
RESET_SERVICE = f'{NAMESPACE}/reset'
"""std_srvs/Trigger: the sim rebuilds the world and starts a new trial at time 0."""
MARKERS_TOPIC = f'{NAMESPACE}/markers'
"""visualization_msgs/MarkerArray in the ``world`` frame: the segments, the LRF rays with their
hit points and firings, the walls and the centre-of-mass path (``sim_node``, bags)."""
TF_TOPIC = '/tf'
"""tf2_msgs/TFMessage: one transform per segment, ``world`` to the robot description's
``segment_ii`` links (bags; Foxglove's stream)."""

FOXGLOVE_SCENE_TOPIC = f'{NAMESPACE}/scene'
"""Foxglove's stream (``--foxglove``): ``foxglove.SceneUpdate``, the markers' scene."""
FOXGLOVE_PORT = 8765
"""The Foxglove WebSocket protocol's usual port, ``--foxglove``'s default."""

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
LASER_SCAN_TYPE = 'sensor_msgs/msg/LaserScan'
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'
IMU_TYPE = 'sensor_msgs/msg/Imu'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
MARKERS_TYPE = 'visualization_msgs/msg/MarkerArray'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
DESCRIPTION_TYPE = 'std_msgs/msg/String'

LRF_FRAME = 'snakebot_lrf'
"""``frame_id`` of the LaserScan. Its 15 ranges come from 15 sensors on 15 segments, not from one
sweeping beam, so the scan's angle fields are 0 and carry no geometry."""

def ros_quaternion(wxyz: Sequence[float] | np.ndarray) -> tuple[float, float, float, float]:
    """A quaternion as ROS messages order it, (x, y, z, w), from the package's (w, x, y, z)."""
    w, x, y, z = (float(v) for v in wxyz)
    return x, y, z, w


JOINT_NAMES: tuple[str, ...] = (
    tuple(f'joint_{i:02d}_horizontal' for i in range(1, N_JOINTS + 1))
    + tuple(f'joint_{i:02d}_vertical' for i in range(1, N_JOINTS + 1)))
"""The 28 actuators, horizontal ones of joints 1..14 then vertical ones: the order of every
joint array on the topics and in the physics engine."""
N_COMMANDS = len(JOINT_NAMES)
N_READINGS = N_SEGMENTS


class MessageError(ValueError):
    """A message that cannot be used; the text says what is wrong, for a warning."""


def _label(index: int, n: int) -> str:
    return JOINT_NAMES[index] if n == N_COMMANDS else f'element {index}'


def _first_non_finite(values: np.ndarray) -> int | None:
    # One reduction for the usual all-finite message; the index only for a bad one.
    if np.isfinite(values).all():
        return None
    return int(np.flatnonzero(~np.isfinite(values))[0])


def check_command(data: Sequence[float], n: int = N_COMMANDS) -> np.ndarray:
    """The ``n`` targets of a command message as a new float64 array, or a ``MessageError``.

    A command of the wrong length or holding NaN or an infinity is refused whole: applying part
    of it, or guessing a value, would move a real robot somewhere nobody asked for.
    """
    values = np.array(data, dtype=np.float64).reshape(-1)
    if values.shape != (n,):
        raise MessageError(f'expected {n} joint commands, got {values.size}')
    bad = _first_non_finite(values)
    if bad is not None:
        raise MessageError(f'non-finite command {values[bad]} for {_label(bad, n)}')
    return values


def joint_positions(names: Sequence[str], positions: Sequence[float],
                    expected: Sequence[str] = JOINT_NAMES) -> np.ndarray:
    """The joint angles of a JointState in ``expected`` order, or a ``MessageError``.

    Names, when given, decide the order, so a robot driver may list its joints in any order (and
    list more joints than these); without names the positions must come in ``expected`` order.
    Every expected joint needs a finite angle: sample-and-hold on a NaN would never fire again.
    """
    values = np.array(positions, dtype=np.float64).reshape(-1)
    if len(names):
        if len(names) != values.size:
            raise MessageError(f'{len(names)} joint names but {values.size} positions')
        if list(names) != list(expected):  # the sim's own order needs no reordering
            index = {name: i for i, name in enumerate(names)}
            missing = [name for name in expected if name not in index]
            if missing:
                raise MessageError(f'{len(missing)} joints missing, first {missing[0]!r}')
            values = values[[index[name] for name in expected]]
    elif values.size != len(expected):
        raise MessageError(f'expected {len(expected)} joint positions, got {values.size}')
    bad = _first_non_finite(values)
    if bad is not None:
        raise MessageError(f'non-finite position {values[bad]} of {expected[bad]}')
    return values


def check_ranges(ranges: Sequence[float], n: int = N_READINGS) -> np.ndarray:
    """The raw readings of a LaserScan as a new float64 array (metres), or a ``MessageError``.

    Only the count is checked: REP 117 lets a reading be ``+inf`` (nothing seen), ``-inf`` (too
    close) or NaN (no valid measurement), and the range gate turns all of those into nothing.
    """
    values = np.array(ranges, dtype=np.float64).reshape(-1)
    if values.shape != (n,):
        raise MessageError(f'expected {n} LRF readings (one per segment), got {values.size}')
    return values


def imu_reading(orientation_xyzw: Sequence[float], angular_velocity_rad_s: Sequence[float],
                linear_acceleration_m_s2: Sequence[float]) -> ImuReading:
    """An Imu message's three quantities as the reading a controller takes, the orientation
    back in the package's (w, x, y, z) order (the estimator normalises it), or a
    ``MessageError``: a zero quaternion, or a value that is not finite, would steer by
    nothing."""
    x, y, z, w = (float(v) for v in orientation_xyzw)
    orientation = np.array([w, x, y, z])
    rates = np.array(angular_velocity_rad_s, dtype=np.float64).reshape(3)
    accelerations = np.array(linear_acceleration_m_s2, dtype=np.float64).reshape(3)
    for name, values in (('orientation', orientation), ('angular velocity', rates),
                         ('linear acceleration', accelerations)):
        if not np.isfinite(values).all():
            raise MessageError(f'non-finite IMU {name} {values.tolist()}')
    if not float(np.linalg.norm(orientation)) > 1e-6:
        raise MessageError('IMU orientation is a zero quaternion: no rotation')
    return ImuReading(orientation=orientation, angular_velocity_rad_s=rates,
                      linear_acceleration_m_s2=accelerations)


def stamp_ns(sec: int, nanosec: int) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(sec) * 1_000_000_000 + int(nanosec)


def stamp_parts(time_ns: int) -> tuple[int, int]:
    """Integer nanoseconds as the ``(sec, nanosec)`` of a ``builtin_interfaces/Time``."""
    return divmod(int(time_ns), 1_000_000_000)


def period_index(time_ns: int, period_ns: int) -> int:
    """Control period k of a sim-time stamp: ``round(time / period)``, in integers.

    Integer arithmetic, so the controller recovers exactly the k the sim stamped, and calls the
    expressions with the same ``k * period_ns / 1e9`` as the offline trial.
    """
    return (2 * int(time_ns) + int(period_ns)) // (2 * int(period_ns))
