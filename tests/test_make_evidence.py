"""The Makefile's evidence targets, run for real on a tiny evolution: ``make report`` and
``make example`` (``make evidence`` is a 10-minute evolution, not run here)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.analyze_support import evolve_tiny
from tests.conftest import REPO

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which('make') is None, reason='needs make')]
VENV = Path(sys.executable).parent.parent


def _make(*args: str) -> subprocess.CompletedProcess[str]:
    # The virtual environment running the tests, taken as installed (-o: never remade here);
    # a make of its own, not a sub-make of `make test` (which would print its directories).
    env = {key: value for key, value in os.environ.items()
           if key not in ('MAKELEVEL', 'MAKEFLAGS', 'MFLAGS', 'MAKEOVERRIDES')}
    return subprocess.run(['make', '-o', str(VENV / '.installed-stamp'), f'VENV={VENV}', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=600, env=env)


@pytest.fixture(scope='module')
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return evolve_tiny(tmp_path_factory.mktemp('evolved') / 'experiment')


def test_report_makes_every_derived_file_of_an_experiment(experiment: Path,
                                                          tmp_path: Path) -> None:
    copy = tmp_path / 'experiment'
    shutil.copytree(experiment, copy)
    (copy / 'README.md').write_text('# tiny\n<!-- table -->\n<!-- /table -->\n')
    done = _make('report', f'EXPERIMENT={copy}',
                 f'BASELINES={REPO / "results" / "baselines" / "corridor_7844"}')
    assert done.returncode == 0, done.stderr
    table = (copy / 'table.md').read_text()
    assert '2 run(s) finished' in table and 'results/baselines/corridor_7844' in table
    assert table.rstrip('\n') in (copy / 'README.md').read_text()
    for name in ('diagnostics.md', 'ablation.md'):
        rows = [line for line in (copy / name).read_text().splitlines()
                if line.startswith('| `')]
        assert len(rows) == 2, name
    assert json.loads((copy / 'run_01' / 'ablation_mujoco.json').read_text())['worlds']
    assert (copy / 'analysis' / 'report.md').is_file()
    assert done.stdout.splitlines()[-1].startswith('report: ')


def test_report_without_an_experiment_stops_with_status_2(tmp_path: Path) -> None:
    done = _make('report')
    assert done.returncode == 2 and 'give EXPERIMENT=DIR' in done.stderr
    done = _make('report', f'EXPERIMENT={tmp_path / "nosuch"}')
    assert done.returncode == 2 and 'give EXPERIMENT=DIR' in done.stderr


def test_example_analyses_the_experiment_and_its_best_from_a_bag(experiment: Path,
                                                                 tmp_path: Path) -> None:
    out = tmp_path / 'example'
    done = _make('example', f'EXAMPLE_FROM={experiment}', f'EXAMPLE_OUT={out}')
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / 'summary.json').read_text())
    best = next(row for row in summary['per_run'] if row['run'] == summary['best']['run'])
    assert f'best genome: {best["genome"]}' in done.stdout
    trial = json.loads((out / 'bag' / 'summary.json').read_text())
    # The bag's trial is the best genome's full-length trial, as evaluate runs it.
    assert trial['complete'] is True and trial['periods'] == 500
    assert (out / 'best' / 'report.md').is_file()
    assert not (out / 'bag' / 'trial.gif').exists()  # --no-render
