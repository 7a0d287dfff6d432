"""scripts/steering_oracle.py: the sidewinding family steered by the body's true state."""
from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from tests.conftest import load_script
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.perturb import load_perturbation_set, world_seeds
from snakebot_ros.sim.robust import perturbed_trials
from snakebot_ros.sim.trial import run_trial

ROOT = Path(__file__).resolve().parents[1]
START = ROOT / 'results' / 'baselines' / 'corridor_2500' / 'seed_0' / 'best.json'


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('steering_oracle')


def unit_box() -> list[float]:
    return list(json.loads(START.read_text())['provenance']['unit_box'])


RATE_LIMITED = ROOT / 'results' / 'baselines' / 'open_rate60_300' / 'seed_0' / 'best.json'


@pytest.mark.parametrize('engine, start', [('mujoco', START), ('pybullet', START),
                                           ('mujoco', RATE_LIMITED)])
def test_without_feedback_it_is_the_start_gaits_trial_bit_for_bit(script: ModuleType,
                                                                  engine: str,
                                                                  start: Path) -> None:
    box, rate = script.read_start(start)
    assert rate == (60.0 if start == RATE_LIMITED else None)
    values = script.values_of(np.array(box + [0.5] * len(script.FEEDBACK)))
    assert values['k_e'] == values['k_psi'] == values['taper'] == values['arc'] == 0.0
    base = TrialConfig(scene='corridor', periods=50, physics=PhysicsConfig(engine=engine))
    # A perturbed world with a one-period actuation delay, as the model set draws them.
    worlds = [base, *perturbed_trials(base, load_perturbation_set('model'), world_seeds(4, 3))]
    assert any(w.world.delay_periods for w in worlds)
    genome = load_genome(start)
    for world in worlds:
        assert script.steered_trial(script.Job(values, world, max_rate_deg_s=rate)) == \
            run_trial(genome, world).fitness


def test_feedback_changes_the_motion_through_the_body_state(script: ModuleType) -> None:
    trial = TrialConfig(scene='corridor', periods=75)
    open_loop = script.values_of(np.array(unit_box() + [0.5] * 4))
    steered = dict(open_loop, k_e=3.0, taper=0.4)
    # The centre line is at y = 0 here: an offset of 0 leaves u = 0 only while the body
    # stays on it, which a sidewinder does not.
    assert script.steered_trial(script.Job(steered, trial)) != \
        script.steered_trial(script.Job(open_loop, trial))
    assert script.centre_y(0.5, 0.69) == 0.0
    assert script.centre_y(6.5 * 0.69, 0.69) == pytest.approx(0.405 * 0.69)


@pytest.mark.parametrize('engine', ['mujoco', 'pybullet'])
def test_the_lifting_levers_held_at_one_are_the_shifted_open_gait(script: ModuleType,
                                                                 engine: str) -> None:
    open_loop = script.values_of(np.array(unit_box() + [0.5] * 4))
    trial = TrialConfig(scene='open_x', periods=25, physics=PhysicsConfig(engine=engine))
    # u = 1 through lift_taper T adds T (i - 7.5) / 6.5 to joint i's lifting amplitude: the
    # head's (joint 1) falls by T and the tail's (joint 14) rises by T.
    tapered = script.simulate(script.Job(dict(open_loop, lift_taper=0.1), trial, constant_u=1.0))
    moved = dict(open_loop, amp_h_head=open_loop['amp_h_head'] - 0.1,
                 amp_h_tail=open_loop['amp_h_tail'] + 0.1)
    assert tapered.fitness == pytest.approx(script.simulate(script.Job(moved, trial)).fitness,
                                            abs=1e-6)
    # u = -1 through phase P shifts the lifting wave by -P.
    shifted = script.simulate(script.Job(dict(open_loop, phase=0.3), trial, constant_u=-1.0))
    later = dict(open_loop, phi=open_loop['phi'] - 0.3)
    assert shifted.fitness == pytest.approx(script.simulate(script.Job(later, trial)).fitness,
                                            abs=1e-6)
    unchanged = script.simulate(script.Job(open_loop, trial)).fitness
    assert tapered.fitness != pytest.approx(unchanged, abs=1e-3)
    assert shifted.fitness != pytest.approx(unchanged, abs=1e-3)


def test_only_the_chosen_levers_are_searched(script: ModuleType) -> None:
    box = unit_box()
    values = script.values_of(np.array(box + [0.5, 0.5, 1.0, 0.0]), ('lift_taper', 'phase'))
    assert (values['lift_taper'], values['phase']) == (0.4, -1.0)
    assert values['taper'] == values['arc'] == 0.0
    assert [p.name for p in script.feedback_parameters(('phase',))] == ['k_e', 'k_psi', 'phase']
    with pytest.raises(ValueError):
        script.values_of(np.array(box + [0.5] * 4), ('phase',))


def test_the_command_line_searches_and_checks(script: ModuleType, tmp_path: Path) -> None:
    out = tmp_path / 'oracle'
    assert script.main(['--start-from', str(START), '--candidates', '1', '--duration', '0.4',
                        '--workers', '1', '--sigma0', '0.01', '--feedback', 'k_e=-3', 'arc=0.08',
                        '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    # The search starts at the given feedback (the others at 0), the gait at the start's.
    for choice in ('best', 'mean'):
        values = result['choices'][choice]['values']
        assert abs(values['k_e'] + 3.0) < 0.5
        assert abs(values['arc'] - 0.08) < 0.05
        assert abs(values['k_psi']) < 0.5
    assert result['start_feedback'] == ['k_e=-3', 'arc=0.08']
    assert result['candidates'] == 11  # one CMA generation of 13 numbers
    for choice in result['choices'].values():
        assert set(choice['checks']) == {'mujoco', 'pybullet'}
        assert all(len(c['perturbed']) == 8 for c in choice['checks'].values())
        # 0.4 s trials cannot reach 150.
        assert choice['robust_success'] == {'mujoco': False, 'pybullet': False}
    assert (out / 'generations.csv').read_text().startswith('generation,')
    # Each answer's gait, its feedback dropped: open-loop, and a start for the LRF families.
    mean = result['choices']['mean']
    gait = load_genome(out / 'mean_gait.json')
    assert not uses(gait.vertical, 'lrf')
    assert (gait.provenance or {})['feedback'] == {
        k: mean['values'][k] for k in ('k_e', 'k_psi', 'taper', 'arc')}
    open_loop = dict(mean['values'], k_e=0.0, k_psi=0.0, taper=0.0, arc=0.0)
    trial = script.corridor('pybullet', 20)
    assert run_trial(gait, trial).fitness == script.steered_trial(script.Job(open_loop, trial))
    assert script.baseline.start_point(out / 'best_gait.json', 'sensing_arc') == \
        result['choices']['best']['unit_box'][:9] + [0.5] * 3


@pytest.mark.parametrize('argv, message', [
    (['--candidates', '1'], 'exists'),
    (['--duration', '0'], '--duration'),
    (['--feedback', 'k_x=1'], '--feedback k_x=1: expected NAME=VALUE'),
    (['--feedback', 'arc=0.9'], 'arc must lie in [-0.4, 0.4]'),
    (['--feedback', 'arc=x'], "'x' is not a number"),
    (['--workers', '0'], '--workers 0'),
    (['--candidates', '-1'], '--candidates -1'),
    (['--sigma0', '0'], '--sigma0 0'),
    (['--seed', '-1'], '--seed -1'),
    (['--search-worlds', '6'], '--search-worlds 6: expected 1 to 5'),
])
def test_refusals_name_the_problem(script: ModuleType, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str], argv: list[str],
                                   message: str) -> None:
    out = tmp_path / 'taken'
    if message == 'exists':
        out.mkdir()
    else:
        out = tmp_path / 'new'
    assert script.main(['--start-from', str(START), '--out', str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert message == 'exists' or not out.exists()


def test_a_genome_without_the_open_familys_box_is_refused(script: ModuleType, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    assert script.main(['--start-from', str(ROOT / 'genomes' / 'sidewinder.json'),
                        '--out', str(tmp_path / 'x')]) == 2
    assert 'sidewinder.json' in capsys.readouterr().err


@pytest.fixture(scope='module')
def levers(script: ModuleType) -> ModuleType:
    return load_script('steering_levers')


def test_a_lever_steers_only_if_each_push_turns_the_other_way_everywhere(
        levers: ModuleType) -> None:
    steering = {'mujoco': {-1.0: [-30.0, -10.0], 0.0: [0.0, 5.0], 1.0: [40.0, 20.0]},
                'pybullet': {-1.0: [-5.0], 0.0: [10.0], 1.0: [90.0]}}
    assert levers.verdict(steering) == (3, 3, True)
    # Opposite ways in each world, but not the same way on both engines: it steers, unalike.
    unalike = dict(steering, pybullet={-1.0: [50.0], 0.0: [10.0], 1.0: [-90.0]})
    assert levers.verdict(unalike) == (3, 3, False)
    # Both pushes turn the body the same way: a spin, not steering.
    spin = dict(steering, pybullet={-1.0: [300.0], 0.0: [10.0], 1.0: [200.0]})
    assert levers.verdict(spin) == (2, 3, False)


def test_the_levers_command_line_measures_turns(levers: ModuleType, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'levers'
    assert levers.main([str(START), '--worlds', '1', '--duration', '0.4', '--workers', '1',
                        '--out', str(out)]) == 0
    record = json.loads((out / 'levers.json').read_text())
    assert [(r['lever'], r['worlds']) for r in record['levers']] == [('taper', 4), ('arc', 4)]
    chosen = tmp_path / 'chosen'
    assert levers.main([str(START), '--worlds', '0', '--duration', '0.2', '--workers', '1',
                        '--levers', 'phase', 'lift_taper', '--out', str(chosen)]) == 0
    assert [r['lever'] for r in json.loads((chosen / 'levers.json').read_text())['levers']] \
        == ['phase', 'lift_taper']
    turns = record['levers'][1]['turns_deg']['mujoco']
    assert len(turns['1.0']) == 2 and turns['1.0'] != turns['-1.0']
    assert '| arc 0.08 | pybullet |' in (out / 'levers.md').read_text()
    capsys.readouterr()
    assert levers.main([str(START), '--out', str(out)]) == 2
    assert 'exists' in capsys.readouterr().err
    assert levers.main([str(ROOT / 'genomes' / 'sidewinder.json'),
                        '--out', str(tmp_path / 'other')]) == 2
    assert 'sidewinder.json' in capsys.readouterr().err
    assert levers.main([str(START), '--worlds', '-1', '--out', str(tmp_path / 'w')]) == 2
    assert '--worlds -1' in capsys.readouterr().err and not (tmp_path / 'w').exists()


def test_no_candidates_checks_the_start_point_itself(script: ModuleType, tmp_path: Path) -> None:
    out = tmp_path / 'start'
    assert script.main(['--start-from', str(START), '--candidates', '0', '--duration', '0.4',
                        '--workers', '1', '--feedback', 'k_e=-3', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    assert list(result['choices']) == ['start'] and result['best_objective'] is None
    start = result['choices']['start']
    assert start['values']['k_e'] == -3.0 and start['values']['arc'] == 0.0
    assert start['unit_box'][:len(unit_box())] == unit_box()
    # The check is the trial itself: the start gait with that feedback in the nominal world.
    for engine in ('mujoco', 'pybullet'):
        assert start['checks'][engine]['nominal'] == script.steered_trial(
            script.Job(start['values'], script.corridor(engine, 10)))


def test_a_blow_up_scores_0_as_in_a_trial(script: ModuleType) -> None:
    # Candidate 21 of corridor_from_corridor_engine_min_300's seed 0, in a model world where
    # MuJoCo lifts its centre of mass above 0.3 m (onto a wall) at t = 19.52 s.
    x = [0.6935718750000001, 0.6980979166666668, 0.8328500000000001, 0.02385416666666667,
         0.39200942857142856, 0.06447466666666667, 0.9735036218970718, 0.0004987500000000478,
         0.94909125]
    base = script.corridor('mujoco', 500)
    world = perturbed_trials(base, load_perturbation_set('model'), [2002])[0]
    result = run_trial(script.baseline.gait_genome(x), world, full_trace=False)
    assert result.blew_up and 'above the ground' in result.blow_up_reason
    outcome = script.simulate(script.Job(script.values_of(np.array(x + [0.5] * 4)), world))
    assert outcome.fitness == 0.0 and np.isnan(outcome.body_turn_deg)


def test_the_feedback_turns_back_toward_the_centre_line_with_negative_gains(
        script: ModuleType) -> None:
    gains = {'k_e': -3.0, 'k_psi': -1.0}
    assert script.feedback(gains, 0.05, 0.0) < 0.0 < script.feedback(gains, -0.05, 0.0)
    assert script.feedback(gains, 0.0, 0.2) < 0.0 < script.feedback(gains, 0.0, -0.2)
    assert script.feedback(gains, 0.0, 0.0) == 0.0
    assert script.feedback(gains, 1.0, 1.0) == pytest.approx(-1.0)  # saturates at 1


@pytest.mark.parametrize('mujoco, pybullet, expected', [
    ((150.0, 150.0), (150.0, 150.0), {'mujoco': True, 'pybullet': True}),
    # MuJoCo's median passes, PyBullet's nominal does not: no success counted for MuJoCo.
    ((200.0, 160.0), (149.9, 200.0), {'mujoco': False, 'pybullet': True}),
    ((149.9, 200.0), (200.0, 160.0), {'mujoco': True, 'pybullet': False}),
    ((300.0, 149.9), (300.0, 100.0), {'mujoco': False, 'pybullet': False}),
])
def test_robust_success_is_spec_8s_rule(script: ModuleType, mujoco: tuple[float, float],
                                         pybullet: tuple[float, float],
                                         expected: dict[str, bool]) -> None:
    checks = {'mujoco': {'nominal': mujoco[0], 'median': mujoco[1]},
              'pybullet': {'nominal': pybullet[0], 'median': pybullet[1]}}
    assert script.robust_success(checks) == expected


def test_a_stuck_actuator_is_held_at_0_as_in_a_trial(script: ModuleType) -> None:
    import dataclasses
    base = script.corridor('mujoco', 40)
    world = dataclasses.replace(base, world=dataclasses.replace(base.world,
                                                                stuck_actuators=(3, 17)))
    values = script.values_of(np.array(unit_box() + [0.5] * 4))
    assert script.steered_trial(script.Job(values, world)) == \
        run_trial(load_genome(START), world).fitness
    assert script.steered_trial(script.Job(values, world)) != \
        script.steered_trial(script.Job(values, base))


def test_the_command_line_takes_other_levers(script: ModuleType, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'phase'
    assert script.main(['--start-from', str(START), '--candidates', '0', '--duration', '0.2',
                        '--workers', '1', '--levers', 'phase', '--feedback', 'k_e=-3',
                        'phase=0.5', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    assert result['levers'] == ['phase']
    start = result['choices']['start']
    assert len(start['unit_box']) == len(unit_box()) + 3
    assert (start['values']['phase'], start['values']['arc']) == (0.5, 0.0)
    assert load_genome(out / 'start_gait.json').provenance['feedback'] == {
        'k_e': -3.0, 'k_psi': 0.0, 'phase': 0.5}
    capsys.readouterr()
    assert script.main(['--start-from', str(START), '--candidates', '0', '--levers', 'phase',
                        '--feedback', 'arc=0.1', '--out', str(tmp_path / 'arc')]) == 2
    assert 'NAME one of k_e, k_psi, phase' in capsys.readouterr().err
    assert not (tmp_path / 'arc').exists()


@pytest.mark.parametrize('engine', ['mujoco', 'pybullet'])
def test_recorded_range_finders_read_what_the_trial_holds(script: ModuleType,
                                                          engine: str) -> None:
    genome = load_genome(START)
    box, _ = script.read_start(START)
    values = script.values_of(np.array(box + [0.5] * 4))
    base = TrialConfig(scene='corridor', periods=60, physics=PhysicsConfig(engine=engine))
    # A world with noisy, dropping range finders: the noise is drawn as the trial draws it.
    world = next(w for w in perturbed_trials(base, load_perturbation_set('default'),
                                             world_seeds(0, 4)) if w.world.lrf_noise_m > 0)
    genes = script.Sensing(genome.lrf.orientation_deg, genome.lrf.range_cm,
                           genome.lrf.threshold_deg)
    outcome = script.simulate(script.Job(values, world, record=(genes, genes)))
    trace = run_trial(genome, world).trace
    expected = np.where(trace.held_lrf <= genome.lrf.range_cm / 100,
                        1 - trace.held_lrf / (genome.lrf.range_cm / 100), 0.0)
    assert outcome.held.shape == (2, 60, 15) and outcome.held[0].any()
    np.testing.assert_array_equal(outcome.held[0], expected)
    np.testing.assert_array_equal(outcome.held[1], expected)
    assert outcome.fitness == run_trial(genome, world).fitness
    com = trace.positions.mean(axis=1)
    np.testing.assert_allclose(outcome.offsets, com[:, 1], atol=1e-12)  # centre line y = 0


def test_an_estimator_steers_by_what_the_range_finders_hold(script: ModuleType) -> None:
    box, _ = script.read_start(START)
    values = dict(script.values_of(np.array(box + [0.5] * 4)), k_e=-3.0, arc=0.08)
    trial = TrialConfig(scene='corridor', periods=60)
    genes = script.Sensing(0.0, 60.0, 0.0)
    # An estimate that is the bias alone is a constant push: the gait with u held there.
    constant = script.Estimator(genes, (0.0,) * 15, 0.05)
    steered = script.simulate(script.Job(values, trial, estimator=constant))
    held = script.simulate(script.Job(values, trial,
                                      constant_u=script.feedback(values, 0.05, 0.0)))
    assert steered.fitness == held.fitness
    # Weights on the readings change the motion, and the estimator's readings are recorded.
    reading = script.simulate(script.Job(values, trial, estimator=script.Estimator(
        genes, (0.2,) * 15, 0.05)))
    assert reading.fitness != steered.fitness and reading.held[0].any()


def test_the_end_rays_see_along_the_body_and_raw_rays_are_not_held(script: ModuleType) -> None:
    box, _ = script.read_start(START)
    values = script.values_of(np.array(box + [0.5] * 4))
    trial = TrialConfig(scene='corridor', periods=30)
    held, raw, ends = (script.Sensing(0.0, 69.0, 0.0, layout)
                       for layout in ('radial', 'radial_raw', 'ends'))
    outcome = script.simulate(script.Job(values, trial, record=(held, raw, ends)))
    # At rest the body, L long from surface to surface, lies along Y across the first pair
    # of walls, L apart: each end's ray, along the axis, reads its wall at 0 (proximity 1).
    assert outcome.held[2, :, 1:-1].max() == 0.0
    np.testing.assert_allclose(outcome.held[2, 0, [0, -1]], 1.0, atol=1e-5)
    # Radially (orientation 0 is +X at rest) nothing is that near.
    assert outcome.held[1, 0].max() < 0.5
    # Held readings change only when a sensor fires; raw ones change every period.
    changes = [np.count_nonzero(np.diff(outcome.held[j], axis=0)) for j in (0, 1)]
    assert changes[1] > changes[0]
    with pytest.raises(ValueError, match="layout 'axial'"):
        script.simulate(script.Job(values, trial, record=(script.Sensing(0, 69, 0, 'axial'),)))


def test_more_search_worlds_are_fresh_and_split_between_the_engines(script: ModuleType) -> None:
    model = load_perturbation_set('model')
    # Two per engine are the seeds the committed oracle searches drew.
    first = 10_000_000 + 3 * 100_000 + 4 * 10
    old = [*perturbed_trials(script.corridor('mujoco', 10), model, [first, first + 1]),
           *perturbed_trials(script.corridor('pybullet', 10), model, [first + 2, first + 3])]
    assert script.worlds(3, 4, model, 10) == old
    found = [script.worlds(0, g, model, 10, per_engine=5) for g in (3, 4)]
    for generation in found:
        assert [w.physics.engine for w in generation] == ['mujoco'] * 5 + ['pybullet'] * 5
    # Ten different worlds in a generation, none shared with the next generation's.
    draws = [repr(w.world) for generation in found for w in generation]
    assert len(set(draws)) == 20


def test_the_search_objective_is_the_worse_engines_mean(script: ModuleType) -> None:
    # Two candidates, three worlds per engine: MuJoCo's first, then PyBullet's.
    scores = np.array([10.0, 20.0, 30.0, 1.0, 2.0, 3.0,
                       50.0, 50.0, 50.0, 90.0, 60.0, 60.0])
    np.testing.assert_array_equal(script.search_objective(scores, 2), [2.0, 50.0])
    two = np.array([4.0, 8.0, 1.0, 2.0])
    assert script.search_objective(two, 1)[0] == min(two[:2].mean(), two[2:].mean())


def test_a_band_ends_the_trial_where_the_body_leaves_it(script: ModuleType) -> None:
    box, _ = script.read_start(START)
    values = script.values_of(np.array(box + [0.5] * 4))
    trial = TrialConfig(scene='open_x', periods=200)
    free = script.simulate(script.Job(values, trial, record=(script.Sensing(0, 69, 0),)))
    strays = np.abs(free.offsets)
    band = float(np.quantile(strays, 0.5))
    leaves = int(np.argmax(strays > band))
    assert 0 < leaves < 200
    # The banded trial is the free one cut at the first period that starts outside the band:
    # its score is the free trial's over those periods.
    banded = script.simulate(script.Job(values, trial, band_m=band))
    cut = script.simulate(script.Job(values, TrialConfig(scene='open_x', periods=leaves)))
    assert banded.fitness == cut.fitness != free.fitness
    # A band wider than any stray changes nothing.
    assert script.simulate(script.Job(values, trial, band_m=10.0)).fitness == free.fitness


def test_the_search_can_score_candidates_in_another_scene(script: ModuleType,
                                                         tmp_path: Path) -> None:
    out = tmp_path / 'open_x'
    assert script.main(['--start-from', str(START), '--candidates', '10', '--duration', '0.4',
                        '--workers', '1', '--search-scene', 'open_x', '--band', '0.3',
                        '--search-worlds', '1', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    assert (result['search_scene'], result['band_robot_lengths']) == ('open_x', 0.3)
    assert result['objective'] == 'worse engine mean over 2 fresh model worlds'
    model = load_perturbation_set('model')
    assert {w.scene for w in script.worlds(0, 0, model, 10, 1, 'open_x')} == {'open_x'}
    assert script.main(['--start-from', str(START), '--search-scene', 'nowhere',
                        '--out', str(tmp_path / 'x')]) == 2
    assert script.main(['--start-from', str(START), '--band', '0',
                        '--out', str(tmp_path / 'y')]) == 2
    assert not (tmp_path / 'x').exists() and not (tmp_path / 'y').exists()


def test_hit_points_keep_only_what_the_side_walls_tell(script: ModuleType) -> None:
    radius = 0.03
    positions = np.array([[0.0, 0.0, radius], [0.1, 0.0, radius]])  # centre of mass x 0.05
    origins = positions.copy()
    across = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    points = script.hit_points(origins, across, np.array([0.2, 0.3]), radius, positions)
    np.testing.assert_allclose(points, [[-0.05, 0.23, 0.0], [0.05, -0.33, 0.0]])
    # Nothing read, the floor, the robot's own other sphere, a ray along the corridor.
    down = np.array([[0.0, 0.6, -0.8], [0.0, -1.0, 0.0]])
    assert np.isnan(script.hit_points(origins, down, np.array([0.5, np.inf]), radius,
                                      positions)).all()
    toward_neighbour = np.array([[1.0, 0.0, 0.0], [0.0, 0.9, 0.436]])
    points = script.hit_points(origins, toward_neighbour, np.array([0.04, 0.1]), radius,
                               positions)
    assert np.isnan(points[0]).all() and np.isfinite(points[1]).all()
    along = np.array([[0.8, 0.6, 0.0], [0.87, 0.49, 0.0]])
    points = script.hit_points(origins, along, np.array([0.5, 0.5]), radius, positions)
    assert np.isfinite(points[0]).all() and np.isnan(points[1]).all()  # 0.49 < 0.5


def test_the_wall_tracker_places_the_walls_and_remembers_them(script: ModuleType) -> None:
    sensing = script.Sensing(0.0, 69.0, 0.0, 'radial_raw')
    tracker = script.WallTracker(script.WallEstimator(sensing, memory=2, width_m=0.6))
    nothing = np.full((3, 3), np.nan)
    assert tracker.update(nothing, 0) == 0.0
    both = np.array([[0.0, 0.34, 0.1], [0.0, 0.30, 0.1], [0.1, -0.26, 0.1]])
    # The left wall at the median 0.32, the right at -0.26: the centre of mass is 3 cm right
    # of the middle.
    assert tracker.update(both, 1) == pytest.approx(-0.03)
    left = np.array([[0.0, 0.25, 0.1], [np.nan] * 3, [np.nan] * 3])
    assert tracker.update(left, 2) == pytest.approx(-(0.25 - 0.26) / 2)
    assert tracker.update(nothing, 3) == pytest.approx(-(0.25 - 0.26) / 2)
    # The right wall was last seen at period 1, more than 2 periods ago: half the width
    # from the left wall alone.
    assert tracker.update(nothing, 4) == pytest.approx(0.3 - 0.25)
    # Both forgotten: the last estimate stays.
    assert tracker.update(nothing, 5) == pytest.approx(0.05)
    # The right wall alone, 0.2 m to the right: the centre of mass is 0.1 m right of the
    # middle of walls 0.6 apart.
    right = np.array([[0.0, -0.2, 0.1], [np.nan] * 3, [np.nan] * 3])
    assert tracker.update(right, 6) == pytest.approx(-0.1)


def test_held_rays_give_a_wall_only_when_they_fire(script: ModuleType) -> None:
    box, _ = script.read_start(START)
    values = script.values_of(np.array(box + [0.5] * 4))
    held = script.Sensing(0.0, 69.0, 0.0)
    outcome = script.simulate(script.Job(values, TrialConfig(scene='corridor', periods=60),
                                         record=(held, script.Sensing(0.0, 69.0, 0.0,
                                                                      'radial_raw'))))
    new = np.isfinite(outcome.points[0, :, :, 0])
    # A held ray gives a point only in a period its sensor fired: where its held proximity
    # changed (its hits on the floor or the robot give none).
    changed = np.zeros_like(new)
    changed[1:] = np.diff(outcome.held[0], axis=0) != 0
    assert new.any() and not (new & ~changed).any()
    assert new.sum() < np.isfinite(outcome.points[1, :, :, 0]).sum()


def test_at_rest_the_end_rays_place_both_walls_of_the_first_pair(script: ModuleType) -> None:
    box, _ = script.read_start(START)
    values = script.values_of(np.array(box + [0.5] * 4))
    ends = script.Sensing(0.0, 69.0, 0.0, 'ends')
    outcome = script.simulate(script.Job(values, TrialConfig(scene='corridor', periods=2),
                                         record=(ends,)))
    # The body, L long, lies along Y across walls L apart: each tip touches its wall.
    length = TrialConfig().robot.length_m
    tips = outcome.points[0, 0, [0, -1], 1]
    np.testing.assert_allclose(sorted(tips), [-length / 2, length / 2], atol=1e-4)
    assert np.isnan(outcome.points[0, 0, 1:-1]).all()
    tracker = script.WallTracker(script.WallEstimator(ends))
    assert abs(tracker.update(outcome.points[0, 0], 0) - outcome.offsets[0]) < 1e-4


PLATEAU = ROOT / 'results' / 'steering_oracle' / 'continued_4levers_8worlds_seed_1'


@pytest.mark.parametrize('engine', ['mujoco', 'pybullet'])
def test_a_wall_estimator_steers_by_the_walls_it_tracks(script: ModuleType, engine: str) -> None:
    # The most robust oracle-steered gait, its gains and levers.
    values = json.loads((PLATEAU / 'result.json').read_text())['choices']['best']['values']
    trial = TrialConfig(scene='corridor', periods=100, physics=PhysicsConfig(engine=engine))
    estimator = script.WallEstimator(script.Sensing(0.0, 69.0, 0.0, 'radial_raw'), memory=5)
    outcome = script.simulate(script.Job(values, trial, estimator=estimator))
    # The estimates are the tracker's, replayed on the recorded hit points.
    tracker = script.WallTracker(estimator)
    replay = [tracker.update(outcome.points[0, k], k) for k in range(trial.periods)]
    np.testing.assert_array_equal(outcome.estimates, replay)
    assert np.isfinite(outcome.points[0]).any(axis=(1, 2)).mean() > 0.5
    # Near the true offset (within 2 cm on average over the first 4 s), and not equal to it.
    error = np.abs(outcome.estimates - outcome.offsets)
    assert 0 < error.mean() < 0.02
    assert outcome.fitness != script.simulate(script.Job(values, trial)).fitness
    # The direction estimated from the offsets matters only through k_psi.
    timed = script.WallEstimator(estimator.sensing, memory=5, speed_m_s=0.2)
    for k_psi, same in ((0.0, True), (values['k_psi'], False)):
        gains = dict(values, k_psi=k_psi)
        assert (script.simulate(script.Job(gains, trial, estimator=timed)).fitness ==
                script.simulate(script.Job(gains, trial, estimator=estimator)).fitness) == same


def test_the_command_line_checks_a_wall_estimator(script: ModuleType, tmp_path: Path) -> None:
    out = tmp_path / 'walls'
    assert script.main(['--start-from', str(START), '--candidates', '0', '--duration', '0.4',
                        '--workers', '1', '--feedback', 'k_e=-3', '--walls', 'radial_raw',
                        '0', '69', '0', '--wall-memory', '5', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    assert result['walls']['sensing'] == {'orientation_deg': 0.0, 'range_cm': 69.0,
                                          'threshold_deg': 0.0, 'layout': 'radial_raw'}
    assert result['walls']['memory_periods'] == 5 and result['walls']['speed_m_s'] is None
    start = result['choices']['start']
    estimator = script.WallEstimator(script.Sensing(0.0, 69.0, 0.0, 'radial_raw'), memory=5)
    for engine in ('mujoco', 'pybullet'):
        assert start['checks'][engine]['nominal'] == script.steered_trial(
            script.Job(start['values'], script.corridor(engine, 10), estimator=estimator))


def test_the_search_steers_its_candidates_by_the_wall_estimator(script: ModuleType,
                                                                tmp_path: Path) -> None:
    out = tmp_path / 'search'
    assert script.main(['--start-from', str(START), '--candidates', '1', '--duration', '0.4',
                        '--workers', '1', '--feedback', 'k_e=-3', '--walls', 'ends', '0',
                        '69', '0', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    best = result['choices']['best']
    # The best objective is that candidate's, scored again steered by the estimator in its
    # generation's worlds.
    estimator = script.WallEstimator(script.Sensing(0.0, 69.0, 0.0, 'ends'))
    trials = script.worlds(0, result['best_generation'], load_perturbation_set('model'), 10)
    scores = np.array([script.steered_trial(script.Job(best['values'], t,
                                                       estimator=estimator)) for t in trials])
    assert script.search_objective(scores, 1)[0] == result['best_objective']
    oracle_scores = np.array([script.steered_trial(script.Job(best['values'], t))
                              for t in trials])
    assert not np.array_equal(scores, oracle_scores)


@pytest.mark.parametrize('argv, message', [
    (['--walls', 'axial', '0', '69', '0'], '--walls axial: expected a layout'),
    (['--walls', 'radial', '0', '99', '0'], 'range in [5, 69] cm'),
    (['--walls', 'radial', '0', 'far', '0'], 'expected three numbers'),
    (['--wall-speed', '0.2'], 'need --walls'),
    (['--walls', 'ends', '0', '69', '0', '--wall-memory', '0'], '--wall-memory 0'),
    (['--walls', 'ends', '0', '69', '0', '--wall-speed', '-1'], '--wall-speed -1'),
])
def test_wall_estimator_refusals_name_the_problem(script: ModuleType, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str],
                                                  argv: list[str], message: str) -> None:
    out = tmp_path / 'new'
    assert script.main(['--start-from', str(START), '--out', str(out), *argv]) == 2
    assert message in capsys.readouterr().err and not out.exists()
