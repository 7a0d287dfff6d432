"""The MuJoCo Snakebot has the paper's numbers and keeps its servo limits; its rays, contacts,
determinism and blow-up handling behave as PyBullet's do (SPEC sections 1, 2 and 8)."""
from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from snakebot_ros.config import ENGINES, MujocoSettings, PhysicsConfig, TrialConfig
from snakebot_ros.evolution.config import EvolutionConfig
from snakebot_ros.evolution.executors import ProcessExecutor
from snakebot_ros.evolution.operators import genome_key
from snakebot_ros.evolution.run import run_evolution
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.physics.engine import make_engine
from snakebot_ros.physics.mujoco_engine import MujocoEngine
from snakebot_ros.scene import Box
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, ROBOT, wall_scene

MUJOCO = PhysicsConfig(engine='mujoco')
TRIAL = TrialConfig(physics=MUJOCO)


@pytest.fixture
def engine() -> Iterator[MujocoEngine]:
    eng = MujocoEngine()
    yield eng
    eng.close()


@pytest.fixture(scope='module')
def sidewinder() -> Genome:
    return load_genome(GENOMES / 'sidewinder.json')


def build(engine: MujocoEngine, *boxes: Box) -> None:
    engine.build(ROBOT, MUJOCO, wall_scene(*boxes), 0.04)


def test_built_body_matches_the_configuration(engine: MujocoEngine) -> None:
    build(engine)
    model = engine.model
    assert model is not None
    assert model.nu == 2 * ROBOT.n_joints and model.njnt == 1 + 2 * ROBOT.n_joints
    state = engine.read_state()
    gaps = np.linalg.norm(np.diff(state.positions, axis=0), axis=1)
    np.testing.assert_allclose(gaps, 0.045, atol=1e-12)
    np.testing.assert_allclose(state.positions[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(state.positions[:, 2], 0.03, atol=1e-12)
    np.testing.assert_allclose(state.positions.mean(axis=0)[:2], 0.0, atol=1e-12)
    assert state.positions[0, 1] > state.positions[-1, 1]  # head at +Y
    np.testing.assert_allclose(model.body_mass[1:], 0.1)
    hinges = range(1, model.njnt)
    for j in hinges:
        expected = (1.0, 0.0, 0.0) if j % 2 == 1 else (0.0, 0.0, 1.0)
        np.testing.assert_allclose(model.jnt_axis[j], expected)
        np.testing.assert_allclose(model.jnt_range[j], [-math.radians(55), math.radians(55)])
        # Both hinges of a joint pass through the joint point, half a spacing up the chain.
        np.testing.assert_allclose(model.jnt_pos[j], [0.0, 0.0225, 0.0])
    # The servo's stall torque is the SPEC's 1.177 N m and its no-load speed 100 deg/s.
    kv = model.actuator_gainprm[:, 0]
    np.testing.assert_allclose(kv * model.actuator_ctrlrange[:, 1], ROBOT.max_torque_nm)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], math.radians(100.0))
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    np.testing.assert_allclose(model.geom_friction[:, 0], 0.5)
    np.testing.assert_allclose(state.rotations, np.broadcast_to(np.eye(3), (15, 3, 3)),
                               atol=1e-12)


def test_a_servo_never_drives_its_joint_past_100_degrees_per_second(
        engine: MujocoEngine) -> None:
    # One tail joint swung from stop to stop: the rest of the body barely moves, so the
    # servo's own power is all that turns the joint.
    build(engine)
    speeds, angles = [], [engine.read_state().joint_angles[13 + 14]]
    for k in range(60):
        command = np.zeros(28)
        command[13 + 14] = 0.9 if (k // 15) % 2 == 0 else -0.9
        engine.apply_commands(command)
        engine.step_period()
        state = engine.read_state()
        speeds.append(abs(state.joint_velocities[13 + 14]))
        angles.append(state.joint_angles[13 + 14])
    per_period = np.abs(np.diff(angles)).max() / 0.04
    assert math.degrees(max(speeds)) <= 100.0 * 1.01
    assert math.degrees(per_period) >= 90.0  # it did run at full speed


def test_a_wave_asking_twice_the_top_speed_is_held_near_it(engine: MujocoEngine) -> None:
    # The PyBullet test's wave (0.9 rad at 4 rad/s asks 206 deg/s). A DC-motor servo brakes a
    # joint that the rest of the body drives faster than its top speed, but does not clamp it
    # as PyBullet's velocity constraint does: the measured worst is 133 deg/s per period
    # (README, "The second engine: MuJoCo", its calibration against PyBullet).
    build(engine)
    i = np.arange(1, 15)
    angles = [engine.read_state().joint_angles]
    for k in range(100):
        t = k * 0.04
        engine.apply_commands(np.concatenate([0.9 * np.sin(4 * t + 0.5 * i),
                                              0.9 * np.cos(4 * t + 0.5 * i)]))
        engine.step_period()
        angles.append(engine.read_state().joint_angles)
    per_period = np.degrees(np.abs(np.diff(angles, axis=0)) / 0.04)
    assert per_period.max() <= 100.0 * 1.4
    assert np.percentile(per_period, 99) <= 100.0 * 1.25
    assert np.percentile(per_period, 90) >= 80.0  # the servos did run fast


def test_same_genome_same_trace_fresh_or_reused_engine(sidewinder: Genome) -> None:
    config = replace(TRIAL, scene='corridor', periods=100)
    first = run_trial(sidewinder, config)
    with MujocoEngine() as engine:
        run_trial(sidewinder, replace(config, scene='open'), engine=engine)
        second = run_trial(sidewinder, config, engine=engine)
        third = run_trial(sidewinder, config, engine=engine)
    assert first.engine == 'mujoco'
    for other in (second, third):
        assert first.trace is not None and other.trace is not None
        for name in ('com', 'positions', 'joint_angles', 'commands', 'raw_lrf', 'held_lrf',
                     'fired', 'contacts'):
            assert np.array_equal(getattr(first.trace, name), getattr(other.trace, name)), name
        assert first.fitness == other.fitness


@pytest.mark.parametrize('engine_name', ENGINES)
def test_the_fast_loop_moves_exactly_as_the_full_trace(engine_name: str) -> None:
    # A genome that uses its sensors: the fast loop reads only the sensors that fire.
    genome = load_genome(GENOMES / 'sidewinder.json')
    from snakebot_ros.gp.tree import parse
    genome = replace(genome, horizontal=parse(
        '(* (+ 0.2 (* 0.3 lrf)) (cos (+ (* 3.5 time) (* 0.6 segment_id))))',
        field='horizontal', allow_adf=False))
    config = TrialConfig(scene='corridor', periods=150,
                         physics=PhysicsConfig(engine=engine_name))
    full = run_trial(genome, config)
    fast = run_trial(genome, config, full_trace=False)
    assert full.trace is not None and fast.trace is not None
    assert full.trace.fired.any()
    assert fast.fitness == full.fitness
    for name in ('com', 'positions', 'joint_angles', 'commands', 'held_lrf', 'fired'):
        assert np.array_equal(getattr(full.trace, name), getattr(fast.trace, name)), name
    read = ~np.isnan(fast.trace.raw_lrf)
    assert np.array_equal(read, full.trace.fired)
    assert np.array_equal(fast.trace.raw_lrf[read], full.trace.raw_lrf[read])


def test_a_numerical_failure_is_a_blow_up_not_a_silent_reset(sidewinder: Genome) -> None:
    # Explicit Euler at 8 ms cannot integrate the servos' damping: MuJoCo's state goes
    # non-finite within a few periods. By default MuJoCo would put the body back at rest
    # and carry on; here the trial must end and score 0.
    unstable = replace(MUJOCO, mujoco=replace(MujocoSettings(), integrator='euler'))
    result = run_trial(sidewinder, replace(TRIAL, physics=unstable, periods=50))
    assert result.blew_up and result.fitness == 0.0
    assert result.blow_up_reason and result.periods < 50


def test_settings_that_cannot_run_are_refused(engine: MujocoEngine) -> None:
    with pytest.raises(ValueError, match='timestep_s'):
        engine.build(ROBOT, replace(MUJOCO, mujoco=replace(MujocoSettings(), timestep_s=0.007)),
                     wall_scene(), 0.04)
    with pytest.raises(ValueError, match='integrator'):
        engine.build(ROBOT, replace(MUJOCO, mujoco=replace(MujocoSettings(), integrator='rk9')),
                     wall_scene(), 0.04)
    with pytest.raises(ValueError, match='engine'):
        make_engine('bullet3')


def test_the_shipped_sidewinder_is_within_the_calibrated_band_on_the_open_plane(
        sidewinder: Genome) -> None:
    # PyBullet: 16.3 cm/s over these 8 s (tests/test_trial.py); calibrated to within 10 %.
    result = run_trial(sidewinder, replace(TRIAL, scene='open', periods=200))
    assert not result.blew_up
    assert 16.3 * 0.9 <= result.speed_cm_s <= 16.3 * 1.1 + 1.0


def test_two_workers_give_the_same_mujoco_run_as_one(tmp_path: Path) -> None:
    config = EvolutionConfig(population=8, generations=3, runs=1, seed=5,
                             trial=replace(TRIAL, periods=40))

    def result(workers: int, directory: Path) -> object:
        with ProcessExecutor(workers) as executor:
            state = run_evolution(config, 0, directory, executor)
        rows = [line.split(',')[:5] for line in
                (directory / 'generations.csv').read_text().splitlines()]
        return rows, [(genome_key(g), g.fitness) for g in state.population]

    assert result(1, tmp_path / 'one') == result(2, tmp_path / 'two')
