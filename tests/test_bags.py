"""Recorded trials: rosbag2 bags in MCAP storage that read back to the same trace, that a
plain MCAP reader with ROS 2 decoding understands, project messages included, and that carry
the robot description, the segments' transforms and the markers a viewer draws."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros import bags
from snakebot_ros.config import TrialConfig
from snakebot_ros.description import robot_urdf, segment_link, sphere_offset_m
from snakebot_ros.genome import genome_from_dict, load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.trial import Trace, TrialResult, run_trial
from tests.conftest import GENOMES, REPO, ROBOT

SENSING = genome_from_dict({
    'format': 'snakebot-genome/1',
    'lrf': {'orientation_deg': 180.0, 'range_cm': 40.0, 'threshold_deg': 5.0},
    'horizontal': '(* -0.3 (cos (+ (* 4.0 time) (* 0.6 segment_id))))',
    'vertical': '(+ (* 0.5 (sin (+ (* 4.0 time) (* 0.6 segment_id)))) (* 0.4 lrf))',
})
PERIODS = 40
TRACE_FIELDS = ('time_s', 'com', 'positions', 'joint_angles', 'commands', 'raw_lrf',
                'held_lrf', 'fired', 'contacts')


@pytest.fixture(scope='module')
def result() -> TrialResult:
    return run_trial(SENSING, TrialConfig(periods=PERIODS))


def _assert_same_trace(got: Trace | None, expected: Trace | None) -> None:
    assert got is not None and expected is not None
    for name in TRACE_FIELDS:
        a, b = getattr(got, name), getattr(expected, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_a_recorded_trial_reads_back_to_the_same_trace(tmp_path: Path,
                                                       result: TrialResult) -> None:
    assert result.trace is not None and np.isfinite(result.trace.held_lrf).any()
    bag = bags.write_trial_bag(tmp_path / 'trial', result, genome=SENSING)
    assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))
    recorded = bags.read_trial_bag(bag)
    _assert_same_trace(recorded.result.trace, result.trace)
    assert recorded.result.summary() == result.summary()
    assert recorded.genome == SENSING
    assert recorded.generations == ()


def test_a_perturbed_trial_records_its_world(tmp_path: Path) -> None:
    world = load_perturbation_set().draw(1003)
    config = TrialConfig(periods=PERIODS, world=world)
    perturbed = run_trial(SENSING, config)
    bag = bags.write_trial_bag(tmp_path / 'trial', perturbed, genome=SENSING, config=config)
    recorded = bags.read_trial_bag(bag)
    assert not world.nominal and recorded.result.world == world
    assert recorded.result.summary() == perturbed.summary()
    # A nominal trial's bag says nominal.
    nominal = run_trial(SENSING, TrialConfig(periods=PERIODS))
    bag = bags.write_trial_bag(tmp_path / 'nominal', nominal, genome=SENSING)
    assert bags.read_trial_bag(bag).result.world.nominal


def _rewrite_summary(source: Path, target: Path, definition: str,
                     change: Any) -> None:
    """A copy of the bag at ``source`` whose summary is written with ``definition`` (its
    fields filled from the original by ``change``), as an earlier version would have."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    new = bags.typestore()
    old = get_typestore(Stores.ROS2_JAZZY)
    old.register(get_types_from_msg(definition, bags.SUMMARY_TYPE))
    with Reader(source) as reader, Writer(target, version=bags.BAG_VERSION,
                                          storage_plugin=StoragePlugin.MCAP) as writer:
        made = {c.id: writer.add_connection(
            c.topic, c.msgtype, typestore=old if c.topic == bags.SUMMARY_TOPIC else new)
            for c in reader.connections}
        for connection, time_ns, raw in reader.messages():
            if connection.topic == bags.SUMMARY_TOPIC:
                message = new.deserialize_cdr(raw, connection.msgtype)
                fields = change({name: getattr(message, name)
                                 for name in old.types[bags.SUMMARY_TYPE].__dataclass_fields__
                                 if hasattr(message, name)})
                raw = old.serialize_cdr(old.types[bags.SUMMARY_TYPE](**fields),
                                        connection.msgtype)
            writer.write(made[connection.id], time_ns, raw)


def test_a_bag_of_an_earlier_summary_reads_with_the_definition_it_stored(
        tmp_path: Path, result: TrialResult) -> None:
    # Written before the summary had world_json: decoded with the bag's own definition.
    bag = bags.write_trial_bag(tmp_path / 'now', result, genome=SENSING)
    text = (REPO / 'msg_defs' / 'TrialSummary.msg').read_text(encoding='utf-8')
    earlier = '\n'.join(line for line in text.splitlines()
                        if not line.startswith('string world_json'))
    _rewrite_summary(bag, tmp_path / 'earlier', earlier, lambda fields: fields)
    recorded = bags.read_trial_bag(tmp_path / 'earlier')
    assert recorded.result.world.nominal
    assert recorded.result.summary() == result.summary()


def test_a_damaged_world_in_a_bag_is_named_once(tmp_path: Path, result: TrialResult) -> None:
    bag = bags.write_trial_bag(tmp_path / 'now', result, genome=SENSING)
    text = (REPO / 'msg_defs' / 'TrialSummary.msg').read_text(encoding='utf-8')
    for world, words in (('{"torque_scale": "x"}', 'world_json: world.torque_scale'),
                         ('{not json', 'world_json: not JSON')):
        target = tmp_path / f'damaged_{len(world)}'
        _rewrite_summary(bag, target, text,
                         lambda fields, world=world: {**fields, 'world_json': world})
        with pytest.raises(bags.BagError) as raised:
            bags.read_trial_bag(target)
        message = str(raised.value)
        assert words in message and message.count(str(target)) == 1, message


def test_a_blown_up_trial_keeps_what_happened_before(tmp_path: Path) -> None:
    # A trial that ends early: truncated trace, zero score, reason kept.
    fake = run_trial(SENSING, TrialConfig(periods=10))
    assert fake.trace is not None
    blown = TrialResult(fitness=0.0, distance_cm=0.0, reached_end=False,
                        wall_contacts=fake.wall_contacts, periods=7, duration_s=0.28,
                        blew_up=True, blow_up_reason='a segment left the scene at t = 0.28 s',
                        scene='corridor', trace=fake.trace.truncated(6))
    recorded = bags.read_trial_bag(bags.write_trial_bag(tmp_path / 'b', blown, genome=SENSING))
    _assert_same_trace(recorded.result.trace, blown.trace)
    assert recorded.result.summary() == blown.summary()


def test_a_bag_is_never_overwritten(tmp_path: Path, result: TrialResult) -> None:
    bag = bags.write_trial_bag(tmp_path / 'trial', result, genome=SENSING)
    before = {path.name: path.stat().st_mtime_ns for path in bag.iterdir()}
    with pytest.raises(Exception, match='exists'):
        bags.write_trial_bag(bag, result, genome=SENSING)
    assert {path.name: path.stat().st_mtime_ns for path in bag.iterdir()} == before


def test_a_plain_mcap_reader_decodes_every_message(tmp_path: Path,
                                                   result: TrialResult) -> None:
    from mcap_ros2.reader import read_ros2_messages

    bag = bags.write_trial_bag(tmp_path / 'trial', result, genome=SENSING)
    (mcap,) = bag.glob('*.mcap')
    decoded: dict[str, list[object]] = {}
    schemas: dict[str, str] = {}
    for message in read_ros2_messages(str(mcap)):
        decoded.setdefault(message.channel.topic, []).append(message.ros_msg)
        schemas[message.channel.topic] = message.schema.name
    assert schemas == {**bags.TRIAL_TOPICS, **bags.VIEW_TOPICS}
    assert result.trace is not None
    assert [len(decoded[topic]) for topic in bags.TRIAL_TOPICS] == [PERIODS] * 5 + [1]
    summary = decoded[bags.SUMMARY_TOPIC][0]
    assert summary.fitness == result.fitness and summary.periods == PERIODS
    assert json.loads(summary.genome_json) == SENSING.to_dict()
    last = decoded[bags.STEPS_TOPIC][-1]
    np.testing.assert_array_equal(last.held_lrf_m, result.trace.held_lrf[-1])
    assert list(last.fired) == result.trace.fired[-1].tolist()
    # The LaserScan carries the raw readings as float32 (what the live topic carries).
    ranges = np.array([scan.ranges for scan in decoded['/snakebot/lrf']])
    np.testing.assert_array_equal(ranges, result.trace.raw_lrf.astype(np.float32))
    commands = np.array([msg.data for msg in decoded['/snakebot/joint_commands']])
    np.testing.assert_array_equal(commands, result.trace.commands)


def _plain_mcap(bag: Path) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, str]]:
    """Every message of the bag's MCAP file by topic, ``(log time, decoded)``, and each
    topic's schema name, through the ``mcap`` reader and its ROS 2 decoder only."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (path,) = bag.glob('*.mcap')
    found: dict[str, list[tuple[int, Any]]] = {}
    schemas: dict[str, str] = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            found.setdefault(channel.topic, []).append((message.log_time, decoded))
            schemas[channel.topic] = schema.name if schema is not None else ''
    return found, schemas


def test_a_recorded_trial_opens_in_a_viewer_as_the_moving_robot(tmp_path: Path,
                                                                result: TrialResult) -> None:
    bag = bags.write_trial_bag(tmp_path / 'trial', result, genome=SENSING)
    found, schemas = _plain_mcap(bag)
    trace = result.trace
    assert trace is not None
    assert {topic: schemas[topic] for topic in bags.VIEW_TOPICS} == {
        '/robot_description': 'std_msgs/msg/String', '/tf': 'tf2_msgs/msg/TFMessage',
        '/snakebot/markers': 'visualization_msgs/msg/MarkerArray'}
    # The description once, latched, at the genome's LRF orientation; a transform per segment
    # every period; the markers every fifth.
    (description,) = found['/robot_description']
    assert description[1].data == robot_urdf(lrf_orientation_deg=180.0)
    assert len(found['/tf']) == PERIODS
    assert len(found['/snakebot/markers']) == PERIODS // bags.MARKERS_EVERY
    with bags.Reader(bag) as reader:
        (latched,) = [c for c in reader.connections if c.topic == '/robot_description']
        assert latched.ext.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'
    period_ns = TrialConfig().period_ns
    for k, (time_ns, tf) in enumerate(found['/tf']):
        assert time_ns == k * period_ns
        transforms = tf.transforms
        assert [t.child_frame_id for t in transforms] == [segment_link(i) for i in range(15)]
        assert {t.header.frame_id for t in transforms} == {'world'}
        frames = []
        for i, t in enumerate(transforms):
            q = t.transform.rotation
            rotation = np.array(
                [[1 - 2 * (q.y ** 2 + q.z ** 2), 2 * (q.x * q.y - q.z * q.w),
                  2 * (q.x * q.z + q.y * q.w)],
                 [2 * (q.x * q.y + q.z * q.w), 1 - 2 * (q.x ** 2 + q.z ** 2),
                  2 * (q.y * q.z - q.x * q.w)],
                 [2 * (q.x * q.z - q.y * q.w), 2 * (q.y * q.z + q.x * q.w),
                  1 - 2 * (q.x ** 2 + q.y ** 2)]])
            origin = np.array([t.transform.translation.x, t.transform.translation.y,
                               t.transform.translation.z])
            # The link frame carries its sphere where the trial recorded it.
            np.testing.assert_allclose(origin + rotation @ np.array(sphere_offset_m(i)),
                                       trace.positions[k, i], atol=1e-12)
            frames.append((origin, rotation))
        # The head's frame is its sphere's centre: the translation is the recorded position.
        np.testing.assert_array_equal(frames[0][0], trace.positions[k, 0])
        # Neighbours meet at their joint point, so the drawn chain is one body (to the 5 mm
        # by which PyBullet's recorded spheres may trail its joint angles).
        for i in range(1, 15):
            joint = frames[i - 1][0] + frames[i - 1][1] @ np.array(
                [0.0, -(ROBOT.spacing_m / 2 if i == 1 else ROBOT.spacing_m), 0.0])
            np.testing.assert_allclose(frames[i][0], joint, atol=5e-3)
    for index, (time_ns, array) in enumerate(found['/snakebot/markers']):
        k = index * bags.MARKERS_EVERY
        assert time_ns == k * period_ns
        by_ns = {(m.ns, m.id): m for m in array.markers}
        assert {m.header.frame_id for m in array.markers} == {'world'}
        spheres = by_ns['segments', 1].points + by_ns['segments', 0].points
        np.testing.assert_allclose([[p.x, p.y, p.z] for p in spheres], trace.positions[k],
                                   atol=1e-12)
        assert sum(len(by_ns['rays', i].points) for i in range(3)) == 30
        # The rays of the sensors that fired in the period, in red.
        starts = np.array([[p.x, p.y, p.z] for p in by_ns['rays', 0].points[0::2]])
        fired = sorted(int(np.argmin(np.linalg.norm(trace.positions[k] - start, axis=1)))
                       for start in starts.reshape(-1, 3))
        assert fired == np.flatnonzero(trace.fired[k]).tolist()
        color = by_ns['rays', 0].color
        assert (color.r, color.g) == pytest.approx((1.0, 0.1))  # float32 on the wire
        assert len([m for m in array.markers if m.ns == 'walls']) == len(
            load_scene('corridor', length_m=ROBOT.length_m).boxes)
    # Some sensor of this genome fires in some marked period, and is drawn so.
    assert trace.fired[::bags.MARKERS_EVERY].any()


def test_generation_statistics_round_trip(tmp_path: Path, result: TrialResult) -> None:
    record = bags.GenerationRecord(run=3, seed=3, generation=17, best=151.5, mean=40.25,
                                   median=33.0, best_size=42, evaluations=196, seconds=12.5,
                                   blew_up=1, stop='', best_genome_json=json.dumps(
                                       SENSING.to_dict()))
    bag = bags.write_trial_bag(tmp_path / 'gen', result, genome=SENSING, generation=record)
    assert bags.read_generations(bag) == [record]
    assert bags.read_trial_bag(bag).generations == (record,)
    assert bags.bag_topics(bag)[bags.GENERATION_TOPIC] == bags.GENERATION_TYPE


def test_message_definitions_come_from_msg_defs() -> None:
    assert bags.msg_defs_dir() == REPO / 'msg_defs'
    store = bags.typestore()
    for name in bags.MESSAGES:
        assert f'snakebot_ros/msg/{name}' in store.types


def test_not_a_trial_bag_is_refused_with_its_name(tmp_path: Path, result: TrialResult) -> None:
    with pytest.raises(bags.BagError, match='cannot read'):
        bags.read_trial_bag(tmp_path / 'nothing')
    with bags.BagWriter(tmp_path / 'gen') as bag:
        bag.write_generation(bags.GenerationRecord(0, 0, 0, 1.0, 1.0, 1.0, 3, 10, 1.0), 0)
    with pytest.raises(bags.BagError, match='not a recorded trial'):
        bags.read_trial_bag(tmp_path / 'gen')


def _evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', *args],
                          capture_output=True, text=True, timeout=120, cwd=REPO)


def test_evaluate_record_writes_the_trial_and_refuses_an_existing_bag(tmp_path: Path) -> None:
    genome = GENOMES / 'sidewinder.json'
    bag = tmp_path / 'rec'
    done = _evaluate('--genome', str(genome), '--duration', '1', '--record', str(bag), '--json')
    assert done.returncode == 0, done.stderr
    printed = json.loads(done.stdout)
    recorded = bags.read_trial_bag(bag)
    assert recorded.result.summary() == printed
    reference = run_trial(load_genome(genome), TrialConfig(periods=25, scene='open'))
    _assert_same_trace(recorded.result.trace, reference.trace)
    again = _evaluate('--genome', str(genome), '--duration', '1', '--record', str(bag))
    assert again.returncode == 2
    assert '--record' in again.stderr and 'exists' in again.stderr
    assert bags.read_trial_bag(bag).result.summary() == printed
