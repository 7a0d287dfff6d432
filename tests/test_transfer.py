"""The transfer report: every engine, nominal, perturbed and blind rows, verdicts, figure."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from snakebot_ros.config import ENGINES
from tests.conftest import GENOMES, REPO


def _analyze(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.analyze', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=600)


def test_a_transfer_report_scores_every_engine_and_judges_each_row(tmp_path: Path) -> None:
    out = tmp_path / 'transfer'
    result = _analyze('--transfer', str(GENOMES / 'sidewinder.json'), '--scene', 'open',
                      '--duration', '4', '--worlds', '3', '--workers', '2', '--out', str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / 'transfer.json').read_text())
    assert [(r['engine'], r['row'].split(' ')[0]) for r in summary['rows']] == [
        (e, row) for e in ENGINES for row in ('nominal', 'perturbed', 'lrf')]
    for engine in ENGINES:
        scores = summary['engines'][engine]
        assert len(scores['perturbed']['fitness']) == 3
        # An open-loop gait does not notice its sensors held at 0.
        assert scores['ablated'] == scores['nominal']
        assert scores['nominal'] > 20  # 4 s of sidewinding on the open plane
    assert all(row['verdict'] for row in summary['rows'])
    assert summary['robust_success'] is False  # 3 worlds are too few to judge, and 4 s of 150
    assert (out / 'transfer.png').stat().st_size > 10_000
    assert 'Robust success' in (out / 'transfer.md').read_text()
    assert 'robust success: no' in result.stdout


def test_transfer_options_are_checked(tmp_path: Path) -> None:
    result = _analyze('--transfer', str(GENOMES / 'sidewinder.json'), '--worlds', '0')
    assert result.returncode == 2 and '--worlds' in result.stderr
    result = _analyze('--transfer', str(tmp_path / 'missing.json'))
    assert result.returncode == 2 and 'missing.json' in result.stderr


def test_the_transfer_report_can_add_a_real_time_ros_row(tmp_path: Path) -> None:
    out = tmp_path / 'ros'
    result = _analyze('--transfer', str(GENOMES / 'sidewinder.json'), '--scene', 'open',
                      '--duration', '3', '--worlds', '1', '--workers', '2', '--ros',
                      '--out', str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / 'transfer.json').read_text())
    for engine in ENGINES:
        live = summary['engines'][engine]['ros_realtime']
        # An open-loop gait through the live loop: within 20 % of the offline trial.
        assert live['world'] == 0 and abs(live['fitness'] / live['offline_fitness'] - 1) < 0.2
    live_rows = [row for row in summary['rows'] if row['row'].startswith('ROS real time')]
    assert len(live_rows) == len(ENGINES)


def test_a_blind_trial_that_scores_the_same_changes_by_plus_zero() -> None:
    from snakebot_ros.analysis.transfer import _verdict_ablated

    # A genome that ignores its sensors: 38.42 both ways read "-0.0 points".
    assert _verdict_ablated(38.42, 38.42).endswith('changes by +0.0 points')
    assert _verdict_ablated(38.42, 38.40).endswith('changes by +0.0 points')
    assert _verdict_ablated(38.42, 36.42).endswith('changes by -2.0 points')
