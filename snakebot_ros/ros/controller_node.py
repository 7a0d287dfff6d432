"""``controller --genome G.json``: the evolved controller on the ROS graph (SPEC section 7).

Takes ``/snakebot/joint_states`` and ``/snakebot/lrf`` (raw readings, from the sim or a robot),
applies the genome's range and threshold to the readings (the shared sensing code), evaluates the
two expressions (the shared evaluator) and publishes 28 commands on ``/snakebot/joint_commands``.

- On sim time (``use_sim_time:=true``) a control period is a new stamp: when the joint states and
  the readings of one stamp are both in, the controller answers with the commands of period
  ``k = stamp / 40 ms``, exactly as the offline trial computes them. This is what drives a
  lockstep sim; each stamp is answered once, unless the sim sends it again after a while (its
  answer was lost). A stamp earlier than the last one means a new trial: sensing starts afresh.
- On the wall clock it runs a 25 Hz timer and evaluates the expressions at the time since the
  first readings came. Readings older than ``readings_timeout_s`` do not count: the controller
  then publishes its last command again (holds it) and warns, throttled.

``controller --managed`` is the same controller as a lifecycle (managed) node, driven through
``/controller/change_state``: ``configure`` loads and checks the genome (``--genome``, or the
``genome`` parameter set before configuring) and the parameters, and fails, staying
unconfigured, with one line naming the file and the field; ``activate`` starts commanding;
``deactivate`` holds (see :class:`ManagedControllerNode`); ``cleanup`` drops the genome;
``shutdown`` works from every state, and Ctrl-C shuts the node down first.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState, LaserScan
from std_msgs.msg import Float64MultiArray

from snakebot_ros.cli.common import USER_ERRORS, UsageError
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.ros import messages, spinning
from snakebot_ros.sim.controller import GenomeController
from snakebot_ros.topics import (COMMANDS_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC, MessageError,
                                 check_ranges, joint_positions, period_index)

PROG = 'controller'
WARN_EVERY_S = 1.0
"""Shortest interval between two warnings of the same kind. Seconds."""
REANSWER_S = 0.4
"""Sim time: answer a stamp again if it comes back this long after the answer (the sim waits
``RESEND_S`` = 0.5 s before sending a state again, so a live exchange never gets two)."""


@dataclass
class _Reading:
    stamp_ns: int
    values: np.ndarray
    arrived_s: float
    """``time.monotonic()`` when it came."""


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``controller``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Evolved Snakebot controller: joint states and raw LRF readings '
        'in, 28 joint commands out. ROS parameters: use_sim_time (true: one period per new '
        'stamp, for a lockstep sim), sensor_qos (reliable|best_effort), readings_timeout_s, '
        'genome (--managed: the file configure loads when --genome is not given).')
    parser.add_argument('--genome', help='genome JSON file (snakebot-genome/1); required '
                        'unless --managed')
    parser.add_argument('--managed', action='store_true',
                        help='run as a lifecycle node: configure loads the genome (--genome or '
                        'the genome parameter), activate starts commanding, deactivate holds')
    return parser


def _load(path: str, config: TrialConfig) -> Genome:
    genome = load_genome(path, max_range_cm=config.robot.length_m * 100.0)
    if genome.uses_walls:
        # Its wall estimator needs /snakebot/imu, which this node does not subscribe to yet.
        raise UsageError(f'{path}: controller.walls: a genome with wall terminals runs '
                         'offline (evaluate, analyze), not through this node yet')
    return genome


class _Controller(Node):
    """Sensing and the two expressions of one genome, between the robot's topics: what the
    unmanaged and the managed controller share. ``_commanding`` says whether inputs may turn
    into commands (always, unmanaged; while active, managed)."""

    _commanding = True

    def _declare_settings(self) -> None:
        self.declare_parameter('sensor_qos', 'reliable')
        self.declare_parameter('readings_timeout_s', 0.2)

    def _settings(self) -> QoSProfile:
        """The sensor QoS, and ``timeout_s`` set, from the parameters (a bad one is a
        :class:`UsageError`)."""
        reliability = self.get_parameter('sensor_qos').value
        self.timeout_s = float(self.get_parameter('readings_timeout_s').value)
        try:
            qos = messages.sensor_qos(str(reliability))
        except ValueError as error:
            raise UsageError(str(error)) from None
        if not self.timeout_s > 0.0:
            raise UsageError(f'readings_timeout_s: expected > 0, got {self.timeout_s}')
        return qos

    def _start(self, genome: Genome, config: TrialConfig, qos: QoSProfile,
               publisher: Publisher) -> None:
        """Fresh state for ``genome``; subscriptions and the timer of the clock in use."""
        self.config = config
        self.controller = GenomeController(genome, config)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self._joints: _Reading | None = None
        self._ranges: _Reading | None = None
        self._last_stamp: int | None = None
        self._answered_s = 0.0
        self._start_ns: int | None = None
        self._last_command: np.ndarray | None = None
        self._last_period_s = time.monotonic()
        self._warn_after_s = 2 * WARN_EVERY_S
        self._pub = publisher
        self._inputs = [
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joint_state, qos),
            self.create_subscription(LaserScan, LRF_TOPIC, self._on_lrf, qos)]
        if self.sim_time:
            # Sim time stands still while nothing comes: the watchdog needs the wall clock.
            self._timer = self.create_timer(WARN_EVERY_S / 2, self._watchdog,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._timer = self.create_timer(config.period_s, self._tick)
        lrf = genome.lrf
        self.get_logger().info(
            f'{"sim-time" if self.sim_time else "real-time"} controller; LRF orientation '
            f'{lrf.orientation_deg:g} deg, range {lrf.range_cm:g} cm, threshold '
            f'{lrf.threshold_deg:g} deg; expressions use lrf: {self.controller.program.uses_lrf}'
            + ('' if genome.max_rate_deg_s is None else
               f'; commands rate-limited to {genome.max_rate_deg_s:g} deg/s')
            + ('' if genome.time_unit == 'second' else
               f'; time in {config.period_s * 1000:g} ms steps')
            + ', as the genome records')

    # -- inputs -----------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            angles = joint_positions(msg.name, msg.position)
        except MessageError as error:
            self.get_logger().warning(f'joint state rejected: {error}',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        self._joints = _Reading(messages.time_of(msg.header.stamp), angles, time.monotonic())
        if self.sim_time and self._commanding:
            self._try_period()

    def _on_lrf(self, msg: LaserScan) -> None:
        try:
            ranges = check_ranges(msg.ranges)
        except MessageError as error:
            self.get_logger().warning(f'LRF scan rejected: {error}',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        self._ranges = _Reading(messages.time_of(msg.header.stamp), ranges, time.monotonic())
        if self.sim_time and self._commanding:
            self._try_period()

    def _new_trial_if_rewound(self, stamp_ns: int) -> None:
        if self._last_stamp is not None and stamp_ns < self._last_stamp:
            self.get_logger().info('time went back: a new trial, sensing starts afresh')
            self.controller.reset()
            self._start_ns = None
            self._last_stamp = None

    def _publish(self, command: np.ndarray) -> None:
        self._pub.publish(messages.command_msg(command))
        self._last_command = command

    # -- sim time: one period per stamp -----------------------------------------------------
    def _try_period(self) -> None:
        joints, ranges = self._joints, self._ranges
        if joints is None or ranges is None or joints.stamp_ns != ranges.stamp_ns:
            return
        stamp = joints.stamp_ns
        now = time.monotonic()
        if stamp == self._last_stamp and now - self._answered_s < REANSWER_S:
            return
        if self._pub.get_subscription_count() == 0:
            # Nobody would get the answer; the sim sends the state again once it hears us.
            return
        self._new_trial_if_rewound(stamp)
        if stamp == self._last_stamp:
            # The same period again, its answer lost: send it again rather than sample twice.
            if self._last_command is not None:
                self._publish(self._last_command)
        else:
            k = period_index(stamp, self.config.period_ns)
            self._publish(self.controller.command(k, ranges.values, joints.values))
        self._last_stamp = stamp
        self._answered_s = self._last_period_s = now

    def _watchdog(self) -> None:
        quiet_s = time.monotonic() - self._last_period_s
        if quiet_s < 2 * WARN_EVERY_S:
            self._warn_after_s = 2 * WARN_EVERY_S
        elif quiet_s >= self._warn_after_s:
            # Each warning waits twice as long as the one before: a sim whose trial is over
            # (waiting for a reset) is quiet for good.
            self._warn_after_s = 2 * quiet_s
            self.get_logger().warning(f'no readings for {quiet_s:.1f} s on sim time; the last '
                                      'command stays')

    # -- wall clock: 25 Hz ------------------------------------------------------------------
    def _tick(self) -> None:
        joints, ranges = self._joints, self._ranges
        now = time.monotonic()
        if (joints is None or ranges is None or now - joints.arrived_s > self.timeout_s
                or now - ranges.arrived_s > self.timeout_s):
            self._hold(now, joints, ranges)
            return
        self._new_trial_if_rewound(joints.stamp_ns)
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            self._start_ns = now_ns
        time_s = (now_ns - self._start_ns) / 1e9
        self._publish(self.controller.command_at(time_s, ranges.values, joints.values))
        self._last_stamp = joints.stamp_ns

    def _hold(self, now: float, joints: _Reading | None, ranges: _Reading | None) -> None:
        if self._last_command is not None:
            self._publish(self._last_command)
        missing = [name for name, reading in (('joint states', joints), ('LRF', ranges))
                   if reading is None or now - reading.arrived_s > self.timeout_s]
        held = 'holding the last command' if self._last_command is not None else 'no command yet'
        self.get_logger().warning(f'no fresh {" and ".join(missing)}; {held}',
                                  throttle_duration_sec=WARN_EVERY_S)


class ControllerNode(_Controller):
    """``controller --genome G.json``: commanding from the start, until the process ends."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__('controller')
        if options.genome is None:
            raise UsageError('--genome G.json is required (or --managed, to give the genome '
                             'at configure)')
        config = TrialConfig()
        genome = _load(options.genome, config)
        self._declare_settings()
        qos = self._settings()
        self._start(genome, config, qos, self.create_publisher(
            Float64MultiArray, COMMANDS_TOPIC, messages.TOPIC_QOS))


_SUCCESS = TransitionCallbackReturn.SUCCESS
_FAILURE = TransitionCallbackReturn.FAILURE


class ManagedControllerNode(LifecycleNodeMixin, _Controller):
    """``controller --managed``: the controller as a lifecycle node.

    ``deactivate`` holds by publishing nothing. The commands follow the ros2_control forward
    command controller's contract, and that controller, like a servo in position mode, keeps
    the last command it got until another one comes: silence keeps the robot at the last
    command (so does ``sim_node``). Publishing the last command again would also defeat the
    usual reason to deactivate, handing ``joint_commands`` over to another controller, which an
    inactive node must leave alone. While inactive the inputs are kept but nothing is computed
    (the held readings and the rate limit stay as they were), so ``activate`` resumes where
    ``deactivate`` paused: on sim time a lockstep sim waits for its period's answer, which comes
    on activation; on the wall clock the expressions' ``time`` does not run while inactive.
    """

    _commanding = False

    def __init__(self, options: argparse.Namespace) -> None:
        Node.__init__(self, 'controller')
        LifecycleNodeMixin.__init__(self)
        self.declare_parameter('genome', options.genome or '')
        self._declare_settings()
        self._configured = False
        self._paused_ns: int | None = None
        self.get_logger().info('managed controller: unconfigured (configure loads the genome)')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        path = str(self.get_parameter('genome').value)
        if not path:
            self.get_logger().error('configure failed: no genome: start with --genome G.json '
                                    'or set the genome parameter')
            return _FAILURE
        config = TrialConfig()
        try:
            genome = _load(path, config)
            qos = self._settings()
        except (*USER_ERRORS, UsageError) as error:
            self.get_logger().error(f'configure failed: {error}')
            return _FAILURE
        self._commands = self.create_lifecycle_publisher(Float64MultiArray, COMMANDS_TOPIC,
                                                         messages.TOPIC_QOS)
        self._start(genome, config, qos, self._commands)
        self._timer.cancel()
        self._configured = True
        self._paused_ns = None
        self.get_logger().info(f'configured with {path}: inactive, not commanding')
        return _SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # enables the commands publisher
        if result != _SUCCESS:
            return result
        if self._paused_ns is not None and self._start_ns is not None:
            # The expressions' time stood still while inactive.
            self._start_ns += self.get_clock().now().nanoseconds - self._paused_ns
        self._paused_ns = None
        self._last_period_s = time.monotonic()
        self._commanding = True
        self._timer.reset()
        self.get_logger().info('active: commanding')
        if self.sim_time:
            self._try_period()  # the period a lockstep sim is waiting for, if any
        return _SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._pause()
        self.get_logger().info('inactive: holding (no new commands; the last one stays)')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._drop()
        self.get_logger().info('cleaned up: unconfigured, no genome')
        return _SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._drop()
        self.get_logger().info(f'shut down from {state.label}')
        return _SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._drop()
        self.get_logger().error(f'error in a transition from {state.label}: unconfigured')
        return _SUCCESS

    def _pause(self) -> None:
        if self._commanding:
            self._commanding = False
            self._timer.cancel()
            self._paused_ns = self.get_clock().now().nanoseconds

    def _drop(self) -> None:
        """Back to nothing: no genome, no subscriptions, timer or publisher."""
        self._pause()
        if not self._configured:
            return
        for subscription in self._inputs:
            self.destroy_subscription(subscription)
        self.destroy_timer(self._timer)
        self.destroy_lifecycle_publisher(self._commands)
        self._inputs = []
        del self.controller
        self._configured = False

    def destroy_node(self) -> None:
        """Shut down first (Ctrl-C in any state), then destroy the node."""
        if (rclpy.ok(context=self.context)
                and self._state_machine.current_state[1] in ('unconfigured', 'inactive',
                                                             'active')):
            self.trigger_shutdown()
        super().destroy_node()


def _make_node(options: argparse.Namespace) -> _Controller:
    return ManagedControllerNode(options) if options.managed else ControllerNode(options)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``controller`` executable."""
    spinning.run_node(PROG, argv, build_parser(), _make_node)


if __name__ == '__main__':
    main()
