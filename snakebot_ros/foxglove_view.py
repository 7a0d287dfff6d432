"""The 3-D view of a trial streamed to Foxglove, without ROS: ``sim_node --foxglove`` (live)
and ``evaluate --foxglove`` (the finished trial, played in real time: :func:`stream_trial`).

A Foxglove WebSocket server (``foxglove-sdk``) on ``127.0.0.1:PORT`` offers two channels with
Foxglove's own schemas: :data:`SCENE_TOPIC` (``foxglove.SceneUpdate``: the same segments, rays,
hit points, walls and path as the ROS markers, :func:`snakebot_ros.views.markers`) and
:data:`TF_TOPIC` (``foxglove.FrameTransforms``: ``world`` to every ``segment_ii``). Foxglove
connects to ``ws://127.0.0.1:PORT`` (Open connection, Foxglove WebSocket) and draws them in a 3-D
panel. Messages are stamped with the wall clock, Foxglove's time for a live source. Nothing is
encoded while no client subscribes, and a channel no client subscribes to costs nothing.

The messages are written in protobuf's wire format here (:class:`SceneEncoder`,
:class:`TransformsEncoder`), under the SDK's own schemas, rather than built of the SDK's message
classes: a view is up to a few hundred points, spheres and transforms, and an SDK object for
each (a ``Vector3`` for every point) made a view's scene and transforms cost 0.47 ms to make
and encode, 0.29 ms here, where a batch of them is one template repeated with numpy and the
doubles written in place, and what never changes (names, sizes, colours, the walls) is written
once.
"""
from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable, Sequence

import foxglove
import numpy as np
from foxglove.messages import FrameTransforms, SceneUpdate

from snakebot_ros import views
from snakebot_ros.config import RobotConfig, TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.scene import Scene
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.sim.trial import Trace
from snakebot_ros.topics import FOXGLOVE_SCENE_TOPIC, TF_TOPIC

SCENE_TOPIC = FOXGLOVE_SCENE_TOPIC
WALLS_EVERY = 25
"""The scene carries the walls at least every this many views."""
FLUSH_S = 0.5
"""What the server's last messages get to reach the clients before it stops. Seconds."""
SETTLE_S = 2.0
"""After a client's first subscription, the longest wait for its others. Seconds."""


# -- protobuf's wire format, for the fields of Foxglove's schemas used here -----------------------
_I64, _LEN = 1, 2
"""Wire types: a 64-bit value (double), a length-delimited one (string, message)."""


def _varint(value: int) -> bytes:
    out = bytearray()
    while value > 0x7F:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _nested(number: int, payload: bytes) -> bytes:
    """Field ``number`` holding a message (or a string) of these bytes."""
    return _varint(number << 3 | _LEN) + _varint(len(payload)) + payload


def _doubles(values: Sequence[float], *, zeros: bool = False) -> bytes:
    """A message of doubles numbered from 1 (``Vector3``, ``Point3``, ``Quaternion``,
    ``Color``); proto3 leaves zeros out, and so does this unless ``zeros``."""
    return b''.join(_double(number, value)
                    for number, value in enumerate(values, 1) if zeros or value != 0.0)


def _double(number: int, value: float) -> bytes:
    return _varint(number << 3 | _I64) + struct.pack('<d', value)


def _text(number: int, text: str) -> bytes:
    return _nested(number, text.encode())


def _stamp(time_ns: int) -> bytes:
    """``timestamp`` (field 1) of a ``google.protobuf.Timestamp``."""
    seconds, nanos = divmod(time_ns, 1_000_000_000)
    return _nested(1, (b'\x08' + _varint(seconds) if seconds else b'')
                   + (b'\x10' + _varint(nanos) if nanos else b''))


_SLOTS = tuple(-1.234567890123e-299 * (k + 1) for k in range(8))
"""Placeholder doubles, marking where a template's doubles go (no length, angle or colour is
one of them)."""
IDENTITY = (0.0, 0.0, 0.0, 1.0)
"""The quaternion ``x, y, z, w`` of no rotation."""


def _pose(position: Sequence[float], *, zeros: bool = False) -> bytes:
    """A ``Pose`` message at ``position``, not rotated."""
    return _nested(1, _doubles(position, zeros=zeros)) + _nested(2, _doubles(IDENTITY))


class _Rows:
    """Repeated field ``number`` of messages that differ only in some doubles. Each row's
    message is made once with :data:`_SLOTS` in place of its doubles; a batch is those bytes
    repeated, with the doubles (and a suffix of fields common to the batch) written in.

    ``build(slots)`` gives a row's message with ``slots`` for its doubles (in their order);
    with several ``rows``, ``build(slots, row)`` a message per row (the same length each).
    """

    def __init__(self, number: int, n_doubles: int,
                 build: Callable[..., bytes], rows: Sequence[object] = ()) -> None:
        slots = _SLOTS[:n_doubles]
        templates = [build(slots, row) for row in rows] if rows else [build(slots)]
        if len({len(t) for t in templates}) != 1:
            raise ValueError('the rows of one batch must have messages of one length')
        self._key = _varint(number << 3 | _LEN)
        self._templates = templates
        self._headed: dict[int, np.ndarray] = {}
        """Per suffix length: the rows' bytes with their field key and length in front."""
        # Runs of doubles that follow one another, each after its one-byte field key (a
        # Vector3's x, y, z): one numpy assignment a run.
        offsets = [templates[0].index(struct.pack('<d', slot)) for slot in slots]
        self._runs: list[tuple[int, int, int]] = []
        """(first double, doubles, offset of the first in the message)."""
        for j, offset in enumerate(offsets):
            first, count, at = self._runs[-1] if self._runs else (0, 0, -99)
            if offset == at + 9 * count:
                self._runs[-1] = (first, count + 1, at)
            else:
                self._runs.append((j, 1, offset))

    def encode(self, values: np.ndarray, suffix: bytes = b'') -> bytes:
        """The field's bytes for one row per row of ``values`` (n, doubles), each message
        followed by ``suffix``."""
        headed = self._headed.get(len(suffix))
        if headed is None:
            width = len(self._templates[0]) + len(suffix)
            head = self._key + _varint(width)
            headed = self._headed[len(suffix)] = np.array(
                [np.frombuffer(head + t, np.uint8) for t in self._templates])
        n, skip = len(values), headed.shape[1] - len(self._templates[0])
        rows = np.empty((n, headed.shape[1] + len(suffix)), np.uint8)
        rows[:, :headed.shape[1]] = headed
        if suffix:
            rows[:, headed.shape[1]:] = np.frombuffer(suffix, np.uint8)
        columns = np.ascontiguousarray(values, dtype='<f8').view(np.uint8).reshape(n, -1, 8)
        for first, count, offset in self._runs:
            start = skip + offset - 1  # each double's key, then its 8 bytes
            rows[:, start:start + 9 * count].reshape(n, count, 9)[:, :, 1:] = (
                columns[:, first:first + count])
        return rows.tobytes()


_LINE_TYPES = {views.LINE_STRIP: 0, views.LINE_LIST: 2}
"""``LinePrimitive.Type`` of the markers' line types."""


class SceneEncoder:
    """Markers as the bytes of one ``foxglove.SceneUpdate`` (:meth:`encode`): each marker an
    entity ``NS/ID`` in the ``world`` frame, one with nothing to draw a deletion. What does
    not change from view to view (names, sizes, colours, a box) is written once."""

    def __init__(self) -> None:
        self._names: dict[tuple[str, int], tuple[bytes, bytes]] = {}
        self._kinds: dict[tuple[object, ...], tuple[bytes, _Rows | None, bytes,
                                                    _Rows | None]] = {}

    def encode(self, markers: Sequence[views.Marker], time_ns: int) -> bytes:
        """The update drawing ``markers``, every entity and deletion stamped ``time_ns``."""
        stamp = _stamp(time_ns)
        out = []
        for spec in markers:
            names = self._names.get((spec.ns, spec.id))
            if names is None:
                name = _text(3, f'{spec.ns}/{spec.id}')
                names = self._names[spec.ns, spec.id] = (_text(2, views.WORLD_FRAME) + name,
                                                         name)
            if spec.empty:
                out.append(_nested(1, names[1] + stamp))
            else:
                out.append(_nested(2, names[0] + self._primitives(spec) + stamp))
        return b''.join(out)

    def _primitives(self, spec: views.Marker) -> bytes:
        """The entity's primitives field: a box, a sphere per point, or one line."""
        per_point = len(spec.colors) > 1
        key = (spec.type, spec.scale, spec.position,
               None if per_point else spec.colors.tobytes())
        kind = self._kinds.get(key)
        if kind is None:
            kind = self._kinds[key] = self._kind(spec, per_point)
        before, rows, after, colors = kind
        if rows is None:
            return before  # a box
        if spec.type == views.SPHERE_LIST:
            return rows.encode(np.hstack([spec.points, spec.colors]) if per_point
                               else spec.points)
        line = before + rows.encode(spec.points) + after
        return _nested(11, line + colors.encode(spec.colors) if colors else line)

    @staticmethod
    def _kind(spec: views.Marker, per_point: bool) -> tuple[bytes, _Rows | None, bytes,
                                                               _Rows | None]:
        """How a marker of this type, size and colour is written: the bytes before its rows,
        its rows (of spheres or of a line's points; None for a box), the bytes after them, and
        a line's per-point colours."""
        size = _nested(2, _doubles(spec.scale))
        color = _nested(3, _doubles(tuple(float(c) for c in spec.colors[0])))
        if spec.type == views.CUBE:
            return _nested(8, _nested(1, _pose(spec.position)) + size + color), None, b'', None
        if spec.type == views.SPHERE_LIST:
            if per_point:
                return b'', _Rows(9, 7, lambda s: (_nested(1, _pose(s[:3], zeros=True)) + size
                                                   + _nested(3, _doubles(s[3:], zeros=True)))
                                  ), b'', None
            return b'', _Rows(9, 3, lambda s: _nested(1, _pose(s, zeros=True)) + size + color
                              ), b'', None
        before = (b'\x08' + _varint(_LINE_TYPES[spec.type])  # type, field 1
                  + _nested(2, _pose((0.0, 0.0, 0.0))) + _double(3, spec.scale[0]))
        points = _Rows(5, 3, lambda s: _doubles(s, zeros=True))
        colors = _Rows(7, 4, lambda s: _doubles(s, zeros=True)) if per_point else None
        return before, points, b'\x32' + color[1:], colors  # color, field 6


class TransformsEncoder:
    """A view's segment frames as the bytes of one ``foxglove.FrameTransforms``
    (:meth:`encode`): ``world`` to each ``segment_ii``
    (:func:`snakebot_ros.views.segment_transforms`)."""

    def __init__(self, robot: RobotConfig = RobotConfig()) -> None:
        self.robot = robot
        children = views.segment_transforms(np.zeros((robot.n_segments, 3)),
                                            np.tile(np.eye(3), (robot.n_segments, 1, 1)),
                                            robot).child_frames
        parent = _text(2, views.WORLD_FRAME)

        def transform(slots: Sequence[float], child: object) -> bytes:
            return (parent + _text(3, str(child)) + _nested(4, _doubles(slots[:3], zeros=True))
                    + _nested(5, _doubles(slots[3:], zeros=True)))

        # One batch per run of child names of one length (segment_00 to segment_99: one).
        self._batches: list[tuple[slice, _Rows]] = []
        start = 0
        for end in range(1, len(children) + 1):
            if end == len(children) or len(children[end]) != len(children[start]):
                self._batches.append((slice(start, end),
                                      _Rows(1, 7, transform, children[start:end])))
                start = end

    def encode(self, view: views.View, time_ns: int) -> bytes:
        """The transforms of ``view``, stamped ``time_ns``."""
        frames = views.segment_transforms(view.positions, view.rotations, self.robot)
        values = np.hstack([frames.translations, frames.rotations])
        stamp = _stamp(time_ns)
        return b''.join(rows.encode(values[span], stamp) for span, rows in self._batches)


class _Listener(foxglove.ServerListener):
    def __init__(self) -> None:
        self.subscribed = threading.Event()
        self.walls_due = True

    def on_subscribe(self, client: object, channel: object) -> None:
        self.walls_due = True  # a new subscriber has none yet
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
        # Channels of bytes under the SDK's own schemas: the encoders write the messages.
        self._scene = foxglove.Channel(SCENE_TOPIC, schema=SceneUpdate.get_schema(),
                                       message_encoding='protobuf', context=self._context)
        self._tf = foxglove.Channel(TF_TOPIC, schema=FrameTransforms.get_schema(),
                                    message_encoding='protobuf', context=self._context)
        self._scene_encoder = SceneEncoder()
        self._tf_encoder = TransformsEncoder(robot)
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
        :data:`SETTLE_S` to subscribe to both channels; whether one came."""
        if not self._listener.subscribed.wait(timeout_s):
            return False
        settled = time.monotonic() + SETTLE_S
        while not (self._scene.has_sinks() and self._tf.has_sinks()):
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
        messages = []
        if scene:
            markers = views.markers(view, self.robot, path=path)
            listener = self._listener
            if listener.walls_due or self._since_walls >= WALLS_EVERY:
                listener.walls_due, self._since_walls = False, 0
                markers += self._walls
            else:
                self._since_walls += 1
            messages.append((self._scene, self._scene_encoder.encode(markers, stamp_ns)))
        if tf:
            messages.append((self._tf, self._tf_encoder.encode(view, stamp_ns)))
        for channel, data in messages:
            channel.log(data, log_time=stamp_ns)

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


def stream_trial(trace: Trace, *, genome: Genome, scene: Scene, config: TrialConfig,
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

    def submit(self, trace: Trace, genome: Genome) -> None:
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
