"""Shared fixtures: short trials keep the suite fast; the physics is the real one."""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from snakebot_ros.config import PhysicsConfig, RobotConfig
from snakebot_ros.physics.pybullet_engine import PyBulletEngine
from snakebot_ros.scene import Box, Scene

REPO = Path(__file__).resolve().parents[1]
GENOMES = REPO / 'genomes'
ROBOT = RobotConfig()


@pytest.fixture
def engine() -> Iterator[PyBulletEngine]:
    """A fresh PyBullet client, closed after the test."""
    eng = PyBulletEngine()
    yield eng
    eng.close()


def wall_scene(*boxes: Box) -> Scene:
    """A scene of just the given boxes (x-displacement fitness, goal 7 L)."""
    return Scene(name='test', boxes=tuple(boxes), goal_distance_m=7 * ROBOT.length_m,
                 planar_fitness=False)


def build(engine: PyBulletEngine, scene: Scene) -> None:
    """Build ``scene`` with the default robot and physics."""
    engine.build(ROBOT, PhysicsConfig(), scene, 0.04)
