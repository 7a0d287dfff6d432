"""Shared fixtures: short trials keep the suite fast; the physics is the real one."""
from __future__ import annotations

import importlib.util
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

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


def load_script(name: str) -> ModuleType:
    """``scripts/<name>.py`` as a module, registered under its name (so that a process pool
    can pickle its functions), with ``scripts/`` importable for the scripts it imports; the
    module already loaded, if there is one."""
    scripts = str(REPO / 'scripts')
    if scripts not in sys.path:
        sys.path.insert(0, scripts)
    path = REPO / 'scripts' / f'{name}.py'
    loaded = sys.modules.get(name)
    if loaded is not None and Path(getattr(loaded, '__file__', '') or '').resolve() == path:
        # Loaded already (here or by another script's import): one module, so that the
        # functions other scripts hold are the ones a pool finds by name.
        return loaded
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def assert_drawn(png: Path) -> None:
    """``png`` is a figure with something drawn on it: varied pixels in more than a few
    colours (a blank or single-colour canvas fails), whatever its encoding."""
    import matplotlib.image as mpimg
    import numpy as np
    pixels = mpimg.imread(png)[:, :, :3]
    assert pixels.std() > 0.02, png
    assert len(np.unique(pixels.reshape(-1, 3).round(2), axis=0)) > 20, png


SLOW_MODULES = frozenset({
    'test_committed_results', 'test_evolution_cli', 'test_evolution_parallel', 'test_transfer',
    'test_adaptation', 'test_holdout', 'test_colcon', 'test_readings',
    'test_evolution_robust', 'test_unchanged'})
"""Modules whose tests take minutes in all (evolutions, replays of every committed result, a
package build): marked ``slow``, which ``make test-fast`` leaves out."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the ROS tests (a module ``test_ros_*``) ``ros`` and the slow modules ``slow``."""
    for item in items:
        module = item.path.stem
        if module.startswith('test_ros_'):
            item.add_marker(pytest.mark.ros)
        if module in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
