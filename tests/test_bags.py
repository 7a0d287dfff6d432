"""Recorded trials: rosbag2 bags in MCAP storage that read back to the same trace, and that a
plain MCAP reader with ROS 2 decoding understands, project messages included."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros import bags
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import genome_from_dict, load_genome
from snakebot_ros.sim.trial import Trace, TrialResult, run_trial
from tests.conftest import GENOMES, REPO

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
    assert schemas == bags.TRIAL_TOPICS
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
    reference = run_trial(load_genome(genome), TrialConfig(periods=25))
    _assert_same_trace(recorded.result.trace, reference.trace)
    again = _evaluate('--genome', str(genome), '--duration', '1', '--record', str(bag))
    assert again.returncode == 2
    assert '--record' in again.stderr and 'exists' in again.stderr
    assert bags.read_trial_bag(bag).result.summary() == printed
