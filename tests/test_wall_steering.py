"""scripts/wall_steering.py: the offset estimated from the walls the rays hit, then steered by."""
from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from tests.conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
PLATEAU = ROOT / 'results' / 'steering_oracle' / 'continued_4levers_8worlds_seed_1'
FEEDBACK = ['k_e=-1.779572', 'k_psi=-0.323486', 'taper=0.002544', 'arc=0.092701',
            'lift_taper=0.20037', 'phase=0.004644']


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('wall_steering')


def test_range_finders_and_speeds_parse_as_written(script: ModuleType) -> None:
    oracle = script.oracle
    assert script.parse_sensing('radial:30:-20', 60.0) == oracle.Sensing(30.0, 60.0, -20.0)
    assert script.parse_sensing('radial_raw:-90', 69.0) == \
        oracle.Sensing(-90.0, 69.0, 0.0, 'radial_raw')
    assert script.parse_sensing('ends', 69.0) == oracle.Sensing(0.0, 69.0, 0.0, 'ends')
    assert script.parse_speed('true') is None and script.parse_speed('0.25') == 0.25
    for text, message in (('axial:0', 'layout one of'), ('radial:x', 'LAYOUT:ORIENTATION'),
                          ('radial:0:80', 'SPEC 2'), ('radial:200', 'SPEC 2'),
                          ('radial:0:0:0', 'SPEC 2')):
        with pytest.raises(ValueError, match=message):
            script.parse_sensing(text, 69.0)
    for text in ('fast', '0', '3'):
        with pytest.raises(ValueError, match=f'--speeds {text}'):
            script.parse_speed(text)


def test_accuracy_is_r2_and_rms_error(script: ModuleType) -> None:
    offsets = np.array([0.0, 0.1, -0.1, 0.2])
    assert script.accuracy(offsets, offsets) == {'r2': 1.0, 'rms_cm': 0.0}
    shifted = script.accuracy(offsets + 0.01, offsets)
    assert shifted['rms_cm'] == pytest.approx(1.0)
    assert shifted['r2'] == pytest.approx(1 - 4e-4 / 0.05)
    assert script.accuracy(np.full(4, offsets.mean()), offsets)['r2'] == pytest.approx(0.0)


def test_the_command_line_scores_and_steers_each_estimator(script: ModuleType,
                                                         tmp_path: Path) -> None:
    oracle = script.oracle
    out = tmp_path / 'walls'
    assert script.main(['--start-from', str(PLATEAU / 'best_gait.json'), '--feedback',
                        *FEEDBACK, '--sensings', 'radial_raw:0', 'ends', '--memories', '5',
                        '--speeds', 'true', '--worlds', '1', '--duration', '1.2',
                        '--workers', '1', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    rows = result['estimators']
    assert [r['label'] for r in rows] == ['radial_raw 0, memory 5, direction true',
                                          'ends, memory 5, direction true']
    assert (out / 'wall_steering.md').read_text().count('| radial_raw 0, memory 5') == 1
    values = dict(oracle.values_of(np.array(oracle.read_start(PLATEAU / 'best_gait.json')[0]
                                            + [0.5] * 4)),
                  **oracle.parse_feedback(FEEDBACK, oracle.GAINS + tuple(oracle.LEVERS.values())))
    for row, sensing in zip(rows, (oracle.Sensing(0.0, 69.0, 0.0, 'radial_raw'),
                                   oracle.Sensing(0.0, 69.0, 0.0, 'ends')), strict=True):
        estimator = oracle.WallEstimator(sensing, 5)
        for engine in oracle.ENGINES:
            # The checks are the estimator's own steering; its accuracy a real R^2.
            steered = oracle.simulate(oracle.Job(values, oracle.corridor(engine, 30),
                                                 estimator=estimator))
            assert row['checks'][engine]['nominal'] == steered.fitness
            # The accuracy is the estimator's, replayed on the oracle's trial in world 3000.
            world = script.perturbed_trials(oracle.corridor(engine, 30),
                                            script.load_perturbation_set('model'), [3000])[0]
            recorded = oracle.simulate(oracle.Job(values, world, record=(sensing,)))
            assert row['accuracy_under_oracle'][engine] == script.accuracy(
                script.replay(estimator, recorded.points[0]), recorded.offsets)
            assert row['accuracy_under_oracle'][engine]['rms_cm'] > 0.0
    assert result['recorded_worlds'] == {'mujoco': 1, 'pybullet': 1}
    assert result['oracle_checks']['mujoco']['nominal'] == oracle.simulate(
        oracle.Job(values, oracle.corridor('mujoco', 30))).fitness


@pytest.mark.parametrize('argv, message', [
    (['--sensings', 'axial'], 'layout one of'),
    (['--speeds', 'x'], '--speeds x'),
    (['--memories', '0'], '--memories need at least 1'),
    (['--range', '80'], '--range 80'),
    (['--feedback', 'k_q=1'], '--feedback k_q=1'),
])
def test_refusals_name_the_problem(script: ModuleType, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str], argv: list[str],
                                   message: str) -> None:
    out = tmp_path / 'new'
    base = ['--start-from', str(PLATEAU / 'best_gait.json'), '--out', str(out)]
    if '--feedback' not in argv:
        base += ['--feedback', 'k_e=-1']
    assert script.main(base + argv) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_the_figure_shows_the_estimate_against_the_truth(tmp_path: Path) -> None:
    figure = load_script('wall_estimate_figure')
    oracle = figure.oracle
    out = tmp_path / 'figure'
    assert figure.main(['--start-from', str(PLATEAU / 'best_gait.json'), '--feedback',
                        *FEEDBACK, '--duration', '1.2', '--memory', '3', '--out',
                        str(out)]) == 0
    assert (out / 'wall_estimate.png').read_bytes()[:4] == b'\x89PNG'
    record = json.loads((out / 'wall_estimate.json').read_text())
    values = dict(oracle.values_of(np.array(oracle.read_start(PLATEAU / 'best_gait.json')[0]
                                            + [0.5] * 4)),
                  **oracle.parse_feedback(FEEDBACK, oracle.GAINS + tuple(oracle.LEVERS.values())))
    sensing = oracle.Sensing(0.0, 69.0, 0.0, 'radial_raw')
    world = figure.perturbed_trials(oracle.corridor('pybullet', 30),
                                    figure.load_perturbation_set('model'), [3000])[0]
    recorded = oracle.simulate(oracle.Job(values, world, record=(sensing,)))
    expected = figure.wall_steering.accuracy(figure.wall_steering.replay(
        oracle.WallEstimator(sensing, 3), recorded.points[0]), recorded.offsets)
    assert record['accuracy']['pybullet'] == dict(expected, fitness=recorded.fitness)
    assert figure.main(['--start-from', str(PLATEAU / 'best_gait.json'), '--feedback',
                        *FEEDBACK, '--memory', '0', '--out', str(tmp_path / 'x')]) == 2
    assert not (tmp_path / 'x').exists()
