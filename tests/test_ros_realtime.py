"""The two nodes on the wall clock: commands flow, either node can die and come back, the reset
service starts a new trial, and SIGINT stops both with status 0.

The command period itself (its median over 10 s) is measured by ``benchmarks/ros_realtime.py``,
not asserted here: a loaded test machine is not a real-time system.
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from snakebot_ros.topics import COMMANDS_TOPIC, JOINT_STATES_TOPIC
from tests.conftest import GENOMES
from tests.ros_support import (NodeProcess, RosGraph, command_array, graph_fixtures, reset_trial,
                                stamps)

SIDEWINDER = GENOMES / 'sidewinder.json'
PERIOD_NS = 40_000_000


graph, _clean = graph_fixtures('realtime')


def _pair(graph: RosGraph, *, sim_name: str = 'sim',
          controller_name: str = 'controller') -> tuple[NodeProcess, NodeProcess]:
    sim = graph.sim('--genome', str(SIDEWINDER), '--mode', 'realtime', '--duration', '0',
                    name=sim_name)
    controller = graph.controller(SIDEWINDER, sim_time=False, name=controller_name)
    _wait_commands(graph, 0.0)
    graph.probe.spin_until(lambda: graph.probe.count(JOINT_STATES_TOPIC) > 5, 30, 'the sim')
    return sim, controller


def _wait_commands(graph: RosGraph, since_s: float, count: int = 5) -> None:
    graph.probe.spin_until(lambda: len(graph.probe.since(COMMANDS_TOPIC, since_s)) >= count,
                           60, f'{count} commands')


def _consecutive(stamps_ns: list[int]) -> bool:
    """One period after another: the sim stepped every period and none twice."""
    return all(b == a + PERIOD_NS for a, b in zip(stamps_ns, stamps_ns[1:], strict=False))


def test_commands_flow_and_the_gait_moves(graph: RosGraph) -> None:
    _pair(graph)
    start = time.monotonic()
    graph.probe.spin(2.0)
    commands = command_array(graph.probe.since(COMMANDS_TOPIC, start))
    assert len(commands) > 20  # 50 at 25 Hz
    assert commands.shape[1] == 28 and np.isfinite(commands).all()
    assert np.ptp(commands, axis=0).max() > 0.1
    states = stamps(graph.probe.since(JOINT_STATES_TOPIC, start))
    assert len(states) > 20 and _consecutive(states)


def test_without_readings_the_controller_holds_its_last_command_and_warns(
        graph: RosGraph) -> None:
    probe = graph.probe
    sim, controller = _pair(graph)
    killed, killed_wall = time.monotonic(), time.time()
    sim.kill()
    probe.spin(0.5)  # what was in flight, and the readings' 0.2 s timeout
    mark = time.monotonic()
    probe.spin(2.5)
    held = command_array(probe.since(COMMANDS_TOPIC, mark))
    assert len(held) > 25 and (held == held[0]).all()
    # The warnings since the kill, by their wall-clock stamps ("[WARN] [1797354268.17...]"):
    # a sim slow to start on a loaded machine can make the controller warn before it, too.
    warnings = [line for line in controller.log().splitlines()
                if 'holding the last command' in line
                and float(line.split('] [', 1)[1].split(']', 1)[0]) >= killed_wall]
    # Throttled: one a second, not one a period (25 a second), over however long the wait
    # took on a loaded machine.
    assert 1 <= len(warnings) <= int(time.monotonic() - killed) + 2
    # A new sim: the controller takes it as a new trial and moves again.
    graph.sim('--genome', str(SIDEWINDER), '--mode', 'realtime', '--duration', '0',
              name='sim2')
    again = time.monotonic()
    probe.spin_until(lambda: any(not np.array_equal(c, held[0]) for c in command_array(
        probe.since(COMMANDS_TOPIC, again))), 60, 'commands from fresh readings')
    assert controller.alive()


def test_the_sim_goes_on_without_the_controller_and_takes_a_new_one(graph: RosGraph) -> None:
    probe = graph.probe
    sim, controller = _pair(graph)
    controller.kill()
    mark = time.monotonic()
    # 1.5 s of a free-running sim is 37 states; a loaded machine may need longer to deliver 21.
    probe.spin_until(lambda: len(probe.since(JOINT_STATES_TOPIC, mark)) > 20, 30,
                     'states without a controller')
    states = stamps(probe.since(JOINT_STATES_TOPIC, mark))
    assert len(states) > 20, (sim.alive(), {k: len(v) for k, v in probe.received.items()},
                              sim.log()[-2000:])
    assert _consecutive(states)
    graph.controller(SIDEWINDER, sim_time=False, name='controller2')
    _wait_commands(graph, time.monotonic(), 10)
    assert sim.alive()


def test_reset_starts_a_new_trial(graph: RosGraph) -> None:
    probe = graph.probe
    _, controller = _pair(graph)
    probe.spin(1.0)
    before = max(stamps(probe.since(JOINT_STATES_TOPIC, 0.0)))
    reset_trial(graph)
    mark = time.monotonic()
    probe.spin(1.0)
    after = stamps(probe.since(JOINT_STATES_TOPIC, mark))
    assert after and after[0] < before and min(after) < 40 * PERIOD_NS
    _wait_commands(graph, mark)
    assert 'a new trial' in controller.log()


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_sigint_stops_both_with_status_0(graph: RosGraph, mode: str) -> None:
    sim = graph.sim('--genome', str(SIDEWINDER), '--mode', mode, '--duration', '0')
    controller = graph.controller(SIDEWINDER, sim_time=mode == 'lockstep')
    _wait_commands(graph, 0.0)
    status = sim.interrupt()
    assert status == 0, (status, sim.log()[-3000:])
    status = controller.interrupt()
    assert status == 0, (status, controller.log()[-3000:])
