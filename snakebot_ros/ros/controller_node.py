"""``controller --genome FILE``: a controller of either kind on the ROS graph (SPEC 7 and 10).

``FILE`` is a GP genome (``snakebot-genome/1``) or a steered gait (``snakebot-steered/1``).
Each period the node builds the :class:`~snakebot_ros.sim.controllers.base.Observation` a
robot measures from ``/snakebot/joint_states``, ``/snakebot/lrf`` (raw readings, from the sim or
a robot) and, for a controller that reads it (a steered gait), ``/snakebot/imu``, and runs the
same controller code as the offline trial (:mod:`snakebot_ros.sim.controllers`: a genome's
sample-and-hold and two expressions; a steered gait's wall estimator and feedback), then
publishes 28 commands on ``/snakebot/joint_commands``. The range applies to the raw readings (a
robot's sensor may see farther); an IMU message of another segment's frame than the one the
controller reads is refused.

- On sim time (``use_sim_time:=true``) a control period is a new stamp: when the joint states,
  the readings (and the IMU, when read) of one stamp are all in, the controller answers with the
  commands of period ``k = stamp / 40 ms``, exactly as the offline trial computes them. This is
  what drives a lockstep sim; each stamp is answered once, unless the sim sends it again after a
  while (its answer was lost). A stamp earlier than the last one means a new trial: sensing
  starts afresh.
- On the wall clock it runs a 25 Hz timer and steps the controller at the time since the
  first readings came. Readings older than ``readings_timeout_s`` do not count: the controller
  then publishes its last command again (holds it).

Either way a silence is said once, not every second: one warning when the inputs have
stopped for a second (two on sim time; the first readings get five, for discovery), one line
when the sim leaves the graph (nothing publishes the joint states), one when readings come
again. The controller does not exit when its sim does: a sim's silence does not tell a
finished trial (a lockstep sim waits for a reset) from a restarting sim or a robot's driver
that paused, and the controller picks up either.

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
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu, JointState, LaserScan
from std_msgs.msg import Float64MultiArray

from snakebot_ros.cli.common import USER_ERRORS, UsageError, load_controller_file
from snakebot_ros.config import TrialConfig
from snakebot_ros.description import segment_link
from snakebot_ros.ros import messages, spinning
from snakebot_ros.sensing.imu import ImuReading
from snakebot_ros.sensing.lrf import gate_range
from snakebot_ros.sim.controllers.base import Controller, Observation, make_controller
from snakebot_ros.topics import (COMMANDS_TOPIC, IMU_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC,
                                 MessageError, check_ranges, imu_reading, joint_positions,
                                 period_index)

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

PROG = 'controller'
WARN_EVERY_S = 1.0
"""Shortest interval between two warnings of the same kind; on the wall clock, how long a
silence lasts before it is said. Seconds."""
FIRST_READINGS_S = 5.0
"""On the wall clock, how long the controller waits for its first readings before it says that
none came: finding a sim that starts with it takes a few seconds of discovery. Seconds."""
REANSWER_S = 0.4
"""Sim time: answer a stamp again if it comes back this long after the answer (the sim waits
``RESEND_S`` = 0.5 s before sending a state again, so a live exchange never gets two)."""


@dataclass
class _Reading:
    stamp_ns: int
    values: np.ndarray | ImuReading
    arrived_s: float
    """``time.monotonic()`` when it came."""


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``controller``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Snakebot controller (an evolved GP genome or a steered gait): '
        f'joint states and raw LRF readings in ({IMU_TOPIC} too for a steered gait), 28 joint '
        'commands out. ROS parameters: use_sim_time (true: one period per new '
        'stamp, for a lockstep sim), sensor_qos (reliable|best_effort), readings_timeout_s, '
        'genome (--managed: the file configure loads when --genome is not given).')
    parser.add_argument('--genome', metavar='FILE',
                        help='controller JSON file, a GP genome or a steered gait '
                        '(snakebot-genome/1, snakebot-steered/1); required unless --managed')
    parser.add_argument('--managed', action='store_true',
                        help='run as a lifecycle node: configure loads the file (--genome or '
                        'the genome parameter), activate starts commanding, deactivate holds')
    return parser


def _load(path: str, config: TrialConfig) -> ControllerSpec:
    return load_controller_file(path, max_range_cm=config.robot.length_m * 100.0)


def _describe(spec: ControllerSpec, controller: Controller, config: TrialConfig) -> str:
    """What the start line says of the controller: its kind, its sensors and what its file
    records that changes its commands."""
    lrf = spec.lrf
    text = (f'{controller.kind} controller; LRF orientation {lrf.orientation_deg:g} deg, range '
            f'{lrf.range_cm:g} cm, ')
    sampling = getattr(lrf, 'sampling', 'held')
    text += (f'threshold {lrf.threshold_deg:g} deg' if sampling == 'held'
             else 'read every period')
    text += '; ' + _reads_words(controller)
    if spec.max_rate_deg_s is not None:
        text += f'; commands rate-limited to {spec.max_rate_deg_s:g} deg/s'
    if getattr(spec, 'time_unit', 'second') != 'second':
        text += f'; time in {config.period_s * 1000:g} ms steps'
    return text + ', as the file records'


def _reads_words(controller: Controller) -> str:
    """What the controller reads besides the joint angles, in plain words: "its expressions
    read the LRF", "its expressions do not read the LRF (joint angles only)", "it reads the
    LRF and the IMU of segment_07"."""
    genome = controller.kind == 'genome'
    who, read = ('its expressions', 'read') if genome else ('it', 'reads')
    sensors = []
    if 'lrf' in controller.reads:
        sensors.append('the LRF')
    if 'imu' in controller.reads and controller.imu_segment is not None:
        sensors.append(f'the IMU of {segment_link(controller.imu_segment)}')
    if not sensors:
        return f'{who} {"do" if genome else "does"} not read the LRF (joint angles only)'
    return f'{who} {read} {" and ".join(sensors)}'


class _Controller(Node):
    """One controller of either kind between the robot's topics: what the unmanaged and the
    managed controller share. ``_commanding`` says whether inputs may turn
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

    def _start(self, spec: ControllerSpec, config: TrialConfig, qos: QoSProfile,
               publisher: Publisher) -> None:
        """Fresh state for the controller of ``spec``; subscriptions and the timer of the clock
        in use."""
        self.config = config
        self.controller = make_controller(spec, config)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self._reads_imu = 'imu' in self.controller.reads
        self._imu_frame = ('' if self.controller.imu_segment is None
                           else segment_link(self.controller.imu_segment))
        self._joints: _Reading | None = None
        self._ranges: _Reading | None = None
        self._imu: _Reading | None = None
        self._rejected_at: dict[str, float] = {}
        """When a message of each kind was last said to be rejected (monotonic seconds)."""
        self._last_stamp: int | None = None
        self._answered_s = 0.0
        self._start_ns: int | None = None
        self._last_command: np.ndarray | None = None
        self._last_period_s = time.monotonic()
        self._quiet_said = False
        """Whether the silence going on was said."""
        self._sim_gone = False
        self._held_since_s: float | None = None
        """Wall clock: when the controller began to hold (None: it commands)."""
        self._pub = publisher
        self._inputs = [
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joint_state, qos),
            self.create_subscription(LaserScan, LRF_TOPIC, self._on_lrf, qos)]
        if self._reads_imu:
            self._inputs.append(self.create_subscription(Imu, IMU_TOPIC, self._on_imu, qos))
        if self.sim_time:
            # Sim time stands still while nothing comes: the watchdog needs the wall clock.
            self._timer = self.create_timer(WARN_EVERY_S / 2, self._watchdog,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._timer = self.create_timer(config.period_s, self._tick)
        self.get_logger().info(f'{"sim-time" if self.sim_time else "real-time"} '
                               + _describe(spec, self.controller, config))

    # -- inputs -----------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        reading = self._received('joint state', msg,
                                 lambda: joint_positions(msg.name, msg.position))
        if reading is not None:
            self._joints = reading
            self._heard()

    def _on_lrf(self, msg: LaserScan) -> None:
        reading = self._received('LRF scan', msg, lambda: check_ranges(msg.ranges))
        if reading is not None:
            self._ranges = reading
            self._heard()

    def _on_imu(self, msg: Imu) -> None:
        def parse() -> Any:
            if msg.header.frame_id and msg.header.frame_id != self._imu_frame:
                raise MessageError(f'frame {msg.header.frame_id!r}, but the controller reads '
                                   f'the IMU of {self._imu_frame!r}')
            o, v, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
            return imu_reading((o.x, o.y, o.z, o.w), (v.x, v.y, v.z), (a.x, a.y, a.z))

        reading = self._received('IMU message', msg, parse)
        if reading is not None:
            self._imu = reading
            self._heard()

    def _received(self, what: str, msg: Any, parse: Callable[[], Any]) -> _Reading | None:
        """``msg``'s content as ``parse`` reads it, stamped; None, with a warning naming
        ``what`` and why, for a message that cannot be read: at most one a second of each kind
        (rclpy's own throttle is per call site, which would let one kind silence another)."""
        try:
            value = parse()
        except MessageError as error:
            now = time.monotonic()
            if now - self._rejected_at.get(what, -WARN_EVERY_S) >= WARN_EVERY_S:
                self._rejected_at[what] = now
                self.get_logger().warning(f'{what} rejected: {error}')
            return None
        return _Reading(messages.time_of(msg.header.stamp), value, time.monotonic())

    def _heard(self) -> None:
        """In lockstep, a new input may complete the period's readings."""
        if self.sim_time and self._commanding:
            self._try_period()

    def _inputs_in(self) -> list[tuple[str, _Reading | None]]:
        """Each input the controller reads, by name, with its latest reading."""
        inputs = [('joint states', self._joints), ('LRF', self._ranges)]
        return inputs + [('IMU', self._imu)] if self._reads_imu else inputs

    def _command(self, k: int, time_s: float) -> np.ndarray:
        """The controller's step on the latest inputs: the observation of period ``k`` at
        ``time_s`` seconds into the trial, built as the offline trial builds it."""
        joints, ranges = self._joints, self._ranges
        assert joints is not None and ranges is not None
        controller = self.controller
        angles = np.asarray(joints.values)
        # A robot's sensor may see farther than the controller's range: its range applies.
        raw = gate_range(np.asarray(ranges.values), controller.mounting.range_m)
        if 'lrf' in controller.reads:
            controller.lrf_wanted(angles)
        imu = self._imu.values if self._reads_imu and self._imu is not None else None
        assert imu is None or isinstance(imu, ImuReading)
        return controller.step(Observation(k=k, time_s=time_s, joint_angles=angles,
                                           raw_lrf=raw, imu=imu))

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
        inputs = [reading for _, reading in self._inputs_in()]
        if any(reading is None for reading in inputs) or len(
                {reading.stamp_ns for reading in inputs if reading is not None}) != 1:
            return
        assert self._joints is not None
        stamp = self._joints.stamp_ns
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
            self._publish(self._command(k, k * self.config.period_ns / 1e9))
        self._last_stamp = stamp
        self._answered_s = self._last_period_s = now

    def _watchdog(self) -> None:
        quiet_s = time.monotonic() - self._last_period_s
        if quiet_s < (2 * WARN_EVERY_S if self._joints is not None else FIRST_READINGS_S):
            self._quiet(None)
        else:
            self._quiet(f'no readings for {quiet_s:.1f} s on sim time; the last command stays')

    # -- saying what stopped, once ------------------------------------------------------------
    def _quiet(self, what: str | None) -> None:
        """Say once that the inputs stopped (``what``, said at the first call of a silence),
        once that they came back (``what`` None), and once that the sim left the graph while
        they were quiet. A sim whose trial is over, or that has exited, is quiet for good: a
        warning a second would bury the last lines worth reading."""
        if what is None:
            if self._quiet_said:
                self.get_logger().info('readings again: commanding')
            self._quiet_said = self._sim_gone = False
            return
        if not self._quiet_said:
            self._quiet_said = True
            self.get_logger().warning(f'{what} (said once; "readings again" when they come)')
        # Left: it was heard before (a controller started first waits for it in silence).
        gone = self._joints is not None and self.count_publishers(JOINT_STATES_TOPIC) == 0
        if gone and not self._sim_gone:
            self.get_logger().info(f'nothing publishes {JOINT_STATES_TOPIC} any more: the sim '
                                   'has left the graph')
        self._sim_gone = gone

    # -- wall clock: 25 Hz ------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        missing = [name for name, reading in self._inputs_in()
                   if reading is None or now - reading.arrived_s > self.timeout_s]
        if missing:
            self._hold(missing, now)
            return
        self._held_since_s = None
        self._quiet(None)
        assert self._joints is not None
        self._new_trial_if_rewound(self._joints.stamp_ns)
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            self._start_ns = now_ns
        elapsed_ns = now_ns - self._start_ns
        # The period the time falls in, for what counts periods (a wall's memory); the time
        # itself drives the gait.
        self._publish(self._command(period_index(elapsed_ns, self.config.period_ns),
                                    elapsed_ns / 1e9))
        self._last_stamp = self._joints.stamp_ns

    def _hold(self, missing: list[str], now: float) -> None:
        if self._last_command is not None:
            self._publish(self._last_command)
        if self._held_since_s is None:
            self._held_since_s = now
        # Said after a while: inputs stopping together (a sim that exits) time out one tick
        # after another, and a blip of a few periods is not worth a line; the first readings
        # wait for discovery too.
        if self._joints is None and self._ranges is None:
            if now - self._held_since_s >= FIRST_READINGS_S:
                self._quiet(f'no {" and ".join(missing)} yet; no command yet')
        elif now - self._held_since_s >= WARN_EVERY_S:
            held = ('holding the last command' if self._last_command is not None
                    else 'no command yet')
            self._quiet(f'no fresh {" and ".join(missing)}; {held}')


class ControllerNode(_Controller):
    """``controller --genome FILE``: commanding from the start, until the process ends."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__('controller')
        if options.genome is None:
            raise UsageError('--genome G.json is required (or --managed, to give the genome '
                             'at configure)')
        config = TrialConfig()
        spec = _load(options.genome, config)
        self._declare_settings()
        qos = self._settings()
        self._start(spec, config, qos, self.create_publisher(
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
            spec = _load(path, config)
            qos = self._settings()
        except (*USER_ERRORS, UsageError) as error:
            self.get_logger().error(f'configure failed: {error}')
            return _FAILURE
        self._commands = self.create_lifecycle_publisher(Float64MultiArray, COMMANDS_TOPIC,
                                                         messages.TOPIC_QOS)
        self._start(spec, config, qos, self._commands)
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
