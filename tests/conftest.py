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


def assert_drawn(png: Path, *, coloured: int = 50) -> None:
    """``png`` is a figure with data drawn on it: at least ``coloured`` pixels of a saturated
    colour (matplotlib draws data in colours, and text, ticks and frames in greys), so an
    empty canvas or a frame of axes without a curve fails. RGB, RGBA or palette PNGs."""
    import matplotlib.image as mpimg
    pixels = mpimg.imread(png)
    assert pixels.ndim == 3, f'{png}: a grey image'
    rgb = pixels[:, :, :3]
    assert int((rgb.max(axis=2) - rgb.min(axis=2) > 0.3).sum()) >= coloured, png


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
