"""``sim_node``: the simulated Snakebot on the ROS graph (SPEC section 7).

Publishes ``/snakebot/joint_states``, ``/snakebot/lrf`` (15 raw readings), ``/snakebot/imu``
(the IMU of one segment, :mod:`snakebot_ros.sensing.imu`, as a robot's IMU reports it: the one
the controller file names, else the middle one) and ``/clock`` (the trial's time, which also
stamps the others), and applies ``/snakebot/joint_commands``. With ``--genome FILE`` (a GP
genome or a steered gait) the sensors are mounted as the file's controller declares, and the
trial runs on the engine, in the scene and world, and is scored by the reading, that the file
records (unless told otherwise). Every ray is cast and published every period, so a controller
may read them all (a steered gait's ``every_period`` sampling) or sample them (a genome's, or
``held``). At start
it publishes the robot's URDF, with the frames of the range finders it simulates, on
``/robot_description`` (latched: transient local, so a later subscriber gets it too).

- ``realtime``: one 40 ms period per 40 ms of wall clock, with the latest valid command.
- ``lockstep``: one period per command received, as fast as the two nodes go. The state of
  period k is published, the controller answers it, the sim steps and publishes period k + 1:
  the same sequence as the offline trial, so the fitness is the same. While it waits, the sim
  publishes its state again when a subscriber appears and every ``RESEND_S``, so a controller
  that starts late, or restarts, picks the trial up where it is.

``/snakebot/reset`` (std_srvs/Trigger) rebuilds the world and starts a new trial at time 0.
The start line and the ``trial over`` line name the world (nominal, or the perturbed world of
``--world`` and its set) and the limp and stuck actuators. A second publisher on
``/snakebot/joint_commands`` (another controller, or another graph on the same domain) is
warned of: its commands would mix into the trial.

Every ``markers_hz`` of trial time, while anyone subscribes, it publishes the 3-D scene on
``/snakebot/markers`` (visualization_msgs/MarkerArray in the ``world`` frame: the segments, the
LRF rays with their hit points and firings, the walls, the centre-of-mass path;
:mod:`snakebot_ros.views`), and with ``--foxglove`` streams the same scene to Foxglove
(:mod:`snakebot_ros.foxglove_view`). Every option is also a ROS parameter (``PARAMETERS``).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.event_handler import (PublisherEventCallbacks, QoSPublisherMatchedInfo,
                                 QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, LaserScan
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from snakebot_ros.cli.common import (UsageError, genome_trial, load_controller_file,
                                     perturb_set_help, scene_help, with_engine,
                                     with_recorded_damage, world_words)
from snakebot_ros.config import RobotConfig, TrialConfig
from snakebot_ros.description import ROBOT_DESCRIPTION_TOPIC, robot_urdf, segment_link
from snakebot_ros.files import write_text
from snakebot_ros.genome import MIN_RANGE_CM, ORIENTATION_LIMITS_DEG
from snakebot_ros.perturb import DEFAULT_SET, load_perturbation_set
from snakebot_ros import views
from snakebot_ros.ros import messages, spinning
from snakebot_ros.sim.controllers.base import make_controller
from snakebot_ros.sim.result import readings_text
from snakebot_ros.sim.world import SimWorld
from snakebot_ros.scene import load_scene
from snakebot_ros.sensing.imu import DEFAULT_IMU_SEGMENT
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.topics import (CLOCK_TOPIC, COMMANDS_TOPIC, FOXGLOVE_PORT, IMU_TOPIC,
                                 JOINT_STATES_TOPIC, LRF_TOPIC, MARKERS_TOPIC, RESET_SERVICE,
                                 MessageError, check_command)

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

PROG = 'sim_node'
MODES = ('realtime', 'lockstep')
LATENCY_TICK_S = 0.002
"""How often delayed messages are looked at. Seconds."""
MARKERS_HZ = 5.0
"""Default rate of the 3-D views, in trial time. Hz."""
WALLS_EVERY_S = 5.0
"""The markers carry the walls at least this often, in trial time. Seconds."""
PATH_EVERY_S = 0.2
"""The markers carry the centre-of-mass path at most this often, in trial time (at 5 Hz with
every view; the path, up to 200 points, is most of a view's cost). Seconds."""
OFF = -1
"""``foxglove_port`` of no Foxglove stream."""
NOMINAL = -1
"""``world`` of the nominal world (no perturbation)."""
RESEND_S = 0.5
"""Lockstep: publish the waiting state again after this long without a command. Seconds."""
WARN_EVERY_S = 1.0
"""Shortest interval between two warnings of the same kind. Seconds."""
DESCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""``/robot_description``: published once and kept for late subscribers, as
robot_state_publisher does."""


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``sim_node``; each one is also the default of a ROS parameter."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Simulated Snakebot: publishes joint states, raw LRF readings, '
        f'the IMU of one segment ({IMU_TOPIC}: the one the controller file names, else '
        f'{DEFAULT_IMU_SEGMENT}) and /clock, and applies joint commands; publishes the URDF '
        'on /robot_description and '
        f'the 3-D scene on {MARKERS_TOPIC}. Every option is also a ROS parameter that '
        'overrides it unless it holds the default (--ros-args -p NAME:=VALUE or '
        '--params-file FILE): '
        + ', '.join(PARAMETERS) + '.')
    parser.add_argument('--genome', default='', metavar='FILE',
                        help='controller JSON file, a GP genome or a steered gait, whose LRF '
                        'orientation, range and threshold the sensors use (otherwise the lrf_* '
                        'parameters) and whose IMU segment the IMU is on')
    parser.add_argument('--scene', default='',
                        help=f"scene: {scene_help(None)} (default: the scene the file's "
                             'provenance records, else corridor)')
    parser.add_argument('--engine', default='', metavar='NAME',
                        help="physics engine: pybullet, mujoco or ode (default: the engine the "
                             "file's provenance records, else pybullet, the reference)")
    parser.add_argument('--perturb-set', default=DEFAULT_SET, metavar='FILE',
                        help=f'perturbation set that --world draws from: {perturb_set_help()}')
    parser.add_argument('--world', type=int, default=NOMINAL, metavar='SEED',
                        help='simulate the world this seed draws from the perturbation set '
                             '(masses, friction, servos, sensor noise and dropouts, actuation '
                             f'delay, start pose, corridor width); default ({NOMINAL}): the '
                             'nominal world')
    parser.add_argument('--latency-ms', type=float, default=0.0, metavar='MS',
                        help='publish each state and scan this long after it happens, as a '
                             'bus or a driver would (default 0)')
    parser.add_argument('--drop-rate', type=float, default=0.0, metavar='P',
                        help='lose each published state or scan with this probability '
                             '(seeded; default 0)')
    parser.add_argument('--start-on-command', action='store_true',
                        help='real time: hold the start pose (publishing it) until the first '
                             'command comes, then start the trial: a run that does not lose '
                             'its first periods to the controller starting up')
    parser.add_argument('--mode', choices=MODES, default='realtime',
                        help='realtime: 25 Hz on the wall clock (default); lockstep: one '
                             'period per command received')
    parser.add_argument('--duration', type=float, default=20.0, metavar='SECONDS',
                        help="trial length (default 20, the paper's); 0 runs until stopped")
    parser.add_argument('--summary', default='', metavar='FILE',
                        help='write the JSON summary of every finished trial to FILE')
    parser.add_argument('--exit-when-done', action='store_true',
                        help='exit (status 0) when the trial is over instead of waiting for '
                             f'{RESET_SERVICE}')
    parser.add_argument('--markers-hz', type=float, default=MARKERS_HZ, metavar='HZ',
                        help=f'publish the 3-D scene on {MARKERS_TOPIC} (and to Foxglove) '
                             f'this often in trial time (default {MARKERS_HZ:g}; 25: every '
                             'period; 0: never)')
    parser.add_argument('--foxglove', type=int, nargs='?', const=FOXGLOVE_PORT, default=OFF,
                        metavar='PORT', help='also stream the 3-D scene over the Foxglove '
                        f'WebSocket protocol on 127.0.0.1:PORT (default port {FOXGLOVE_PORT}; '
                        '0: any free port)')
    return parser


PARAMETERS = ('genome', 'mode', 'scene', 'engine', 'duration_s', 'perturb_set', 'world',
              'latency_ms', 'drop_rate', 'start_on_command', 'summary', 'exit_when_done',
              'markers_hz', 'foxglove_port', 'lrf_orientation_deg', 'lrf_range_cm',
              'lrf_threshold_deg')
"""The node's ROS parameters, in the order of ``config/snakebot.yaml``."""


@dataclass(frozen=True)
class Settings:
    """What the node runs with: its options, overridden by its ROS parameters, checked."""

    config: TrialConfig
    mode: str
    orientation_deg: float
    range_cm: float
    threshold_deg: float
    latency_s: float
    drop_rate: float
    start_on_command: bool
    summary: str
    exit_when_done: bool
    markers_hz: float
    foxglove_port: int
    imu_segment: int = DEFAULT_IMU_SEGMENT
    """The segment whose IMU is published: the controller's, else the middle one."""
    every_period: bool = False
    """Whether the controller reads every ray every period (the views show them all fired)."""
    note: str = ''
    """The one line saying what was taken from the genome's record ('' when nothing)."""
    world: str = 'nominal world'
    """The world in a few words (:func:`world_words`): the perturbed world and its set, the
    limp and stuck actuators; 'nominal world' for neither."""


def _settings(node: Node, options: argparse.Namespace) -> Settings:
    """Declare every parameter with its option as the default, read and check them.

    A parameter overrides its option, unless it holds the option's own default: so the shipped
    parameter file, which lists every parameter at its default, changes nothing that the
    options set. The ``lrf_*`` parameters override the genome's LRF likewise.
    """
    defaults = build_parser().parse_args([])

    def declare(name: str, option: Any, default: Any) -> Any:
        value = node.declare_parameter(name, option).value
        return option if value == default else value

    def declare_option(name: str, dest: str, kind: type) -> Any:
        return kind(declare(name, kind(getattr(options, dest)), kind(getattr(defaults, dest))))

    base = TrialConfig()
    robot = base.robot
    max_range_cm = robot.length_m * 100.0
    genome_path = declare_option('genome', 'genome', str)
    lrf = {'orientation': 0.0, 'range': max_range_cm, 'threshold': 0.0}
    genes = dict(lrf)
    genome: ControllerSpec | None = None
    imu_segment = DEFAULT_IMU_SEGMENT
    every_period = False
    if genome_path:
        genome = load_controller_file(genome_path, max_range_cm=max_range_cm)
        genes = {'orientation': genome.lrf.orientation_deg, 'range': genome.lrf.range_cm,
                 'threshold': genome.lrf.threshold_deg}
        # The segment the controller reads its IMU on, and whether it reads every ray every
        # period, as it declares them.
        controller = make_controller(genome, base)
        declared = controller.imu_segment
        imu_segment = DEFAULT_IMU_SEGMENT if declared is None else declared
        every_period = controller.lrf_wanted(np.zeros(2 * robot.n_joints)) is None
    mode = declare_option('mode', 'mode', str)
    scene_name = declare_option('scene', 'scene', str)
    engine = declare_option('engine', 'engine', str)
    duration_s = declare_option('duration_s', 'duration', float)
    perturb_set = declare_option('perturb_set', 'perturb_set', str)
    world = declare_option('world', 'world', int)
    latency_ms = declare_option('latency_ms', 'latency_ms', float)
    drop_rate = declare_option('drop_rate', 'drop_rate', float)
    start_on_command = declare_option('start_on_command', 'start_on_command', bool)
    summary = declare_option('summary', 'summary', str)
    exit_when_done = declare_option('exit_when_done', 'exit_when_done', bool)
    markers_hz = declare_option('markers_hz', 'markers_hz', float)
    foxglove_port = declare_option('foxglove_port', 'foxglove', int)
    orientation_deg, range_cm, threshold_deg = (
        float(declare(f'lrf_{name}_{unit}', float(genes[name]), float(lrf[name])))
        for name, unit in (('orientation', 'deg'), ('range', 'cm'), ('threshold', 'deg')))
    if mode not in MODES:
        raise UsageError(f'mode: expected one of {", ".join(MODES)}, got {mode!r}')
    if not 0.0 <= duration_s <= 86400.0 or not math.isfinite(duration_s):
        raise UsageError(f'duration: expected 0 <= seconds <= 86400, got {duration_s}')
    low, high = ORIENTATION_LIMITS_DEG
    if not low <= orientation_deg <= high:
        raise UsageError(f'lrf_orientation_deg: expected [{low:g}, {high:g}], got '
                         f'{orientation_deg}')
    if not MIN_RANGE_CM <= range_cm <= max_range_cm:
        raise UsageError(f'lrf_range_cm: expected [{MIN_RANGE_CM:g}, {max_range_cm:g}], got '
                         f'{range_cm}')
    if not -180.0 <= threshold_deg <= 180.0:
        raise UsageError(f'lrf_threshold_deg: expected [-180, 180], got {threshold_deg}')
    if not 0.0 <= latency_ms <= 1000.0:
        raise UsageError(f'latency_ms: expected 0 to 1000, got {latency_ms}')
    if not 0.0 <= drop_rate < 1.0:
        raise UsageError(f'drop_rate: expected a probability below 1, got {drop_rate}')
    if not 0.0 <= markers_hz <= 1000.0:
        raise UsageError(f'markers_hz: expected 0 to 1000, got {markers_hz}')
    if not OFF <= foxglove_port <= 65535:
        raise UsageError(f'foxglove_port: expected {OFF} (off), 0 (any free port) or a port '
                         f'up to 65535, got {foxglove_port}')
    if world < NOMINAL:
        raise UsageError(f'world: expected a seed >= 0, or {NOMINAL} for the nominal world, '
                         f'got {world}')
    base = replace(base, periods=round(duration_s / base.period_s))
    note = ''
    if genome is None:
        config = with_engine(replace(base, scene=scene_name or base.scene),
                             engine or base.physics.engine)
    else:
        # The genome's engine, scene, damage and fitness reading (the trial's summary scores
        # by it), unless a parameter says otherwise.
        config, note = genome_trial(PROG, genome, base, source=genome_path,
                                    engine=engine or None, scene=scene_name or None,
                                    flags={'fitness': ''})
    if world != NOMINAL:
        perturbations = load_perturbation_set(perturb_set)
        config = replace(config, world=with_recorded_damage(
            config, perturbations.draw(world, robot)))
        world_text = world_words(config, world, perturbations.name)
    else:
        world_text = world_words(config)
    return Settings(config=config, mode=mode, orientation_deg=orientation_deg,
                    range_cm=range_cm, threshold_deg=threshold_deg,
                    latency_s=latency_ms / 1000.0, drop_rate=drop_rate,
                    start_on_command=start_on_command, summary=summary,
                    exit_when_done=exit_when_done, markers_hz=markers_hz,
                    foxglove_port=foxglove_port, imu_segment=imu_segment,
                    every_period=every_period, note=note,
                    world=world_text or 'nominal world')


def _foxglove_view(port: int, walls: list[views.Marker], robot: RobotConfig) -> Any:
    """The Foxglove server of ``--foxglove``, or a :class:`UsageError` saying why not."""
    try:
        # Imported here: foxglove-sdk is needed only by those who stream.
        from snakebot_ros.foxglove_view import FoxgloveView
    except ImportError as error:
        raise UsageError(f'--foxglove needs the foxglove-sdk package ({error})') from None
    try:
        return FoxgloveView(port, walls, robot)
    except OSError as error:
        raise UsageError(f'--foxglove: {error}') from None


class _Views:
    """The 3-D views of the running trial: ``visualization_msgs/MarkerArray`` on
    :data:`MARKERS_TOPIC` every ``every`` periods while anyone subscribes, and the same scene
    to Foxglove with ``--foxglove``. With ``markers_hz`` 0 there is nothing: no publisher, no
    work in the period loop.

    The walls never move, and a viewer keeps a marker until told otherwise: they go with the
    first view, to every new subscriber's next one, and every :data:`WALLS_EVERY_S` of trial
    time (a viewer that was reset), not with every view; the path goes every
    :data:`PATH_EVERY_S` at most.
    """

    def __init__(self, node: Node, settings: Settings, world: SimWorld) -> None:
        config = settings.config
        self.every = (0 if settings.markers_hz == 0.0 else
                      max(1, round(1.0 / (settings.markers_hz * config.period_s))))
        self._last_k: int | None = None
        self.drawn = 0
        """Views drawn in this trial (published as markers, streamed to Foxglove, or both)."""
        self.foxglove: Any = None
        if settings.foxglove_port != OFF and not self.every:
            raise UsageError('--foxglove streams the views: markers_hz must be above 0')
        if not self.every:
            return
        robot = config.robot
        self._robot = robot
        self._tracker = views.ViewTracker(robot, world.mounting,
                                          math.radians(settings.threshold_deg),
                                          every_period=settings.every_period)
        walls = views.wall_markers(world.scene)
        self._arrays = messages.MarkerArrays(walls)
        self._walls_every = max(1, round(WALLS_EVERY_S / (self.every * config.period_s)))
        self._path_every = max(1, round(PATH_EVERY_S / (self.every * config.period_s)))
        self._walls_due = True
        self._views_since_walls = 0
        self._publisher = node.create_publisher(
            MarkerArray, MARKERS_TOPIC, messages.TOPIC_QOS,
            event_callbacks=PublisherEventCallbacks(matched=self._on_matched))
        if settings.foxglove_port != OFF:
            self.foxglove = _foxglove_view(settings.foxglove_port, walls, robot)

    def describe(self) -> str:
        """What the log's start line says of the views."""
        if not self.every:
            return '; no markers'
        text = f'; markers every {self.every} periods on {MARKERS_TOPIC}'
        if self.foxglove is not None:
            text += f'; Foxglove on ws://127.0.0.1:{self.foxglove.port}'
        return text

    def reset(self) -> None:
        """A new trial: sensing and the path start afresh."""
        self._last_k = None
        self.drawn = 0
        if self.every:
            self._tracker.reset()
            self._walls_due = True

    def on_state(self, world: SimWorld) -> None:
        """Take the state about to be published; draw it on a view period."""
        if not self.every or world.k == self._last_k:
            return  # off, or the same state published again
        self._last_k = world.k
        state = world.state
        self._tracker.update(state.joint_angles)
        if world.k % self.every:
            return
        ros = self._publisher.get_subscription_count() > 0
        fox = self.foxglove is not None and self.foxglove.wanted()
        if ros or fox:
            view = self._tracker.view(world.time_ns, state.positions, state.rotations,
                                      world.readings())
            path = self.drawn % self._path_every == 0
            if ros:
                walls = self._walls_due or self._views_since_walls >= self._walls_every
                self._publisher.publish(self._arrays.message(view, self._robot, walls=walls,
                                                             path=path))
                self._walls_due = False
                self._views_since_walls = 0 if walls else self._views_since_walls + 1
            if fox:
                self.foxglove.publish(view, path=path)
            self.drawn += 1

    def _on_matched(self, info: QoSPublisherMatchedInfo) -> None:
        if info.current_count_change > 0:
            self._walls_due = True  # a new subscriber has none yet

    def close(self) -> None:
        if self.foxglove is not None:
            self.foxglove.close()


class SimNode(Node):
    """The simulated robot: state and readings out, commands in."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__('sim_node')
        settings = _settings(self, options)
        config = settings.config
        robot = config.robot
        self._start_on_command = settings.start_on_command
        self._latency_s = settings.latency_s
        self._drop_rate = settings.drop_rate
        self._drop_rng = np.random.default_rng([config.world.noise_seed, 0xD809])
        # The IMU's losses are drawn apart, so the states and scans are lost as before it.
        self._imu_drop_rng = np.random.default_rng([config.world.noise_seed, 0xD809, 1])
        self._delayed: list[tuple[float, Any, Any]] = []
        self.config = config
        self.lockstep = settings.mode == 'lockstep'
        self.summary_path = Path(settings.summary) if settings.summary else None
        self.exit_when_done = settings.exit_when_done
        self.world_text = settings.world
        self.finished = Future()
        """Done when a trial is over and ``--exit-when-done`` was given."""
        scene = load_scene(config.scene, length_m=robot.length_m)
        mounting = LrfMounting.from_genes(settings.orientation_deg, settings.range_cm,
                                          robot.radius_m)
        # The IMU only observes the poses: keeping it changes no trial.
        self.world = SimWorld(config, mounting, scene, imu_segment=settings.imu_segment)
        self._imu_frame = segment_link(settings.imu_segment)
        self._command: np.ndarray | None = None
        self._last_publish = 0.0
        self._first_step_s: float | None = None

        matched = PublisherEventCallbacks(matched=self._on_matched)
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, messages.CLOCK_QOS)
        self._state_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC,
                                                messages.TOPIC_QOS, event_callbacks=matched)
        self._lrf_pub = self.create_publisher(LaserScan, LRF_TOPIC, messages.TOPIC_QOS,
                                              event_callbacks=matched)
        self._imu_pub = self.create_publisher(Imu, IMU_TOPIC, messages.TOPIC_QOS)
        self.create_subscription(
            Float64MultiArray, COMMANDS_TOPIC, self._on_command, messages.TOPIC_QOS,
            event_callbacks=SubscriptionEventCallbacks(matched=self._on_commanders))
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        # Kept on the node: a latched message lives as long as its publisher.
        self._description_pub = self.create_publisher(String, ROBOT_DESCRIPTION_TOPIC,
                                                      DESCRIPTION_QOS)
        self._description_pub.publish(String(data=robot_urdf(robot, settings.orientation_deg)))
        self._views = _Views(self, settings, self.world)
        if self.lockstep:
            self.create_timer(RESEND_S / 2, self._resend)
        else:
            self.create_timer(config.period_s, self._tick)
        if self._latency_s > 0.0:
            self.create_timer(LATENCY_TICK_S, self._release)
        if settings.note:
            self.get_logger().info(settings.note)
        self.get_logger().info(
            f'{settings.mode} trial of {config.duration_s:g} s in scene {scene.name!r} on '
            f'{config.physics.engine}, {settings.world}; LRF '
            f'orientation {settings.orientation_deg:g} deg, range {settings.range_cm:g} cm; '
            f'IMU on {self._imu_frame}' + self._views.describe())
        self._publish_state()

    # -- publishing -----------------------------------------------------------------------------
    def _publish_state(self) -> None:
        world = self.world
        now_ns = world.time_ns
        # What the controller needs goes first; /clock last, while the controller computes.
        for publisher, message, drops in (
                (self._state_pub, messages.joint_state_msg(world.state, now_ns),
                 self._drop_rng),
                (self._lrf_pub, messages.laser_scan_msg(
                    world.readings(), now_ns, range_m=world.mounting.range_m,
                    period_s=self.config.period_s), self._drop_rng),
                (self._imu_pub, messages.imu_msg(world.imu(), now_ns,
                                                 frame_id=self._imu_frame),
                 self._imu_drop_rng)):
            if self._drop_rate and drops.random() < self._drop_rate:
                continue  # lost on the way
            if self._latency_s > 0.0:
                self._delayed.append((time.monotonic() + self._latency_s, publisher, message))
            else:
                publisher.publish(message)
        self._clock_pub.publish(messages.clock_msg(now_ns))
        self._views.on_state(world)
        self._last_publish = time.monotonic()

    def _release(self) -> None:
        """Publish the delayed messages whose time has come."""
        now = time.monotonic()
        while self._delayed and self._delayed[0][0] <= now:
            _, publisher, message = self._delayed.pop(0)
            publisher.publish(message)

    def _on_matched(self, info: QoSPublisherMatchedInfo) -> None:
        # A controller that just appeared missed the state it must answer: send it again.
        if self.lockstep and info.current_count_change > 0 and not self.world.done:
            self._publish_state()

    def _on_commanders(self, info: QoSSubscriptionMatchedInfo) -> None:
        # Two controllers, or another graph on this ROS domain: their commands would mix, and
        # a lockstep trial would step once per command of either.
        if info.current_count > 1 and info.current_count_change > 0:
            self.get_logger().warning(
                f'{info.current_count} publishers on {COMMANDS_TOPIC}: their commands mix in '
                'this trial (another controller, or another graph on this ROS_DOMAIN_ID?)')

    def _resend(self) -> None:
        if not self.world.done and time.monotonic() - self._last_publish >= RESEND_S:
            self._publish_state()

    # -- commands and periods -------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            command = check_command(msg.data)
        except MessageError as error:
            self.get_logger().warning(f'command rejected, the last valid one stays: {error}',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        self._command = command
        if self.lockstep and not self.world.done:
            self._advance()

    def _tick(self) -> None:
        if self.world.done:
            return
        if self._start_on_command and self._command is None:
            self._publish_state()  # the start pose, until the controller answers
            return
        self._advance()

    def _advance(self) -> None:
        if self._first_step_s is None:
            self._first_step_s = time.monotonic()
        self.world.step(self._command)
        if self.world.done:
            self._finish()
        else:
            self._publish_state()

    def _finish(self) -> None:
        result = self.world.result()
        summary = result.summary()
        # Wall time from the first step to the last: the lockstep benchmark's figure.
        start = self._first_step_s if self._first_step_s is not None else time.monotonic()
        summary['wall_time_s'] = round(time.monotonic() - start, 6)
        summary['views_drawn'] = self._views.drawn
        text = json.dumps(summary)
        scored = readings_text(result.fitness_reading, result.fitness_displacement,
                               result.fitness_path)
        self.get_logger().info(
            f'trial over: fitness {scored}, distance {result.distance_cm:.1f} cm in '
            f'{result.duration_s:.2f} s ({self.world_text})'
            + ('; exiting (exit_when_done)' if self.exit_when_done
               else f'; {RESET_SERVICE} starts another'))
        self.get_logger().info(f'trial summary: {text}')
        if self.summary_path is not None:
            write_text(self.summary_path, text + '\n')  # a reader never sees half of it
        if self.exit_when_done:
            self.finished.set_result(summary)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        periods = self.world.k
        self.world.reset()
        self._views.reset()
        self._command = None
        self._first_step_s = None
        self._publish_state()
        response.success = True
        response.message = f'new trial at t = 0 (the previous one ran {periods} periods)'
        return response

    def destroy_node(self) -> None:
        """Close the physics client and the Foxglove server with the node."""
        self._views.close()
        self.world.close()
        super().destroy_node()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``sim_node`` executable."""
    spinning.run_node(PROG, argv, build_parser(), SimNode,
                      until=lambda node: node.finished if node.exit_when_done else None)


if __name__ == '__main__':
    main()
