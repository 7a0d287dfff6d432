"""``analyze --diagnose``: why a run does or does not clear the corridor, from a real run."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.analysis.diagnostics import diagnose
from tests.conftest import assert_drawn
from tests.analyze_support import analyze, evolve_tiny, refused


@pytest.fixture(scope='module')
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two finished runs of a tiny evolution (30-period trials), as the evolver writes them."""
    return evolve_tiny(tmp_path_factory.mktemp('evolved') / 'experiment')


def test_a_run_can_be_diagnosed(experiment: Path, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'out'
    code, printed, err = analyze(['--diagnose', str(experiment / 'run_00'), '--out', str(out)],
                                 capsys)
    assert code == 0, err
    report = json.loads((out / 'diagnostics.json').read_text())
    assert json.loads(printed.splitlines()[0])['best_fitness'] == report['best_fitness']
    assert report['best_fitness'] == report['recorded_fitness']
    assert len(report['new_offspring_share']) == 3 and report['new_offspring_share'][0] == 1.0
    assert 0.0 <= report['command_speed_over_limit_share'] <= 1.0
    assert report['final_population']['population'] == 8
    assert_drawn(out / 'diagnostics.png')
    assert report['improvements'][0]['operators'] == 'initial population'
    assert len(report['best_tree_sizes']) == 3
    # The quick preset has no command rate limit, so nothing can bind.
    assert report['max_rate_deg_s'] is None and report['rate_limit_binding_share'] is None
    assert report['sensors'] == 15 and 0 <= report['sensors_fired'] <= 15
    assert report['speed_cm_s'] >= 0.0 and isinstance(report['travelling_wave']['vertical'], bool)
    robust = json.loads((experiment / 'run_00' / 'robust.json').read_text())
    assert report['perturbed_median'] == robust['median']
    assert not (experiment / 'run_00' / 'diagnostics.json').exists()


def test_the_rate_limit_binding_is_measured(experiment: Path, tmp_path: Path) -> None:
    # The same run with its best genome rate-limited: at 1 deg/s nearly every command moves
    # at the limit; at 1000 deg/s none does.
    shares = {}
    for rate in (1.0, 1000.0):
        run = tmp_path / f'rate_{rate:g}'
        shutil.copytree(experiment / 'run_00', run)
        best = json.loads((run / 'best.json').read_text())
        best['controller'] = {'max_rate_deg_s': rate}
        (run / 'best.json').write_text(json.dumps(best))
        found = diagnose(run)
        assert found.report['max_rate_deg_s'] == rate
        shares[rate] = found.report['rate_limit_binding_share']
        assert found.asked_rad_s.max() <= np.radians(rate) * (1 + 1e-9)
    assert shares[1.0] > 0.9 and shares[1000.0] == 0.0


def test_an_experiment_gets_one_table_of_its_finished_runs(
        experiment: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / 'experiment'
    shutil.copytree(experiment, copy)
    (copy / 'run_01' / 'robust.json').unlink()  # under way
    shutil.copytree(copy / 'run_00', copy / 'run_02')
    code, _, err = analyze(['--diagnose', str(copy)], capsys)
    assert code == 0, err
    assert 'run_01: not finished' in err
    lines = (copy / 'diagnostics.md').read_text().splitlines()
    rows = [line for line in lines if line.startswith('| `')]
    assert [row.split(' | ')[0] for row in rows] == [f'| `{copy / "run_00"}`',
                                                     f'| `{copy / "run_02"}`']
    assert rows[0].split('|')[2:] == rows[1].split('|')[2:]
    record = json.loads((copy / 'diagnostics.json').read_text())
    assert record['command'] == f'analyze --diagnose {copy}' and len(record['runs']) == 2
    assert (copy / 'run_02' / 'diagnostics.png').is_file()
    assert not (copy / 'run_01' / 'diagnostics.json').exists()


def test_bad_runs_exit_2_and_write_nothing(experiment: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    refused(['--diagnose', str(tmp_path / 'nothing')], capsys, 'nothing', 'no such directory')
    (tmp_path / 'empty').mkdir()
    refused(['--diagnose', str(tmp_path / 'empty')], capsys, 'empty', 'not a run folder')
    copy = tmp_path / 'experiment'
    shutil.copytree(experiment, copy)
    refused(['--diagnose', str(copy), '--out', str(tmp_path / 'one')], capsys,
            '--out takes one run folder')
    refused(['--diagnose', str(copy / 'run_00'), str(copy / 'run_01'), '--out',
             str(tmp_path / 'one')], capsys, '--out takes one run folder')
    assert not (tmp_path / 'one').exists()
    # A damaged second run stops it all before the first run's files are written.
    (copy / 'run_01' / 'checkpoint.json').write_text('{"population": [')
    refused(['--diagnose', str(copy)], capsys, 'run_01/checkpoint.json', 'not valid JSON')
    config = json.loads((copy / 'run_01' / 'config.json').read_text())
    config['config']['population'] = 'eight'
    (copy / 'run_01' / 'config.json').write_text(json.dumps(config))
    refused(['--diagnose', str(copy)], capsys, 'run_01/config.json', 'population')
    (copy / 'run_01' / 'generations.csv').write_text('generation,best\n0,1.0\n1,1.5\n2,2.0\n')
    (copy / 'run_01' / 'config.json').write_text(
        (experiment / 'run_01' / 'config.json').read_text())
    refused(['--diagnose', str(copy)], capsys, 'run_01/generations.csv', 'evaluations')
    assert not list(copy.glob('**/diagnostics.*'))
