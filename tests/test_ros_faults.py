"""Bad messages are refused with a warning and change nothing: a command of the wrong length or
with NaN leaves the sim on its last valid command, a LaserScan or JointState of the wrong length
leaves the controller without an answer for that period.
"""
from __future__ import annotations

import math
import time

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.ros import messages
from snakebot_ros.sim.controller import GenomeController
from snakebot_ros.topics import COMMANDS_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC
from tests.conftest import GENOMES
from tests.ros_support import RosGraph, body_state, command_array, graph_fixtures

SIDEWINDER = GENOMES / 'sidewinder.json'
PERIOD_NS = 40_000_000


graph, _clean = graph_fixtures('faults')


def _publish_for(graph: RosGraph, seconds: float, data: list[float]) -> None:
    """Publish one command at 25 Hz for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        graph.probe.publish(COMMANDS_TOPIC, messages.command_msg(np.asarray(data)))
        graph.probe.spin(0.04)


def _angles(graph: RosGraph) -> np.ndarray:
    return np.asarray(graph.probe.received[JOINT_STATES_TOPIC][-1].msg.position)


def test_bad_commands_are_rejected_and_the_last_valid_one_stays(graph: RosGraph) -> None:
    probe = graph.probe
    sim = graph.sim('--genome', str(SIDEWINDER), '--mode', 'realtime', '--duration', '0')
    probe.wait_for_publisher(JOINT_STATES_TOPIC)
    probe.spin_until(lambda: probe.subscribers(COMMANDS_TOPIC) > 0, 30, 'the sim to listen')
    probe.spin(0.5)
    # Vertical actuators bend the body in the ground plane: 0.3 rad is easy to reach and hold.
    target = [0.0] * 14 + [0.3] * 14
    _publish_for(graph, 1.5, target)
    reached = _angles(graph)
    np.testing.assert_allclose(reached[14:], 0.3, atol=0.05)
    # Warnings are throttled to one a second: the two bad kinds are sent a second apart.
    _publish_for(graph, 1.1, [0.0] * 27)
    _publish_for(graph, 1.1, [math.nan] + [0.0] * 27)
    np.testing.assert_allclose(_angles(graph)[14:], 0.3, atol=0.05)
    log = sim.log()
    assert 'command rejected, the last valid one stays: expected 28 joint commands, got 27' \
        in log
    assert 'non-finite command nan for joint_01_horizontal' in log
    assert sim.alive()


def test_bad_sensor_messages_are_rejected(graph: RosGraph) -> None:
    probe = graph.probe
    controller = graph.controller(SIDEWINDER, sim_time=True)
    probe.wait_for_controller('the controller to listen', 30)
    rng = np.random.default_rng(4)
    angles = rng.uniform(-0.5, 0.5, size=(5, 28))
    raw = rng.uniform(0.05, 0.3, size=(5, 15))

    def send(k: int, *, n_ranges: int = 15, n_joints: int = 28) -> None:
        state = messages.joint_state_msg(body_state(angles[k]), k * PERIOD_NS)
        state.name = state.name[:n_joints]
        state.position = state.position[:n_joints]
        state.velocity = state.velocity[:n_joints]
        probe.publish(JOINT_STATES_TOPIC, state)
        probe.publish(LRF_TOPIC, messages.laser_scan_msg(raw[k][:n_ranges], k * PERIOD_NS,
                                                         range_m=0.3, period_s=0.04))
        probe.spin(0.5)

    send(0)
    assert probe.count(COMMANDS_TOPIC) == 1
    send(1, n_ranges=14)
    send(2, n_joints=27)
    assert probe.count(COMMANDS_TOPIC) == 1
    send(3)
    assert probe.count(COMMANDS_TOPIC) == 2
    log = controller.log()
    assert 'LRF scan rejected: expected 15 LRF readings (one per segment), got 14' in log
    assert "joint state rejected: 1 joints missing, first 'joint_14_vertical'" in log
    # The two good periods are answered as the shared core answers them (float32 readings).
    core = GenomeController(load_genome(SIDEWINDER), TrialConfig())
    expected = [core.command(k, raw[k].astype(np.float32).astype(float), angles[k])
                for k in (0, 3)]
    np.testing.assert_array_equal(command_array(probe.since(COMMANDS_TOPIC, 0.0)),
                                  np.array(expected))
