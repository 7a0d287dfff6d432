"""The ODE Snakebot has the paper's numbers and keeps its servo limits; its rays, contacts,
determinism and blow-up handling behave as the other engines' do (SPEC sections 1, 2, 8, 9)."""
from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from snakebot_ros.config import OdeSettings, PhysicsConfig, TrialConfig, WorldVariation
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.physics import ode_engine
from snakebot_ros.physics.engine import engine_problem, make_engine
from snakebot_ros.physics.ode_engine import OdeEngine
from snakebot_ros.scene import Box, load_scene
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, ROBOT, wall_scene

ODE = PhysicsConfig(engine='ode')
NOMINAL = WorldVariation()
TRIAL = TrialConfig(physics=ODE)


@pytest.fixture
def engine() -> Iterator[OdeEngine]:
    eng = OdeEngine()
    yield eng
    eng.close()


@pytest.fixture(scope='module')
def sidewinder() -> Genome:
    return load_genome(GENOMES / 'sidewinder.json')


def build(engine: OdeEngine, *boxes: Box, physics: PhysicsConfig = ODE,
          world: WorldVariation = NOMINAL) -> None:
    engine.build(ROBOT, physics, wall_scene(*boxes), 0.04, world)


def rx(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_the_built_chain_is_the_paper_s_robot_at_rest(engine: OdeEngine) -> None:
    build(engine)
    state = engine.read_state()
    gaps = np.linalg.norm(np.diff(state.positions, axis=0), axis=1)
    np.testing.assert_allclose(gaps, 0.045, atol=1e-12)
    np.testing.assert_allclose(state.positions[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(state.positions[:, 2], 0.03, atol=1e-12)
    assert state.positions[0, 1] > state.positions[-1, 1]  # head at +Y
    np.testing.assert_allclose(state.rotations, np.broadcast_to(np.eye(3), (15, 3, 3)),
                               atol=1e-12)
    np.testing.assert_allclose(state.joint_angles, 0.0, atol=1e-12)
    # Neighbours overlap by a quarter of a diameter and do not collide: a body at rest with
    # its servos holding 0 stays where it is.
    for _ in range(25):
        engine.apply_commands(np.zeros(28))
        engine.step_period()
    after = engine.read_state()
    assert np.abs(after.positions - state.positions).max() < 2e-3


@pytest.mark.parametrize('actuator', ['universal', 'amotor_euler'])
def test_joint_angles_are_the_child_s_turn_about_x_then_z(actuator: str) -> None:
    # The convention every engine shares: segment i's frame is segment i-1's turned first by
    # the horizontal actuator's angle about X, then by the vertical one's about the new Z.
    physics = replace(ODE, ode=replace(OdeSettings(), actuator=actuator))
    with OdeEngine() as engine:
        build(engine, physics=physics)
        target = np.concatenate([np.full(14, 0.2), np.full(14, 0.35)])
        for _ in range(40):
            engine.apply_commands(target)
            engine.step_period()
        state = engine.read_state()
    np.testing.assert_allclose(state.joint_angles, target, atol=0.03)
    for i in range(1, 15):
        relative = state.rotations[i - 1].T @ state.rotations[i]
        expected = rx(state.joint_angles[i - 1]) @ rz(state.joint_angles[14 + i - 1])
        np.testing.assert_allclose(relative, expected, atol=5e-3)


def test_a_servo_never_drives_its_joint_past_100_degrees_per_second(engine: OdeEngine) -> None:
    # One tail joint swung from stop to stop: the motor constraint holds the top speed.
    build(engine)
    angles = [engine.read_state().joint_angles[13 + 14]]
    for k in range(60):
        command = np.zeros(28)
        command[13 + 14] = 0.9 if (k // 15) % 2 == 0 else -0.9
        engine.apply_commands(command)
        engine.step_period()
        angles.append(engine.read_state().joint_angles[13 + 14])
    per_period = np.degrees(np.abs(np.diff(angles)) / 0.04)
    assert per_period.max() <= 100.0 * 1.01
    assert per_period.max() >= 95.0  # it did run at full speed


def test_a_limp_servo_gives_no_torque_and_a_weak_one_is_slower(engine: OdeEngine) -> None:
    lift = np.zeros(28)
    lift[13] = 0.9  # the tail joint's horizontal actuator lifts the tail sphere
    build(engine, world=WorldVariation(limp_actuators=(13,)))
    for _ in range(20):
        engine.apply_commands(lift)
        engine.step_period()
    assert abs(engine.read_state().joint_angles[13]) < 0.05
    build(engine, world=WorldVariation(speed_scale=0.5))
    for _ in range(5):
        engine.apply_commands(lift)
        engine.step_period()
    # 5 periods at 50 deg/s: 10 degrees, not the full 20.
    assert engine.read_state().joint_angles[13] == pytest.approx(math.radians(10.0), abs=0.01)


def test_wall_contacts_name_the_side_and_segment(engine: OdeEngine) -> None:
    # A wall box pressed against the head's +X side: the head touches a 'left' wall and
    # nothing else touches anything.
    build(engine, Box((0.03 + 0.05 - 1e-3, 0.315, 0.1), (0.05, 0.01, 0.1), 'left'))
    engine.apply_commands(np.zeros(28))
    engine.step_period()
    contacts = engine.wall_contacts()
    assert contacts.shape == (15, 3)
    assert contacts[0, 0] and contacts.sum() == 1


def test_rays_of_any_count_hit_alike_and_their_results_are_the_caller_s(
        engine: OdeEngine) -> None:
    # The chain lies along Y at x = 0; a wall 30 cm along +X. Rays from beside each sphere
    # towards it, one a segment (the LRF's count, cast through the engine's own buffers) or any
    # other number.
    build(engine, Box((0.3, 0.0, 0.1), (0.01, 1.0, 0.1), 'left'))
    starts = engine.read_state().positions + np.array([0.04, 0.0, 0.0])
    first = engine.cast_rays(starts, starts + np.array([0.6, 0.0, 0.0]))
    np.testing.assert_allclose(first.fractions, (0.29 - 0.04) / 0.6, atol=1e-9)
    assert first.hit.all()
    few = engine.cast_rays(starts[:3], starts[:3] + np.array([0.6, 0.0, 0.0]))
    np.testing.assert_array_equal(few.fractions, first.fractions[:3])
    # A later cast into the same buffers leaves what an earlier one returned as it was.
    kept = first.fractions.copy()
    up = engine.cast_rays(starts, starts + np.array([0.0, 0.0, 0.1]))
    assert not up.hit.any() and np.all(up.fractions == 1.0)
    np.testing.assert_array_equal(first.fractions, kept)
    assert first.hit.all()


def test_same_genome_same_trace_fresh_reused_or_interleaved(sidewinder: Genome) -> None:
    # Quickstep draws from ODE's one global generator: each world keeps its own stream, so
    # a trial is the same whatever another world in the process did meanwhile.
    quick = replace(ODE, ode=replace(OdeSettings(), solver='quickstep', timestep_s=0.008))
    for physics in (ODE, quick):
        config = replace(TRIAL, scene='corridor', periods=100, physics=physics)
        first = run_trial(sidewinder, config)
        with OdeEngine() as engine, OdeEngine() as other:
            run_trial(sidewinder, replace(config, scene='open'), engine=engine)
            scene = load_scene('corridor', length_m=ROBOT.length_m)
            other.build(ROBOT, physics, scene, 0.04)
            for _ in range(30):  # another world steps between this one's trials
                other.apply_commands(np.full(28, 0.5))
                other.step_period()
            second = run_trial(sidewinder, config, engine=engine)
        assert first.engine == second.engine == 'ode'
        assert first.trace is not None and second.trace is not None
        for name in ('com', 'positions', 'joint_angles', 'commands', 'raw_lrf', 'contacts'):
            assert np.array_equal(getattr(first.trace, name), getattr(second.trace, name)), name
        assert first.fitness == second.fitness


def test_the_friction_box_is_world_aligned_and_turns_with_the_friction_yaw(
        sidewinder: Genome) -> None:
    # dContactApprox1 bounds the two friction forces along ODE's tangent directions, world X
    # and Y on the ground: a box, not a circle. A body started 45 degrees off world Y moves
    # otherwise than one along Y, unless the box turns with it: then its motion is the same
    # motion turned by 45 degrees.
    config = replace(TRIAL, scene='open', periods=25)
    turned = WorldVariation(start_heading_rad=math.radians(45.0))
    yawed = replace(config.physics, ode=replace(OdeSettings(), friction_yaw_deg=45.0))
    straight = run_trial(sidewinder, config)
    off_axis = run_trial(sidewinder, replace(config, world=turned))
    with_box = run_trial(sidewinder, replace(config, world=turned, physics=yawed))
    assert straight.trace is not None and off_axis.trace is not None
    assert with_box.trace is not None
    rotation = rz(math.radians(45.0))
    expected = straight.trace.positions @ rotation.T
    assert np.abs(with_box.trace.positions - expected).max() < 1e-6
    assert np.abs(off_axis.trace.positions - expected).max() > 1e-4


def test_settings_that_cannot_run_are_refused(engine: OdeEngine) -> None:
    with pytest.raises(ValueError, match='timestep_s'):
        build(engine, physics=replace(ODE, ode=replace(OdeSettings(), timestep_s=0.007)))
    with pytest.raises(ValueError, match='solver'):
        build(engine, physics=replace(ODE, ode=replace(OdeSettings(), solver='dantzig')))
    with pytest.raises(ValueError, match='actuator'):
        build(engine, physics=replace(ODE, ode=replace(OdeSettings(), actuator='hinge')))


def test_without_the_built_stepper_the_engine_says_what_to_install(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ode_engine, '_LIBRARY', None)
    monkeypatch.setattr(ode_engine, 'library_path', lambda: None)
    problem = engine_problem('ode')
    assert 'libode-dev' in problem and '--engine ode' in problem
    with pytest.raises(RuntimeError, match='libode-dev'):
        make_engine('ode')
    assert engine_problem('mujoco') == ''


def test_rough_ground_lifts_the_body(sidewinder: Genome) -> None:
    # The height field is the terrain's grid, right way round: spheres over a bump rest
    # higher than on the flat, and a gait crosses it without blowing up.
    result = run_trial(sidewinder, replace(TRIAL, scene='rough', periods=250))
    assert not result.blew_up and result.trace is not None
    scene = load_scene('rough', length_m=ROBOT.length_m)
    terrain = scene.terrain
    assert terrain is not None
    grid = terrain.grid()
    (x0, x1), (y0, y1) = terrain.x_range_m, terrain.y_range_m
    positions = result.trace.positions.reshape(-1, 3)
    columns = np.clip(np.round((positions[:, 0] - x0) / (x1 - x0) * (grid.shape[1] - 1)),
                      0, grid.shape[1] - 1).astype(int)
    rows = np.clip(np.round((positions[:, 1] - y0) / (y1 - y0) * (grid.shape[0] - 1)),
                   0, grid.shape[0] - 1).astype(int)
    ground = grid[rows, columns]
    bumpy = ground > 0.008
    assert bumpy.sum() > 50
    # Over a bump a sphere's centre is higher than its radius above the flat ground.
    assert np.median(positions[bumpy, 2]) > ROBOT.radius_m + 0.004
