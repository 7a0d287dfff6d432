"""The evolver node: the evolution of ``evolver``, its statistics on the graph as it runs, a
bag of every generation's best trial, and that trial played to Foxglove."""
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


def test_each_generations_best_plays_to_foxglove(graph: RosGraph, tmp_path: Path) -> None:
    import asyncio
    import re
    import time

    import numpy as np

    from snakebot_ros.cli.evolver import build_parser, experiment_options
    from snakebot_ros.evolution.run import plan_experiment
    from snakebot_ros.genome import load_genome
    from snakebot_ros.sim.trial import run_trial
    from tests.test_ros_views import _collect, decode_transforms

    out = tmp_path / 'watched'
    options = ['--preset', 'quick', '--population', '6', '--generations', '2',
               '--trial-periods', '25', '--workers', '1', '--seed', '5']
    evolver = graph.start('snakebot_ros.ros.evolver_node', *options, '--no-bags', '--foxglove',
                          '0', '--out', str(out), name='evolver_foxglove')
    deadline = time.monotonic() + 120
    port = None
    while port is None and time.monotonic() < deadline and evolver.alive():
        port = re.search(r'ws://127\.0\.0\.1:(\d+)', evolver.log())
        time.sleep(0.1)
    assert port is not None, evolver.log()
    got = asyncio.run(_collect(f'ws://127.0.0.1:{port.group(1)}', time.monotonic() + 120,
                               10_000))  # everything until the node ends
    assert evolver.wait(60) == 0, evolver.log()
    assert not (out / 'run_00' / 'bags').exists()
    # At least the last generation's best, whole, at the end: its head where its trial has it.
    heads = np.array([decode_transforms(payload)[0][2] for _, payload in got['/tf']])
    assert len(heads) >= 25 and len(got['/snakebot/scene']) == len(heads)
    # The trial as the node ran it: the experiment's own trial configuration.
    planned = build_parser().parse_args([*options, '--out', str(tmp_path / 'plan')])
    config = plan_experiment(planned.out, experiment_options(planned), resume=False).config
    best = load_genome(out / 'run_00' / 'best_gen_001.json', max_range_cm=config.max_range_cm)
    trial = run_trial(best, config.trial)
    assert trial.trace is not None
    np.testing.assert_allclose(heads[-25:], trial.trace.positions[:, 0], atol=1e-12)

