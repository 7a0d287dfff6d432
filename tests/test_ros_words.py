"""What the nodes say to a user watching them (issue 32): a silence said once, not every second;
the controller's start line in plain words; the sim's world and damage named; the evolver
node's bag folder named; a second publisher of commands warned of."""
from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from snakebot_ros.config import TrialConfig
from snakebot_ros.ros import controller_node, messages
from snakebot_ros.ros.launching import private_domain_id
from snakebot_ros.sim.controllers.base import make_controller, read_controller
from snakebot_ros.topics import COMMANDS_TOPIC, JOINT_STATES_TOPIC
from tests.conftest import GENOMES, REPO
from tests.ros_support import RosGraph, ros_env, ros_graph

SIDEWINDER = GENOMES / 'sidewinder.json'
SENSING = REPO / 'results' / 'evolution' / 'paper' / 'run_00' / 'best.json'
STEERED = REPO / 'results' / 'wall_estimator' / 'steered.json'


@pytest.fixture(scope='module')
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosGraph]:
    yield from ros_graph(tmp_path_factory, 'words')


@pytest.fixture(autouse=True)
def _clean(request: pytest.FixtureRequest) -> Iterator[None]:
    yield
    if 'graph' in request.fixturenames:
        request.getfixturevalue('graph').stop_all()


# -- the controller's start line ---------------------------------------------------------------
def _reads(path: Path) -> str:
    spec = read_controller(str(path), max_range_cm=TrialConfig().robot.length_m * 100.0)
    return controller_node._reads_words(make_controller(spec, TrialConfig()))


def test_the_start_line_says_in_words_what_the_controller_reads() -> None:
    assert _reads(SIDEWINDER) == 'its expressions do not read the LRF (joint angles only)'
    assert _reads(SENSING) == 'its expressions read the LRF'
    assert _reads(STEERED).startswith('it reads the LRF and the IMU of segment_')


# -- a silence, said once ----------------------------------------------------------------------
class _Quiet:
    """The controller's state for saying a silence, with a clock and a log of its own."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, *, publishers: int = 1) -> None:
        self.now = 0.0
        monkeypatch.setattr(controller_node.time, 'monotonic', lambda: self.now)
        self.lines: list[str] = []
        log = SimpleNamespace(warning=lambda text: self.lines.append(f'WARN {text}'),
                              info=lambda text: self.lines.append(f'INFO {text}'))
        self.publishers = publishers
        node: Any = SimpleNamespace(
            _last_period_s=0.0, _quiet_said=False, _sim_gone=False, _held_since_s=None,
            _joints=object(), _ranges=object(), _last_command=None, get_logger=lambda: log,
            count_publishers=lambda topic: self.publishers if topic == JOINT_STATES_TOPIC
            else 1)
        node._quiet = lambda *a, **k: controller_node._Controller._quiet(node, *a, **k)
        node._publish = lambda command: None
        self.node = node

    def watchdog(self) -> None:
        controller_node._Controller._watchdog(self.node)

    def hold(self, missing: list[str]) -> None:
        controller_node._Controller._hold(self.node, missing, self.now)


def test_on_sim_time_a_quiet_sim_is_warned_of_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # A lockstep sim whose trial is over waits for a reset, quiet for good: one warning
    # after 2 s, not one a second (nor one each time the quiet doubles).
    quiet = _Quiet(monkeypatch)
    for tick in range(121):  # a minute of the watchdog's half-second ticks
        quiet.now = tick / 2
        quiet.watchdog()
    assert quiet.lines == ['WARN no readings for 2.0 s on sim time; the last command stays '
                           '(said once; "readings again" when they come)']
    # Readings again, said once; then quiet again: warned once more, after 2 s.
    quiet.node._last_period_s = 60.0
    quiet.lines.clear()
    for tick in range(121, 127):
        quiet.now = tick / 2
        quiet.watchdog()
    assert quiet.lines == ['INFO readings again: commanding',
                           'WARN no readings for 2.0 s on sim time; the last command stays '
                           '(said once; "readings again" when they come)']


def test_on_the_wall_clock_a_silence_is_said_once(monkeypatch: pytest.MonkeyPatch) -> None:
    quiet = _Quiet(monkeypatch)
    quiet.node._last_command = object()
    for tick in range(36 * 25):  # 36 s of the 25 Hz timer without readings
        quiet.now = tick * 0.04
        # Inputs that stop together time out a tick apart: one silence, said after a second.
        quiet.hold(['joint states'] if tick == 0 else ['joint states', 'LRF'])
        quiet.publishers = 0 if tick > 30 * 25 else 1
    assert quiet.lines == [
        'WARN no fresh joint states and LRF; holding the last command (said once; "readings '
        'again" when they come)',
        f'INFO nothing publishes {JOINT_STATES_TOPIC} any more: the sim has left the graph']
    quiet.lines.clear()
    quiet.node._held_since_s = None  # what a tick with fresh readings does
    quiet.node._quiet(None)
    quiet.node._quiet(None)
    assert quiet.lines == ['INFO readings again: commanding']
    # A blip shorter than a second is not worth a line.
    quiet.lines.clear()
    for tick in range(10):
        quiet.now = 100.0 + tick * 0.04
        quiet.hold(['LRF'])
    assert quiet.lines == []


def test_the_first_readings_get_time_to_be_discovered(monkeypatch: pytest.MonkeyPatch) -> None:
    # A controller started with its sim finds it in a few seconds: no warning before five.
    quiet = _Quiet(monkeypatch)
    quiet.node._joints = quiet.node._ranges = None
    for tick in range(10 * 25):
        quiet.now = tick * 0.04
        quiet.hold(['joint states', 'LRF'])
        if quiet.now < 5.0:
            assert quiet.lines == []
    assert quiet.lines == ['WARN no joint states and LRF yet; no command yet (said once; '
                           '"readings again" when they come)']
    sim_time = _Quiet(monkeypatch)
    sim_time.node._joints = None
    for tick in range(20):
        sim_time.now = tick / 2
        sim_time.watchdog()
    assert [line.split(' s ')[0] for line in sim_time.lines] == ['WARN no readings for 5.0']


def test_after_the_sim_exits_the_controller_warns_once(graph: RosGraph) -> None:
    probe = graph.probe
    sim = graph.sim('--genome', str(SIDEWINDER), '--engine', 'mujoco', '--mode', 'realtime',
                    '--duration', '0', name='sim')
    controller = graph.controller(SIDEWINDER, sim_time=False)
    probe.spin_until(lambda: probe.count(COMMANDS_TOPIC) > 10, 90, 'the controller to command')
    assert sim.interrupt() == 0
    probe.spin(8.0)
    assert controller.alive()
    log = controller.log()
    # One line, not one a second (8 over these 8 s); before the sim, maybe one of waiting.
    assert log.count('holding the last command') == 1, log
    assert log.count('no fresh') <= 2 and log.count('the sim has left the graph') <= 1


# -- the sim names its world -------------------------------------------------------------------
def test_the_sim_names_its_world_and_damage_at_start_and_at_the_end(
        graph: RosGraph, tmp_path: Path) -> None:
    damaged = json.loads(SIDEWINDER.read_text())
    damaged.setdefault('provenance', {})['limp'] = [3]
    genome = tmp_path / 'limp.json'
    genome.write_text(json.dumps(damaged))
    sim = graph.sim('--genome', str(genome), '--engine', 'mujoco', '--mode', 'lockstep',
                    '--world', '3', '--duration', '0.2', '--exit-when-done', name='sim_world')
    graph.controller(genome, sim_time=True, name='controller_world')
    assert sim.wait(120) == 0, sim.log()
    lines = sim.log().splitlines()
    (start,) = [line for line in lines if ' trial of ' in line]
    (over,) = [line for line in lines if 'trial over' in line]
    world = "perturbed world 3 of set 'default', limp actuators 3"
    assert f'on mujoco, {world}; LRF' in start
    assert f'in 0.20 s ({world}); exiting' in over


def test_a_second_publisher_of_commands_is_warned_of(graph: RosGraph) -> None:
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    sim = graph.sim('--genome', str(SIDEWINDER), '--engine', 'mujoco', '--mode', 'realtime',
                    '--duration', '0', name='sim_two')
    probe = graph.probe
    probe.spin_until(lambda: ' trial of ' in sim.log(), 90, 'the sim to start')
    probe.publish(COMMANDS_TOPIC, messages.command_msg(np.zeros(28)))
    other = Node('other_graph', context=graph.context)
    try:
        other.create_publisher(Float64MultiArray, COMMANDS_TOPIC, messages.TOPIC_QOS)
        probe.spin_until(lambda: f'2 publishers on {COMMANDS_TOPIC}' in sim.log(), 60,
                         'the warning of two publishers')
    finally:
        other.destroy_node()
    assert 'another graph on this ROS_DOMAIN_ID' in sim.log()


# -- the evolver node names its bags' folder ---------------------------------------------------
def test_the_evolver_node_names_its_bag_folder_once_a_run(tmp_path: Path) -> None:
    out = tmp_path / 'experiment'
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.ros.evolver_node', '--preset', 'quick',
         '--population', '6', '--generations', '2', '--trial-periods', '25', '--workers', '1',
         '--seed', '5', '--out', str(out)],
        env=ros_env(private_domain_id(), tmp_path), cwd=tmp_path, capture_output=True,
        text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    bags = out / 'run_00' / 'bags'
    named = [line for line in done.stdout.splitlines() if str(bags) in line]
    assert named == [f'evolver_node: run 00: the best trial of each generation is recorded '
                     f'as a bag in {bags}/gen_NNN (`analyze {bags}/gen_000` draws one)']
    assert (bags / 'gen_000').is_dir() and (bags / 'gen_001').is_dir()
