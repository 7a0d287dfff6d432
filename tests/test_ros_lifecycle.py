"""``controller --managed``: a lifecycle node driven through ``/controller/change_state``.

Configure loads and checks the genome (a bad one fails the transition, the node stays
unconfigured and the log names the file and the field); activate starts commanding, with the
commands the shared core computes; deactivate holds by publishing nothing and computing nothing,
so that activate resumes where it paused; cleanup drops the genome; shutdown works from every
state and Ctrl-C ends the process with status 0.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import genome_from_dict, load_genome
from snakebot_ros.ros import messages
from snakebot_ros.sim.controller import GenomeController
from snakebot_ros.topics import COMMANDS_TOPIC, IMU_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC
from tests.conftest import GENOMES, REPO
from tests.ros_support import (STARTUP_S, NodeProcess, RosGraph, body_state, command_array,
                                graph_fixtures)

PERIOD_NS = 40_000_000
STEERED = REPO / 'results' / 'wall_estimator' / 'steered.json'
SENSING = {
    'format': 'snakebot-genome/1',
    'lrf': {'orientation_deg': 180.0, 'range_cm': 40.0, 'threshold_deg': 5.0},
    'horizontal': '(* -0.3 (cos (+ (* 4.0 time) (* 0.6 segment_id))))',
    'vertical': '(+ (* 0.5 (sin (+ (* 4.0 time) (* 0.6 segment_id)))) (* 0.4 lrf))',
}
"""A sidewinder whose vertical actuators add 0.4 x the proximity its sensor holds: its commands
depend on the readings and on every period the sample-and-hold has seen."""
QUIET_S = 1.0
"""How long a test listens to make sure that nothing comes. Seconds."""


graph, _clean = graph_fixtures('lifecycle')


class Lifecycle:
    """The probe as a lifecycle manager of the node ``/controller``."""

    def __init__(self, graph: RosGraph) -> None:
        self.probe = graph.probe
        node = self.probe.node
        self._change = node.create_client(ChangeState, '/controller/change_state')
        self._get = node.create_client(GetState, '/controller/get_state')
        self._set = node.create_client(SetParameters, '/controller/set_parameters')
        for client in (self._change, self._get, self._set):
            self.probe.spin_until(client.service_is_ready, STARTUP_S, client.srv_name)

    def _call(self, client, request):  # type: ignore[no-untyped-def]
        future = client.call_async(request)
        self.probe.spin_until(future.done, 30, f'an answer of {client.srv_name}')
        response = future.result()
        assert response is not None
        return response

    def change(self, label: str) -> bool:
        """Ask for the transition ``label``; whether it succeeded."""
        request = ChangeState.Request(transition=Transition(label=label))
        return bool(self._call(self._change, request).success)

    def state(self) -> str:
        return str(self._call(self._get, GetState.Request()).current_state.label)

    def set_genome(self, path: Path) -> None:
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(path))
        response = self._call(self._set, SetParameters.Request(
            parameters=[Parameter(name='genome', value=value)]))
        assert response.results[0].successful

    def close(self) -> None:
        for client in (self._change, self._get, self._set):
            self.probe.node.destroy_client(client)


def _managed(graph: RosGraph, *args: str, sim_time: bool,
             parameters: tuple[str, ...] = ()) -> tuple[NodeProcess, Lifecycle]:
    """``controller --managed ARGS`` with ROS parameters (``name:=value``), and its manager."""
    ros_args = [arg for parameter in (f'use_sim_time:={str(sim_time).lower()}', *parameters)
                for arg in ('-p', parameter)]
    node = graph.start('snakebot_ros.ros.controller_node', '--managed', *args, '--ros-args',
                       *ros_args, name='controller')
    return node, Lifecycle(graph)


class Inputs:
    """Joint states and raw readings of a few periods, and what the core answers to them."""

    def __init__(self, genome: Path, n: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.angles = rng.uniform(-0.5, 0.5, size=(n, 28))
        self.raw = rng.uniform(0.05, 0.3, size=(n, 15))
        self.genome = genome

    def send(self, graph: RosGraph, k: int, *, wall_time: bool = False) -> None:
        stamp_ns = time.time_ns() if wall_time else k * PERIOD_NS
        graph.probe.publish(JOINT_STATES_TOPIC,
                            messages.joint_state_msg(body_state(self.angles[k]), stamp_ns))
        graph.probe.publish(LRF_TOPIC, messages.laser_scan_msg(
            self.raw[k], stamp_ns, range_m=0.3, period_s=0.04))

    def expected(self, periods: list[int]) -> np.ndarray:
        """The core's commands for ``periods`` in that order (readings float32, as on the
        wire)."""
        core = GenomeController(load_genome(self.genome), TrialConfig())
        return np.array([core.command(k, self.raw[k].astype(np.float32).astype(float),
                                      self.angles[k]) for k in periods])


def _commands(graph: RosGraph) -> int:
    return graph.probe.count(COMMANDS_TOPIC)


def _sensing_genome(tmp_path: Path) -> Path:
    path = tmp_path / 'sensing.json'
    path.write_text(json.dumps(genome_from_dict(SENSING).to_dict()))
    return path


def test_every_transition_on_sim_time(graph: RosGraph, tmp_path: Path) -> None:
    probe = graph.probe
    genome = _sensing_genome(tmp_path)
    inputs = Inputs(genome, 6, seed=7)
    node, lifecycle = _managed(graph, '--genome', str(genome), sim_time=True)
    try:
        assert lifecycle.state() == 'unconfigured'
        assert lifecycle.change('configure')
        assert lifecycle.state() == 'inactive'
        graph.probe.wait_for_controller('the configured controller on the topics')

        # Inactive: a period comes and is not answered.
        inputs.send(graph, 0)
        probe.spin(QUIET_S)
        assert _commands(graph) == 0
        # Activate: the waiting period is answered, then each new one.
        assert lifecycle.change('activate')
        assert lifecycle.state() == 'active'
        probe.spin_until(lambda: _commands(graph) == 1, 10, 'the answer of period 0')
        for k in (1, 2):
            inputs.send(graph, k)
            probe.spin_until(lambda k=k: _commands(graph) == k + 1, 10, f'period {k}')

        # Deactivate holds: nothing is published, not even the last command again, and the
        # period that comes meanwhile is not computed.
        assert lifecycle.change('deactivate')
        assert lifecycle.state() == 'inactive'
        inputs.send(graph, 3)
        probe.spin(QUIET_S)
        assert _commands(graph) == 3
        assert 'holding' in node.log()
        # Activate resumes: period 3 is answered as if nothing had paused the controller.
        assert lifecycle.change('activate')
        probe.spin_until(lambda: _commands(graph) == 4, 10, 'the answer of period 3')
        inputs.send(graph, 4)
        probe.spin_until(lambda: _commands(graph) == 5, 10, 'period 4')
        np.testing.assert_array_equal(command_array(probe.since(COMMANDS_TOPIC, 0.0)),
                                      inputs.expected([0, 1, 2, 3, 4]))

        # Cleanup: unconfigured, the genome dropped; nothing answers any more.
        assert lifecycle.change('deactivate')
        assert lifecycle.change('cleanup')
        assert lifecycle.state() == 'unconfigured'
        probe.spin_until(lambda: probe.subscribers(JOINT_STATES_TOPIC) == 0, 10,
                         'the controller to stop listening')
        inputs.send(graph, 5)
        probe.spin(QUIET_S)
        assert _commands(graph) == 5
        # A configured node can be configured again after cleanup, and shut down from active.
        assert lifecycle.change('configure')
        assert lifecycle.change('activate')
        assert lifecycle.change('shutdown')
        assert lifecycle.state() == 'finalized'
        assert node.alive()
    finally:
        lifecycle.close()
    assert node.interrupt() == 0, node.log()
    log = node.log()
    assert 'shut down from active' in log
    assert 'Traceback' not in log


def test_wall_clock_deactivate_publishes_nothing(graph: RosGraph, tmp_path: Path) -> None:
    """On the wall clock the unmanaged controller sends its last command again when readings
    stop; an inactive managed one stays silent even while fresh readings keep coming."""
    probe = graph.probe
    genome = GENOMES / 'sidewinder.json'
    inputs = Inputs(genome, 1, seed=3)
    node, lifecycle = _managed(graph, '--genome', str(genome), sim_time=False)

    def feed(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            inputs.send(graph, 0, wall_time=True)
            probe.spin(0.04)

    try:
        assert lifecycle.change('configure')
        graph.probe.wait_for_controller('the configured controller on the topics')
        feed(QUIET_S)
        assert _commands(graph) == 0
        assert lifecycle.change('activate')
        feed(1.0)
        active = probe.count(COMMANDS_TOPIC)
        assert active >= 10  # 25 Hz
        assert lifecycle.change('deactivate')
        deactivated_s = time.monotonic()
        feed(QUIET_S)
        # Commands published before the transition may still be in flight for a moment.
        assert probe.since(COMMANDS_TOPIC, deactivated_s + 0.2) == []
        # Shutdown from inactive.
        assert lifecycle.change('shutdown')
        assert lifecycle.state() == 'finalized'
    finally:
        lifecycle.close()
    assert node.interrupt() == 0, node.log()


def test_a_bad_genome_fails_configure_and_names_the_file(graph: RosGraph,
                                                         tmp_path: Path) -> None:
    missing = tmp_path / 'missing.json'
    malformed = tmp_path / 'malformed.json'
    malformed.write_text('{"format": ')
    out_of_range = tmp_path / 'far.json'
    out_of_range.write_text(json.dumps({**SENSING, 'lrf': {**SENSING['lrf'],  # type: ignore
                                                            'range_cm': 900.0}}))
    steered = json.loads(STEERED.read_text())
    bad_steered = tmp_path / 'bad_steered.json'
    bad_steered.write_text(json.dumps({**steered, 'lrf': {**steered['lrf'],
                                                          'sampling': 'sometimes'}}))
    # The genome given as a ROS parameter, as a launch file would.
    node, lifecycle = _managed(graph, sim_time=True, parameters=(f'genome:={missing}',))
    try:
        for path, problem in ((missing, 'no such controller file'),
                              (malformed, 'not JSON: Expecting value at line 1 column 12'),
                              (out_of_range, 'lrf.range_cm: must be in [5, 69] cm, got 900.0'),
                              (bad_steered, "lrf.sampling: expected one of held, "
                                            "every_period, got 'sometimes'")):
            if path != missing:
                lifecycle.set_genome(path)
            assert not lifecycle.change('configure')
            assert lifecycle.state() == 'unconfigured'
            graph.probe.spin(0.2)
            assert f'configure failed: {path}: {problem}' in node.log()
        assert graph.probe.subscribers(JOINT_STATES_TOPIC) == 0
        # Fixed: the same node configures, with a genome or a steered gait.
        lifecycle.set_genome(GENOMES / 'sidewinder.json')
        assert lifecycle.change('configure')
        assert lifecycle.state() == 'inactive'
        assert lifecycle.change('cleanup')
        lifecycle.set_genome(STEERED)
        assert lifecycle.change('configure')
        assert lifecycle.state() == 'inactive'
        # A steered gait reads the IMU.
        graph.probe.spin_until(lambda: graph.probe.subscribers(IMU_TOPIC) == 1, STARTUP_S,
                               'the IMU subscription')
        assert lifecycle.change('shutdown')
        assert lifecycle.state() == 'finalized'
    finally:
        lifecycle.close()
    assert node.interrupt() == 0, node.log()
    assert 'Traceback' not in node.log()


def test_no_genome_fails_configure_with_a_clear_message(graph: RosGraph) -> None:
    node, lifecycle = _managed(graph, sim_time=True)
    try:
        assert not lifecycle.change('configure')
        assert lifecycle.state() == 'unconfigured'
        graph.probe.spin(0.2)
        assert ('configure failed: no genome: start with --genome G.json or set the genome '
                'parameter') in node.log()
        assert node.alive()
    finally:
        lifecycle.close()
    # Ctrl-C in unconfigured: a clean exit, through the shutdown transition.
    assert node.interrupt() == 0, node.log()
    assert 'shut down from unconfigured' in node.log()


def test_unmanaged_without_a_genome_is_a_usage_error(graph: RosGraph) -> None:
    result = subprocess.run([sys.executable, '-m', 'snakebot_ros.ros.controller_node'],
                            capture_output=True, text=True, cwd=REPO, env=graph.env, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        'controller: error: --genome G.json is required (or --managed, to give the genome at '
        'configure)']
