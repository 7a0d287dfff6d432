"""``sim_node``: the simulated Snakebot on the ROS graph (SPEC section 7).

Publishes ``/snakebot/joint_states``, ``/snakebot/lrf`` (15 raw readings) and ``/clock`` (the
trial's time, which also stamps the other two), and applies ``/snakebot/joint_commands``. At start
it publishes the robot's URDF, with the frames of the range finders it simulates, on
``/robot_description`` (latched: transient local, so a later subscriber gets it too).

- ``realtime``: one 40 ms period per 40 ms of wall clock, with the latest valid command.
- ``lockstep``: one period per command received, as fast as the two nodes go. The state of
  period k is published, the controller answers it, the sim steps and publishes period k + 1:
  the same sequence as the offline trial, so the fitness is the same. While it waits, the sim
  publishes its state again when a subscriber appears and every ``RESEND_S``, so a controller
  that starts late, or restarts, picks the trial up where it is.

``/snakebot/reset`` (std_srvs/Trigger) rebuilds the world and starts a new trial at time 0.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherMatchedInfo
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, LaserScan
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from snakebot_ros.cli.common import UsageError, perturb_set_help, scene_help, with_engine
from snakebot_ros.config import TrialConfig
from snakebot_ros.description import ROBOT_DESCRIPTION_TOPIC, robot_urdf
from snakebot_ros.files import write_text
from snakebot_ros.genome import MIN_RANGE_CM, ORIENTATION_LIMITS_DEG, load_genome
from snakebot_ros.perturb import DEFAULT_SET, load_perturbation_set
from snakebot_ros.ros import messages, spinning
from snakebot_ros.ros.core import SimWorld
from snakebot_ros.scene import load_scene
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.topics import (CLOCK_TOPIC, COMMANDS_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC,
                                 RESET_SERVICE, MessageError, check_command)

PROG = 'sim_node'
MODES = ('realtime', 'lockstep')
LATENCY_TICK_S = 0.002
"""How often delayed messages are looked at. Seconds."""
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
        prog=PROG, description='Simulated Snakebot: publishes joint states, raw LRF readings '
        'and /clock, and applies joint commands; publishes the URDF on /robot_description. '
        'ROS parameters (--ros-args -p NAME:=VALUE) '
        'override the options: mode, scene, engine, duration_s, lrf_orientation_deg, '
        'lrf_range_cm.')
    parser.add_argument('--genome', help='genome JSON file whose LRF orientation and range '
                        'the sensors use (otherwise the lrf_* parameters)')
    parser.add_argument('--scene', default='corridor', help=f'scene: {scene_help()}')
    parser.add_argument('--engine', default='pybullet', metavar='NAME',
                        help='physics engine: pybullet (default, the reference), mujoco or ode')
    parser.add_argument('--perturb-set', default=DEFAULT_SET, metavar='FILE',
                        help=f'perturbation set that --world draws from: {perturb_set_help()}')
    parser.add_argument('--world', type=int, default=None, metavar='SEED',
                        help='simulate the world this seed draws from the perturbation set '
                             '(masses, friction, servos, sensor noise and dropouts, actuation '
                             'delay, start pose, corridor width); default: the nominal world')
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
    parser.add_argument('--summary', metavar='FILE',
                        help='write the JSON summary of every finished trial to FILE')
    parser.add_argument('--exit-when-done', action='store_true',
                        help='exit (status 0) when the trial is over instead of waiting for '
                             f'{RESET_SERVICE}')
    return parser


class SimNode(Node):
    """The simulated robot: state and readings out, commands in."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__('sim_node')
        base = TrialConfig()
        robot = base.robot
        orientation_deg, range_cm = 0.0, robot.length_m * 100.0
        if options.genome:
            genome = load_genome(options.genome, max_range_cm=robot.length_m * 100.0)
            orientation_deg, range_cm = genome.lrf.orientation_deg, genome.lrf.range_cm
        mode = self.declare_parameter('mode', options.mode).value
        scene_name = self.declare_parameter('scene', options.scene).value
        engine = str(self.declare_parameter('engine', options.engine).value)
        duration_s = float(self.declare_parameter('duration_s', float(options.duration)).value)
        orientation_deg = float(self.declare_parameter('lrf_orientation_deg',
                                                       float(orientation_deg)).value)
        range_cm = float(self.declare_parameter('lrf_range_cm', float(range_cm)).value)
        if mode not in MODES:
            raise UsageError(f'mode: expected one of {", ".join(MODES)}, got {mode!r}')
        if not 0.0 <= duration_s <= 86400.0 or not math.isfinite(duration_s):
            raise UsageError(f'duration: expected 0 <= seconds <= 86400, got {duration_s}')
        low, high = ORIENTATION_LIMITS_DEG
        if not low <= orientation_deg <= high:
            raise UsageError(f'lrf_orientation_deg: expected [{low:g}, {high:g}], got '
                             f'{orientation_deg}')
        if not MIN_RANGE_CM <= range_cm <= robot.length_m * 100.0:
            raise UsageError(f'lrf_range_cm: expected [{MIN_RANGE_CM:g}, '
                             f'{robot.length_m * 100.0:g}], got {range_cm}')
        config = with_engine(replace(base, scene=str(scene_name),
                                     periods=round(duration_s / base.period_s)), engine)
        if options.world is not None:
            perturbations = load_perturbation_set(options.perturb_set)
            config = replace(config, world=perturbations.draw(options.world, robot))
        if not 0.0 <= options.latency_ms <= 1000.0:
            raise UsageError(f'--latency-ms: expected 0 to 1000, got {options.latency_ms}')
        if not 0.0 <= options.drop_rate < 1.0:
            raise UsageError(f'--drop-rate: expected a probability below 1, got '
                             f'{options.drop_rate}')
        self._start_on_command = bool(options.start_on_command)
        self._latency_s = options.latency_ms / 1000.0
        self._drop_rate = float(options.drop_rate)
        self._drop_rng = np.random.default_rng([config.world.noise_seed, 0xD809])
        self._delayed: list[tuple[float, Any, Any]] = []
        self.config = config
        self.lockstep = mode == 'lockstep'
        self.summary_path = Path(options.summary) if options.summary else None
        self.exit_when_done = bool(options.exit_when_done)
        self.finished = Future()
        """Done when a trial is over and ``--exit-when-done`` was given."""
        scene = load_scene(config.scene, length_m=robot.length_m)
        mounting = LrfMounting.from_genes(orientation_deg, range_cm, robot.radius_m)
        self.world = SimWorld(config, mounting, scene)
        self._command: np.ndarray | None = None
        self._last_publish = 0.0
        self._first_step_s: float | None = None

        matched = PublisherEventCallbacks(matched=self._on_matched)
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, messages.CLOCK_QOS)
        self._state_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC,
                                                messages.TOPIC_QOS, event_callbacks=matched)
        self._lrf_pub = self.create_publisher(LaserScan, LRF_TOPIC, messages.TOPIC_QOS,
                                              event_callbacks=matched)
        self.create_subscription(Float64MultiArray, COMMANDS_TOPIC, self._on_command,
                                 messages.TOPIC_QOS)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        # Kept on the node: a latched message lives as long as its publisher.
        self._description_pub = self.create_publisher(String, ROBOT_DESCRIPTION_TOPIC,
                                                      DESCRIPTION_QOS)
        self._description_pub.publish(String(data=robot_urdf(config.robot, orientation_deg)))
        if self.lockstep:
            self.create_timer(RESEND_S / 2, self._resend)
        else:
            self.create_timer(config.period_s, self._tick)
        if self._latency_s > 0.0:
            self.create_timer(LATENCY_TICK_S, self._release)
        self.get_logger().info(
            f'{mode} trial of {duration_s:g} s in scene {scene.name!r}; LRF orientation '
            f'{orientation_deg:g} deg, range {range_cm:g} cm')
        self._publish_state()

    # -- publishing -----------------------------------------------------------------------------
    def _publish_state(self) -> None:
        world = self.world
        now_ns = world.time_ns
        # What the controller needs goes first; /clock last, while the controller computes.
        for publisher, message in (
                (self._state_pub, messages.joint_state_msg(world.state, now_ns)),
                (self._lrf_pub, messages.laser_scan_msg(
                    world.readings(), now_ns, range_m=world.mounting.range_m,
                    period_s=self.config.period_s))):
            if self._drop_rate and self._drop_rng.random() < self._drop_rate:
                continue  # lost on the way
            if self._latency_s > 0.0:
                self._delayed.append((time.monotonic() + self._latency_s, publisher, message))
            else:
                publisher.publish(message)
        self._clock_pub.publish(messages.clock_msg(now_ns))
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
        summary = self.world.result().summary()
        # Wall time from the first step to the last: the lockstep benchmark's figure.
        start = self._first_step_s if self._first_step_s is not None else time.monotonic()
        summary['wall_time_s'] = round(time.monotonic() - start, 6)
        text = json.dumps(summary)
        self.get_logger().info(f'trial over: {text}')
        if self.summary_path is not None:
            write_text(self.summary_path, text + '\n')  # a reader never sees half of it
        if self.exit_when_done:
            self.finished.set_result(summary)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        periods = self.world.k
        self.world.reset()
        self._command = None
        self._first_step_s = None
        self._publish_state()
        response.success = True
        response.message = f'new trial at t = 0 (the previous one ran {periods} periods)'
        return response

    def destroy_node(self) -> None:
        """Close the physics client with the node."""
        self.world.close()
        super().destroy_node()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``sim_node`` executable."""
    spinning.run_node(PROG, argv, build_parser(), SimNode,
                      until=lambda node: node.finished if node.exit_when_done else None)


if __name__ == '__main__':
    main()
