"""The small interface between the simulated world and everything that uses it.

Sensing, control and evolution talk to a :class:`PhysicsEngine` only: build a scene, apply joint
commands, step one control period, read the body's state, cast rays and list wall contacts. A
engine (PyBullet, MuJoCo, ODE, or a real robot's state estimate) implements the same six calls, and
:func:`make_engine` is the one place that turns an engine's name into an engine.
"""
from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass
from collections.abc import Iterable
from typing import Protocol

import numpy as np

from snakebot_ros.config import ENGINES, PhysicsConfig, RobotConfig, NOMINAL_WORLD, WorldVariation
from snakebot_ros.scene import Scene


@dataclass(frozen=True)
class BodyState:
    """State of the chain at one instant (arrays are fresh copies, safe to keep)."""

    positions: np.ndarray
    """(n_segments, 3) sphere centres in the world. Metres."""
    rotations: np.ndarray
    """(n_segments, 3, 3) segment frames: column 0 is the segment's horizontal-actuator axis
    (world X at rest), column 1 its longitudinal axis (world Y at rest), column 2 its
    vertical-actuator axis (world Z at rest)."""
    joint_angles: np.ndarray
    """(2 * n_joints,) actual angles: horizontal actuators of joints 1..14, then vertical ones.
    Radians."""
    joint_velocities: np.ndarray
    """(2 * n_joints,) actual angular speeds, same order. rad/s."""


@dataclass(frozen=True)
class RayHits:
    """Result of a batch of ray casts."""

    fractions: np.ndarray
    """(n,) hit distance as a fraction of each ray's length; 1.0 where nothing was hit."""
    hit: np.ndarray
    """(n,) bool: whether the ray hit anything."""


class PhysicsEngine(Protocol):
    """What the trial loop needs from a physics engine."""

    def build(self, robot: RobotConfig, physics: PhysicsConfig, scene: Scene,
              period_s: float, world: WorldVariation = NOMINAL_WORLD) -> None:
        """(Re)create the world from scratch: ground, scene boxes and the robot at rest, with
        the body's part of ``world`` (masses, frictions, servo limits, limp actuators and the
        start pose) applied."""

    def apply_commands(self, targets_rad: np.ndarray) -> None:
        """Set the 28 servo targets (horizontal actuators of joints 1..14, then vertical)."""

    def step_period(self) -> None:
        """Advance the world by one control period (all physics sub-steps)."""

    def read_state(self) -> BodyState:
        """Return the chain's current state."""

    def cast_rays(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Cast straight rays from ``starts`` to ``ends`` ((n, 3) arrays, metres)."""

    def wall_contacts(self) -> np.ndarray:
        """Return (n_segments, n_sides) bool: which segment touches which side's walls now."""

    def close(self) -> None:
        """Release the engine's resources."""


def choice(value: str, allowed: Iterable[str], field: str) -> None:
    """Refuse a setting that is not one of ``allowed`` (names, or a mapping's keys), naming its
    ``field``: ``ValueError``."""
    names = list(allowed)
    if value not in names:
        raise ValueError(f'{field}: expected one of {", ".join(names)}, got {value!r}')


def substeps_per_period(timestep_s: float, period_s: float, field: str) -> int:
    """The whole number of physics steps of ``timestep_s`` that make one control period;
    ``ValueError`` naming ``field`` when they do not."""
    substeps = round(period_s / timestep_s)
    if substeps < 1 or not math.isclose(substeps * timestep_s, period_s, rel_tol=1e-9):
        raise ValueError(f'{field}: {timestep_s} s does not divide the control period of '
                         f'{period_s} s')
    return substeps


def rest_positions(robot: RobotConfig, world: WorldVariation = NOMINAL_WORLD) -> np.ndarray:
    """Sphere centres of the straight chain at rest: along world Y, head at +Y, centred on 0,
    then turned by the world's start heading about Z and shifted by its start offset."""
    n = robot.n_segments
    y = (np.arange(n)[::-1] - (n - 1) / 2) * robot.spacing_m
    c, s = math.cos(world.start_heading_rad), math.sin(world.start_heading_rad)
    return np.column_stack([-s * y + world.start_x_m, c * y + world.start_y_m,
                            np.full(n, robot.radius_m)])


def start_quaternion(world: WorldVariation) -> tuple[float, float, float, float]:
    """The head's start orientation (w, x, y, z): the start heading about world Z."""
    half = world.start_heading_rad / 2
    return (math.cos(half), 0.0, 0.0, math.sin(half))


ENGINE_MODULES = {'pybullet': 'pybullet', 'mujoco': 'mujoco'}
"""The Python package each engine imports (ODE's is this package's own C stepper)."""
ENGINE_INSTALL = {'pybullet': 'pip install pybullet; where it has no wheel, as on Python 3.12, '
                              'pip builds it from source: docs/ros.md',
                  'mujoco': 'pip install mujoco'}
"""How each engine's package is installed."""


def engine_problem(name: str) -> str:
    """Why ``name`` cannot run here, as a one-line message naming the option ('' if it can):
    an unknown name, an engine whose Python package is not installed (PyBullet on a Python
    it has no wheel for), or the ODE engine without libode or its built stepper."""
    if name not in ENGINES:
        return f'--engine: unknown engine {name!r}; choose one of {", ".join(ENGINES)}'
    module = ENGINE_MODULES.get(name)
    if module is not None and importlib.util.find_spec(module) is None:
        others = ', '.join(other for other in ENGINES if other != name)
        return (f'engine {name} needs the Python package {module}, which is not installed '
                f'here ({ENGINE_INSTALL[name]}); choose another engine: {others}')
    if name == 'ode':
        from snakebot_ros.physics import ode_engine
        try:
            ode_engine.load_library()
        except RuntimeError as error:
            return str(error)
    return ''


def make_engine(name: str) -> PhysicsEngine:
    """A new engine of the named kind (one of ``config.ENGINES``); imported only when asked for,
    so that a PyBullet user never loads MuJoCo and the other way round."""
    if name == 'pybullet':
        from snakebot_ros.physics.pybullet_engine import PyBulletEngine
        return PyBulletEngine()
    if name == 'mujoco':
        from snakebot_ros.physics.mujoco_engine import MujocoEngine
        return MujocoEngine()
    if name == 'ode':
        from snakebot_ros.physics.ode_engine import OdeEngine
        return OdeEngine()
    raise ValueError(f'engine: expected one of {", ".join(ENGINES)}, got {name!r}')
