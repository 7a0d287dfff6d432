"""Conversions between the nodes' numpy values and ROS messages, and the topics' QoS.

QoS: every topic is reliable with a short keep-last queue. Lockstep loses a whole period's
exchange if one message drops, and a reliable publisher still serves best-effort subscribers
(``ros2 topic echo``, a recorder using sensor-data QoS). The controller's sensor subscriptions can
be made best effort (parameter ``sensor_qos``) for a robot driver that publishes best effort,
which a reliable subscription would not match.
"""
from __future__ import annotations

from array import array

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, LaserScan
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from snakebot_ros.config import RobotConfig
from snakebot_ros.physics.engine import BodyState
from snakebot_ros.sensing.imu import ImuReading
from snakebot_ros.topics import (JOINT_NAMES, LRF_FRAME, N_COMMANDS, ros_quaternion, stamp_ns,
                                 stamp_parts)
from snakebot_ros import views

TOPIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""Joint states, readings and commands."""
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""/clock: only the newest time matters (rclpy's time source reads it best effort, depth 1)."""
SENSOR_QOS_CHOICES = ('reliable', 'best_effort')


def sensor_qos(reliability: str) -> QoSProfile:
    """The controller's subscription QoS for joint states and readings."""
    if reliability not in SENSOR_QOS_CHOICES:
        raise ValueError(f'sensor_qos: expected one of {", ".join(SENSOR_QOS_CHOICES)}, '
                         f'got {reliability!r}')
    policy = (ReliabilityPolicy.RELIABLE if reliability == 'reliable'
              else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=policy,
                      durability=DurabilityPolicy.VOLATILE)


def time_msg(time_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` of integer nanoseconds."""
    sec, nanosec = stamp_parts(time_ns)
    return Time(sec=sec, nanosec=nanosec)


def time_of(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp_ns(stamp.sec, stamp.nanosec)


def clock_msg(time_ns: int) -> Clock:
    """The /clock message of a sim time."""
    return Clock(clock=time_msg(time_ns))


def joint_state_msg(state: BodyState, time_ns: int) -> JointState:
    """The 28 actual angles and speeds of ``state``, in the order of :data:`JOINT_NAMES`."""
    msg = JointState()
    msg.header.stamp = time_msg(time_ns)
    msg.name = list(JOINT_NAMES)
    # array.array takes the message's fast path: no per-element range check in Python.
    msg.position = array('d', state.joint_angles.tobytes())
    msg.velocity = array('d', state.joint_velocities.tobytes())
    return msg


def laser_scan_msg(raw_m: np.ndarray, time_ns: int, *, range_m: float,
                   period_s: float) -> LaserScan:
    """The 15 raw readings as a LaserScan: metres, ``+inf`` for nothing (REP 117).

    The ranges come from one sensor per segment, not a sweep, so the angles are all 0.
    ``ranges`` is float32 on the wire: a reading keeps about 7 significant digits.
    """
    msg = LaserScan()
    msg.header.stamp = time_msg(time_ns)
    msg.header.frame_id = LRF_FRAME
    msg.scan_time = float(period_s)
    msg.range_min = 0.0
    msg.range_max = float(range_m)
    msg.ranges = array('f', np.asarray(raw_m, dtype=np.float32).tobytes())
    return msg


def imu_msg(reading: ImuReading, time_ns: int, *, frame_id: str) -> Imu:
    """One IMU reading as ``sensor_msgs/Imu`` in the segment's frame ``frame_id``: the
    orientation in ROS's (x, y, z, w) order, rad/s and m/s²; the covariances 0 (unknown)."""
    msg = Imu()
    msg.header.stamp = time_msg(time_ns)
    msg.header.frame_id = frame_id
    o = msg.orientation
    o.x, o.y, o.z, o.w = ros_quaternion(reading.orientation)
    v = msg.angular_velocity
    v.x, v.y, v.z = (float(c) for c in reading.angular_velocity_rad_s)
    a = msg.linear_acceleration
    a.x, a.y, a.z = (float(c) for c in reading.linear_acceleration_m_s2)
    return msg


def command_msg(command: np.ndarray) -> Float64MultiArray:
    """28 joint commands in radians, as a forward command controller takes them."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='joint', size=N_COMMANDS, stride=N_COMMANDS)]
    msg.data = array('d', np.asarray(command, dtype=np.float64).tobytes())
    return msg



def _marker(spec: views.Marker, stamp: Time, msg: Marker | None = None) -> Marker:
    """``spec`` as a Marker: ``msg`` (the same marker's message of an earlier view) updated,
    or a new one; a Marker's construction costs more than filling it."""
    if msg is None:
        msg = Marker()
        msg.header.frame_id = views.WORLD_FRAME
        msg.ns, msg.id, msg.type = spec.ns, spec.id, spec.type
        msg.pose.orientation.w = 1.0
        msg.scale.x, msg.scale.y, msg.scale.z = (float(v) for v in spec.scale)
        if spec.type == views.CUBE:
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
                float(v) for v in spec.position)
    msg.header.stamp = stamp
    if spec.empty:
        msg.action = Marker.DELETE
        msg.points, msg.colors = [], []
        return msg
    msg.action = Marker.ADD
    r, g, b, a = spec.colors[0].tolist()
    msg.color = ColorRGBA(r=r, g=g, b=b, a=a)
    if spec.type != views.CUBE:
        msg.points = [Point(x=x, y=y, z=z) for x, y, z in spec.points.tolist()]
        msg.colors = ([ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in spec.colors.tolist()]
                      if len(spec.colors) > 1 else [])
    return msg


class MarkerArrays:
    """The ``/snakebot/markers`` messages of a scene's views (``visualization_msgs``, the
    ``world`` frame, stamped with the trial's time). Each marker's message is made once and
    updated view by view; one with nothing to draw is a DELETE of its previous drawing."""

    def __init__(self, walls: list[views.Marker]) -> None:
        self._walls = [_marker(spec, Time()) for spec in walls]
        self._drawn: dict[tuple[str, int], Marker] = {}

    def message(self, view: views.View, robot: RobotConfig, *, walls: bool,
                path: bool = True) -> MarkerArray:
        """The markers of ``view`` (the path's if ``path``), and the walls' if ``walls``."""
        stamp = time_msg(view.time_ns)
        drawn = []
        for spec in views.markers(view, robot, path=path):
            key = (spec.ns, spec.id)
            self._drawn[key] = msg = _marker(spec, stamp, self._drawn.get(key))
            drawn.append(msg)
        if walls:
            for wall in self._walls:
                wall.header.stamp = stamp
            drawn += self._walls
        return MarkerArray(markers=drawn)
