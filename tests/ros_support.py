"""What the ROS tests share: nodes in their own processes (the package's launcher,
:mod:`snakebot_ros.ros.launching`), and a probe node in the test's.

Every test module gets its own ROS domain (drawn at random) and discovery limited to this host,
so that modules, and other work on the machine, never hear each other.
"""
from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState, LaserScan  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from snakebot_ros.physics.engine import BodyState  # noqa: E402
from snakebot_ros.ros import messages  # noqa: E402
from snakebot_ros.ros.launching import NodeProcess, isolated_env, private_domain_id  # noqa: E402
from snakebot_ros.sim.result import TrialResult  # noqa: E402
from snakebot_ros.topics import (COMMANDS_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC,  # noqa: E402
                                 RESET_SERVICE)

STARTUP_S = 30.0
"""Longest wait for a node to appear on the graph (imports and discovery, on a busy machine)."""


def ros_env(domain_id: int, log_dir: Path) -> dict[str, str]:
    """Environment of a node process: its domain, host-only discovery, logs in ``log_dir``."""
    env = isolated_env(domain_id, log_dir)
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


@dataclass
class Received:
    """A message and its arrival time (``time.monotonic()``)."""

    at_s: float
    msg: Any


PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=messages.TOPIC_QOS.reliability,
                       durability=messages.TOPIC_QOS.durability)
"""The probe records: the topics' QoS with a deep queue, so that a test process starved on a
loaded machine for more than ten periods does not lose the older messages from its queue
(a gap the tests would take for a sim that skipped a period)."""


class Probe:
    """A node in the test process that listens to and talks on the Snakebot topics."""

    def __init__(self, context: Context, name: str = 'probe') -> None:
        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[Received]] = {
            JOINT_STATES_TOPIC: [], LRF_TOPIC: [], COMMANDS_TOPIC: []}
        for topic, kind in ((JOINT_STATES_TOPIC, JointState), (LRF_TOPIC, LaserScan),
                            (COMMANDS_TOPIC, Float64MultiArray)):
            self.node.create_subscription(kind, topic, self._keep(topic), PROBE_QOS)
        self._publishers: dict[str, Any] = {}

    def publish(self, topic: str, msg: Any) -> None:
        """Publish on one of the three topics (the publisher is made on first use, so that a
        probe that only listens is never taken for a sim or a controller)."""
        publisher = self._publishers.get(topic)
        if publisher is None:
            kind = {COMMANDS_TOPIC: Float64MultiArray, JOINT_STATES_TOPIC: JointState,
                    LRF_TOPIC: LaserScan}[topic]
            publisher = self.node.create_publisher(kind, topic, messages.TOPIC_QOS)
            self._publishers[topic] = publisher
        publisher.publish(msg)

    def subscribers(self, topic: str) -> int:
        """Subscriptions to ``topic`` other than the probe's own."""
        return self.node.count_subscribers(topic) - (topic in self.received)

    def _keep(self, topic: str) -> Callable[[Any], None]:
        def keep(msg: Any) -> None:
            self.received[topic].append(Received(time.monotonic(), msg))
        return keep

    def spin(self, seconds: float) -> None:
        """Handle messages for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.02, max(0.0, end - time.monotonic())))

    def spin_until(self, condition: Callable[[], bool], timeout_s: float,
                   what: str = 'the condition') -> None:
        """Handle messages until ``condition()`` holds; fail the test after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > end:
                raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def count(self, topic: str) -> int:
        return len(self.received[topic])

    def since(self, topic: str, start_s: float) -> list[Any]:
        """Messages on ``topic`` that arrived after ``start_s`` (monotonic seconds)."""
        return [r.msg for r in self.received[topic] if r.at_s > start_s]

    def wait_for_publisher(self, topic: str, timeout_s: float = STARTUP_S) -> None:
        self.spin_until(lambda: self.node.count_publishers(topic) > 0, timeout_s,
                        f'a publisher on {topic}')

    def wait_for_controller(self, what: str, timeout_s: float = STARTUP_S) -> None:
        """Wait until a controller listens to the joint states and the LRF and publishes
        commands, then half a second more (the graph may list its subscriptions before they
        have matched the probe's publishers), so that what the test sends next is heard."""
        self.spin_until(lambda: self.subscribers(JOINT_STATES_TOPIC) > 0
                        and self.subscribers(LRF_TOPIC) > 0
                        and self.node.count_publishers(COMMANDS_TOPIC) > 0, timeout_s, what)
        self.spin(0.5)

    def clear(self) -> None:
        """Forget what was heard, after taking what nodes of an earlier test left queued."""
        self.spin(0.3)
        for messages_ in self.received.values():
            messages_.clear()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def stamps(msgs: list[Any]) -> list[int]:
    """Header stamps of messages, in integer nanoseconds."""
    return [messages.time_of(m.header.stamp) for m in msgs]


def command_array(msgs: list[Any]) -> np.ndarray:
    """Commands of Float64MultiArray messages as a (n, 28) array."""
    return np.array([np.asarray(m.data, dtype=np.float64) for m in msgs]).reshape(len(msgs), 28)


@dataclass
class RosGraph:
    """A test module's ROS domain: its probe and the node processes it started."""

    domain_id: int
    context: Context
    log_dir: Path
    probe: Probe
    started: list[NodeProcess] = field(default_factory=list)

    @property
    def env(self) -> dict[str, str]:
        return ros_env(self.domain_id, self.log_dir)

    def start(self, module: str, *args: str, name: str) -> NodeProcess:
        """Start a node; its stderr goes to ``LOG_DIR/NAME.log`` (appended across restarts;
        the node's ``log()`` is its own process's lines)."""
        node = NodeProcess(module, list(args), self.env, self.log_dir / f'{name}.log')
        self.started.append(node)
        return node

    def sim(self, *args: str, name: str = 'sim') -> NodeProcess:
        return self.start('snakebot_ros.ros.sim_node', *args, name=name)

    def controller(self, genome: Path, *args: str, sim_time: bool,
                   name: str = 'controller') -> NodeProcess:
        ros_args = ['--ros-args', '-p', f'use_sim_time:={str(sim_time).lower()}', *args]
        return self.start('snakebot_ros.ros.controller_node', '--genome', str(genome),
                          *ros_args, name=name)

    def stop_all(self) -> None:
        for node in self.started:
            node.stop()
        self.started.clear()


def ros_graph(tmp_path_factory: pytest.TempPathFactory, name: str) -> Iterator[RosGraph]:
    """Body of a module-scoped fixture: a fresh domain, a probe, and clean-up of all nodes."""
    domain_id = private_domain_id()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = Context()
    # No signal handlers in the test process: Ctrl-C must still stop pytest.
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    log_dir = tmp_path_factory.mktemp(name)
    probe = Probe(context)
    graph = RosGraph(domain_id, context, log_dir, probe)
    try:
        yield graph
    finally:
        graph.stop_all()
        probe.close()
        rclpy.try_shutdown(context=context)


def graph_fixtures(name: str) -> tuple[object, object]:
    """The two fixtures of a test module whose tests all use the ROS graph, to be bound at
    module level as ``graph, _clean = graph_fixtures(NAME)``.

    ``graph`` is module-scoped (:func:`ros_graph`: one domain and one probe for all the
    module's tests, rclpy started once); the autouse ``_clean`` gives each test a probe that
    has heard nothing yet and stops every node the test started, so that no test hears
    another's nodes. ``name`` names the module's log folder. Made here, not written out in each
    module, so that the modules cannot drift apart.
    """
    @pytest.fixture(scope='module', name='graph')
    def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosGraph]:
        """The module's ROS domain, probe and node processes."""
        yield from ros_graph(tmp_path_factory, name)

    @pytest.fixture(autouse=True, name='_clean')
    def clean(graph: RosGraph) -> Iterator[None]:
        """Each test on a cleared probe; its nodes stopped after it."""
        graph.probe.clear()
        yield
        graph.stop_all()

    return graph, clean


def body_state(angles: np.ndarray) -> BodyState:
    """A body at the origin with the joint angles ``angles`` (28) and no motion: all that a
    JointState message carries, for a probe that stands in for the sim."""
    return BodyState(positions=np.zeros((15, 3)), rotations=np.zeros((15, 3, 3)),
                     joint_angles=angles, joint_velocities=np.zeros(28))


def run_heard_trial(graph: RosGraph, genome: Path, *args: str, topic: str,
                    publisher: str) -> None:
    """A lockstep trial of ``genome`` (sim ``ARGS``, ``--exit-when-done``) run to its end,
    with the probe's own subscription to ``topic`` (made by the caller) in place first;
    ``publisher`` names the sim's publisher on ``topic`` in a time-out's message.

    The controller starts only once the sim's publisher on ``topic`` is on the graph and a
    second more has passed, so that the sim has matched the caller's subscription before the
    first period: none of the trial's messages on ``topic`` is lost.
    """
    probe = graph.probe
    sim = graph.sim('--genome', str(genome), '--mode', 'lockstep', *args, '--exit-when-done')
    probe.spin_until(lambda: probe.node.count_publishers(topic) > 0, 60,
                     f'the {publisher} publisher')
    probe.spin(1.0)  # the sim sees this subscription before the controller comes
    graph.controller(genome, sim_time=True)
    probe.spin_until(lambda: not sim.alive(), 120, 'the end of the trial')
    probe.spin(0.5)


def reset_trial(graph: RosGraph) -> None:
    """Call the sim's reset service and wait for its success."""
    probe = graph.probe
    client = probe.node.create_client(Trigger, RESET_SERVICE)
    try:
        assert client.wait_for_service(timeout_sec=30)
        future = client.call_async(Trigger.Request())
        probe.spin_until(future.done, 30, 'the reset')
        response = future.result()
        assert response is not None and response.success
    finally:
        probe.node.destroy_client(client)


def lockstep_trial(graph: RosGraph, genome: Path, tmp_path: Path, periods: int, *,
                   engine: str = 'pybullet', extra: tuple[str, ...] = ()) -> dict[str, object]:
    """One trial of ``periods`` periods of the controller file ``genome`` through the two
    nodes in lockstep on ``engine``; the sim's summary.

    The probe may discover the nodes after they have found each other and run the whole trial,
    so the trial it checks is the second one, after a reset: a new trial from scratch.
    """
    probe = graph.probe
    summary = tmp_path / 'summary.json'
    sim = graph.sim('--genome', str(genome), '--engine', engine, '--mode', 'lockstep',
                    '--duration', str(periods * 0.04), '--summary', str(summary), *extra)
    controller = graph.controller(genome, sim_time=True)
    probe.spin_until(summary.exists, 120, 'the end of the first trial')
    # Discovery can take seconds on a busy machine (a missed announcement waits for the next).
    probe.spin_until(lambda: probe.node.count_publishers(COMMANDS_TOPIC) > 0
                     and probe.node.count_publishers(JOINT_STATES_TOPIC) > 0, 60,
                     'the probe to discover both nodes')
    probe.spin(0.5)
    first = json.loads(summary.read_text())
    # A probe that the graph lists may still miss a trial's first messages while its readers
    # match the writers (seen on a loaded machine): a trial it did not hear whole is run again.
    for _ in range(3):
        summary.unlink()
        probe.clear()
        reset_trial(graph)
        probe.spin_until(summary.exists, 120, 'the end of the trial after a reset')
        probe.spin(0.3)  # the last messages in flight
        heard = stamps(probe.since(JOINT_STATES_TOPIC, 0.0))
        if (len(probe.since(COMMANDS_TOPIC, 0.0)) >= periods
                and {stamp // 40_000_000 for stamp in heard} >= set(range(periods))):
            break
    second = json.loads(summary.read_text())
    assert sim.alive() and controller.alive(), sim.log() + controller.log()
    assert 'a new trial' in controller.log()
    first.pop('wall_time_s')
    second.pop('wall_time_s')
    assert first == second  # a reset starts the same trial again
    return second


def assert_same_trial(graph: RosGraph, summary: dict[str, object], reference: TrialResult,
                      periods: int) -> None:
    """The lockstep trial the probe heard is ``reference`` (the offline trial): its summary,
    its commands and its states, to the bit."""
    expected = reference.summary()
    for key in ('fitness', 'fitness_reading', 'fitness_displacement', 'fitness_path',
                'distance_cm', 'path_cm', 'wall_contacts_by_side', 'periods', 'blew_up'):
        assert summary[key] == expected[key], key
    assert reference.trace is not None
    # Every period's 28 commands, exactly, one per period: none lost, none twice.
    commands = command_array(graph.probe.since(COMMANDS_TOPIC, 0.0))
    np.testing.assert_array_equal(commands, reference.trace.commands)
    # And every state the sim published.
    states = graph.probe.since(JOINT_STATES_TOPIC, 0.0)
    heard = {stamp // 40_000_000: np.asarray(msg.position)
             for stamp, msg in zip(stamps(states), states, strict=True)}
    assert sorted(heard) == list(range(periods))
    for k, angles in heard.items():
        np.testing.assert_array_equal(angles, reference.trace.joint_angles[k])
