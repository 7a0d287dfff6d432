"""The 3-D view of a trial streamed to Foxglove, without ROS: ``sim_node --foxglove`` (live)
and ``evaluate --foxglove`` (the finished trial, played in real time: :func:`stream_trial`).

A Foxglove WebSocket server (``foxglove-sdk``) on ``127.0.0.1:PORT`` offers two channels with
Foxglove's own schemas: :data:`SCENE_TOPIC` (``foxglove.SceneUpdate``: the same segments, rays,
hit points, walls and path as the ROS markers, :func:`snakebot_ros.views.markers`) and
:data:`TF_TOPIC` (``foxglove.FrameTransforms``: ``world`` to every ``segment_ii``). Foxglove
connects to ``ws://127.0.0.1:PORT`` (Open connection, Foxglove WebSocket) and draws them in a 3-D
panel. Messages are stamped with the wall clock, Foxglove's time for a live source. They are
the SDK's own message objects on its typed channels; a channel's message is made only while a
client subscribes to that channel, so nothing is made without a client.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (Color, CubePrimitive, FrameTransform, FrameTransforms,
                               LinePrimitive, LinePrimitiveLineType, Point3, Pose, Quaternion,
                               SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive,
                               Timestamp, Vector3)

from snakebot_ros import views
from snakebot_ros.config import RobotConfig, TrialConfig
from snakebot_ros.scene import Scene
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.sim.trial import Trace
from snakebot_ros.topics import FOXGLOVE_SCENE_TOPIC, TF_TOPIC

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

SCENE_TOPIC = FOXGLOVE_SCENE_TOPIC
IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
ORIGIN = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=IDENTITY)
"""A line's pose: its points are in the entity's frame. Explicit, since proto3's default
quaternion is all zeros, not a rotation."""
WALLS_EVERY = 25
"""The scene carries the walls at least every this many views."""
FLUSH_S = 0.5
"""What the server's last messages get to reach the clients before it stops. Seconds."""
SETTLE_S = 2.0
"""After a client's first subscription, the longest wait for its others. Seconds."""
LINES_KEPT = 8
"""Each line's last views whose point objects are kept for reuse."""
_LINE_TYPES = {views.LINE_LIST: LinePrimitiveLineType.LineList,
               views.LINE_STRIP: LinePrimitiveLineType.LineStrip}


def _color(rgba: np.ndarray) -> Color:
    r, g, b, a = (float(v) for v in rgba)
    return Color(r=r, g=g, b=b, a=a)


def _pose(x: float, y: float, z: float) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=IDENTITY)


def stamp_of(time_ns: int) -> Timestamp:
    """``time_ns`` (nanoseconds since the epoch) as a message's timestamp."""
    sec, nsec = divmod(time_ns, 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


class SceneBuilder:
    """Markers as one ``foxglove.SceneUpdate`` (:meth:`update`): each marker an entity
    ``NS/ID`` in the ``world`` frame, one with nothing to draw a deletion. The objects of what
    does not change from view to view (colours, sizes, a box) are made once, and so are the
    points of a line that its last views began with: the path, which grows by a point a view
    (and, played from a recording, alternates between thinned subsets of the trial's)."""

    def __init__(self) -> None:
        self._colors: dict[bytes, Color] = {}
        self._sizes: dict[tuple[float, float, float], Vector3] = {}
        self._cubes: dict[tuple[object, ...], CubePrimitive] = {}
        self._lines: dict[tuple[str, int], deque[tuple[bytes, list[Point3]]]] = {}
        """Per line: its last views' points and their objects."""

    def update(self, markers: list[views.Marker], stamp: Timestamp) -> SceneUpdate:
        """The update drawing ``markers``, every entity and deletion stamped ``stamp``."""
        return SceneUpdate(
            deletions=[SceneEntityDeletion(timestamp=stamp, id=f'{m.ns}/{m.id}')
                       for m in markers if m.empty],
            entities=[self._entity(m, stamp) for m in markers if not m.empty])

    def _entity(self, spec: views.Marker, stamp: Timestamp) -> SceneEntity:
        common: dict[str, Any] = {'timestamp': stamp, 'frame_id': views.WORLD_FRAME,
                                  'id': f'{spec.ns}/{spec.id}'}
        per_point = len(spec.colors) > 1
        color = self._color(spec.colors[0])
        if spec.type == views.CUBE:
            key = (spec.position, spec.scale, spec.colors[0].tobytes())
            cube = self._cubes.get(key)
            if cube is None:
                cube = self._cubes[key] = CubePrimitive(
                    pose=_pose(*(float(v) for v in spec.position)), size=self._size(spec.scale),
                    color=color)
            return SceneEntity(**common, cubes=[cube])
        if spec.type == views.SPHERE_LIST:
            size = self._size(spec.scale)
            points = spec.points.tolist()
            if per_point:
                return SceneEntity(**common, spheres=[
                    SpherePrimitive(pose=_pose(*point), size=size, color=_color(rgba))
                    for point, rgba in zip(points, spec.colors, strict=True)])
            return SceneEntity(**common, spheres=[
                SpherePrimitive(pose=_pose(*point), size=size, color=color)
                for point in points])
        return SceneEntity(**common, lines=[LinePrimitive(
            type=_LINE_TYPES[spec.type], pose=ORIGIN, thickness=float(spec.scale[0]),
            points=self._line_points(spec), color=color,
            colors=[_color(c) for c in spec.colors] if per_point else None)])

    def _color(self, rgba: np.ndarray) -> Color:
        key = rgba.tobytes()
        color = self._colors.get(key)
        if color is None:
            color = self._colors[key] = _color(rgba)
        return color

    def _size(self, scale: tuple[float, float, float]) -> Vector3:
        size = self._sizes.get(scale)
        if size is None:
            x, y, z = (float(v) for v in scale)
            size = self._sizes[scale] = Vector3(x=x, y=y, z=z)
        return size

    def _line_points(self, spec: views.Marker) -> list[Point3]:
        """The line's points, reusing the objects of the longest of its last
        :data:`LINES_KEPT` views' points that this one starts with."""
        points = np.ascontiguousarray(spec.points, dtype=float)
        data = points.tobytes()  # a prefix of points is a prefix of these bytes
        recent = self._lines.setdefault((spec.ns, spec.id), deque(maxlen=LINES_KEPT))
        reused: list[Point3] = []
        for before, objects in recent:
            if len(objects) > len(reused) and data.startswith(before):
                reused = objects
        made = reused + [Point3(x=x, y=y, z=z) for x, y, z in points[len(reused):].tolist()]
        recent.append((data, made))
        return made


def frame_transforms(view: views.View, stamp: Timestamp,
                     robot: RobotConfig = RobotConfig()) -> FrameTransforms:
    """``world`` to each ``segment_ii`` (:func:`snakebot_ros.views.segment_transforms`)."""
    frames = views.segment_transforms(view.positions, view.rotations, robot)
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=stamp, parent_frame_id=views.WORLD_FRAME, child_frame_id=child,
                       translation=Vector3(x=x, y=y, z=z),
                       rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))
        for child, (x, y, z), (qx, qy, qz, qw) in zip(
            frames.child_frames, frames.translations.tolist(), frames.rotations.tolist(),
            strict=True)])


class _Listener(foxglove.ServerListener):
    """What the server's subscription callbacks told: the topics ever subscribed, and
    whether a scene subscriber still waits for the walls. The callbacks come on the server's
    thread; foxglove-sdk adds a channel's sink before it calls ``on_subscribe``, so a scene
    published between the two reaches the new subscriber without the walls, and the flag the
    callback then sets gives it them with the next scene: once, keyed to the callback."""

    def __init__(self) -> None:
        self.subscribed = threading.Event()
        self.topics: set[str] = set()
        self.walls_due = False

    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic == SCENE_TOPIC:
            self.walls_due = True  # a new scene subscriber has none yet
        self.topics.add(channel.topic)
        self.subscribed.set()


class FoxgloveView:
    """A Foxglove WebSocket server that streams views (``port`` 0: any free port, then
    :attr:`port`). Closed by :meth:`close`."""

    def __init__(self, port: int, walls: list[views.Marker], robot: RobotConfig = RobotConfig(),
                 *, host: str = '127.0.0.1') -> None:
        self.robot = robot
        self._walls = walls
        self._context = foxglove.Context()
        self._listener = _Listener()
        try:
            self._server = foxglove.start_server(name='snakebot', host=host, port=port,
                                                 server_listener=self._listener,
                                                 context=self._context)
        except RuntimeError as error:
            raise OSError(f'Foxglove server on {host}:{port}: {error}') from None
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self._context)
        self._tf = FrameTransformsChannel(TF_TOPIC, context=self._context)
        self._builder = SceneBuilder()
        self._since_walls = 0

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self._server.port)

    def wanted(self) -> bool:
        """Whether any client subscribes to the scene or the transforms."""
        return self._scene.has_sinks() or self._tf.has_sinks()

    def wait_for_client(self, timeout_s: float | None = None) -> bool:
        """Block until a client subscribes (or ``timeout_s`` passes), then give it up to
        :data:`SETTLE_S` until both channels have a sink and both callbacks have run (the
        callbacks are counted since the server started: this waits for the first client);
        whether one came."""
        if not self._listener.subscribed.wait(timeout_s):
            return False
        settled = time.monotonic() + SETTLE_S
        while not (self._scene.has_sinks() and self._tf.has_sinks()
                   and {SCENE_TOPIC, TF_TOPIC} <= self._listener.topics):
            if time.monotonic() > settled:
                break
            time.sleep(0.01)
        return True

    def publish(self, view: views.View, *, path: bool = True) -> None:
        """The view's scene (its path if ``path``) and transforms, stamped now, to the
        channels a client subscribes to; the walls, which never move, with a new subscriber's
        first scene and every :data:`WALLS_EVERY` scenes."""
        scene, tf = self._scene.has_sinks(), self._tf.has_sinks()
        if not (scene or tf):
            return
        stamp_ns = time.time_ns()
        stamp = stamp_of(stamp_ns)
        update: SceneUpdate | None = None
        transforms: FrameTransforms | None = None
        if scene:
            markers = views.markers(view, self.robot, path=path)
            listener = self._listener
            if listener.walls_due or self._since_walls >= WALLS_EVERY:
                listener.walls_due, self._since_walls = False, 0
                markers += self._walls
            else:
                self._since_walls += 1
            update = self._builder.update(markers, stamp)
        if tf:
            transforms = frame_transforms(view, stamp, self.robot)
        # Both made first, then handed over together: a client gets a view's two at once.
        if update is not None:
            self._scene.log(update, log_time=stamp_ns)
        if transforms is not None:
            self._tf.log(transforms, log_time=stamp_ns)

    def close(self) -> None:
        """Stop the server, once the messages logged have had time to go out."""
        time.sleep(FLUSH_S)
        self._server.stop()


def play_trace(stream: FoxgloveView, trace: Trace, mounting: LrfMounting, *,
               config: TrialConfig = TrialConfig(), speed: float = 1.0) -> int:
    """Stream a recorded trial's views, one per control period, at ``speed`` times real time;
    the number of views sent."""
    period_s = config.period_s / speed
    start = time.monotonic()
    sent = 0
    for k, view in enumerate(views.trace_views(trace, mounting, config.robot, every=1)):
        delay = start + k * period_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        stream.publish(view)
        sent += 1
    return sent


def stream_trial(trace: Trace, *, genome: ControllerSpec, scene: Scene, config: TrialConfig,
                 port: int, announce: Callable[[str], None],
                 wait_s: float | None = None) -> int:
    """``evaluate --foxglove``: serve a finished trial on ``port`` and play it in real time as
    soon as a client subscribes (``announce`` tells the user where to connect); the number of
    views sent, 0 if no client came within ``wait_s``. An ``OSError`` names a port in use."""
    robot = config.robot
    stream = FoxgloveView(port, views.wall_markers(scene), robot)
    try:
        announce(f'Foxglove: open ws://127.0.0.1:{stream.port} (Open connection, Foxglove '
                 'WebSocket); the trial plays in real time when a client subscribes')
        if not stream.wait_for_client(wait_s):
            return 0
        mounting = LrfMounting.from_genes(genome.lrf.orientation_deg, genome.lrf.range_cm,
                                          robot.radius_m)
        return play_trace(stream, trace, mounting, config=config)
    finally:
        stream.close()


class TrialReplays:
    """Trials played to Foxglove in real time, one after the other, beside the work that makes
    them (``evolver_node --foxglove``: each generation's best). A thread of its own plays the
    newest trial submitted while a client subscribes; one that a newer trial replaces before
    its turn is not played. :meth:`close` lets the trial that is playing, or waiting while a
    client subscribes, finish."""

    def __init__(self, port: int, scene: Scene, config: TrialConfig) -> None:
        self.stream = FoxgloveView(port, views.wall_markers(scene), config.robot)
        self.config = config
        self.played = 0
        """Trials played to the end."""
        self._next: tuple[Trace, LrfMounting] | None = None
        self._closed = False
        self._lock = threading.Condition()
        self._thread = threading.Thread(target=self._run, name='foxglove-replays', daemon=True)
        self._thread.start()

    def submit(self, trace: Trace, genome: ControllerSpec) -> None:
        """Play ``trace`` next (in place of any trial still waiting)."""
        mounting = LrfMounting.from_genes(genome.lrf.orientation_deg, genome.lrf.range_cm,
                                          self.config.robot.radius_m)
        with self._lock:
            self._next = (trace, mounting)
            self._lock.notify()

    def _take(self) -> tuple[Trace, LrfMounting] | None:
        """The next trial to play once a client subscribes; None when closed."""
        with self._lock:
            while True:
                if self._next is not None and self.stream.wanted():
                    taken, self._next = self._next, None
                    return taken
                if self._closed:
                    return None
                self._lock.wait(0.2)

    def _run(self) -> None:
        while (taken := self._take()) is not None:
            self.stream.wait_for_client(0.0)  # the client's other channel too
            play_trace(self.stream, taken[0], taken[1], config=self.config)
            self.played += 1

    def close(self, timeout_s: float | None = None) -> None:
        """Finish the trial under way (at most ``timeout_s``), then stop the server."""
        with self._lock:
            self._closed = True
            self._lock.notify()
        self._thread.join(timeout_s)
        self.stream.close()
