"""The 3-D view of a trial: what RViz's markers, the Foxglove scene and a bag's ``/tf`` draw.

One instant of a trial (:class:`View`) is the spheres' centres and frames, every range finder's
ray with its hit point and whether the sensor fired, and the centre-of-mass path so far.
:func:`markers` and :func:`wall_markers` turn it and the scene's walls into neutral marker
descriptions (:class:`Marker`), which the node layer makes ``visualization_msgs/MarkerArray``
messages of, the bag writer the same type of its typestore, and :mod:`snakebot_ros.foxglove_view`
a ``foxglove.SceneUpdate``; :func:`segment_transforms` gives the link frames of the robot
description in the ``world`` frame, the ``/tf`` of a bag and the Foxglove transforms.

Pure numpy; everything is in the ``world`` frame (the engines' coordinates), in metres.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from snakebot_ros.config import RobotConfig
from snakebot_ros.description import link_origins, segment_link, segment_rotations
from snakebot_ros.scene import Scene
from snakebot_ros.sensing.lrf import LrfMounting, SampleAndHold, sensor_rays

if TYPE_CHECKING:
    from snakebot_ros.sim.trial import Trace

WORLD_FRAME = 'world'
"""The fixed frame of every view: the engines' world (X along the corridor, Z up)."""
HEAD_RGBA = (0.85, 0.35, 0.1, 1.0)
SEGMENT_RGBA = (0.2, 0.45, 0.75, 1.0)
FIRED_RGBA = (1.0, 0.1, 0.1, 1.0)
"""A ray or hit point of a sensor that fired in this period."""
HIT_RGBA = (1.0, 0.8, 0.1, 0.9)
"""A ray that sees something, its sensor not firing."""
MISS_RGBA = (0.6, 0.6, 0.6, 0.35)
"""A ray that sees nothing within the range."""
WALL_RGBA = (0.55, 0.55, 0.5, 0.6)
PATH_RGBA = (0.1, 0.7, 0.3, 1.0)
RAY_WIDTH_M = 0.003
HIT_DIAMETER_M = 0.012
PATH_WIDTH_M = 0.006
MAX_PATH_POINTS = 200
"""The centre-of-mass path is drawn through at most this many points: past them, every other
one is dropped (:func:`thinned`), so a long trial's path costs its views no more."""

SPHERE_LIST, LINE_LIST, LINE_STRIP, CUBE = 7, 5, 4, 1
"""``visualization_msgs/Marker`` types used here (the message's own constants)."""
ADD, DELETE = 0, 2
"""``visualization_msgs/Marker`` actions."""


@dataclass(frozen=True)
class View:
    """One instant of a trial as the 3-D views draw it."""

    time_ns: int
    """Trial time. Integer nanoseconds."""
    positions: np.ndarray
    """(n, 3) sphere centres. Metres."""
    rotations: np.ndarray
    """(n, 3, 3) segment frames (columns: horizontal-actuator, longitudinal, vertical axes)."""
    ray_starts: np.ndarray
    """(n, 3) where each sensor's ray leaves its sphere. Metres."""
    ray_ends: np.ndarray
    """(n, 3) the hit point, or the end of the range where nothing is seen. Metres."""
    hit: np.ndarray
    """(n,) bool: the ray sees something within the range."""
    fired: np.ndarray
    """(n,) bool: the sensor fired in this period (the genome's threshold)."""
    path: np.ndarray
    """(m, 3) the centre of mass at the views so far, oldest first (thinned past
    :data:`MAX_PATH_POINTS`). Metres."""


@dataclass(frozen=True)
class Marker:
    """One marker of a view, in the terms of ``visualization_msgs/Marker``: a list of points
    (spheres, line segments or a strip) with a colour per point, or one box."""

    ns: str
    id: int
    type: int
    """:data:`SPHERE_LIST`, :data:`LINE_LIST`, :data:`LINE_STRIP` or :data:`CUBE`."""
    scale: tuple[float, float, float]
    """Sphere diameters, line width (x), or the box's size. Metres."""
    points: np.ndarray
    """(m, 3) points; empty for a box. Metres."""
    colors: np.ndarray
    """(m, 4) RGBA per point, or (1, 4): one colour for all (and a box's)."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """A box's centre. Metres."""

    @property
    def empty(self) -> bool:
        """Nothing to draw (no points; a strip needs two): viewers are told to delete it."""
        return self.type != CUBE and len(self.points) < (2 if self.type == LINE_STRIP else 1)


def view_of(time_ns: int, positions: np.ndarray, rotations: np.ndarray, raw_m: np.ndarray,
            mounting: LrfMounting, fired: np.ndarray, path: np.ndarray) -> View:
    """The view of a state: its rays from the frames and the sensors' mounting, ending at the
    raw readings (metres from the sphere's surface, ``inf`` or NaN for nothing)."""
    starts, _, directions = sensor_rays(positions, rotations, mounting)
    raw = np.asarray(raw_m, dtype=float)
    hit = np.isfinite(raw) & (raw <= mounting.range_m)
    reach = mounting.radius_m + np.where(hit, raw, mounting.range_m)
    ends = positions + reach[:, None] * directions
    return View(time_ns=int(time_ns), positions=np.asarray(positions, dtype=float),
                rotations=np.asarray(rotations, dtype=float), ray_starts=starts, ray_ends=ends,
                hit=hit, fired=np.asarray(fired, dtype=bool), path=np.asarray(path, float))


RAY_KINDS = ('fired', 'seen', 'none')
"""The rays' markers, ids 0, 1, 2 of ``rays``: the sensor fired in the period, sees something
without firing, or neither; ``hits`` 0 and 1 are the hit points of the first two."""
RAY_RGBA = {'fired': FIRED_RGBA, 'seen': HIT_RGBA, 'none': MISS_RGBA}


def ray_kinds(view: View) -> dict[str, np.ndarray]:
    """Each ray's kind (:data:`RAY_KINDS`) as a mask over the segments."""
    return {'fired': view.fired, 'seen': view.hit & ~view.fired,
            'none': ~view.hit & ~view.fired}


def wall_markers(scene: Scene) -> list[Marker]:
    """One box per wall of ``scene``."""
    return [Marker('walls', i, CUBE, (2.0 * hx, 2.0 * hy, 2.0 * hz), np.zeros((0, 3)),
                   np.array([WALL_RGBA]), position=box.centre_m)
            for i, box in enumerate(scene.boxes) for hx, hy, hz in [box.half_extents_m]]


def markers(view: View, robot: RobotConfig = RobotConfig(), *,
            path: bool = True) -> list[Marker]:
    """The markers of ``view``: the segments as spheres (``segments`` 0, the head ``segments``
    1, orange), the rays and their hit points by kind (:func:`ray_kinds`), and the
    centre-of-mass path (unless not ``path``: a viewer keeps the one it has); the walls, which
    never move, are :func:`wall_markers`. One colour a marker, so that a view is few objects
    to make and send. A marker of no points stays in the list, empty: the drawing of the
    previous view is replaced by nothing."""
    diameter = 2.0 * robot.radius_m
    sphere = (diameter, diameter, diameter)
    drawn = [Marker('segments', 0, SPHERE_LIST, sphere, view.positions[1:],
                    np.array([SEGMENT_RGBA])),
             Marker('segments', 1, SPHERE_LIST, sphere, view.positions[:1],
                    np.array([HEAD_RGBA]))]
    for i, (kind, mask) in enumerate(ray_kinds(view).items()):
        rays = np.empty((2 * int(mask.sum()), 3))
        rays[0::2], rays[1::2] = view.ray_starts[mask], view.ray_ends[mask]
        color = np.array([RAY_RGBA[kind]])
        drawn.append(Marker('rays', i, LINE_LIST, (RAY_WIDTH_M, 0.0, 0.0), rays, color))
        if kind != 'none':
            drawn.append(Marker('hits', i, SPHERE_LIST, (HIT_DIAMETER_M,) * 3,
                                view.ray_ends[mask & view.hit], color))
    if path:
        drawn.append(Marker('path', 0, LINE_STRIP, (PATH_WIDTH_M, 0.0, 0.0), view.path,
                            np.array([PATH_RGBA])))
    return drawn


def quaternions(rotations: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions ``x, y, z, w`` of rotation matrices (n, 3, 3), ``w >= 0``."""
    r = np.asarray(rotations, dtype=float)
    trace = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    # Each component from the diagonal, its sign from the off-diagonal differences.
    w = np.sqrt(np.maximum(0.0, 1.0 + trace)) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - r[:, 0, 0] + r[:, 1, 1] - r[:, 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - r[:, 0, 0] - r[:, 1, 1] + r[:, 2, 2])) / 2
    x = np.copysign(x, r[:, 2, 1] - r[:, 1, 2])
    y = np.copysign(y, r[:, 0, 2] - r[:, 2, 0])
    z = np.copysign(z, r[:, 1, 0] - r[:, 0, 1])
    q = np.stack([x, y, z, w], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@dataclass(frozen=True)
class Transforms:
    """Where the robot description's segment links are: one transform per segment from
    :data:`WORLD_FRAME` to ``segment_ii``."""

    child_frames: tuple[str, ...]
    translations: np.ndarray
    """(n, 3) the link frames' origins (the head's centre, the other segments' joint points).
    Metres."""
    rotations: np.ndarray
    """(n, 4) quaternions ``x, y, z, w``."""


def segment_transforms(positions: np.ndarray, rotations: np.ndarray,
                       robot: RobotConfig = RobotConfig()) -> Transforms:
    """The transforms that put the URDF's segment links (``snakebot_ros.description``) where
    spheres at ``positions`` with frames ``rotations`` are, so that a viewer draws the
    description as the moving robot."""
    return Transforms(tuple(segment_link(i) for i in range(len(positions))),
                      link_origins(positions, rotations, robot), quaternions(rotations))


class ViewTracker:
    """What a live view adds to a world's states: which sensors fire (the controller's rule,
    by the genome's threshold, from the same joint angles; all of them every period for a
    controller that reads ``every_period``) and the centre-of-mass path.

    :meth:`update` takes every period's state, since firing is a crossing from one period to
    the next; :meth:`view` makes the view of the latest one and extends the path.
    """

    def __init__(self, robot: RobotConfig, mounting: LrfMounting, threshold_rad: float, *,
                 every_period: bool = False) -> None:
        self.robot = robot
        self.mounting = mounting
        self.every_period = every_period
        self._sampler = SampleAndHold(robot.n_segments, threshold_rad)
        self.fired = np.zeros(robot.n_segments, dtype=bool)
        self._path: list[np.ndarray] = []

    def reset(self) -> None:
        """A new trial: no angle history, no path."""
        self._sampler.reset()
        self.fired = np.zeros(self.robot.n_segments, dtype=bool)
        self._path.clear()

    def update(self, joint_angles: np.ndarray) -> None:
        """Take one period's 28 joint angles (radians)."""
        if self.every_period:
            self.fired = np.ones(self.robot.n_segments, dtype=bool)
            return
        self.fired = self._sampler.fire(np.asarray(joint_angles)[:self.robot.n_joints])

    def view(self, time_ns: int, positions: np.ndarray, rotations: np.ndarray,
             raw_m: np.ndarray) -> View:
        """The view of the latest state (its raw readings in metres)."""
        self._path.append(np.asarray(positions, dtype=float).mean(axis=0))
        if len(self._path) > MAX_PATH_POINTS:
            self._path = self._path[len(self._path) % 2::2]  # the newest point stays
        return view_of(time_ns, positions, rotations, raw_m, self.mounting, self.fired,
                       np.array(self._path))


def thinned(path: np.ndarray) -> np.ndarray:
    """``path`` with every other point dropped, from the oldest, until at most
    :data:`MAX_PATH_POINTS` are left; the newest point always stays."""
    while len(path) > MAX_PATH_POINTS:
        path = path[len(path) % 2::2]
    return path


def trace_views(trace: Trace, mounting: LrfMounting, robot: RobotConfig = RobotConfig(), *,
                every: int = 1) -> Iterator[View]:
    """The views of a recorded trial, of every ``every``-th period from the first: the frames
    recovered from the recorded centres and joint angles
    (:func:`snakebot_ros.description.segment_rotations`), the rays ending at the recorded raw
    readings, the recorded firings, and the path through the centres of mass of the views."""
    for k in range(0, len(trace.time_s), every):
        positions = trace.positions[k]
        rotations = segment_rotations(positions, trace.joint_angles[k], robot)
        yield view_of(round(float(trace.time_s[k]) * 1e9), positions, rotations,
                      trace.raw_lrf[k], mounting, trace.fired[k],
                      thinned(trace.com[:k + 1:every]))
