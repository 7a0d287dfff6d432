"""The robot description: a URDF of the Snakebot made from :class:`RobotConfig` (SPEC 1, 9).

One source of numbers: the spheres' radius and mass, the spacing, the joints' stops, torque and
speed all come from the configuration the engines build from. The chain is the one the PyBullet
engine builds. ``segment_00`` (the head) is the base link, its frame at the sphere's centre;
each universal joint i is two revolute joints through a light cardan link ``cardan_ii``: first
``joint_ii_horizontal`` (axis X at rest, bends in the vertical plane), then
``joint_ii_vertical`` (axis Z of the frame the first has turned, bends in the horizontal plane).
Both axes pass through the joint point halfway between the two sphere centres, so the frame of
``segment_ii`` (i >= 1) sits at that point, with its sphere half a spacing further down the
chain along its -Y axis. At rest every frame is aligned with the world's: body along Y, head at
+Y, X across the body, Z up. With an LRF orientation, a fixed frame ``lrf_ii`` per segment marks
its range finder (SPEC 2): on the sphere's surface, x along the ray (REP 103), y along the body.
Pure Python: the node layer publishes the text, ``analyze --urdf`` writes it to a file, and
:func:`segment_rotations` and :func:`link_origins` place the links from a recorded trace (the
bags' ``/tf``).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from snakebot_ros.config import RobotConfig
from snakebot_ros.genome import ORIENTATION_LIMITS_DEG

ROBOT_NAME = 'snakebot'
ROBOT_DESCRIPTION_TOPIC = '/robot_description'
"""std_msgs/String holding the URDF, latched (transient local), published by ``sim_node``."""
CARDAN_MASS_KG = 1e-3
"""Mass of the link between a joint's two actuators: the PyBullet engine's, positive so that
a simulator loading this file keeps the link, 1 % of a segment so that the spheres' dynamics
dominate."""
CARDAN_INERTIA_KG_M2 = 1e-7
"""Principal moments of inertia of a cardan link (the PyBullet engine's). kg·m²."""
HEAD_RGBA = (0.85, 0.35, 0.1, 1.0)
SEGMENT_RGBA = (0.2, 0.45, 0.75, 1.0)


def segment_link(index: int) -> str:
    """Name of segment ``index``'s sphere link (0, the head, to n - 1): ``segment_07``."""
    return f'segment_{index:02d}'


def cardan_link(joint: int) -> str:
    """Name of the cardan link of joint ``joint`` (1 to n - 1): ``cardan_07``."""
    return f'cardan_{joint:02d}'


def lrf_frame(index: int) -> str:
    """Name of the range finder's frame on segment ``index``: ``lrf_07``."""
    return f'lrf_{index:02d}'


def joint_names(robot: RobotConfig = RobotConfig()) -> tuple[str, ...]:
    """The revolute joints in the topics' order (SPEC 7): the horizontal actuators of joints
    1 to n - 1, then their vertical actuators."""
    joints = range(1, robot.n_joints + 1)
    return (tuple(f'joint_{i:02d}_horizontal' for i in joints)
            + tuple(f'joint_{i:02d}_vertical' for i in joints))


def sphere_offset_m(index: int, robot: RobotConfig = RobotConfig()) -> tuple[float, float, float]:
    """Where segment ``index``'s sphere centre lies in its link frame: the origin for the head,
    half a spacing down the chain (-Y) for the others, whose frames sit at their joint points.
    Metres."""
    return (0.0, 0.0 if index == 0 else -robot.spacing_m / 2, 0.0)


def lrf_pose(index: int, orientation_deg: float,
             robot: RobotConfig = RobotConfig()) -> tuple[tuple[float, float, float],
                                                          tuple[float, float, float]]:
    """``(xyz, rpy)`` of segment ``index``'s range finder in its link frame, as URDF takes them.

    The sensor sits where the ray of ``sensing.lrf.sensor_rays`` leaves the sphere: on the circle
    the plane of the two joint axes (the segment's X and Z) cuts from its surface, at
    ``orientation_deg`` from X towards Z. Its x axis points along the ray, radially outward; its
    y axis is the segment's longitudinal axis, so the frame is the segment's turned by
    ``-orientation`` about Y. Metres and radians.
    """
    angle = math.radians(orientation_deg)
    cx, cy, cz = sphere_offset_m(index, robot)
    xyz = (cx + robot.radius_m * math.cos(angle), cy, cz + robot.radius_m * math.sin(angle))
    return xyz, (0.0, -angle, 0.0)


def _number(value: float) -> str:
    text = f'{value:.12g}'
    return '0' if text == '-0' else text


def _vector(values: tuple[float, ...]) -> str:
    return ' '.join(_number(v) for v in values)


def _origin(parent: ET.Element, xyz: tuple[float, float, float],
            rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, 'origin', xyz=_vector(xyz), rpy=_vector(rpy))


def _inertial(link: ET.Element, mass_kg: float, moment_kg_m2: float,
              centre: tuple[float, float, float]) -> None:
    inertial = ET.SubElement(link, 'inertial')
    _origin(inertial, centre)
    ET.SubElement(inertial, 'mass', value=_number(mass_kg))
    moment = _number(moment_kg_m2)
    ET.SubElement(inertial, 'inertia', ixx=moment, ixy='0', ixz='0', iyy=moment, iyz='0',
                  izz=moment)


def _sphere_link(root: ET.Element, index: int, robot: RobotConfig) -> None:
    link = ET.SubElement(root, 'link', name=segment_link(index))
    centre = sphere_offset_m(index, robot)
    # A solid sphere, as PyBullet derives it from the collision shape: 2/5 m r².
    _inertial(link, robot.mass_kg, 0.4 * robot.mass_kg * robot.radius_m ** 2, centre)
    for kind in ('visual', 'collision'):
        element = ET.SubElement(link, kind)
        _origin(element, centre)
        geometry = ET.SubElement(element, 'geometry')
        ET.SubElement(geometry, 'sphere', radius=_number(robot.radius_m))
        if kind == 'visual':
            ET.SubElement(element, 'material', name='head' if index == 0 else 'segment')


def _revolute(root: ET.Element, name: str, parent: str, child: str,
              xyz: tuple[float, float, float], axis: tuple[float, float, float],
              robot: RobotConfig) -> None:
    joint = ET.SubElement(root, 'joint', name=name, type='revolute')
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    _origin(joint, xyz)
    ET.SubElement(joint, 'axis', xyz=_vector(axis))
    ET.SubElement(joint, 'limit', lower=_number(-robot.joint_limit_rad),
                  upper=_number(robot.joint_limit_rad), effort=_number(robot.max_torque_nm),
                  velocity=_number(robot.max_speed_rad_s))


def robot_urdf(robot: RobotConfig = RobotConfig(),
               lrf_orientation_deg: float | None = None) -> str:
    """The URDF of ``robot`` as text: 15 sphere links, 14 cardan links and 28 revolute joints
    named and listed as on the topics, with the configuration's stops (±55°), torque and speed
    as limits; and, when ``lrf_orientation_deg`` is given (a genome's ``lrf.orientation_deg``),
    one fixed frame ``lrf_ii`` per segment at its range finder. A ``ValueError`` names an
    orientation outside [-180, 180] degrees."""
    if lrf_orientation_deg is not None:
        low, high = ORIENTATION_LIMITS_DEG
        if not low <= lrf_orientation_deg <= high:  # NaN fails too
            raise ValueError(f'lrf_orientation_deg: expected [{low:g}, {high:g}], got '
                             f'{lrf_orientation_deg}')
    root = ET.Element('robot', name=ROBOT_NAME)
    root.append(ET.Comment(' Generated by snakebot_ros.description from RobotConfig: lengths in '
                           'metres, masses in kilograms, angles in radians. '))
    for name, rgba in (('head', HEAD_RGBA), ('segment', SEGMENT_RGBA)):
        material = ET.SubElement(root, 'material', name=name)
        ET.SubElement(material, 'color', rgba=_vector(rgba))
    _sphere_link(root, 0, robot)
    for i in range(1, robot.n_segments):
        cardan = ET.SubElement(root, 'link', name=cardan_link(i))
        _inertial(cardan, CARDAN_MASS_KG, CARDAN_INERTIA_KG_M2, (0.0, 0.0, 0.0))
        _sphere_link(root, i, robot)
    # Joints in the topics' order, which is the order tools list a URDF's joints in.
    names, nj = joint_names(robot), robot.n_joints
    for i in range(1, robot.n_segments):
        # The joint point: half a spacing past the head's centre, or a full spacing past the
        # previous joint point, where the parent's frame sits.
        step = robot.spacing_m / 2 if i == 1 else robot.spacing_m
        _revolute(root, names[i - 1], segment_link(i - 1), cardan_link(i), (0.0, -step, 0.0),
                  (1.0, 0.0, 0.0), robot)
    for i in range(1, robot.n_segments):
        _revolute(root, names[nj + i - 1], cardan_link(i), segment_link(i), (0.0, 0.0, 0.0),
                  (0.0, 0.0, 1.0), robot)
    if lrf_orientation_deg is not None:
        for i in range(robot.n_segments):
            ET.SubElement(root, 'link', name=lrf_frame(i))
            joint = ET.SubElement(root, 'joint', name=f'{lrf_frame(i)}_mount', type='fixed')
            ET.SubElement(joint, 'parent', link=segment_link(i))
            ET.SubElement(joint, 'child', link=lrf_frame(i))
            _origin(joint, *lrf_pose(i, lrf_orientation_deg, robot))
    ET.indent(root, space='  ')
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding='unicode') + '\n'


# -- the chain's pose from a trace ----------------------------------------------------------------
def _relative_rotations(joint_angles: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(n, 3, 3): each segment's frame in the head's, by the URDF's joints: segment i is
    segment i - 1 turned by ``Rx(horizontal_i)`` then ``Rz(vertical_i)``."""
    nj = robot.n_joints
    angles = np.asarray(joint_angles, dtype=float)
    ch, sh = np.cos(angles[:nj]), np.sin(angles[:nj])
    cv, sv = np.cos(angles[nj:2 * nj]), np.sin(angles[nj:2 * nj])
    relative = np.empty((robot.n_segments, 3, 3))
    relative[0] = np.eye(3)
    for i in range(1, robot.n_segments):
        c, s, cz, sz = ch[i - 1], sh[i - 1], cv[i - 1], sv[i - 1]
        turn = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]) @ np.array(
            [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
        relative[i] = relative[i - 1] @ turn
    return relative


def segment_rotations(positions: np.ndarray, joint_angles: np.ndarray,
                      robot: RobotConfig = RobotConfig()) -> np.ndarray:
    """The segments' frames (n, 3, 3; columns X, Y, Z as ``BodyState.rotations``) from what a
    trace records, the sphere centres (n, 3, metres) and the 28 joint angles (radians).

    The joint angles give every frame relative to the head's; the head's own rotation is the
    one that best turns the chain's sphere-to-sphere steps, so computed, onto the recorded ones
    (Kabsch's least squares; exact for a rigid chain). A straight chain leaves the roll about
    its axis open: a vanishing weight on "Z up" settles it there, as the robot starts.
    """
    relative = _relative_rotations(joint_angles, robot)
    centres = np.asarray(positions, dtype=float)
    down = np.array([0.0, -robot.spacing_m / 2, 0.0])
    # Centre i - centre i-1 = R0 (Q[i-1] + Q[i]) down, for sphere centres half a spacing
    # either side of each joint point.
    model = (relative[:-1] + relative[1:]) @ down
    seen = np.diff(centres, axis=0)
    up = np.array([[0.0, 0.0, 1e-4 * robot.spacing_m]])
    h = np.vstack([model, up]).T @ np.vstack([seen, up])
    u, _, vt = np.linalg.svd(h)
    flip = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(vt.T @ u.T))) or 1.0])
    head = vt.T @ flip @ u.T
    return np.asarray(head @ relative)


def link_origins(positions: np.ndarray, rotations: np.ndarray,
                 robot: RobotConfig = RobotConfig()) -> np.ndarray:
    """(n, 3): where each ``segment_ii`` link frame of the URDF lies in the world, for sphere
    centres ``positions`` and frames ``rotations``: the head's centre, and the joint point half
    a spacing up the chain from each other sphere. Metres."""
    offsets = np.array([sphere_offset_m(i, robot) for i in range(robot.n_segments)])
    return np.asarray(positions, dtype=float) - np.einsum('nij,nj->ni', rotations, offsets)
