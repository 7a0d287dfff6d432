"""Trials and generations as rosbag2 bags in MCAP storage, written and read with rosbags.

A recorded trial holds the four live topics of SPEC section 7, stamped with the trial's time
(``/clock``, ``/snakebot/joint_states``, ``/snakebot/lrf``, ``/snakebot/joint_commands``), so
that ``ros2 bag play`` replays it to the same consumers as the sim, plus the project's own
messages, defined in ``msg_defs/*.msg`` and stored with their definitions in the MCAP file:

- ``/snakebot/trial/steps`` (``snakebot_ros/msg/TrialStep``): per period, the rest of the trace
  (centre of mass, sphere centres, exact raw and held readings, firings, wall contacts);
- ``/snakebot/trial/summary`` (``snakebot_ros/msg/TrialSummary``): the outcome, once, at the end;
- ``/snakebot/evolution/generation`` (``snakebot_ros/msg/GenerationStats``): one per generation.

So that a viewer (Foxglove, RViz through ``ros2 bag play``) draws a recorded trial as the moving
robot, the bag also holds its 3-D view (:mod:`snakebot_ros.views`): ``/robot_description``
(std_msgs/String, the URDF at the genome's LRF orientation, once, latched), ``/tf``
(tf2_msgs/TFMessage: per period one transform per segment, ``world`` to ``segment_ii``) and
``/snakebot/markers`` (visualization_msgs/MarkerArray, every :data:`MARKERS_EVERY` periods).

:func:`read_trial_bag` turns a recorded trial back into a :class:`TrialResult` with its trace.
Pure Python: no ROS installation is needed, only rosbags.
"""
from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from rosbags.interfaces import (MessageDefinitionFormat, Qos, QosDurability, QosHistory,
                                QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from snakebot_ros import views
from snakebot_ros.config import NOMINAL_WORLD, TrialConfig, WorldVariation
from snakebot_ros.description import ROBOT_DESCRIPTION_TOPIC, robot_urdf, segment_rotations
from snakebot_ros.genome import Genome, genome_from_dict
from snakebot_ros.perturb import PerturbationError, world_from_dict, world_to_dict
from snakebot_ros.scene import SIDES, Scene, SceneError, load_scene
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.sim.fitness import path_length_m
from snakebot_ros.sim.trial import Trace, TrialResult
from snakebot_ros.topics import (CLOCK_TOPIC, CLOCK_TYPE, COMMAND_TYPE, COMMANDS_TOPIC,
                                 DESCRIPTION_TYPE, JOINT_NAMES, JOINT_STATE_TYPE,
                                 JOINT_STATES_TOPIC, LASER_SCAN_TYPE, LRF_FRAME, LRF_TOPIC,
                                 MARKERS_TOPIC, MARKERS_TYPE, N_COMMANDS, TF_TOPIC, TF_TYPE,
                                 stamp_ns, stamp_parts)

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

PACKAGE = 'snakebot_ros'
MESSAGES = ('TrialSummary', 'TrialStep', 'GenerationStats')
"""The project's messages, each defined in ``msg_defs/NAME.msg`` as ``snakebot_ros/msg/NAME``."""
SUMMARY_TYPE = f'{PACKAGE}/msg/TrialSummary'
STEP_TYPE = f'{PACKAGE}/msg/TrialStep'
GENERATION_TYPE = f'{PACKAGE}/msg/GenerationStats'
SUMMARY_TOPIC = '/snakebot/trial/summary'
STEPS_TOPIC = '/snakebot/trial/steps'
GENERATION_TOPIC = '/snakebot/evolution/generation'
BAG_VERSION: Literal[9] = 9
"""rosbag2 metadata version that Jazzy's ``ros2 bag`` writes."""
TRIAL_TOPICS: dict[str, str] = {
    CLOCK_TOPIC: CLOCK_TYPE, JOINT_STATES_TOPIC: JOINT_STATE_TYPE, LRF_TOPIC: LASER_SCAN_TYPE,
    COMMANDS_TOPIC: COMMAND_TYPE, STEPS_TOPIC: STEP_TYPE, SUMMARY_TOPIC: SUMMARY_TYPE,
}
"""Topics of a recorded trial and their message types: what reading one needs."""
VIEW_TOPICS: dict[str, str] = {
    ROBOT_DESCRIPTION_TOPIC: DESCRIPTION_TYPE, TF_TOPIC: TF_TYPE, MARKERS_TOPIC: MARKERS_TYPE,
}
"""The 3-D view of a recorded trial, for viewers (a bag without them still reads back)."""
MARKERS_EVERY = 5
"""A bag's markers come every this many periods (5 Hz), its transforms every period."""
LATCHED = Qos(history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE,
              durability=QosDurability.TRANSIENT_LOCAL, deadline=QosTime(0, 0),
              lifespan=QosTime(0, 0), liveliness=QosLiveliness.AUTOMATIC,
              liveliness_lease_duration=QosTime(0, 0), avoid_ros_namespace_conventions=False)
"""``/robot_description``'s QoS, so that ``ros2 bag play`` offers it as ``sim_node`` does."""


class BagError(ValueError):
    """A bag that cannot be read as a recorded trial; the message names the bag and why."""


# -- message definitions ------------------------------------------------------------------------
def _candidate_dirs() -> Iterator[Path]:
    here = Path(__file__).resolve()
    # A source checkout or an editable install: msg_defs/ sits next to the package.
    yield here.parent.parent / 'msg_defs'
    # A colcon or pip install puts data files in PREFIX/share/snakebot_ros; the module lives
    # in PREFIX/lib/pythonX.Y/site-packages/snakebot_ros, so PREFIX is one of its parents.
    for parent in here.parents:
        yield parent / 'share' / PACKAGE / 'msg_defs'
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            yield Path(prefix) / 'share' / PACKAGE / 'msg_defs'
    yield Path(sys.prefix) / 'share' / PACKAGE / 'msg_defs'


def msg_defs_dir() -> Path:
    """The directory holding the project's ``.msg`` files, wherever the package was installed.

    Looked for next to the package (source checkout, editable install), under the install
    prefix (colcon, pip), then under the ``AMENT_PREFIX_PATH`` prefixes and ``sys.prefix``.
    """
    tried: list[str] = []
    for directory in _candidate_dirs():
        if all((directory / f'{name}.msg').is_file() for name in MESSAGES):
            return directory
        tried.append(str(directory))
    raise FileNotFoundError(f'the {PACKAGE} message definitions ({", ".join(MESSAGES)}) are '
                            f'in none of: {", ".join(dict.fromkeys(tried))}')


@lru_cache(maxsize=8)
def typestore(stored: tuple[tuple[str, str], ...] = ()) -> Typestore:
    """Jazzy's message types plus the project's, read from :func:`msg_defs_dir`, or as a bag
    stored them (``stored``: (type name, its definition) pairs, so that a bag written by an
    earlier version, with fewer fields, reads as it was written)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    directory = msg_defs_dir()
    types: dict[str, Any] = {}
    for name in MESSAGES:
        kind = f'{PACKAGE}/msg/{name}'
        text = dict(stored).get(kind) or (directory / f'{name}.msg').read_text(encoding='utf-8')
        types.update(get_types_from_msg(text, kind))
    store.register(types)
    return store


def _stored_definitions(connections: Iterable[Any]) -> tuple[tuple[str, str], ...]:
    """The project's message definitions as a bag's connections carry them (the message's
    own part, before its dependencies)."""
    found: dict[str, str] = {}
    for connection in connections:
        msgdef = getattr(connection, 'msgdef', None)
        if (connection.msgtype.startswith(f'{PACKAGE}/msg/') and msgdef is not None
                and msgdef.data and msgdef.format == MessageDefinitionFormat.MSG):
            found[connection.msgtype] = re.split(r'^=+$', msgdef.data, maxsplit=1,
                                                 flags=re.MULTILINE)[0]
    return tuple(sorted(found.items()))


# -- writing ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GenerationRecord:
    """One generation's statistics as :data:`GENERATION_TYPE` holds them."""

    run: int
    seed: int
    generation: int
    best: float
    mean: float
    median: float
    best_size: int
    evaluations: int
    seconds: float
    """Wall time of the generation. Seconds."""
    blew_up: int = 0
    failed: int = 0
    stop: str = ''
    """Why the run ends after this generation, or empty."""
    best_genome_json: str = ''

    @classmethod
    def from_stats(cls, stats: Any, *, run: int, seed: int, stop: str = '',
                   best_genome: Genome | None = None) -> GenerationRecord:
        """From an evolution ``GenerationStats`` row (any object with its attributes)."""
        genome_json = '' if best_genome is None else json.dumps(best_genome.to_dict())
        return cls(run=run, seed=seed, generation=int(stats.generation), best=float(stats.best),
                   mean=float(stats.mean), median=float(stats.median),
                   best_size=int(stats.best_size), evaluations=int(stats.evaluations),
                   seconds=float(stats.seconds), blew_up=int(getattr(stats, 'blew_up', 0)),
                   failed=int(getattr(stats, 'failed', 0)), stop=stop,
                   best_genome_json=genome_json)


def _scene_of(config: TrialConfig) -> Scene | None:
    """The trial's scene, for the markers' walls; None (no walls drawn) when it cannot be read
    again: a bag never fails for its picture."""
    try:
        return load_scene(config.scene, length_m=config.robot.length_m)
    except (SceneError, OSError):
        return None


class BagWriter:
    """A new rosbag2 bag in MCAP storage, written message by message (a context manager).

    Refuses a path that exists: a bag is a record, never overwritten.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.store = typestore()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[str, Any] = {}
        self._writer.open()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``."""
        self._writer.close()

    def write(self, topic: str, msgtype: str, message: object, time_ns: int) -> None:
        """Serialize ``message`` (a typestore message of ``msgtype``) on ``topic``."""
        connection = self._connections.get(topic)
        if connection is None:
            qos = (LATCHED,) if topic == ROBOT_DESCRIPTION_TOPIC else ()
            connection = self._writer.add_connection(topic, msgtype, typestore=self.store,
                                                     offered_qos_profiles=qos)
            self._connections[topic] = connection
        self._writer.write(connection, time_ns, self.store.serialize_cdr(message, msgtype))

    def _time(self, time_ns: int) -> Any:
        sec, nanosec = stamp_parts(time_ns)
        return self.store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)

    def _header(self, time_ns: int, frame_id: str = '') -> Any:
        return self.store.types['std_msgs/msg/Header'](stamp=self._time(time_ns),
                                                       frame_id=frame_id)

    def write_trial(self, result: TrialResult, *, genome: ControllerSpec,
                    config: TrialConfig = TrialConfig(), start_ns: int = 0,
                    scene: Scene | None = None) -> None:
        """All periods of ``result``'s trace, then its summary; period k at ``start_ns + k T``;
        and the trial's 3-D view (:meth:`write_views`).

        ``genome`` gives the LaserScan's ``range_max`` and the sensors' mounting, and is stored
        in the summary; ``scene`` (default: ``config.scene``'s) gives the walls.
        """
        trace = result.trace
        if trace is None:
            raise ValueError('the trial result has no trace to record')
        self.write_views(trace, genome=genome, config=config, start_ns=start_ns,
                         scene=scene if scene is not None else _scene_of(config))
        types = self.store.types
        period_ns = config.period_ns
        range_m = genome.lrf.range_cm / 100.0
        empty = np.zeros(0)
        dim = types['std_msgs/msg/MultiArrayDimension'](label='joint', size=N_COMMANDS,
                                                        stride=N_COMMANDS)
        layout = types['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
        for k in range(len(trace.time_s)):
            time_ns = start_ns + k * period_ns
            self.write(CLOCK_TOPIC, CLOCK_TYPE, types[CLOCK_TYPE](clock=self._time(time_ns)),
                       time_ns)
            self.write(JOINT_STATES_TOPIC, JOINT_STATE_TYPE, types[JOINT_STATE_TYPE](
                header=self._header(time_ns), name=list(JOINT_NAMES),
                position=np.array(trace.joint_angles[k], dtype=np.float64), velocity=empty,
                effort=empty), time_ns)
            self.write(LRF_TOPIC, LASER_SCAN_TYPE, types[LASER_SCAN_TYPE](
                header=self._header(time_ns, LRF_FRAME), angle_min=0.0, angle_max=0.0,
                angle_increment=0.0, time_increment=0.0, scan_time=config.period_s,
                range_min=0.0, range_max=range_m,
                ranges=np.array(trace.raw_lrf[k], dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32)), time_ns)
            self.write(COMMANDS_TOPIC, COMMAND_TYPE, types[COMMAND_TYPE](
                layout=layout, data=np.array(trace.commands[k], dtype=np.float64)), time_ns)
            self.write(STEPS_TOPIC, STEP_TYPE, types[STEP_TYPE](
                stamp=self._time(time_ns), period=k,
                com_m=np.array(trace.com[k], dtype=np.float64),
                positions_m=np.array(trace.positions[k], dtype=np.float64).reshape(-1),
                raw_lrf_m=np.array(trace.raw_lrf[k], dtype=np.float64),
                held_lrf_m=np.array(trace.held_lrf[k], dtype=np.float64),
                fired=np.array(trace.fired[k], dtype=bool),
                contacts=np.array(trace.contacts[k], dtype=bool).reshape(-1)), time_ns)
        end_ns = start_ns + result.periods * period_ns
        contacts = result.wall_contacts
        self.write(SUMMARY_TOPIC, SUMMARY_TYPE, types[SUMMARY_TYPE](
            stamp=self._time(end_ns), fitness=float(result.fitness),
            distance_cm=float(result.distance_cm), reached_end=bool(result.reached_end),
            wall_contacts_left=int(contacts.get('left', 0)),
            wall_contacts_right=int(contacts.get('right', 0)),
            wall_contacts_back=int(contacts.get('back', 0)), periods=int(result.periods),
            duration_s=float(result.duration_s), blew_up=bool(result.blew_up),
            blow_up_reason=result.blow_up_reason, scene=result.scene,
            engine=result.engine, com_start_m=np.array(trace.com[0], dtype=np.float64),
            com_end_m=np.array(trace.com[len(trace.time_s)], dtype=np.float64),
            genome_json=json.dumps(genome.to_dict()),
            world_json='' if result.world.nominal else json.dumps(world_to_dict(result.world))),
            end_ns)

    def write_views(self, trace: Trace, *, genome: ControllerSpec, config: TrialConfig,
                    start_ns: int, scene: Scene | None) -> None:
        """The trial's 3-D view: the URDF once, a ``/tf`` of every segment each period, and
        the markers (:func:`snakebot_ros.views.markers`) every :data:`MARKERS_EVERY`."""
        types = self.store.types
        robot = config.robot
        self.write(ROBOT_DESCRIPTION_TOPIC, DESCRIPTION_TYPE, types[DESCRIPTION_TYPE](
            data=robot_urdf(robot, genome.lrf.orientation_deg)), start_ns)
        stamped = types['geometry_msgs/msg/TransformStamped']
        transform = types['geometry_msgs/msg/Transform']
        vector = types['geometry_msgs/msg/Vector3']
        quaternion = types['geometry_msgs/msg/Quaternion']
        for k in range(len(trace.time_s)):
            time_ns = start_ns + k * config.period_ns
            header = self._header(time_ns, views.WORLD_FRAME)
            positions = trace.positions[k]
            frames = views.segment_transforms(
                positions, segment_rotations(positions, trace.joint_angles[k], robot), robot)
            self.write(TF_TOPIC, TF_TYPE, types[TF_TYPE](transforms=[
                stamped(header=header, child_frame_id=child, transform=transform(
                    translation=vector(x=x, y=y, z=z),
                    rotation=quaternion(x=qx, y=qy, z=qz, w=qw)))
                for child, (x, y, z), (qx, qy, qz, qw) in zip(
                    frames.child_frames, frames.translations.tolist(),
                    frames.rotations.tolist(), strict=True)]), time_ns)
        mounting = LrfMounting.from_genes(genome.lrf.orientation_deg, genome.lrf.range_cm,
                                          robot.radius_m)
        walls = ([] if scene is None else
                 [self._marker(spec, 0) for spec in views.wall_markers(scene)])
        for view in views.trace_views(trace, mounting, robot, every=MARKERS_EVERY):
            time_ns = start_ns + view.time_ns
            for wall in walls:
                wall.header.stamp = self._time(time_ns)
            self.write(MARKERS_TOPIC, MARKERS_TYPE, types[MARKERS_TYPE](markers=[
                self._marker(spec, time_ns) for spec in views.markers(view, robot)] + walls),
                time_ns)

    def _marker(self, spec: views.Marker, time_ns: int) -> Any:
        """A view's marker as the typestore's ``visualization_msgs/msg/Marker``."""
        types = self.store.types
        point, color = types['geometry_msgs/msg/Point'], types['std_msgs/msg/ColorRGBA']
        kind = types['visualization_msgs/msg/Marker']
        empty = spec.empty
        r, g, b, a = spec.colors[0].tolist()
        x, y, z = (float(v) for v in spec.position)
        sx, sy, sz = (float(v) for v in spec.scale)
        points = [] if empty else [point(x=px, y=py, z=pz) for px, py, pz in spec.points.tolist()]
        colors = ([] if empty or len(spec.colors) == 1 else
                  [color(r=cr, g=cg, b=cb, a=ca) for cr, cg, cb, ca in spec.colors.tolist()])
        no_bytes = np.zeros(0, dtype=np.uint8)
        return kind(
            header=self._header(time_ns, views.WORLD_FRAME), ns=spec.ns, id=spec.id,
            type=spec.type, action=views.DELETE if empty else views.ADD,
            pose=types['geometry_msgs/msg/Pose'](
                position=point(x=x, y=y, z=z),
                orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            scale=types['geometry_msgs/msg/Vector3'](x=sx, y=sy, z=sz),
            color=color(r=r, g=g, b=b, a=a),
            lifetime=types['builtin_interfaces/msg/Duration'](sec=0, nanosec=0),
            frame_locked=False, points=points, colors=colors, texture_resource='',
            texture=types['sensor_msgs/msg/CompressedImage'](
                header=self._header(0), format='', data=no_bytes),
            uv_coordinates=[], text='', mesh_resource='',
            mesh_file=types['visualization_msgs/msg/MeshFile'](filename='', data=no_bytes),
            mesh_use_embedded_materials=False)

    def write_generation(self, record: GenerationRecord, time_ns: int) -> None:
        """One generation's statistics on :data:`GENERATION_TOPIC`."""
        self.write(GENERATION_TOPIC, GENERATION_TYPE, self.store.types[GENERATION_TYPE](
            run=record.run, seed=record.seed, generation=record.generation, best=record.best,
            mean=record.mean, median=record.median, best_size=record.best_size,
            evaluations=record.evaluations, seconds=record.seconds, blew_up=record.blew_up,
            failed=record.failed, stop=record.stop, best_genome_json=record.best_genome_json),
            time_ns)


def write_trial_bag(path: str | os.PathLike[str], result: TrialResult, *, genome: ControllerSpec,
                    config: TrialConfig = TrialConfig(),
                    generation: GenerationRecord | None = None,
                    scene: Scene | None = None) -> Path:
    """Record one trial (with its trace and its 3-D view) as a new bag at ``path``; return the
    path.

    ``generation``, when given, is stored too: the evolver's bag of a generation's best trial.
    ``scene`` gives the walls of the markers (default: ``config.scene``'s).
    """
    with BagWriter(path) as bag:
        bag.write_trial(result, genome=genome, config=config, scene=scene)
        if generation is not None:
            bag.write_generation(generation, result.periods * config.period_ns)
    return Path(path)


# -- reading ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RecordedTrial:
    """A trial read back from a bag."""

    result: TrialResult
    """The outcome, with the whole trace."""
    genome: ControllerSpec
    """The controller the trial ran, of either kind (a GP genome or a steered gait)."""
    generations: tuple[GenerationRecord, ...]
    """Generation statistics stored in the bag (the evolver's bags), oldest first."""


def bag_problem(bag: Path, error: Exception) -> str:
    """One line saying why the bag at ``bag`` cannot be read (rosbags' own message spans
    several lines when ``metadata.yaml`` is damaged): the metadata file that is not YAML,
    where, or the first line of the reader's message."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import MarkedYAMLError, YAMLError

    metadata = bag / 'metadata.yaml'
    cut = 'cut off or changed after it was written'
    try:
        loaded = YAML(typ='safe').load(metadata.read_text(encoding='utf-8'))
    except MarkedYAMLError as damaged:
        mark = damaged.problem_mark
        where = f' at line {mark.line + 1} column {mark.column + 1}' if mark else ''
        return (f'{metadata}: damaged bag metadata, not valid YAML{where} '
                f'({damaged.problem or damaged.context}): {cut}')
    except (YAMLError, UnicodeDecodeError) as damaged:
        first = ' '.join(str(damaged).split())
        return f'{metadata}: damaged bag metadata, not valid YAML ({first}): {cut}'
    except OSError:
        loaded = None
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    reason = lines[0] if lines else type(error).__name__
    if metadata.is_file() and (not isinstance(loaded, dict) or not isinstance(
            loaded.get('rosbag2_bagfile_information'), dict) or 'metadata key' in reason):
        return f'{metadata}: damaged bag metadata ({reason}): {cut}'
    return f'{bag}: cannot read the bag: {reason}'


def bag_topics(path: str | os.PathLike[str]) -> dict[str, str]:
    """The topics of a bag and their message types."""
    with Reader(Path(path)) as reader:
        return {connection.topic: connection.msgtype for connection in reader.connections}


def _messages(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """The messages of the trial's and the generations' topics (the views are for viewers)."""
    found: dict[str, list[tuple[int, Any]]] = {}
    with Reader(path) as reader:
        wanted = [c for c in reader.connections if c.topic not in VIEW_TOPICS]
        store = typestore(_stored_definitions(wanted))
        for connection, time_ns, raw in reader.messages(connections=wanted):
            found.setdefault(connection.topic, []).append(
                (time_ns, store.deserialize_cdr(raw, connection.msgtype)))
    return found


def _generation(msg: Any) -> GenerationRecord:
    return GenerationRecord(
        run=int(msg.run), seed=int(msg.seed), generation=int(msg.generation),
        best=float(msg.best), mean=float(msg.mean), median=float(msg.median),
        best_size=int(msg.best_size), evaluations=int(msg.evaluations),
        seconds=float(msg.seconds), blew_up=int(msg.blew_up), failed=int(msg.failed),
        stop=str(msg.stop), best_genome_json=str(msg.best_genome_json))


def read_generations(path: str | os.PathLike[str]) -> list[GenerationRecord]:
    """The generation statistics stored in a bag, in the order written."""
    return [_generation(msg) for _, msg in _messages(Path(path)).get(GENERATION_TOPIC, [])]


def _joint_angles(msg: Any) -> np.ndarray:
    index = {name: i for i, name in enumerate(msg.name)}
    return np.asarray(msg.position, dtype=np.float64)[[index[name] for name in JOINT_NAMES]]


def _world(text: str, source: str) -> WorldVariation:
    """The world a summary's ``world_json`` names (nominal when empty)."""
    if not text:
        return NOMINAL_WORLD
    try:
        return world_from_dict(json.loads(text), source=f'{source}: world_json')
    except PerturbationError as error:
        raise BagError(str(error)) from None
    except json.JSONDecodeError as error:
        raise BagError(f'{source}: world_json: not JSON ({error})') from None


def _readings(recorded: float, distance_cm: float, trace: Trace, genome: ControllerSpec,
              blew_up: bool) -> dict[str, Any]:
    """Both fitness readings of a recorded trial: the summary holds the one it was scored by
    (the genome's); the other follows from the two lengths, since both readings are 150 x a
    length / the same goal distance. A blow-up scores 0 by both."""
    reading = genome.fitness_reading
    if blew_up:
        return {'fitness_reading': reading}
    path_cm = 100.0 * path_length_m(trace.com)
    own, other = (path_cm, distance_cm) if reading == 'path' else (distance_cm, path_cm)
    derived = recorded * other / own if own else 0.0
    by_path = reading == 'path'
    return {'fitness_reading': reading, 'path_cm': path_cm,
            'fitness_path': recorded if by_path else derived,
            'fitness_displacement': derived if by_path else recorded}


def _recorded_controller(data: object, source: str) -> ControllerSpec:
    """The controller a bag's summary stores, of either kind (SPEC 10): a GP genome read with
    no range bound (the bag's own record), a steered gait as its reader checks it."""
    from snakebot_ros.sim.controllers.base import KINDS

    if isinstance(data, dict) and KINDS.get(str(data.get('format'))) == 'steered':
        from snakebot_ros.sim.controllers.steered import steered_from_dict
        return steered_from_dict(data, source=source)
    return genome_from_dict(data, source=source, max_range_cm=float('inf'))


def read_trial_bag(path: str | os.PathLike[str]) -> RecordedTrial:
    """Read a bag written by :func:`write_trial_bag` back into a result with its trace.

    Angles come from ``/snakebot/joint_states``, commands from ``/snakebot/joint_commands`` and
    the rest of the trace from the project's messages, so the trace equals the recorded one.
    """
    bag = Path(path)
    try:
        found = _messages(bag)
    except (ReaderError, OSError) as error:
        raise BagError(bag_problem(bag, error)) from None
    missing = [topic for topic in TRIAL_TOPICS if topic not in found]
    if missing:
        raise BagError(f'{bag}: not a recorded trial: no {", ".join(missing)}')
    steps = [msg for _, msg in found[STEPS_TOPIC]]
    counts = {topic: len(found[topic]) for topic in (JOINT_STATES_TOPIC, COMMANDS_TOPIC)}
    if any(count != len(steps) for count in counts.values()):
        raise BagError(f'{bag}: {len(steps)} trial steps but {counts}')
    summary = found[SUMMARY_TOPIC][-1][1]
    n_sides = len(SIDES)
    positions = np.array([np.asarray(s.positions_m, dtype=np.float64).reshape(-1, 3)
                          for s in steps]).reshape(len(steps), -1, 3)
    n_segments = positions.shape[1]
    trace = Trace(
        time_s=np.array([stamp_ns(s.stamp.sec, s.stamp.nanosec) / 1e9 for s in steps]),
        com=np.array([np.asarray(s.com_m, dtype=np.float64) for s in steps]
                     + [np.asarray(summary.com_end_m, dtype=np.float64)]),
        positions=positions,
        joint_angles=np.array([_joint_angles(msg) for _, msg in found[JOINT_STATES_TOPIC]]
                              ).reshape(len(steps), N_COMMANDS),
        commands=np.array([np.asarray(msg.data, dtype=np.float64)
                           for _, msg in found[COMMANDS_TOPIC]]).reshape(len(steps), N_COMMANDS),
        raw_lrf=np.array([np.asarray(s.raw_lrf_m, dtype=np.float64) for s in steps]
                         ).reshape(len(steps), n_segments),
        held_lrf=np.array([np.asarray(s.held_lrf_m, dtype=np.float64) for s in steps]
                          ).reshape(len(steps), n_segments),
        fired=np.array([np.asarray(s.fired, dtype=bool) for s in steps]
                       ).reshape(len(steps), n_segments),
        contacts=np.array([np.asarray(s.contacts, dtype=bool).reshape(-1, n_sides)
                           for s in steps]).reshape(len(steps), n_segments, n_sides))
    contacts = {side: int(getattr(summary, f'wall_contacts_{side}')) for side in SIDES}
    genome = _recorded_controller(json.loads(summary.genome_json), f'{bag} (summary)')
    result = TrialResult(
        fitness=float(summary.fitness), distance_cm=float(summary.distance_cm),
        reached_end=bool(summary.reached_end), wall_contacts=contacts,
        periods=int(summary.periods), duration_s=float(summary.duration_s),
        blew_up=bool(summary.blew_up), blow_up_reason=str(summary.blow_up_reason),
        scene=str(summary.scene), engine=str(getattr(summary, 'engine', '')), trace=trace,
        world=_world(str(getattr(summary, 'world_json', '')), f'{bag} (summary)'),
        **_readings(float(summary.fitness), float(summary.distance_cm), trace, genome,
                    bool(summary.blew_up)))
    generations = tuple(_generation(msg) for _, msg in found.get(GENERATION_TOPIC, []))
    return RecordedTrial(result=result, genome=genome, generations=generations)

