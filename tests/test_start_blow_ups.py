"""Worlds whose start throws the body before any command can: named, with their start pair.

Two of the 8 worlds of ``evaluate --perturb 8 --seed 100`` (100001 and 100003) narrow the
start pair to 0.971 and 0.980 L. The body, L long, lies across it pressed into both walls, and
PyBullet's rigid contacts throw it out in the first 40 ms period, before a servo can turn by
more than 4 degrees: a controller that commands the rest pose blows up there just as the
sidewinder does. (In worlds nearer the edge the first commands can tip it either way: over 200
worlds the still controller loses 16 at the start and the sidewinder 13: results/start_blow_ups/.)
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import pytest

from snakebot_ros.cli.evaluate import start_blow_ups_text
from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.executors import TrialOutcome, simulate
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.physics.engine import make_engine
from snakebot_ros.sim.robust import robust_score
from tests.conftest import REPO

pytest.importorskip('pybullet')


class InProcess:
    """One engine in this process: enough for a few short trials."""

    workers = 1

    def __init__(self, engine: str) -> None:
        self.engine = make_engine(engine)

    def map(self, genomes: Sequence[Genome],
            trial: TrialConfig | Sequence[TrialConfig], *, on_done=None) -> list[TrialOutcome]:
        trials = [trial] * len(genomes) if isinstance(trial, TrialConfig) else list(trial)
        return [simulate(self.engine, g, t) for g, t in zip(genomes, trials, strict=True)]

    def close(self) -> None:
        self.engine.close()


def _still(tmp_path: Path) -> Path:
    """The shipped sidewinder with both expressions 0: a controller that commands the rest
    pose from the first period on."""
    data = json.loads((REPO / 'genomes' / 'sidewinder.json').read_text(encoding='utf-8'))
    data.update(horizontal='0.0', vertical='0.0', provenance={'origin': 'a test'})
    path = tmp_path / 'still.json'
    path.write_text(json.dumps(data), encoding='utf-8')
    return path


@pytest.mark.parametrize('genome', ['still', 'sidewinder'])
def test_the_squeezed_starts_blow_up_in_the_first_period_whatever_the_controller(
        tmp_path: Path, genome: str) -> None:
    path = _still(tmp_path) if genome == 'still' else REPO / 'genomes' / 'sidewinder.json'
    config = replace(TrialConfig(), periods=3)
    config = replace(config, physics=replace(config.physics, engine='pybullet'))
    perturbations = load_perturbation_set('default')
    executor = InProcess('pybullet')
    try:
        score = robust_score(load_genome(path), config, perturbations,
                             [100000, 100001, 100002, 100003], executor)
    finally:
        executor.close()
    assert score.blew_up_at_start == (100001, 100003)
    assert score.blew_up == 2
    assert score.fitness[1] == score.fitness[3] == 0.0
    assert 'blew_up_at_start' not in score.to_dict()  # records stay as they were
    text = start_blow_ups_text(config, perturbations, score.blew_up_at_start)
    assert '100001 (start pair 0.971 L), 100003 (start pair 0.980 L)' in text
    assert 'pybullet' in text


def test_mujoco_lets_the_same_starts_go() -> None:
    # Its soft contacts push the body out of the walls without throwing it.
    config = replace(TrialConfig(), periods=3)
    config = replace(config, physics=replace(config.physics, engine='mujoco'))
    executor = InProcess('mujoco')
    try:
        score = robust_score(load_genome(REPO / 'genomes' / 'sidewinder.json'), config,
                             load_perturbation_set('default'), [100001, 100003], executor)
    finally:
        executor.close()
    assert score.blew_up == 0 and score.blew_up_at_start == ()
