"""The robot's knowledge of itself and of the walls: forward kinematics from the joint angles
against the engines' own segment poses, and the wall estimator in a corridor whose truth is
known."""
from __future__ import annotations

import math

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig, WorldVariation
from snakebot_ros.genome import load_genome
from snakebot_ros.physics.engine import make_engine
from snakebot_ros.scene import Box, Scene, load_scene
from snakebot_ros.sensing.kinematics import body_shape
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.sensing.walls import WallEstimator, WallSettings
from snakebot_ros.sim.controller import GenomeController
from snakebot_ros.sim.world import SimWorld
from tests.conftest import GENOMES, ROBOT

WIDTH_L = 1.1
WIDTH_M = WIDTH_L * ROBOT.length_m
"""The straight corridor's width: 1.1 L, so that the body fits across it."""
IMU = 7


def straight_corridor() -> Scene:
    """Two walls along X, 1.1 L apart about y = 0, from x = -1 to 3 m."""
    half = WIDTH_M / 2
    boxes = tuple(Box(centre_m=(1.0, side * (half + 0.05), 0.1), half_extents_m=(2.0, 0.05, 0.1),
                      side=name) for side, name in ((1, 'left'), (-1, 'right')))
    return Scene(name='straight', boxes=boxes, goal_distance_m=7 * ROBOT.length_m,
                 planar_fitness=False, corridor=((-1.0, 3.0, -half, half),))


def _relative(positions: np.ndarray, rotations: np.ndarray,
              reference: int) -> tuple[np.ndarray, np.ndarray]:
    frame = rotations[reference]
    return (positions - positions[reference]) @ frame, frame.T @ rotations


def test_the_shape_from_the_joint_angles_is_the_engines_on_a_bent_body_at_rest() -> None:
    rng = np.random.default_rng(5)
    engine = make_engine('mujoco')
    try:
        engine.build(ROBOT, PhysicsConfig(engine='mujoco'), straight_corridor(), 0.04)
        targets = rng.uniform(-0.6, 0.6, 2 * ROBOT.n_joints)
        for _ in range(40):
            engine.apply_commands(targets)
            engine.step_period()
        state = engine.read_state()
        assert np.abs(state.joint_angles).max() > 0.4  # truly bent
        positions, rotations = body_shape(state.joint_angles, ROBOT, IMU)
        true_positions, true_rotations = _relative(state.positions, state.rotations, IMU)
        assert np.abs(positions - true_positions).max() < 1e-9
        assert np.abs(rotations - true_rotations).max() < 1e-9
        # And in the head's frame, the default reference.
        head, _ = body_shape(state.joint_angles, ROBOT)
        assert np.abs(head - _relative(state.positions, state.rotations, 0)[0]).max() < 1e-9
    finally:
        engine.close()


@pytest.mark.parametrize('engine_name, tolerance_m', [
    ('mujoco', 1e-9), ('ode', 3e-3), ('pybullet', 3e-2)])
def test_the_shape_from_the_joint_angles_follows_the_engines_in_motion(
        engine_name: str, tolerance_m: float) -> None:
    # MuJoCo's bodies are its joint coordinates. ODE's joints are constraints that give a
    # little under load (1.2 mm here). PyBullet's link frames are those of its last forward
    # kinematics, one physics sub-step (8 ms) older than its joint angles (12 mm here; with
    # the frames recomputed they agree to 1e-15); at rest all three agree.
    genome = load_genome(GENOMES / 'sidewinder.json')
    config = TrialConfig(periods=40, scene='open', physics=PhysicsConfig(engine=engine_name))
    controller = GenomeController(genome, config)
    engine = make_engine(engine_name)
    try:
        engine.build(ROBOT, config.physics, load_scene('open', length_m=ROBOT.length_m),
                     0.04)
        worst = 0.0
        for k in range(config.periods):
            state = engine.read_state()
            positions, _ = body_shape(state.joint_angles, ROBOT, IMU)
            true_positions, _ = _relative(state.positions, state.rotations, IMU)
            worst = max(worst, float(np.abs(positions - true_positions).max()))
            engine.apply_commands(controller.commands(k))
            engine.step_period()
        assert np.abs(state.joint_angles).max() > 0.3
        assert worst < tolerance_m, worst
    finally:
        engine.close()


def _world(start_y_m: float, heading_deg: float) -> SimWorld:
    config = TrialConfig(periods=0, physics=PhysicsConfig(engine='mujoco'),
                         world=WorldVariation(start_y_m=start_y_m,
                                              start_heading_rad=math.radians(heading_deg)))
    return SimWorld(config, LrfMounting(0.0, 0.69), straight_corridor(), imu_segment=IMU)


@pytest.mark.parametrize('orientation_deg, offset_m, heading_deg', [
    (0.0, 0.05, 60.0), (180.0, 0.05, 60.0), (0.0, -0.04, -50.0), (180.0, 0.0, 120.0)])
def test_a_straight_body_at_a_known_offset_and_yaw_is_placed_exactly(
        orientation_deg: float, offset_m: float, heading_deg: float) -> None:
    # The body lies straight at rest, turned by heading_deg, its centre offset_m to the left
    # of the centre line; every ray points the same way and sees one wall, so the offset comes
    # from the nominal width, which is the true one here. The corridor runs along world X.
    world = _world(offset_m, heading_deg)
    mounting = LrfMounting(math.radians(orientation_deg), 0.69)
    world.mounting = mounting
    try:
        estimator = WallEstimator(WallSettings(width_l=WIDTH_L), mounting, ROBOT, IMU)
        estimator.reset(corridor_yaw_rad=0.0)
        state = world.state
        estimate = estimator.update(0, state.joint_angles, world.readings(),
                                    world.imu().orientation)
        assert estimate.walls_seen == 1
        assert np.isfinite(estimator.points[:, 1]).sum() >= 10
        assert estimate.offset_m == pytest.approx(offset_m, abs=1e-6)
        assert math.degrees(estimate.yaw_rad) == pytest.approx(heading_deg, abs=1e-6)
    finally:
        world.close()


def test_a_bent_body_between_both_walls_is_placed_as_the_engine_has_it() -> None:
    # A C-shaped body (every joint bent alike in the horizontal plane) across the corridor: its
    # rays fan out over 130 degrees and see both walls, and the offset of its centre of mass is
    # the engine's, whatever the nominal width (here set wrong on purpose: two walls need none).
    world = _world(0.02, 0.0)
    try:
        bend = np.concatenate([np.zeros(ROBOT.n_joints), np.full(ROBOT.n_joints, -0.16)])
        for _ in range(30):
            world.step(bend)
        settings = WallSettings(width_l=1.3)
        estimator = WallEstimator(settings, world.mounting, ROBOT, IMU)
        estimator.reset(corridor_yaw_rad=0.0)
        state = world.state
        estimate = estimator.update(0, state.joint_angles, world.readings(),
                                    world.imu().orientation)
        true_offset = float(state.positions.mean(axis=0)[1])
        true_yaw = math.atan2(state.rotations[IMU][1, 0], state.rotations[IMU][0, 0])
        assert estimate.walls_seen == 2
        assert estimate.offset_m == pytest.approx(true_offset, abs=1e-6)
        assert estimate.yaw_rad == pytest.approx(true_yaw, abs=1e-6)
    finally:
        world.close()


def test_the_corridor_is_where_the_robot_measured_it_at_its_start() -> None:
    # Without a known direction, the first attitude sets it: a body started turned by 10 degrees
    # takes the corridor to run 10 degrees off, and reads its own yaw as 0.
    world = _world(0.0, 10.0)
    try:
        estimator = WallEstimator(WallSettings(), world.mounting, ROBOT, IMU)
        state = world.state
        estimate = estimator.update(0, state.joint_angles, world.readings(),
                                    world.imu().orientation)
        assert estimate.yaw_rad == pytest.approx(0.0, abs=1e-12)
    finally:
        world.close()


def test_the_heading_is_the_offsets_change_over_its_window_at_the_known_speed() -> None:
    # Readings made by hand: a straight body turned 60 degrees, drifting left at 5 cm/s, its
    # rays meeting the left wall. The offset follows the drift; the heading needs a full
    # window, then is atan2(change over the window, known speed x window).
    settings = WallSettings(window_periods=5, speed_m_s=0.2, width_l=WIDTH_L)
    mounting = LrfMounting(0.0, 0.69)
    estimator = WallEstimator(settings, mounting, ROBOT, IMU)
    estimator.reset(corridor_yaw_rad=0.0)
    yaw = math.radians(60.0)
    quaternion = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    angles = np.zeros(2 * ROBOT.n_joints)
    across = body_shape(angles, ROBOT, IMU)[0] @ np.array([math.sin(yaw), math.cos(yaw), 0.0])
    estimates = []
    for k in range(8):
        offset = 0.002 * k
        readings = (WIDTH_M / 2 - offset - across) / math.sin(yaw) - ROBOT.radius_m
        estimates.append(estimator.update(k, angles, readings, quaternion))
    assert [e.offset_m for e in estimates] == pytest.approx([0.002 * k for k in range(8)],
                                                             abs=1e-9)
    assert [e.heading_rad for e in estimates[:5]] == [0.0] * 5
    assert [e.heading_rad for e in estimates[5:]] == pytest.approx(
        [math.atan2(0.01, 0.2 * 5 * 0.04)] * 3, abs=1e-9)


@pytest.mark.parametrize('gain', [0.0, 1.0])
def test_a_width_learnt_from_both_walls_centres_a_corridor_of_another_width(gain: float) -> None:
    # The bent body of the test above sees both walls of a corridor 1.1 L wide; the nominal
    # width is set to 0.8 L. Later only the left wall is seen: with the width learnt from the
    # two walls the offset is the engine's; with the nominal width it is off by half the
    # difference of the widths.
    world = _world(0.02, 0.0)
    try:
        bend = np.concatenate([np.zeros(ROBOT.n_joints), np.full(ROBOT.n_joints, -0.16)])
        for _ in range(30):
            world.step(bend)
        settings = WallSettings(width_l=0.8, width_gain=gain, memory_periods=2)
        estimator = WallEstimator(settings, world.mounting, ROBOT, IMU)
        estimator.reset(corridor_yaw_rad=0.0)
        state = world.state
        readings = world.readings()
        orientation = world.imu().orientation
        assert estimator.update(0, state.joint_angles, readings, orientation).walls_seen == 2
        assert np.nanmin(estimator.points[:, 1]) < 0 < np.nanmax(estimator.points[:, 1])
        left_only = np.where(estimator.points[:, 1] > 0, readings, np.inf)
        estimate = estimator.update(5, state.joint_angles, left_only, orientation)
        true_offset = float(state.positions.mean(axis=0)[1])
        assert estimate.walls_seen == 1
        error = (0.8 - WIDTH_L) * ROBOT.length_m / 2 * (1.0 - gain)
        assert estimate.offset_m == pytest.approx(true_offset + error, abs=1e-6)
    finally:
        world.close()
