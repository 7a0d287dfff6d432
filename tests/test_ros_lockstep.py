"""``sim_node`` and ``controller`` in lockstep give the offline trial, period for period, on either
engine.

Real nodes in their own processes; the probe in the test process listens to the live topics.
LaserScan ranges are float32 on the wire, and the shared sensing code rounds readings to float32
in the offline trial too, so a genome that uses its sensors is compared with ``evaluate`` as it
is; a chaotic body turns any difference at all, even 1e-8 m, into a different gait, so nothing
less than identical floats is asked for.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from snakebot_ros import bags
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import genome_from_dict, load_genome
from snakebot_ros.sim.trial import TrialResult, run_trial, scored_by
from snakebot_ros.topics import CLOCK_TOPIC, COMMANDS_TOPIC, JOINT_STATES_TOPIC, LRF_TOPIC
from tests.conftest import GENOMES, REPO
from tests.ros_support import (RosGraph, assert_same_trial, graph_fixtures, lockstep_trial,
                                stamps)

SIDEWINDER = GENOMES / 'sidewinder.json'
SENSING = {
    'format': 'snakebot-genome/1',
    'lrf': {'orientation_deg': 180.0, 'range_cm': 40.0, 'threshold_deg': 5.0},
    'horizontal': '(* -0.3 (cos (+ (* 4.0 time) (* 0.6 segment_id))))',
    'vertical': '(+ (* 0.5 (sin (+ (* 4.0 time) (* 0.6 segment_id)))) (* 0.4 lrf))',
}
"""A sidewinder whose vertical actuators add 0.4 x the proximity its sensor holds."""
PERIODS = 75


graph, _clean = graph_fixtures('lockstep')


def _lockstep(graph: RosGraph, genome: Path, tmp_path: Path,
              engine: str = 'pybullet', extra: tuple[str, ...] = ()) -> dict[str, object]:
    return lockstep_trial(graph, genome, tmp_path, PERIODS, engine=engine, extra=extra)


def _assert_same_trial(graph: RosGraph, summary: dict[str, object],
                       reference: TrialResult) -> None:
    assert_same_trial(graph, summary, reference, PERIODS)


def test_open_loop_genome_gives_the_fitness_of_evaluate(graph: RosGraph,
                                                        tmp_path: Path) -> None:
    summary = _lockstep(graph, SIDEWINDER, tmp_path)
    reference = run_trial(load_genome(SIDEWINDER), TrialConfig(periods=PERIODS, scene='open'))
    _assert_same_trial(graph, summary, reference)


def test_a_genome_scored_by_its_path_gives_the_path_reading_of_evaluate(
        graph: RosGraph, tmp_path: Path) -> None:
    path = tmp_path / 'by_path.json'
    path.write_text(json.dumps({**json.loads(SIDEWINDER.read_text()), 'fitness_reading': 'path'}))
    genome = load_genome(path)
    summary = _lockstep(graph, path, tmp_path)
    reference = run_trial(genome, scored_by(TrialConfig(periods=PERIODS, scene='open'), genome))
    assert reference.fitness_reading == 'path' and reference.fitness == reference.fitness_path
    _assert_same_trial(graph, summary, reference)


def test_sensing_genome_gives_the_fitness_of_evaluate(graph: RosGraph,
                                                      tmp_path: Path) -> None:
    path = tmp_path / 'sensing.json'
    path.write_text(json.dumps(SENSING))
    genome = genome_from_dict(SENSING)
    config = TrialConfig(periods=PERIODS)
    # The test means something only if the sensors change the gait within the trial.
    ablated = run_trial(genome, config, ablate_lrf=True)
    summary = _lockstep(graph, path, tmp_path)
    reference = run_trial(genome, config)
    assert reference.trace is not None and ablated.trace is not None
    assert np.abs(reference.trace.commands - ablated.trace.commands).max() > 0.1
    _assert_same_trial(graph, summary, reference)


def test_mujoco_engine_gives_the_fitness_of_evaluate(graph: RosGraph, tmp_path: Path) -> None:
    # On MuJoCo, and with the genome's commands rate-limited: the limit travels in the file.
    rated = {**SENSING, 'controller': {'max_rate_deg_s': 60.0}}
    path = tmp_path / 'sensing.json'
    path.write_text(json.dumps(rated))
    genome = genome_from_dict(rated)
    config = TrialConfig(periods=PERIODS, physics=PhysicsConfig(engine='mujoco'))
    ablated = run_trial(genome, config, ablate_lrf=True)
    summary = _lockstep(graph, path, tmp_path, engine='mujoco')
    reference = run_trial(genome, config)
    assert reference.trace is not None and ablated.trace is not None
    # The sensors change the gait on this engine too, and it is not PyBullet's trial.
    assert np.abs(reference.trace.commands - ablated.trace.commands).max() > 0.1
    pybullet = run_trial(genome, TrialConfig(periods=PERIODS))
    assert summary['fitness'] != pybullet.fitness
    assert summary['engine'] == 'mujoco'  # the sim node's summary names its engine
    # The limit binds: without it the commands are others.
    unlimited = run_trial(genome_from_dict(SENSING), config)
    assert unlimited.trace is not None
    assert np.abs(reference.trace.commands - unlimited.trace.commands).max() > 0.1
    _assert_same_trial(graph, summary, reference)
    # And `evaluate --engine mujoco` prints that same fitness.
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
                           str(path), '--engine', 'mujoco', '--duration', str(PERIODS * 0.04),
                           '--json'], capture_output=True, text=True, timeout=120, check=True,
                          cwd=REPO)
    assert json.loads(done.stdout)['fitness'] == summary['fitness']


def test_a_perturbed_world_through_ros_is_the_offline_trial_in_that_world(
        graph: RosGraph, tmp_path: Path) -> None:
    # World 1001 of the default set: an actuation delay of one period, 7.8 mm of sensor noise,
    # 1.8 % of readings lost, and every mass, friction and servo a little off.
    from snakebot_ros.perturb import load_perturbation_set
    world = load_perturbation_set().draw(1001)
    assert world.delay_periods == 1 and world.lrf_noise_m > 0.005
    path = tmp_path / 'sensing.json'
    path.write_text(json.dumps(SENSING))
    genome = genome_from_dict(SENSING)
    config = TrialConfig(periods=PERIODS, physics=PhysicsConfig(engine='mujoco'), world=world)
    summary = _lockstep(graph, path, tmp_path, engine='mujoco', extra=('--world', '1001'))
    reference = run_trial(genome, config)
    nominal = run_trial(genome, TrialConfig(periods=PERIODS,
                                            physics=PhysicsConfig(engine='mujoco')))
    assert summary['fitness'] != nominal.fitness  # the world did change the trial
    assert summary['world'] == reference.summary()['world']  # and the summary says which
    _assert_same_trial(graph, summary, reference)


# A kill lands between two periods by wall-clock timing: an answer the controller sent just
# before it died can reach the sim after the sim's first resend (seen twice in full suites,
# never alone), so the state the sim waits in is taken once it has been resent twice.
@pytest.mark.flaky(reruns=2)
def test_controller_killed_and_restarted_the_sim_waits_then_goes_on(
        graph: RosGraph, tmp_path: Path) -> None:
    probe = graph.probe
    sim = graph.sim('--genome', str(SIDEWINDER), '--mode', 'lockstep', '--duration', '0')
    first = graph.controller(SIDEWINDER, sim_time=True)
    probe.spin_until(lambda: probe.count(COMMANDS_TOPIC) > 50
                     and probe.count(JOINT_STATES_TOPIC) > 0, 60, 'lockstep periods')
    first.kill()
    # Left without an answer, the sim sends its last state again every RESEND_S. The first
    # stamp the probe hears three times in a row is the state the sim waits in, however far
    # behind the sim the probe is on a loaded machine (one writer, reliable: messages come in
    # order).
    def repeated() -> int | None:
        heard = stamps(probe.since(JOINT_STATES_TOPIC, 0.0))
        return heard[-1] if len(heard) > 2 and heard[-1] == heard[-2] == heard[-3] > 0 else None

    probe.spin_until(lambda: repeated() is not None, 60, 'the sim to send its state again')
    waiting = repeated()
    assert waiting is not None
    mark = probe.received[JOINT_STATES_TOPIC][-1].at_s
    probe.spin_until(lambda: len(probe.since(JOINT_STATES_TOPIC, mark)) >= 2, 60,
                     'two more resent states')
    # The sim waits for an answer: it sends the same state again, and does not step alone.
    assert sim.alive()
    assert set(stamps(probe.since(JOINT_STATES_TOPIC, mark))) == {waiting}
    graph.controller(SIDEWINDER, sim_time=True, name='controller2')
    probe.spin_until(lambda: max(stamps(probe.since(JOINT_STATES_TOPIC, mark)), default=0)
                     > waiting + 50 * 40_000_000, 60, 'the trial to go on')
    assert sim.alive()


def test_a_recording_of_the_live_topics_has_the_topics_and_types_of_evaluate_record(
        graph: RosGraph, tmp_path: Path) -> None:
    # What `ros2 bag record` does, done with rosbags: take the live CDR bytes off the graph.
    probe = graph.probe
    live = tmp_path / 'live'
    store = get_typestore(Stores.ROS2_JAZZY)
    kinds = {CLOCK_TOPIC: 'rosgraph_msgs/msg/Clock',
             JOINT_STATES_TOPIC: 'sensor_msgs/msg/JointState',
             LRF_TOPIC: 'sensor_msgs/msg/LaserScan',
             COMMANDS_TOPIC: 'std_msgs/msg/Float64MultiArray'}
    raw: dict[str, list[bytes]] = {topic: [] for topic in kinds}
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, LaserScan
    from std_msgs.msg import Float64MultiArray
    for topic, kind in ((CLOCK_TOPIC, Clock), (JOINT_STATES_TOPIC, JointState),
                        (LRF_TOPIC, LaserScan), (COMMANDS_TOPIC, Float64MultiArray)):
        probe.node.create_subscription(kind, topic, raw[topic].append, qos_profile_sensor_data,
                                       raw=True)
    graph.sim('--genome', str(SIDEWINDER), '--mode', 'realtime', '--duration', '0')
    graph.controller(SIDEWINDER, sim_time=False)
    probe.spin_until(lambda: all(len(v) > 5 for v in raw.values()), 60, 'the live topics')
    hashes = {topic: probe.node.get_publishers_info_by_topic(topic)[0].topic_type_hash
              for topic in kinds}
    with Writer(live, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, kind in kinds.items():
            connection = writer.add_connection(topic, kind, typestore=store)
            for index, data in enumerate(raw[topic]):
                writer.write(connection, index, data)
                store.deserialize_cdr(data, kind)  # the bytes decode as the bag's type
            # The live type is the one the bag declares, down to its type hash (RIHS01).
            assert str(hashes[topic]) == connection.digest, topic
    recorded = tmp_path / 'recorded'
    result = run_trial(load_genome(SIDEWINDER), TrialConfig(periods=5))
    bags.write_trial_bag(recorded, result, genome=load_genome(SIDEWINDER))
    recorded_topics = bags.bag_topics(recorded)
    for topic, kind in bags.bag_topics(live).items():
        assert recorded_topics[topic] == kind
