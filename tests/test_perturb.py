"""Perturbed worlds: sets as validated data, deterministic draws, and each perturbation doing in
both engines what it says (SPEC section 8)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig, WorldVariation
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.gp.tree import parse
from snakebot_ros.perturb import (PerturbationError, load_perturbation_set, set_from_dict,
                                  world_from_dict, world_seeds, world_to_dict)
from snakebot_ros.physics.engine import make_engine
from snakebot_ros.scene import load_scene, with_width_scale
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, REPO, ROBOT, wall_scene

ENGINES = ['pybullet', 'mujoco']
SENSING = '(* (+ 0.2 (* 0.3 lrf)) (cos (+ (* 3.5 time) (* 0.6 segment_id))))'


@pytest.fixture(scope='module')
def sensing() -> Genome:
    genome = load_genome(GENOMES / 'sidewinder.json')
    return replace(genome, horizontal=parse(SENSING, field='horizontal', allow_adf=False))


def test_the_default_set_draws_the_same_world_for_the_same_seed() -> None:
    perturbations = load_perturbation_set()
    first, again, other = (perturbations.draw(s) for s in (7, 7, 8))
    assert first == again and first != other
    assert len(first.segment_mass_scale) == ROBOT.n_segments
    assert all(0.95 <= m <= 1.05 for m in first.segment_mass_scale)
    assert first.ground_friction is not None and 0.4 <= first.ground_friction <= 0.6
    assert 0.9 <= first.torque_scale <= 1.1 and 0.9 <= first.speed_scale <= 1.1
    assert 0.0 <= first.lrf_noise_m <= 0.01 and 0.0 <= first.lrf_dropout <= 0.05
    assert first.delay_periods in (0, 1)
    assert abs(first.start_x_m) <= 0.01 and abs(math.degrees(first.start_heading_rad)) <= 3
    assert world_seeds(3, 3) == [3000, 3001, 3002]
    # Draws over many seeds cover the ranges, not one corner of them.
    delays = {perturbations.draw(s).delay_periods for s in range(40)}
    assert delays == {0, 1}


@pytest.mark.parametrize('change, words', [
    ({'format': 'x'}, 'format'),
    ({'parameters': {}}, 'parameters'),
    ({'parameters': {'mass': {'unit': 'relative', 'fixed': 0.1}}}, "unknown parameter 'mass'"),
    ({'parameters': {'segment_mass': {'unit': 'kg', 'fixed': 0.1}}}, 'segment_mass.unit'),
    ({'parameters': {'segment_mass': {'unit': 'relative'}}}, 'exactly one of'),
    ({'parameters': {'segment_mass': {'unit': 'relative', 'uniform': [0.1, -0.1]}}}, 'low'),
    ({'parameters': {'segment_mass': {'unit': 'relative', 'uniform': [-1.5, 0]}}}, '-1'),
    ({'parameters': {'lrf_dropout': {'unit': 'probability', 'fixed': 1.5}}}, 'exceed 1'),
    ({'parameters': {'lrf_noise': {'unit': 'cm', 'normal': [0, 'a']}}}, 'normal[1]'),
])
def test_a_bad_set_is_refused_naming_the_field(change: dict[str, object], words: str) -> None:
    data = {'format': 'snakebot-perturbations/1', 'name': 't',
            'parameters': {'servo_torque': {'unit': 'relative', 'fixed': 0.0}}}
    data.update(change)
    with pytest.raises(PerturbationError, match=words.replace('[', r'\[').replace(']', r'\]')):
        set_from_dict(data, source='mine.json')


def test_a_world_reads_back_from_its_stored_form_and_damage_names_the_field() -> None:
    for world in (load_perturbation_set(name).draw(seed)
                  for name in ('default', 'model') for seed in (1001, 1003, 7)):
        stored = json.loads(json.dumps(world_to_dict(world)))
        assert world_from_dict(stored, source='bag') == world
    damage = (({'torque_scale': 'x'}, 'world.torque_scale'),
              ({'limp_actuators': [3, 28]}, r'world.limp_actuators\[1\]'),
              ({'delay_periods': 1.5}, 'world.delay_periods'),
              ({'noise_seed': True}, 'world.noise_seed'),
              ({'segment_mass_scale': 1.0}, 'world.segment_mass_scale'),
              ({'gravity': 9.8}, 'world.gravity: not a field'),
              ({'segment_mass_scale': [1.0, 1.0]}, 'world.segment_mass_scale: expected 15'),
              ({'segment_mass_scale': [1.0] * 14 + [0.0]},
               r'world.segment_mass_scale\[14\]: must be at least 0.05'),
              ({'torque_scale': -1.0}, 'world.torque_scale: must be at least 0.05'),
              ({'ground_friction': -0.1}, 'world.ground_friction: must be at least 0'),
              ({'lrf_noise_m': -0.01}, 'world.lrf_noise_m: must be at least 0'),
              ({'lrf_dropout': 1.5}, 'world.lrf_dropout: a probability'))
    for data, words in damage:
        with pytest.raises(PerturbationError, match=f'^bag: {words}'):
            world_from_dict(data, source='bag')
    with pytest.raises(PerturbationError, match='expected an object'):
        world_from_dict([], source='bag')


def test_evaluate_refuses_a_bad_set_with_one_line_and_status_2(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.json'
    bad.write_text(json.dumps({'format': 'snakebot-perturbations/1',
                               'parameters': {'speed': {'unit': 'relative', 'fixed': 1}}}))
    result = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
         str(GENOMES / 'sidewinder.json'), '--perturb', '2', '--perturb-set', str(bad)],
        capture_output=True, text=True, cwd=REPO, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().count('\n') == 0 and str(bad) in result.stderr
    assert "unknown parameter 'speed'" in result.stderr


@pytest.mark.parametrize('engine_name', ENGINES)
def test_the_body_part_of_a_world_is_built(engine_name: str) -> None:
    world = WorldVariation(start_x_m=0.02, start_y_m=-0.01,
                           start_heading_rad=math.radians(30.0))
    engine = make_engine(engine_name)
    try:
        engine.build(ROBOT, PhysicsConfig(engine=engine_name), wall_scene(), 0.04, world)
        state = engine.read_state()
    finally:
        engine.close()
    centre = state.positions.mean(axis=0)
    np.testing.assert_allclose(centre[:2], [0.02, -0.01], atol=1e-9)
    along = state.positions[0] - state.positions[-1]
    assert math.degrees(math.atan2(-along[0], along[1])) == pytest.approx(30.0, abs=1e-6)


def test_masses_frictions_and_servos_reach_the_mujoco_model() -> None:
    world = WorldVariation(segment_mass_scale=tuple(np.linspace(0.9, 1.1, 15)),
                           ground_friction=0.3, wall_friction=0.7, torque_scale=0.5,
                           speed_scale=1.2, limp_actuators=(3,))
    engine = make_engine('mujoco')
    engine.build(ROBOT, PhysicsConfig(engine='mujoco'),
                 wall_scene(*load_scene('corridor', length_m=ROBOT.length_m).boxes[:2]),
                 0.04, world)
    model = engine.model  # type: ignore[attr-defined]
    np.testing.assert_allclose(model.body_mass[1:], 0.1 * np.linspace(0.9, 1.1, 15))
    assert model.geom_friction[model.geom('ground').id, 0] == pytest.approx(0.3)
    walls = [g for g in range(model.ngeom) if model.geom(g).name.startswith('wall_')]
    np.testing.assert_allclose(model.geom_friction[walls, 0], 0.7)
    top = math.radians(100) * 1.2
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], top)
    kv = model.actuator_gainprm[:, 0]
    assert kv[3] == 0.0
    np.testing.assert_allclose(np.delete(kv, 3) * top, ROBOT.max_torque_nm * 0.5)


def test_the_model_set_adds_the_model_s_own_uncertainty_to_the_default_worlds() -> None:
    default, model = load_perturbation_set(), load_perturbation_set('model')
    assert model.name == 'model'
    fields = ('servo_stiffness_scale', 'rotor_inertia_scale', 'contact_timeconst_scale')
    for seed in range(20):
        world = model.draw(seed)
        # What the default set perturbs is drawn exactly as the default set draws it.
        assert replace(world, **{name: 1.0 for name in fields}) == default.draw(seed)
        assert 1.0 <= world.servo_stiffness_scale <= 3.0
        assert 0.5 <= world.rotor_inertia_scale <= 2.0
        assert 0.8 <= world.contact_timeconst_scale <= 1.5
    assert len({model.draw(seed).servo_stiffness_scale for seed in range(5)}) == 5


def test_the_model_s_uncertainty_reaches_the_mujoco_model_and_changes_its_servos() -> None:
    world = WorldVariation(servo_stiffness_scale=2.5, rotor_inertia_scale=0.5,
                           contact_timeconst_scale=1.5)
    engine = make_engine('mujoco')
    scene = load_scene('open', length_m=ROBOT.length_m)
    engine.build(ROBOT, PhysicsConfig(engine='mujoco'), scene, 0.04, world)
    model = engine.model  # type: ignore[attr-defined]
    top = math.radians(100)
    np.testing.assert_allclose(model.actuator_gainprm[:, 0] * top, 2.5 * ROBOT.max_torque_nm)
    np.testing.assert_allclose(model.actuator_forcerange[:, 1], ROBOT.max_torque_nm)
    np.testing.assert_allclose(model.dof_armature[6:], 0.5e-3)
    np.testing.assert_allclose(model.geom_solref[:, 0], 0.03)
    # And the gait moves differently with the other servo, rotor and contacts.
    genome = load_genome(GENOMES / 'sidewinder.json')
    config = TrialConfig(scene='open', periods=100, physics=PhysicsConfig(engine='mujoco'))
    nominal = run_trial(genome, config, full_trace=False).fitness
    stiff = run_trial(genome, replace(config, world=world), full_trace=False).fitness
    assert stiff != nominal


@pytest.mark.parametrize('engine_name', ENGINES)
def test_stuck_servos_hold_zero_and_delay_holds_the_first_period(engine_name: str,
                                                                 sensing: Genome) -> None:
    config = TrialConfig(scene='open', periods=40, physics=PhysicsConfig(engine=engine_name))
    stuck = run_trial(sensing, replace(config, world=WorldVariation(stuck_actuators=(5, 19))))
    assert stuck.trace is not None
    assert np.abs(stuck.trace.joint_angles[:, [5, 19]]).max() < math.radians(3)
    assert np.abs(stuck.trace.joint_angles[:, 6]).max() > math.radians(10)
    late = run_trial(sensing, replace(config, world=WorldVariation(delay_periods=2)))
    nominal = run_trial(sensing, config)
    assert late.trace is not None and nominal.trace is not None
    # For two periods the servos still hold the rest pose: the joints barely move.
    assert np.abs(late.trace.joint_angles[2]).max() < 0.02
    assert np.abs(nominal.trace.joint_angles[2]).max() > 0.05


@pytest.mark.parametrize('engine_name', ENGINES)
def test_noisy_sensing_is_the_same_in_the_fast_and_the_full_loop(engine_name: str,
                                                                 sensing: Genome) -> None:
    world = WorldVariation(lrf_noise_m=0.005, lrf_dropout=0.2, noise_seed=4)
    config = TrialConfig(scene='corridor', periods=120, world=world,
                         physics=PhysicsConfig(engine=engine_name))
    full = run_trial(sensing, config)
    fast = run_trial(sensing, config, full_trace=False)
    assert full.trace is not None and fast.trace is not None
    assert fast.fitness == full.fitness
    assert np.array_equal(fast.trace.held_lrf, full.trace.held_lrf)
    # An open-loop gait moves the same with and without noise: the readings differ by it.
    sidewinder = load_genome(GENOMES / 'sidewinder.json')
    noisy = run_trial(sidewinder, config)
    clean = run_trial(sidewinder, replace(config, world=WorldVariation()))
    assert noisy.trace is not None and clean.trace is not None
    raw, exact = noisy.trace.raw_lrf, clean.trace.raw_lrf
    both = np.isfinite(raw) & np.isfinite(exact)
    # Noise of 5 mm moves readings by 4 mm on average; some readings are lost.
    assert 0.003 < np.abs(raw[both] - exact[both]).mean() < 0.005
    assert (np.isinf(raw) & np.isfinite(exact)).any()
    assert full.summary()['world']['lrf_dropout'] == 0.2


def test_a_wider_corridor_moves_both_walls_about_the_centre_line() -> None:
    scene = load_scene('corridor', length_m=ROBOT.length_m)
    wide = with_width_scale(scene, 1.1)
    for (_, _, right, left), (_, _, right2, left2) in zip(scene.corridor, wide.corridor,
                                                            strict=True):
        assert left2 - right2 == pytest.approx(1.1 * (left - right))
        assert (left2 + right2) / 2 == pytest.approx((left + right) / 2)
    left_box, right_box = wide.boxes[0], wide.boxes[1]
    assert left_box.centre_m[1] - left_box.half_extents_m[1] == pytest.approx(wide.corridor[0][3])
    assert right_box.centre_m[1] + right_box.half_extents_m[1] == pytest.approx(
        wide.corridor[0][2])
    assert with_width_scale(scene, 1.0) is scene


def test_evaluate_perturb_prints_the_distribution(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
         str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--engine', 'mujoco',
         '--duration', '4', '--perturb', '3', '--seed', '2', '--json', '--workers', '2'],
        capture_output=True, text=True, cwd=REPO, timeout=300)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary['worlds'] == 3 and summary['seeds'] == [2000, 2001, 2002]
    assert summary['median'] == pytest.approx(float(np.median(summary['fitness'])))
    assert 0.0 <= summary['reached_share'] <= 1.0 and summary['engine'] == 'mujoco'
    # Each world is reproducible on its own with --world.
    one = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
         str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--engine', 'mujoco',
         '--duration', '4', '--world', '2001', '--json'],
        capture_output=True, text=True, cwd=REPO, timeout=300)
    assert one.returncode == 0, one.stderr
    single = json.loads(one.stdout)
    assert single['fitness'] == pytest.approx(summary['fitness'][1], abs=1e-6)
    assert single['world']['noise_seed'] == 2001


def test_harder_scenes_are_data() -> None:
    narrow = load_scene('corridor_narrow', length_m=ROBOT.length_m)
    sharp = load_scene('corridor_sharp', length_m=ROBOT.length_m)
    grippy = load_scene('corridor_grippy', length_m=ROBOT.length_m)
    widths = [(left - right) / ROBOT.length_m for _, _, right, left in narrow.corridor]
    assert widths[0] == pytest.approx(1.0) and widths[1:] == pytest.approx([0.8] * 7)
    shift = [((left + right) / 2) / ROBOT.length_m for _, _, right, left in sharp.corridor]
    assert max(shift) == pytest.approx(0.54) and max(np.diff(shift)) == pytest.approx(0.18)
    assert grippy.wall_friction == 1.0
    engine = make_engine('mujoco')
    engine.build(ROBOT, PhysicsConfig(engine='mujoco'), grippy, 0.04)
    model = engine.model  # type: ignore[attr-defined]
    walls = [g for g in range(model.ngeom) if model.geom(g).name.startswith('wall_')]
    np.testing.assert_allclose(model.geom_friction[walls, 0], 1.0)
    assert model.geom_friction[model.geom('ground').id, 0] == pytest.approx(0.5)


@pytest.mark.parametrize('engine_name', ENGINES)
def test_rough_ground_is_the_scene_s_height_field_in_both_engines(engine_name: str) -> None:
    scene = load_scene('rough', length_m=ROBOT.length_m)
    terrain = scene.terrain
    assert terrain is not None
    grid = terrain.grid()
    assert 0.0 < grid.max() <= 0.015 and grid.min() >= 0.0
    (x0, x1), (y0, y1) = terrain.x_range_m, terrain.y_range_m
    rows, columns = terrain.shape
    # Straight down onto grid points away from the flat start: the ray meets their height.
    picks = [(r, c) for r in range(5, rows - 5, rows // 7) for c in range(5, columns - 5,
                                                                       columns // 7)]
    points = np.array([(x0 + c * (x1 - x0) / (columns - 1), y0 + r * (y1 - y0) / (rows - 1))
                       for r, c in picks])
    engine = make_engine(engine_name)
    try:
        engine.build(ROBOT, PhysicsConfig(engine=engine_name), scene, 0.04)
        start = engine.read_state().positions
        hits = engine.cast_rays(np.column_stack([points, np.full(len(points), 0.5)]),
                                np.column_stack([points, np.full(len(points), -0.5)]))
    finally:
        engine.close()
    np.testing.assert_allclose(0.5 - hits.fractions, [grid[r, c] for r, c in picks], atol=1e-3)
    np.testing.assert_allclose(start[:, 2], ROBOT.radius_m)  # the start is level
