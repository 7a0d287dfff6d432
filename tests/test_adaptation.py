"""Adaptation: an evolved population continues in a new scene or with a damaged body."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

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


def test_an_adapted_population_gets_the_rate_limit_asked_for(source: Path) -> None:
    from snakebot_ros.evolution.config import resolve
    from snakebot_ros.evolution.run import adapted_population
    # The source ran without a limit; --max-rate on the adaptation stamps it on generation 0.
    rated = adapted_population(resolve('quick', population=8, start_from=str(source),
                                       max_rate=60.0))
    assert {genome.max_rate_deg_s for genome in rated} == {60.0}
    kept = adapted_population(resolve('quick', population=8, start_from=str(source)))
    assert {genome.max_rate_deg_s for genome in kept} == {None}
