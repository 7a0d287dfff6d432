"""The evolver node: the evolution of ``evolver``, its statistics on the graph as it runs, and a
bag of every generation's best trial."""
from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray

from snakebot_ros import bags
from snakebot_ros.ros.evolver_node import STATS_QOS, STATS_TOPIC
from tests.ros_support import RosGraph, ros_graph

GENERATIONS = 3


@pytest.fixture(scope='module')
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosGraph]:
    yield from ros_graph(tmp_path_factory, 'evolver')


def test_statistics_are_published_and_each_best_trial_is_recorded(graph: RosGraph,
                                                                  tmp_path: Path) -> None:
    probe = graph.probe
    received: list[DiagnosticArray] = []
    probe.node.create_subscription(DiagnosticArray, STATS_TOPIC, received.append, STATS_QOS)
    out = tmp_path / 'experiment'
    evolver = graph.start('snakebot_ros.ros.evolver_node', '--preset', 'quick', '--population',
                          '6', '--generations', str(GENERATIONS), '--trial-periods', '100',
                          '--workers', '1', '--seed', '5', '--out', str(out), name='evolver')
    probe.spin_until(lambda: not evolver.alive() or len(received) >= GENERATIONS, 180,
                     'the evolution')
    assert evolver.wait(60) == 0, evolver.log()
    with open(out / 'run_00' / 'generations.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == GENERATIONS
    # What the graph heard is what the run wrote.
    heard = {}
    for msg in received:
        (status,) = msg.status
        values = {kv.key: kv.value for kv in status.values}
        heard[int(values['generation'])] = values
    assert sorted(heard) == list(range(GENERATIONS))
    for row in rows:
        values = heard[int(row['generation'])]
        assert values['run'] == '0' and values['seed'] == '5'
        assert float(values['best']) == pytest.approx(float(row['best']), abs=1e-6)
        assert int(values['evaluations']) == int(row['evaluations'])
    assert heard[GENERATIONS - 1]['stop'] == 'generations'
    # One bag per generation: the best genome's trial, its fitness, and the statistics.
    for row in rows:
        generation = int(row['generation'])
        recorded = bags.read_trial_bag(out / 'run_00' / 'bags' / f'gen_{generation:03d}')
        best = json.loads((out / 'run_00' / f'best_gen_{generation:03d}.json').read_text())
        assert recorded.genome.to_dict()['horizontal'] == best['horizontal']
        assert recorded.result.fitness == pytest.approx(float(row['best']), abs=1e-6)
        assert recorded.result.periods == 100
        (record,) = recorded.generations
        assert record.generation == generation and record.seed == 5
