"""Words that fit the scene: on the open plane no end, corridor or walls in what ``analyze`` and
``evaluate`` print and write, the strategies of a scene without walls, and ``analyze
--transfer`` scoring a genome in the scene it records. Short trials."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from snakebot_ros.analysis import strategies
from snakebot_ros.analysis.report import thresholds_section
from tests.analyze_support import analyze
from tests.conftest import GENOMES, REPO

SIDEWINDER = GENOMES / 'sidewinder.json'
CORRIDOR_WORDS = ('corridor', 'the end', 'reached end', 'wall contact', 'walls')


def _free_of_corridor_words(text: str) -> None:
    lowered = text.lower()
    for words in CORRIDOR_WORDS:
        assert words not in lowered, (words, text)


def test_analyze_on_the_open_plane_speaks_of_the_open_plane(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'open'
    code, printed, err = analyze(['--genome', str(SIDEWINDER), '--scene', 'open',
                                  '--duration', '2', '--no-render', '--out', str(out)], capsys)
    assert code == 0, err
    summary = json.loads((out / 'summary.json').read_text())
    # 2 s of sidewinding are short of 150, which is 7 L of planar displacement here.
    assert summary['strategy'] == strategies.SHORT_OF_GOAL == 'did not reach 150'
    assert summary['walls'] is False
    _free_of_corridor_words(printed)
    report = (out / 'report.md').read_text()
    assert '(a scene without walls)' in report  # the one mention of them: there are none
    _free_of_corridor_words(report.replace('(a scene without walls)', ''))
    assert 'fitness (150 = 7 L of planar displacement in 2 s)' in report


def test_the_corridor_keeps_its_words(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'corridor'
    code, printed, err = analyze(['--genome', str(SIDEWINDER), '--scene', 'corridor',
                                  '--duration', '2', '--no-render', '--out', str(out)], capsys)
    assert code == 0, err
    assert 'reached end no, wall contacts left' in printed
    assert '(did not reach the end)' in printed
    assert 'wall contact events left / right / back' in (out / 'report.md').read_text()


def test_open_plane_labels_follow_the_numbers() -> None:
    numbers = {'ablated_fitness': 150.0, 'left_contacts': 0, 'right_contacts': 0}
    assert strategies.classify(fitness=149.9, walls=False, **numbers) == strategies.SHORT_OF_GOAL
    # Held at 0, 9.9 points lost: not evidence of sensing; 10 are.
    assert strategies.classify(fitness=159.9, walls=False, **numbers) == strategies.OPEN_LOOP
    assert strategies.classify(fitness=160.0, walls=False, **numbers) == \
        strategies.OPEN_SENSING
    assert strategies.classify(fitness=175.0, walls=False, plausible=False, **numbers) == \
        strategies.IMPLAUSIBLE
    # With walls, the paper's labels, as before.
    assert strategies.classify(fitness=149.9, **numbers) == strategies.NOT_REACHED
    assert strategies.classify(fitness=159.9, **numbers) == strategies.CONTACTLESS_OPEN_LOOP
    text = '\n'.join(thresholds_section(walls=False))
    assert 'wall following' not in text and 'left' not in text
    assert strategies.OPEN_SENSING in text and strategies.SHORT_OF_GOAL in text


def _evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=300)


def test_evaluate_prints_wall_contacts_only_where_there_are_walls() -> None:
    done = _evaluate('--genome', str(SIDEWINDER), '--scene', 'open', '--duration', '0.4')
    assert done.returncode == 0, done.stderr
    assert 'wall contacts' not in done.stdout
    done = _evaluate('--genome', str(SIDEWINDER), '--scene', 'corridor', '--duration', '0.4')
    assert done.returncode == 0, done.stderr
    assert 'wall contacts left 0, right 0, back 0' in done.stdout
    # The JSON keeps its fields (SPEC 7), walls or not.
    done = _evaluate('--genome', str(SIDEWINDER), '--scene', 'open', '--duration', '0.4',
                     '--json')
    assert json.loads(done.stdout)['wall_contacts'] == 0


def _transfer(tmp_path: Path, genome: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--transfer', str(genome),
         '--duration', '4', '--worlds', '1', '--workers', '2', '--out', str(tmp_path / 't'),
         *extra], capture_output=True, text=True, cwd=REPO, timeout=600)


def test_transfer_scores_the_genome_in_the_scene_it_records(tmp_path: Path) -> None:
    # The shipped sidewinder is an open-plane gait, and its provenance says so.
    assert json.loads(SIDEWINDER.read_text())['provenance']['scene'] == 'open'
    done = _transfer(tmp_path, SIDEWINDER)
    assert done.returncode == 0, done.stderr
    assert [line for line in done.stderr.splitlines() if line.startswith('analyze: scene')] == [
        'analyze: scene open, as the genome records (--scene to change)']
    summary = json.loads((tmp_path / 't' / 'transfer.json').read_text())
    assert summary['scene'] == 'open'
    assert summary['goal'] == '7 L of planar displacement in 4 s'
    verdicts = ' '.join(row['verdict'] for row in summary['rows'])
    assert 'nothing to transfer' not in verdicts and 'the end' not in verdicts
    nominal = [row for row in summary['rows'] if row['row'] == 'nominal']
    assert all(row['verdict'].startswith('does not reach 150 (') for row in nominal)
    _free_of_corridor_words(done.stdout)
    _free_of_corridor_words((tmp_path / 't' / 'transfer.md').read_text())
    assert 'fitness by the displacement reading; 150 = 7 L of planar displacement in 4 s' in \
        done.stdout


def test_a_genome_that_records_no_scene_is_scored_in_the_corridor(
        tmp_path: Path) -> None:
    data = json.loads(SIDEWINDER.read_text())
    del data['provenance']['scene']
    genome = tmp_path / 'g.json'
    genome.write_text(json.dumps(data))
    done = _transfer(tmp_path, genome, '--duration', '1')
    assert done.returncode == 0, done.stderr
    # The default scene, as for every reader of a genome (cli.common.genome_trial).
    assert 'scene open' not in done.stderr
    assert json.loads((tmp_path / 't' / 'transfer.json').read_text())['scene'] == 'corridor'


def test_an_open_plane_experiment_is_told_in_the_open_plane_s_words(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'exp'
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evolver', '--scene', 'open',
                           '--population', '5', '--generations', '2', '--trial-periods', '10',
                           '--runs', '1', '--workers', '1', '--out', str(experiment)],
                          capture_output=True, text=True, cwd=REPO, timeout=300,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    out = tmp_path / 'analysis'
    code, printed, err = analyze([str(experiment), '--out', str(out), '--no-render'], capsys)
    assert code == 0, err
    assert printed.startswith('0 of 1 runs reached 150 (7 L of planar displacement); '
                              'strategies: did not reach 150 1')
    summary = json.loads((out / 'summary.json').read_text())
    assert (summary['goal'], summary['walls']) == ('150 (7 L of planar displacement)', False)
    report = (out / 'report.md').read_text()
    assert '**0 of 1 runs** reached 150 (7 L of planar displacement)' in report
    assert '(a scene without walls)' in report and 'wall following' not in report
