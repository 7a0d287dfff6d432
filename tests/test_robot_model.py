"""The simulated Snakebot has the paper's numbers (SPEC section 1) and keeps its servo limits."""
from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from snakebot_ros.config import RobotConfig
from snakebot_ros.physics.pybullet_engine import PyBulletEngine
from tests.conftest import ROBOT, build, wall_scene


def test_configuration_numbers() -> None:
    robot = RobotConfig()
    assert robot.n_segments == 15 and robot.n_joints == 14
    assert robot.radius_m == pytest.approx(0.03)
    assert robot.mass_kg == pytest.approx(0.100)
    assert robot.spacing_m == pytest.approx(0.045)
    # 25 % overlap: neighbours' spheres overlap by a quarter of the diameter... of one radius
    # pair: 2r - spacing = 1.5 cm = 25 % of 6 cm.
    assert (2 * robot.radius_m - robot.spacing_m) / (2 * robot.radius_m) == pytest.approx(0.25)
    assert robot.length_m == pytest.approx(0.69)
    assert robot.max_torque_nm == pytest.approx(1.177, abs=1e-3)
    assert math.degrees(robot.max_speed_rad_s) == pytest.approx(100.0)
    assert math.degrees(robot.joint_limit_rad) == pytest.approx(55.0)


def test_built_body_matches_the_configuration(engine: PyBulletEngine) -> None:
    build(engine, wall_scene())
    body, client = engine._robot_id, engine._client
    assert pb.getNumJoints(body, physicsClientId=client) == 2 * ROBOT.n_joints
    state = engine.read_state()
    assert state.positions.shape == (15, 3)
    gaps = np.linalg.norm(np.diff(state.positions, axis=0), axis=1)
    np.testing.assert_allclose(gaps, 0.045, atol=1e-9)
    np.testing.assert_allclose(state.positions[:, 0], 0.0, atol=1e-12)  # along Y at rest
    np.testing.assert_allclose(state.positions[:, 2], 0.03, atol=1e-12)  # on the ground
    np.testing.assert_allclose(state.positions.mean(axis=0)[:2], 0.0, atol=1e-12)
    assert state.positions[0, 1] > state.positions[-1, 1]  # head at +Y
    spheres = [pb.getDynamicsInfo(body, link, physicsClientId=client)[0]
               for link in engine._sphere_links]
    np.testing.assert_allclose(spheres, 0.1)
    for joint in range(2 * ROBOT.n_joints):
        info = pb.getJointInfo(body, joint, physicsClientId=client)
        assert info[2] == pb.JOINT_REVOLUTE
        # Horizontal actuators turn about X at rest, vertical ones about Z.
        expected = (1.0, 0.0, 0.0) if joint % 2 == 0 else (0.0, 0.0, 1.0)
        assert info[13] == pytest.approx(expected)
    np.testing.assert_allclose(state.rotations, np.broadcast_to(np.eye(3), (15, 3, 3)),
                               atol=1e-12)


@pytest.mark.parametrize('target', [1.5, -1.5])
def test_commands_beyond_the_stops_stay_within_them(engine: PyBulletEngine,
                                                    target: float) -> None:
    build(engine, wall_scene())
    # Alternate signs along the body: a zigzag that pushes every actuator past its stop without
    # folding the chain onto itself.
    zigzag = np.where(np.arange(28) % 2 == 0, target, -target)
    worst = 0.0
    for _ in range(50):  # 2 s
        engine.apply_commands(zigzag)
        engine.step_period()
        worst = max(worst, float(np.abs(engine.read_state().joint_angles).max()))
    assert math.degrees(worst) <= 55.0 + 1.0
    assert math.degrees(worst) >= 50.0  # the joints did go to the stops


def test_joint_speed_is_limited_to_100_degrees_per_second(engine: PyBulletEngine) -> None:
    build(engine, wall_scene())
    i = np.arange(1, 15)
    angles = [engine.read_state().joint_angles]
    speeds = []
    for k in range(100):
        t = k * 0.04
        # Waves of 0.9 rad at 4 rad/s ask for 206 °/s.
        engine.apply_commands(np.concatenate([0.9 * np.sin(4 * t + 0.5 * i),
                                              0.9 * np.cos(4 * t + 0.5 * i)]))
        engine.step_period()
        state = engine.read_state()
        angles.append(state.joint_angles)
        speeds.append(np.abs(state.joint_velocities).max())
    per_period = np.abs(np.diff(angles, axis=0)).max() / 0.04
    assert math.degrees(per_period) <= 100.0 * 1.05
    assert math.degrees(np.percentile(speeds, 99)) <= 100.0 * 1.01
    assert math.degrees(per_period) >= 90.0  # the servos did run at full speed
