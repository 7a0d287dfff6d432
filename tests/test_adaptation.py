"""Adaptation: an evolved population continues in a new scene or with a damaged body."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO

SMALL = ['--population', '8', '--generations', '3', '--runs', '1', '--trial-periods', '30',
         '--workers', '2']


def _evolver(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evolver', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=600)


@pytest.fixture(scope='module')
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('source') / 'experiment'
    result = _evolver(*SMALL, '--out', str(out))
    assert result.returncode == 0, result.stderr
    return out / 'run_00'


def test_a_damaged_body_adapts_from_the_evolved_population(source: Path,
                                                           tmp_path: Path) -> None:
    out = tmp_path / 'adapted'
    result = _evolver(*SMALL, '--resume-from', str(source), '--limp', '3,17', '--stuck', '20',
                      '--out', str(out))
    assert result.returncode == 0, result.stderr
    run = out / 'run_00'
    config = json.loads((run / 'config.json').read_text())['config']
    assert config['start_from'] == str(source)
    assert config['trial']['world']['limp_actuators'] == [3, 17]
    assert config['trial']['world']['stuck_actuators'] == [20]
    # Generation 0 is the source's last population, scored again in the damaged body.
    source_population = {json.dumps(g['horizontal']) for g in
                         json.loads((source / 'checkpoint.json').read_text())['population']}
    first = json.loads((run / 'best_gen_000.json').read_text())
    assert json.dumps(first['horizontal']) in source_population
    adaptation = json.loads((run / 'adaptation.json').read_text())
    assert adaptation['source_best'] == json.loads((source / 'best.json').read_text())['fitness']
    assert adaptation['final_best'] >= adaptation['generation_0_best']
    assert (run / 'adaptation.png').is_file()


def test_bad_adaptation_options_are_refused(source: Path, tmp_path: Path) -> None:
    result = _evolver(*SMALL, '--resume-from', str(tmp_path), '--out', str(tmp_path / 'x'))
    assert result.returncode == 2 and 'no usable checkpoint' in result.stderr
    result = _evolver(*SMALL, '--limp', '40', '--out', str(tmp_path / 'y'))
    assert result.returncode == 2 and '--limp' in result.stderr
    result = _evolver(*SMALL, '--scene', str(tmp_path / 'none.json'), '--out',
                      str(tmp_path / 'z'))
    assert result.returncode == 2 and 'none.json' in result.stderr
    assert not (tmp_path / 'x').exists() and not (tmp_path / 'z').exists()


def _diagnose(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(REPO / 'scripts' / 'diagnose_run.py'), *args],
                          capture_output=True, text=True, cwd=REPO, timeout=300)


def test_a_run_can_be_diagnosed(source: Path, tmp_path: Path) -> None:
    result = _diagnose(str(source), '--out', str(tmp_path))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / 'diagnostics.json').read_text())
    assert report['best_fitness'] == report['recorded_fitness']
    assert len(report['new_offspring_share']) == 3 and report['new_offspring_share'][0] == 1.0
    assert 0.0 <= report['command_speed_over_limit_share'] <= 1.0
    assert report['final_population']['population'] == 8
    assert (tmp_path / 'diagnostics.png').is_file()
    assert report['improvements'][0]['operators'] == 'initial population'
    # The quick preset has no command rate limit, so nothing can bind.
    assert report['max_rate_deg_s'] is None and report['rate_limit_binding_share'] is None
    assert report['sensors'] == 15 and 0 <= report['sensors_fired'] <= 15
    assert report['speed_cm_s'] >= 0.0 and isinstance(report['travelling_wave']['vertical'], bool)
    bad = _diagnose(str(tmp_path / 'nothing'))
    assert bad.returncode == 2 and 'not a finished run directory' in bad.stderr


def test_the_rate_limit_binding_is_measured(source: Path, tmp_path: Path) -> None:
    # The same run with its best genome rate-limited: at 1 deg/s nearly every command moves
    # at the limit; at 1000 deg/s none does.
    from tests.conftest import load_script
    diagnose_run = load_script('diagnose_run')
    shares = {}
    for rate in (1.0, 1000.0):
        run = tmp_path / f'rate_{rate:g}'
        shutil.copytree(source, run)
        best = json.loads((run / 'best.json').read_text())
        best['controller'] = {'max_rate_deg_s': rate}
        (run / 'best.json').write_text(json.dumps(best))
        report, asked, _ = diagnose_run.diagnose(run)
        assert report['max_rate_deg_s'] == rate
        shares[rate] = report['rate_limit_binding_share']
        assert asked.max() <= np.radians(rate) * (1 + 1e-9)
    assert shares[1.0] > 0.9 and shares[1000.0] == 0.0


def test_several_runs_make_one_table(source: Path, tmp_path: Path) -> None:
    other = tmp_path / 'run_01'
    shutil.copytree(source, other)
    table = tmp_path / 'table'
    result = _diagnose(str(source), str(other), '--table', str(table))
    assert result.returncode == 0, result.stderr
    lines = (table / 'diagnostics.md').read_text().splitlines()
    rows = [line for line in lines if line.startswith('| `')]
    assert len(rows) == 2 and rows[0].split('|')[2:] == rows[1].split('|')[2:]
    record = json.loads((table / 'diagnostics.json').read_text())
    assert len(record['runs']) == 2 and 'diagnose_run.py' in record['command']
    assert (other / 'diagnostics.json').is_file()
    refused = _diagnose(str(source), str(other), '--out', str(tmp_path / 'one'))
    assert refused.returncode == 2 and '--out takes one run' in refused.stderr
    assert not (tmp_path / 'one').exists()


def test_an_adapted_population_gets_the_rate_limit_asked_for(source: Path) -> None:
    from snakebot_ros.evolution.config import resolve
    from snakebot_ros.evolution.run import adapted_population
    # The source ran without a limit; --max-rate on the adaptation stamps it on generation 0.
    rated = adapted_population(resolve('quick', population=8, start_from=str(source),
                                       max_rate=60.0))
    assert {genome.max_rate_deg_s for genome in rated} == {60.0}
    kept = adapted_population(resolve('quick', population=8, start_from=str(source)))
    assert {genome.max_rate_deg_s for genome in kept} == {None}
