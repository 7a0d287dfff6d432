"""The IMU of one named segment (SPEC 10): what it reads from the body's motion, the errors a
perturbed world gives it, and perturbation sets that leave every existing world as it was."""
from __future__ import annotations

import copy
import json
import math
from dataclasses import replace
from importlib import resources

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig, WorldVariation
from snakebot_ros.perturb import (IMU_FIELDS, PerturbationError, load_perturbation_set,
                                  set_from_dict, world_from_dict, world_to_dict)
from snakebot_ros.scene import load_scene
from snakebot_ros.sensing.imu import (Imu, matrix_from_quaternion, quaternion_from_matrix,
                                      rotation_vector, yaw_matrix)
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.sim.world import SimWorld
from tests.conftest import ROBOT

G = 9.80665


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    x = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    y = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return yaw_matrix(yaw) @ y @ x


def test_quaternions_and_rotation_vectors_invert_each_other() -> None:
    for angles in ((0.1, -0.4, 2.9), (3.0, 0.2, -3.1), (0.0, 0.0, 0.0), (-1.5, 1.4, 0.3)):
        rotation = _rotation(*angles)
        q = quaternion_from_matrix(rotation)
        assert q[0] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
        assert np.allclose(matrix_from_quaternion(q), rotation, atol=1e-12)
    assert np.allclose(rotation_vector(yaw_matrix(0.3)), [0.0, 0.0, 0.3], atol=1e-12)


def test_a_turning_accelerating_segment_reads_its_rate_and_specific_force() -> None:
    # A segment turning at 0.5 rad/s about the vertical while accelerating at 2 m/s^2 along X:
    # the finite differences over a period give the rate exactly and the acceleration of a
    # quadratic path exactly, both in the segment's frame, gravity read as +g up.
    dt, rate, accel = 0.04, 0.5, 2.0
    imu = Imu(0, dt, G, WorldVariation())
    poses = [(np.array([[0.5 * accel * (k * dt) ** 2, 0.0, 0.03]]),
              yaw_matrix(rate * k * dt)[None]) for k in range(4)]
    imu.start(*poses[0])
    first = imu.read()
    assert np.allclose(first.linear_acceleration_m_s2, [0.0, 0.0, G])
    assert np.allclose(first.angular_velocity_rad_s, 0.0)
    for positions, rotations in poses[1:]:
        imu.advance(positions, rotations)
    reading = imu.read()
    assert np.allclose(reading.angular_velocity_rad_s, [0.0, 0.0, rate], atol=1e-12)
    expected = yaw_matrix(rate * 3 * dt).T @ np.array([accel, 0.0, G])
    assert np.allclose(reading.linear_acceleration_m_s2, expected, atol=1e-9)
    assert np.allclose(reading.rotation, yaw_matrix(rate * 3 * dt), atol=1e-12)


def test_a_perfect_imu_reads_the_named_segments_pose_and_gravity_at_rest() -> None:
    config = TrialConfig(periods=10, scene='open', physics=PhysicsConfig(engine='mujoco'),
                         world=WorldVariation(start_heading_rad=0.4))
    scene = load_scene('open', length_m=ROBOT.length_m)
    world = SimWorld(config, LrfMounting(0.0, 0.3), scene, imu_segment=11)
    try:
        for _ in range(8):
            world.step(np.zeros(2 * ROBOT.n_joints))
        reading = world.imu()
        assert np.allclose(reading.rotation, world.state.rotations[11], atol=1e-12)
        # Lying still on the ground: no rate, the specific force is gravity, up.
        assert np.linalg.norm(reading.angular_velocity_rad_s) < 0.05
        assert np.allclose(reading.rotation @ reading.linear_acceleration_m_s2, [0, 0, G],
                           atol=0.2)
    finally:
        world.close()


def test_a_worlds_imu_drifts_in_yaw_and_is_noisy_as_it_says() -> None:
    dt, drift = 0.04, 0.01
    world = WorldVariation(imu_yaw_drift_rad_s=drift, imu_gyro_noise_rad_s=0.02,
                           imu_gyro_bias_rad_s=(0.1, 0.0, -0.1), noise_seed=3)
    imu = Imu(0, dt, G, world)
    still = (np.zeros((1, 3)), np.eye(3)[None])
    imu.start(*still)
    rates = []
    for _ in range(400):
        imu.advance(*still)
        rates.append(imu.read().angular_velocity_rad_s)
    reading = imu.read()
    assert rotation_vector(reading.rotation) == pytest.approx([0, 0, drift * 400 * dt])
    rates_ = np.array(rates)
    assert np.allclose(rates_.mean(axis=0), [0.1, 0.0, -0.1], atol=0.005)
    assert rates_.std(axis=0) == pytest.approx([0.02] * 3, rel=0.15)
    # The same world draws the same noise; another seed other noise.
    again = Imu(0, dt, G, world)
    again.start(*still)
    again.advance(*still)
    other = Imu(0, dt, G, replace(world, noise_seed=4))
    other.start(*still)
    other.advance(*still)
    assert np.array_equal(again.read().angular_velocity_rad_s, rates_[0])
    assert not np.array_equal(other.read().angular_velocity_rad_s, rates_[0])


def _default_data() -> dict[str, object]:
    text = (resources.files('snakebot_ros') / 'data' / 'perturbations' /
            'default.json').read_text(encoding='utf-8')
    return json.loads(text)


def test_the_imu_fields_leave_every_world_of_the_default_set_as_it_was() -> None:
    # The shipped default set names the IMU's errors as fixed zeros; without them it is the set
    # as it was before the IMU: every world draws the same, and is stored the same.
    data = _default_data()
    before = copy.deepcopy(data)
    parameters = before['parameters']
    assert isinstance(parameters, dict)
    for name in [n for n in parameters if n.startswith('imu_')]:
        del parameters[name]
    assert len(parameters) == 12
    shipped = load_perturbation_set('default')
    old = set_from_dict(before, source='before')
    for seed in (0, 7, 1001, 100_003):
        world = shipped.draw(seed)
        assert world == old.draw(seed)
        assert not set(IMU_FIELDS) & set(world_to_dict(world))


def test_the_imu_set_adds_imu_errors_to_the_default_worlds() -> None:
    default, imu = load_perturbation_set('default'), load_perturbation_set('imu')
    for seed in range(4):
        plain, imperfect = default.draw(seed), imu.draw(seed)
        perfect = replace(imperfect, **{name: getattr(WorldVariation(), name)
                                        for name in IMU_FIELDS})
        assert perfect == plain
        assert abs(imperfect.imu_yaw_drift_rad_s) <= math.radians(0.1)
        assert len(imperfect.imu_gyro_bias_rad_s) == 3
        stored = json.loads(json.dumps(world_to_dict(imperfect)))
        assert world_from_dict(stored, source='bag') == imperfect


@pytest.mark.parametrize('parameters, words', [
    ({'imu_gyro_noise': {'unit': 'deg/s', 'uniform': [-1.0, 1.0]}}, 'must not be negative'),
    ({'imu_yaw_drift': {'unit': 'deg', 'fixed': 0.1}}, 'imu_yaw_drift.unit'),
    ({'imu_accel_bias': {'unit': 'm/s2', 'normal': [0.0]}}, 'normal'),
])
def test_a_bad_imu_parameter_is_refused_naming_it(parameters: dict[str, object],
                                                  words: str) -> None:
    with pytest.raises(PerturbationError, match=words):
        set_from_dict({'format': 'snakebot-perturbations/1', 'parameters': parameters},
                      source='mine.json')
    with pytest.raises(PerturbationError, match=r'world.imu_gyro_bias_rad_s: expected 3'):
        world_from_dict({'imu_gyro_bias_rad_s': [0.1]}, source='bag')
    with pytest.raises(PerturbationError, match='world.imu_gyro_noise_rad_s: must be at least'):
        world_from_dict({'imu_gyro_noise_rad_s': -0.1}, source='bag')
