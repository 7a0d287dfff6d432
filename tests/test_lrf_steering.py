"""scripts/lrf_steering.py: the oracle's offset read from the range finders, then steered by."""
from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from tests.conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
START = ROOT / 'results' / 'baselines' / 'corridor_2500' / 'seed_0' / 'best.json'


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('lrf_steering')


def test_the_read_out_recovers_a_linear_law_and_scores_it(script: ModuleType) -> None:
    rng = np.random.default_rng(0)
    features = rng.random((400, 15))
    law = np.linspace(-0.2, 0.2, 15)
    targets = features @ law + 0.03
    weights, bias = script.fit(features, targets)
    np.testing.assert_allclose(weights, law, atol=0.01)
    assert bias == pytest.approx(0.03, abs=0.01)
    assert script.r_squared(features, targets, weights, bias) > 0.99
    # A read-out of noise explains nothing out of sample; a constant guess scores 0.
    noise = rng.normal(size=400)
    w, b = script.fit(features[:200], noise[:200])
    assert script.r_squared(features[200:], noise[200:], w, b) < 0.1
    assert script.r_squared(features, targets, np.zeros(15), float(targets.mean())) == \
        pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('items, message', [
    (['k_e=-3', 'k_psi=1'], 'no direction of motion'),
    (['arc=0.08'], 'k_e is 0'),
    (['k_e=9'], 'k_e must lie in [-3, 3]'),
    (['gain=1'], 'NAME one of k_e'),
    (['k_e=x'], "'x' is not a number"),
])
def test_feedback_it_cannot_imitate_is_refused(script: ModuleType, items: list[str],
                                               message: str) -> None:
    with pytest.raises(ValueError, match=message.replace('[', r'\[')):
        script.parse_feedback(items)


def test_the_command_line_fits_steers_and_refits(script: ModuleType, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'read'
    assert script.main(['--start-from', str(START), '--feedback', 'k_e=-3', 'arc=0.08',
                        '--orientations', '0', '30', '--thresholds', '0', '--train-worlds',
                        '1', '--test-worlds', '1', '--duration', '0.8', '--workers', '1',
                        '--layouts', 'radial', 'ends', '--out', str(out)]) == 0
    result = json.loads((out / 'result.json').read_text())
    assert [(r['sensing']['layout'], r['sensing']['orientation_deg'])
            for r in result['read_outs']] == [('radial', 0.0), ('radial', 30.0), ('ends', 0.0)]
    assert all(len(r['weights']) == 15 for r in result['read_outs'])
    # The end rays fill the end segments' columns only: the others carry no weight.
    ends = result['read_outs'][2]['weights']
    assert ends[1:-1] == [0.0] * 13
    assert [s['layout'] for s in result['steered']] == ['radial', 'ends']
    for run in result['steered']:
        assert run['sensing'] in [r['sensing'] for r in result['read_outs']]
        # The plain fit, then one refit on the states the read-out reached: more samples.
        assert [r['round'] for r in run['rounds']] == [0, 1]
        assert run['rounds'][1]['samples'] > run['rounds'][0]['samples']
        for checks in [result['oracle_checks']] + [r['checks'] for r in run['rounds']]:
            assert set(checks) == {'mujoco', 'pybullet'}
            assert all(len(c['perturbed']) == 8 for c in checks.values())
    assert '| ends read-out, round 1 |' in (out / 'lrf_steering.md').read_text()
    capsys.readouterr()
    assert script.main(['--start-from', str(START), '--feedback', 'k_e=-3',
                        '--out', str(out)]) == 2
    assert 'exists' in capsys.readouterr().err
    assert script.main(['--start-from', str(START), '--feedback', 'k_e=-3', '--range', '80',
                        '--out', str(tmp_path / 'far')]) == 2
    assert '--range 80' in capsys.readouterr().err and not (tmp_path / 'far').exists()


def test_a_windowed_read_out_sees_in_training_what_it_steers_by(script: ModuleType) -> None:
    oracle = script.oracle
    box, _ = oracle.read_start(START)
    values = dict(oracle.values_of(np.array(box + [0.5] * 4)), k_e=-3.0, arc=0.08)
    trial = oracle.corridor('mujoco', 40)
    sensing = oracle.Sensing(150.0, 69.0, 0.0, 'radial_raw')
    rng = np.random.default_rng(1)
    estimator = oracle.Estimator(sensing, tuple(rng.normal(0, 0.3, 15)), 0.01, window=5)
    outcome = oracle.simulate(oracle.Job(values, trial, estimator=estimator))
    # The estimate it steered by at period k is the read-out of the mean of the last 5
    # periods' proximities (fewer at the start), as training computes the features.
    held = outcome.held[0]
    assert held.any()
    for k in (0, 3, 20, 39):
        mean = held[max(0, k - 4):k + 1].sum(axis=0) / min(k + 1, 5)
        assert outcome.estimates[k] == pytest.approx(
            estimator.bias + mean @ np.array(estimator.weights), abs=1e-12)
    features = script.smoothed(outcome.held, 5)[0]
    np.testing.assert_allclose(estimator.bias + features @ np.array(estimator.weights),
                               outcome.estimates, atol=1e-12)
    # And the window is what the estimator steers by: without it the motion differs.
    current = oracle.Estimator(sensing, estimator.weights, estimator.bias)
    assert oracle.simulate(oracle.Job(values, trial, estimator=current)).fitness != \
        outcome.fitness
