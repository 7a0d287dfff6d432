"""The live 3-D views (SPEC 9): ``sim_node``'s markers on ``/snakebot/markers`` draw the trial
that runs (in lockstep, the offline trial's spheres and firings period by period), nothing is
published with the views off, and ``sim_node --foxglove`` and ``evaluate --foxglove`` stream
the scene and the segments' transforms to a Foxglove WebSocket client."""
from __future__ import annotations

import asyncio
import base64
import json
import re
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros import views
from snakebot_ros.config import RobotConfig, TrialConfig
from snakebot_ros.description import segment_link
from snakebot_ros.genome import genome_from_dict, load_genome
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.controllers import read_controller
from snakebot_ros.sim.trial import run_trial
from snakebot_ros.topics import MARKERS_TOPIC
from tests.conftest import GENOMES, REPO

ROBOT = RobotConfig()
STEERED = json.loads((REPO / 'results' / 'wall_estimator' / 'steered.json').read_text())
SIDEWINDER = GENOMES / 'sidewinder.json'
SENSING = {
    'format': 'snakebot-genome/1',
    'lrf': {'orientation_deg': 180.0, 'range_cm': 40.0, 'threshold_deg': 5.0},
    'horizontal': '(* -0.3 (cos (+ (* 4.0 time) (* 0.6 segment_id))))',
    'vertical': '(+ (* 0.5 (sin (+ (* 4.0 time) (* 0.6 segment_id)))) (* 0.4 lrf))',
}


# -- the views themselves -----------------------------------------------------------------------
def test_quaternions_turn_as_their_matrices() -> None:
    rng = np.random.default_rng(5)
    matrices = np.linalg.qr(rng.normal(size=(50, 3, 3)))[0]
    matrices *= np.sign(np.linalg.det(matrices))[:, None, None]  # proper rotations only
    q = views.quaternions(matrices)
    x, y, z, w = q.T
    back = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)
    np.testing.assert_allclose(back, matrices, atol=1e-12)
    assert (w >= 0).all()


def test_a_view_draws_the_rays_to_their_hits_by_firing() -> None:
    mounting = views.LrfMounting.from_genes(90.0, 40.0, ROBOT.radius_m)
    positions = np.array([[0.0, -i * ROBOT.spacing_m, 0.03] for i in range(15)])
    rotations = np.tile(np.eye(3), (15, 1, 1))
    raw = np.full(15, np.inf)
    raw[3], raw[7] = 0.1, 0.25
    fired = np.zeros(15, dtype=bool)
    fired[[7, 9]] = True
    view = views.view_of(0, positions, rotations, raw, mounting, fired, positions[:1])
    drawn = {(m.ns, m.id): m for m in views.markers(view)}
    np.testing.assert_array_equal(drawn['segments', 1].points, positions[:1])  # the head
    np.testing.assert_array_equal(drawn['segments', 0].points, positions[1:])
    np.testing.assert_array_equal(drawn['segments', 1].colors, [views.HEAD_RGBA])
    # Pointing up (90 degrees towards the vertical axis): ray 3 sees 0.1 m above the surface,
    # ray 7 fires on 0.25 m, ray 9 fires on nothing, the others see nothing.
    up = np.array([0.0, 0.0, 1.0])
    fired_rays, seen, empty = (drawn['rays', i].points for i in range(3))
    np.testing.assert_allclose(seen, [positions[3] + (0.03 + 1e-6) * up,
                                      positions[3] + 0.13 * up], atol=1e-15)
    np.testing.assert_allclose(fired_rays, [positions[7] + (0.03 + 1e-6) * up,
                                            positions[7] + 0.28 * up,
                                            positions[9] + (0.03 + 1e-6) * up,
                                            positions[9] + 0.43 * up], atol=1e-15)
    assert len(empty) == 2 * 12
    np.testing.assert_allclose(empty[1], positions[0] + 0.43 * up, atol=1e-15)
    np.testing.assert_allclose(drawn['hits', 0].points, [positions[7] + 0.28 * up], atol=1e-15)
    np.testing.assert_allclose(drawn['hits', 1].points, [positions[3] + 0.13 * up], atol=1e-15)
    assert [tuple(drawn['rays', i].colors[0]) for i in range(3)] == [
        views.FIRED_RGBA, views.HIT_RGBA, views.MISS_RGBA]
    assert drawn['path', 0].empty and not drawn['segments', 0].empty
    assert ('path', 0) not in {(m.ns, m.id) for m in views.markers(view, path=False)}
    walls = views.wall_markers(load_scene('corridor', length_m=ROBOT.length_m))
    assert walls and all(w.type == views.CUBE and not w.empty for w in walls)


def fired_segments(ray_points: Any, positions: np.ndarray) -> list[int]:
    """Which segments the rays of a LINE_LIST start from (the nearest sphere to each start)."""
    starts = np.array([[p.x, p.y, p.z] for p in ray_points[0::2]]).reshape(-1, 3)
    return sorted(int(np.argmin(np.linalg.norm(positions - start, axis=1)))
                  for start in starts)


# -- sim_node's markers -------------------------------------------------------------------------
@pytest.fixture(scope='module')
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    ros_support = pytest.importorskip('tests.ros_support')
    yield from ros_support.ros_graph(tmp_path_factory, 'views')


@pytest.fixture(autouse=True)
def _clean(request: pytest.FixtureRequest) -> Iterator[None]:
    yield
    if 'graph' in request.fixturenames:
        request.getfixturevalue('graph').stop_all()


def _markers(graph: Any) -> tuple[list[Any], Any]:
    from visualization_msgs.msg import MarkerArray

    from tests.ros_support import PROBE_QOS

    received: list[Any] = []
    subscription = graph.probe.node.create_subscription(MarkerArray, MARKERS_TOPIC,
                                                        received.append, PROBE_QOS)
    return received, subscription


# A GP genome, whose sensors fire by its threshold, and a steered gait reading every ray
# every period.
@pytest.mark.parametrize('data', [SENSING, STEERED], ids=['genome', 'steered'])
def test_lockstep_markers_draw_the_offline_trial(graph: Any, tmp_path: Path,
                                                 data: dict[str, Any]) -> None:
    from snakebot_ros.ros.messages import time_of
    from tests.ros_support import run_heard_trial

    genome = tmp_path / 'controller.json'
    genome.write_text(json.dumps(data), encoding='utf-8')
    received, subscription = _markers(graph)
    try:
        run_heard_trial(graph, genome, '--duration', '2', '--markers-hz', '25',
                        topic=MARKERS_TOPIC, publisher='markers')
    finally:
        graph.probe.node.destroy_subscription(subscription)
    offline = run_trial(read_controller(data), TrialConfig(periods=50))
    trace = offline.trace
    assert trace is not None
    by_period: dict[int, Any] = {}
    for array in received:
        markers = {(m.ns, m.id): m for m in array.markers}
        k, rest = divmod(time_of(markers['segments', 0].header.stamp), 40_000_000)
        assert rest == 0
        by_period[k] = markers
    assert len(by_period) >= 25, sorted(by_period)  # most periods, every one a right one
    for k, markers in by_period.items():
        assert {m.header.frame_id for m in markers.values()} == {'world'}
        spheres = markers['segments', 1].points + markers['segments', 0].points
        np.testing.assert_array_equal([[p.x, p.y, p.z] for p in spheres], trace.positions[k])
        fired = [] if markers['rays', 0].action else fired_segments(markers['rays', 0].points,
                                                                     trace.positions[k])
        assert fired == np.flatnonzero(trace.fired[k]).tolist(), k
    assert trace.fired.any()
    # The walls come with the first view a subscriber gets, not with every one.
    first = by_period[min(by_period)]
    walls = [key for key in first if key[0] == 'walls']
    assert len(walls) == len(load_scene('corridor', length_m=ROBOT.length_m).boxes)
    assert sum(any(key[0] == 'walls' for key in m) for m in by_period.values()) < len(by_period)
    # The path gains a point a view (drawn from its second on: a strip needs two), and comes
    # at 5 Hz at most.
    with_path = [k for k in sorted(by_period) if ('path', 0) in by_period[k]]
    assert len(with_path) <= len(by_period) // 4
    periods = [k for k in with_path if by_period[k]['path', 0].points]
    lengths = [len(by_period[k]['path', 0].points) for k in periods]
    assert len(periods) >= 5
    assert np.diff(lengths).tolist() == np.diff(periods).tolist(), (periods, lengths)


def test_no_markers_when_the_views_are_off(graph: Any) -> None:
    received, subscription = _markers(graph)
    try:
        sim = graph.sim('--genome', str(SIDEWINDER), '--mode', 'realtime', '--duration', '0',
                        '--ros-args', '-p', 'markers_hz:=0.0')
        graph.probe.spin_until(lambda: ' trial of ' in sim.log(), 60, 'sim_node to start')
        graph.probe.spin(1.5)
    finally:
        graph.probe.node.destroy_subscription(subscription)
    assert 'no markers' in sim.log()
    assert graph.probe.node.count_publishers(MARKERS_TOPIC) == 0 and not received


# -- Foxglove -----------------------------------------------------------------------------------
def _varint(data: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, i


def protobuf_fields(data: bytes) -> dict[int, list[Any]]:
    """A protobuf message's fields by number (the wire format; nested messages as bytes)."""
    fields: dict[int, list[Any]] = {}
    i = 0
    while i < len(data):
        key, i = _varint(data, i)
        number, wire = key >> 3, key & 7
        value: Any
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 1:
            value, i = struct.unpack_from('<d', data, i)[0], i + 8
        elif wire == 2:
            size, i = _varint(data, i)
            value, i = data[i:i + size], i + size
        elif wire == 5:
            value, i = struct.unpack_from('<f', data, i)[0], i + 4
        else:
            raise ValueError(f'wire type {wire}')
        fields.setdefault(number, []).append(value)
    return fields


def _vector(data: bytes) -> list[float]:
    fields = protobuf_fields(data)  # proto3 leaves zeros out
    return [fields.get(n, [0.0])[0] for n in (1, 2, 3)]


def decode_transforms(payload: bytes) -> list[tuple[str, str, list[float]]]:
    """``foxglove.FrameTransforms``: (parent, child, translation) of each transform."""
    out = []
    for transform in protobuf_fields(payload).get(1, []):
        fields = protobuf_fields(transform)
        out.append((fields[2][0].decode(), fields[3][0].decode(), _vector(fields[4][0])))
    return out


def decode_scene(payload: bytes) -> dict[str, dict[int, int]]:
    """``foxglove.SceneUpdate``: entity id -> {primitive field number: count}."""
    entities = {}
    for entity in protobuf_fields(payload).get(2, []):
        fields = protobuf_fields(entity)
        entities[fields[3][0].decode()] = {n: len(v) for n, v in fields.items() if n >= 7}
    return entities


async def _collect(url: str, until: float, enough: int) -> dict[str, list[tuple[int, bytes]]]:
    """Subscribe to every channel of a Foxglove server; (log time, payload) by topic, until
    ``enough`` of each, the server goes away, or ``until`` (monotonic seconds)."""
    import websockets

    topics: dict[int, str] = {}
    got: dict[str, list[tuple[int, bytes]]] = {}
    while time.monotonic() < until:
        try:
            async with websockets.connect(url, subprotocols=['foxglove.sdk.v1'],
                                          open_timeout=2) as ws:
                while time.monotonic() < until:
                    try:
                        message = await asyncio.wait_for(ws.recv(), 0.5)
                    except TimeoutError:
                        continue
                    if isinstance(message, str):
                        info = json.loads(message)
                        if info['op'] == 'advertise':
                            channels = {c['id']: c for c in info['channels']}
                            assert {c['schemaName'] for c in channels.values()} == {
                                'foxglove.SceneUpdate', 'foxglove.FrameTransforms'}
                            subscriptions = [{'id': i, 'channelId': c}
                                             for i, c in enumerate(channels)]
                            topics.update({s['id']: channels[s['channelId']]['topic']
                                           for s in subscriptions})
                            await ws.send(json.dumps({'op': 'subscribe',
                                                      'subscriptions': subscriptions}))
                        continue
                    opcode, subscription, log_time = struct.unpack_from('<BIQ', message)
                    assert opcode == 1
                    got.setdefault(topics[subscription], []).append((log_time, message[13:]))
                    if min((len(got.get(t, [])) for t in ('/snakebot/scene', '/tf')),
                           default=0) >= enough:
                        return got
        except (OSError, websockets.exceptions.WebSocketException):
            if got:
                return got  # the server went away: its stream is over
            await asyncio.sleep(0.2)  # the server is not up yet
    return got


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def _parsers(schemas: dict[str, tuple[str, bytes]]) -> dict[str, Any]:
    """Per topic, a protobuf class made from its schema (name, ``FileDescriptorSet``): what
    Foxglove decodes the stream with."""
    pytest.importorskip('google.protobuf')
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    parsers = {}
    for topic, (name, data) in schemas.items():
        pool = descriptor_pool.DescriptorPool()
        for file in descriptor_pb2.FileDescriptorSet.FromString(data).file:
            pool.Add(file)
        parsers[topic] = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return parsers


def _advertised(ws: Any) -> dict[str, dict[str, Any]]:
    """The channels a Foxglove server advertises to a new client, by topic."""
    channels: dict[str, dict[str, Any]] = {}
    while len(channels) < 2:
        info = json.loads(ws.recv(timeout=10))
        if info['op'] == 'advertise':
            channels.update({c['topic']: c for c in info['channels']})
    return channels


def _trial(every: int = 5) -> tuple[Any, list[views.View]]:
    """A short corridor trial of a genome whose sensors see and fire: its trace and its
    views of every ``every``-th period."""
    genome = genome_from_dict(SENSING)
    trace = run_trial(genome, TrialConfig(periods=50)).trace
    assert trace is not None
    mounting = views.LrfMounting.from_genes(genome.lrf.orientation_deg, genome.lrf.range_cm,
                                            ROBOT.radius_m)
    return trace, list(views.trace_views(trace, mounting, ROBOT, every=every))


def _nanoseconds(stamp: Any) -> int:
    return int(stamp.seconds) * 10**9 + int(stamp.nanos)


def _drawn(entity: Any) -> tuple[np.ndarray, list[tuple[float, ...]]]:
    """A decoded entity's points (sphere centres, a line's points or a box's centre) and the
    colours it gives them, checking that every pose is unrotated."""
    poses = [s.pose for s in entity.spheres] + [c.pose for c in entity.cubes]
    poses += [line.pose for line in entity.lines]
    assert poses and all((p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
                         == (0.0, 0.0, 0.0, 1.0) for p in poses), entity.id
    if entity.lines:
        (line,) = entity.lines
        assert (line.pose.position.x, line.pose.position.y, line.pose.position.z) == (0, 0, 0)
        points = [(p.x, p.y, p.z) for p in line.points]
        colors = [line.color] if not line.colors else list(line.colors)
    else:
        primitives = list(entity.spheres) + list(entity.cubes)
        points = [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in primitives]
        colors = [p.color for p in primitives]
    return np.array(points), [(c.r, c.g, c.b, c.a) for c in colors]


def _check_scene(scene: Any, markers: list[views.Marker], time_ns: int) -> None:
    """A decoded ``foxglove.SceneUpdate`` draws ``markers`` exactly (an empty one deleted),
    every entity and deletion stamped ``time_ns``, in the ``world`` frame."""
    entities = {e.id: e for e in scene.entities}
    assert sorted(entities) == sorted(f'{m.ns}/{m.id}' for m in markers if not m.empty)
    assert sorted(d.id for d in scene.deletions) == sorted(
        f'{m.ns}/{m.id}' for m in markers if m.empty)
    assert {_nanoseconds(d.timestamp) for d in scene.deletions} <= {time_ns}
    for m in markers:
        if m.empty:
            continue
        entity = entities[f'{m.ns}/{m.id}']
        assert entity.frame_id == 'world' and _nanoseconds(entity.timestamp) == time_ns
        points, colors = _drawn(entity)
        np.testing.assert_array_equal(points, [m.position] if m.type == views.CUBE
                                      else m.points)
        expected = [tuple(c) for c in m.colors]
        assert colors == (expected * len(points) if len(expected) == 1 and entity.spheres
                          else expected), entity.id


def test_a_client_decodes_the_trial_it_is_streamed() -> None:
    # Decoded with the schemas the server advertises, as Foxglove decodes them: each view's
    # scene has the trial's sphere centres, its rays, hits and path (when sent), the walls with
    # the client's first scene only, and its transforms put the segment links where the view
    # has them, the head's at the head's centre; a view's two are stamped alike.
    pytest.importorskip('foxglove')
    from websockets.sync.client import connect

    from snakebot_ros.foxglove_view import FoxgloveView

    walls = views.wall_markers(load_scene('corridor', length_m=ROBOT.length_m))
    trace, trial = _trial()
    stream = FoxgloveView(0, walls, ROBOT)
    try:
        with connect(f'ws://127.0.0.1:{stream.port}', subprotocols=['foxglove.sdk.v1'],
                     open_timeout=10) as ws:
            channels = _advertised(ws)
            assert {c['encoding'] for c in channels.values()} == {'protobuf'}
            parsers = _parsers({topic: (c['schemaName'], base64.b64decode(c['schema']))
                                for topic, c in channels.items()})
            topics = ['/snakebot/scene', '/tf']
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': i, 'channelId': channels[topic]['id']} for i, topic in enumerate(topics)]}))
            assert stream.wait_for_client(10)
            for k, view in enumerate(trial):
                stream.publish(view, path=k % 2 == 0)
            got: dict[str, list[tuple[int, Any]]] = {topic: [] for topic in topics}
            while sum(len(v) for v in got.values()) < 2 * len(trial):
                message = ws.recv(timeout=10)
                if isinstance(message, bytes):
                    opcode, subscription, log_time = struct.unpack_from('<BIQ', message)
                    assert opcode == 1
                    topic = topics[subscription]
                    got[topic].append((log_time, parsers[topic].FromString(message[13:])))
    finally:
        stream.close()
    assert len(got['/snakebot/scene']) == len(got['/tf']) == len(trial) == 10
    fired = False
    for k, (view, (time_ns, scene), (tf_ns, tf)) in enumerate(zip(
            trial, got['/snakebot/scene'], got['/tf'], strict=True)):
        assert time_ns == tf_ns
        markers = views.markers(view, ROBOT, path=k % 2 == 0) + (walls if k == 0 else [])
        _check_scene(scene, markers, time_ns)
        entities = {e.id: e for e in scene.entities}
        centres = np.vstack([_drawn(entities['segments/1'])[0], _drawn(entities['segments/0'])[0]])
        np.testing.assert_array_equal(centres, trace.positions[5 * k])  # the head first
        assert ('path/0' in entities) == (k % 2 == 0 and k > 0)  # a strip needs 2 points
        assert len([i for i in entities if i.startswith('walls/')]) == (len(walls) if k == 0
                                                                         else 0)
        fired |= 'rays/0' in entities
        frames = views.segment_transforms(view.positions, view.rotations, ROBOT)
        assert [(t.parent_frame_id, t.child_frame_id) for t in tf.transforms] == [
            ('world', segment_link(i)) for i in range(15)]
        assert {_nanoseconds(t.timestamp) for t in tf.transforms} == {time_ns}
        np.testing.assert_array_equal(
            [(t.translation.x, t.translation.y, t.translation.z) for t in tf.transforms],
            frames.translations)
        np.testing.assert_array_equal(
            [(t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w) for t in tf.transforms],
            frames.rotations)
        head = tf.transforms[0].translation
        np.testing.assert_allclose((head.x, head.y, head.z), trace.positions[5 * k, 0],
                                   atol=1e-12)
    assert fired  # the rays of sensors that fired were drawn too


def test_the_scene_draws_every_kind_of_marker_and_reused_points_right() -> None:
    # Per-point colours, boxes and deletions, and the path's points, whose objects are reused
    # from the views before: over a long trial's thinned paths (which alternate between
    # subsets once thinned), each view's path is exactly its own.
    pytest.importorskip('foxglove')
    from foxglove.messages import SceneUpdate

    from snakebot_ros.foxglove_view import SceneBuilder, stamp_of

    schema = SceneUpdate.get_schema()
    parser = _parsers({'scene': (schema.name, schema.data)})['scene']
    rng = np.random.default_rng(3)
    painted = [views.Marker('painted', 0, views.SPHERE_LIST, (0.01, 0.02, 0.03),
                            rng.normal(size=(4, 3)), rng.uniform(size=(4, 4))),
               views.Marker('painted', 1, views.LINE_STRIP, (0.004, 0.0, 0.0),
                            rng.normal(size=(5, 3)), rng.uniform(size=(5, 4))),
               views.Marker('painted', 2, views.LINE_LIST, (0.004, 0.0, 0.0),
                            np.empty((0, 3)), np.array([views.HIT_RGBA]))]
    walls = views.wall_markers(load_scene('corridor', length_m=ROBOT.length_m))
    history = rng.normal(size=(700, 3))
    builder = SceneBuilder()
    for k in range(0, 700, 3):
        time_ns = 1_700_000_000_123_456_789 + k * 40_000_000
        path = views.Marker('path', 0, views.LINE_STRIP, (views.PATH_WIDTH_M, 0.0, 0.0),
                            views.thinned(history[:k + 1]), np.array([views.PATH_RGBA]))
        markers = [path] + (painted + walls if k % 30 == 0 else [])
        scene = parser.FromString(builder.update(markers, stamp_of(time_ns)).encode())
        _check_scene(scene, markers, time_ns)


def test_only_what_a_client_subscribes_to_is_made(monkeypatch: pytest.MonkeyPatch) -> None:
    # No client: no message is made or sent. A client of the transforms only: only they are
    # made, and only they arrive.
    pytest.importorskip('foxglove')
    from websockets.sync.client import connect

    from snakebot_ros import foxglove_view

    made: list[str] = []
    update, transforms = foxglove_view.SceneBuilder.update, foxglove_view.frame_transforms
    monkeypatch.setattr(foxglove_view.SceneBuilder, 'update', lambda self, *args: (
        made.append('scene'), update(self, *args))[1])
    monkeypatch.setattr(foxglove_view, 'frame_transforms', lambda *args: (
        made.append('tf'), transforms(*args))[1])
    stream = foxglove_view.FoxgloveView(0, [], ROBOT)
    try:
        _, trial = _trial()
        for view in trial:
            stream.publish(view)
        assert made == [] and not stream.wanted()
        with connect(f'ws://127.0.0.1:{stream.port}', subprotocols=['foxglove.sdk.v1'],
                     open_timeout=10) as ws:
            channels = _advertised(ws)
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': 7, 'channelId': channels['/tf']['id']}]}))
            deadline = time.monotonic() + 10
            while not stream.wanted() and time.monotonic() < deadline:
                time.sleep(0.01)
            for view in trial:
                stream.publish(view)
            got = []
            while len(got) < len(trial):
                message = ws.recv(timeout=10)
                if isinstance(message, bytes):
                    got.append(struct.unpack_from('<BI', message))
    finally:
        stream.close()
    assert made == ['tf'] * len(trial)
    assert got == [(1, 7)] * len(trial)  # message data of subscription 7, the transforms


def test_sim_node_streams_the_scene_to_foxglove(graph: Any) -> None:
    port = _free_port()
    sim = graph.sim('--genome', str(SIDEWINDER), '--mode', 'realtime', '--duration', '0',
                    '--scene', 'corridor', '--markers-hz', '25', '--foxglove', str(port))
    got = asyncio.run(_collect(f'ws://127.0.0.1:{port}', time.monotonic() + 90, 10))
    assert f'Foxglove on ws://127.0.0.1:{port}' in sim.log()
    assert len(got.get('/tf', [])) >= 10 and len(got.get('/snakebot/scene', [])) >= 10, (
        sim.log())
    transforms = decode_transforms(got['/tf'][-1][1])
    assert [child for _, child, _ in transforms] == [segment_link(i) for i in range(15)]
    assert {parent for parent, _, _ in transforms} == {'world'}
    # A robot on the ground, one spacing between joint points (0.045 m), moving.
    origins = np.array([t for _, _, t in transforms])
    steps = np.linalg.norm(np.diff(origins[1:], axis=0), axis=1)
    np.testing.assert_allclose(steps, ROBOT.spacing_m, atol=2e-3)
    first = np.array(decode_transforms(got['/tf'][0][1])[0][2])
    assert np.linalg.norm(origins[0] - first) > 0.0
    scenes = [decode_scene(payload) for _, payload in got['/snakebot/scene']]
    entities = scenes[-1]
    assert entities['segments/0'] == {9: 14} and entities['segments/1'] == {9: 1}  # spheres
    assert any(entities.get(f'rays/{i}') == {11: 1} for i in range(3))  # line lists
    assert {11: 1} in [scene.get('path/0') for scene in scenes]
    # The walls, which never move, come with the client's first scene, and not with each.
    walls = [name for name in scenes[0] if name.startswith('walls/')]
    assert len(walls) == len(load_scene('corridor', length_m=ROBOT.length_m).boxes)
    assert not [name for name in scenes[1] if name.startswith('walls/')]


def test_evaluate_plays_the_trial_to_a_foxglove_client(tmp_path: Path) -> None:
    process = subprocess.Popen(
        [sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome', str(SIDEWINDER),
         '--scene', 'open', '--engine', 'mujoco', '--duration', '1', '--json',
         '--foxglove', '0'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=REPO)
    try:
        assert process.stdout is not None and process.stderr is not None
        line = process.stdout.readline()
        while not line.startswith('{'):  # an engine's own banner may come first
            line = process.stdout.readline()
        printed = json.loads(line)
        port = None
        while port is None:
            announced = process.stderr.readline()
            assert announced, 'evaluate ended without announcing its Foxglove server'
            port = re.search(r'ws://127\.0\.0\.1:(\d+)', announced)
        got = asyncio.run(_collect(f'ws://127.0.0.1:{port.group(1)}',
                                   time.monotonic() + 60, 25))
        assert process.wait(timeout=60) == 0
    finally:
        process.kill()
    config = TrialConfig(scene='open', periods=25)
    offline = run_trial(load_genome(SIDEWINDER), replace_engine(config, 'mujoco'))
    assert printed['fitness'] == offline.summary()['fitness']
    trace = offline.trace
    assert trace is not None
    # The whole trial, one view a period, in real time (25 Hz), with the head's transform at
    # the recorded head position.
    assert len(got['/tf']) == len(got['/snakebot/scene']) == 25
    heads = np.array([decode_transforms(payload)[0][2] for _, payload in got['/tf']])
    np.testing.assert_allclose(heads, trace.positions[:, 0], atol=1e-12)
    times = np.array([log_time for log_time, _ in got['/tf']]) / 1e9
    assert 0.6 < times[-1] - times[0] < 3.0
    assert not [name for name in decode_scene(got['/snakebot/scene'][0][1])
                if name.startswith('walls/')]  # the open plane has none


def replace_engine(config: TrialConfig, engine: str) -> TrialConfig:
    from dataclasses import replace

    return replace(config, physics=replace(config.physics, engine=engine))
