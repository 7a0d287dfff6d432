"""``analyze --ablation``: a run's best with and without its sensors, in its own worlds."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from snakebot_ros.analysis.ablation import loses_a_third, verdict
from snakebot_ros.genome import genome_from_dict, save_genome
from tests.analyze_support import analyze, refused
from tests.conftest import REPO

SIDEWINDER = json.loads((REPO / 'genomes' / 'sidewinder.json').read_text())['horizontal']
# Bending driven by the range finders alone: without them the body stays straight.
SENSING = '(* 3.0 (sin (+ lrf (* 4.0 time))))'


def _run(directory: Path, horizontal: str, seeds: list[int] | None) -> Path:
    """A run folder of 40-period MuJoCo trials; finished (with robust.json) if ``seeds``."""
    directory.mkdir(parents=True)
    with open(directory / 'generations.csv', 'w', newline='') as stream:
        csv.writer(stream).writerows([['generation', 'best'], [0, 1.0]])
    trial = {'period_s': 0.04, 'periods': 40, 'scene': 'corridor',
             'physics': {'engine': 'mujoco'}}
    (directory / 'config.json').write_text(json.dumps({'run': 0, 'seed': 0,
                                                       'config': {'trial': trial}}))
    data = json.loads((REPO / 'genomes' / 'sidewinder.json').read_text())
    data['horizontal'] = horizontal
    save_genome(genome_from_dict(data, source='test'), directory / 'best.json')
    if seeds is not None:
        (directory / 'robust.json').write_text(json.dumps(
            {'seeds': seeds, 'engine': 'mujoco', 'perturbation_set': 'default'}))
    return directory


def test_verdicts_follow_the_analysis_rules() -> None:
    def world(fitness: float, blind: float, contacts: int) -> dict[str, float]:
        return {'fitness': fitness, 'fitness_lrf_held_at_0': blind, 'wall_contacts': contacts}
    assert verdict([world(50, 50, 9)] * 3) == 'blind'
    assert verdict([world(50, 49, 9)] * 3) == 'sensors change it, no gain'
    assert verdict([world(50, 30, 9)] * 3) == 'sensor user'
    assert verdict([world(50, 30, 0), world(50, 30, 1), world(50, 30, 9)]) == \
        'contactless sensor user'
    # A loss in the median world, not in one lucky world, counts.
    assert verdict([world(90, 10, 0), world(50, 50, 0), world(50, 50, 0)]) == \
        'sensors change it, no gain'


def test_a_third_of_the_median_lost_without_the_sensors_is_counted() -> None:
    def worlds(*pairs: tuple[float, float]) -> list[dict[str, float]]:
        return [{'fitness': f, 'fitness_lrf_held_at_0': b} for f, b in pairs]
    assert loses_a_third(worlds((60, 40), (60, 40), (60, 40)))  # exactly a third
    assert not loses_a_third(worlds((60, 41), (60, 41), (60, 41)))
    # The medians are compared, not the worlds one by one: one lucky world does not count.
    assert not loses_a_third(worlds((90, 0), (50, 50), (50, 50)))
    assert loses_a_third(worlds((9.3, 0.0), (9.3, 0.0), (1, 5)))  # small, but a third
    assert not loses_a_third(worlds((0, -5), (0, -5), (0, -5)))  # nothing to lose


def test_an_experiment_gets_a_record_per_finished_run_and_a_table(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'experiment'
    blind = _run(experiment / 'run_00', SIDEWINDER, [7000, 7001])
    sensing = _run(experiment / 'run_01', SENSING, [7000])
    _run(experiment / 'run_02', SIDEWINDER, None)  # under way
    code, out, err = analyze(['--ablation', str(experiment), '--workers', '2'], capsys)
    assert code == 0, err
    assert 'run_02: not finished' in err
    record = json.loads((blind / 'ablation_mujoco.json').read_text())
    assert [w['world'] for w in record['worlds']] == [7000, 7001]
    assert record['verdict'] == 'blind' and record['uses_lrf'] is False
    assert all(w['fitness'] == w['fitness_lrf_held_at_0'] for w in record['worlds'])
    assert record['command'] == f'analyze --ablation {experiment} --workers 2'
    other = json.loads((sensing / 'ablation_mujoco.json').read_text())
    assert other['uses_lrf'] is True and other['worlds'][0]['sensors_fired'] > 0
    assert other['worlds'][0]['fitness'] != other['worlds'][0]['fitness_lrf_held_at_0']
    rows = [line for line in (experiment / 'ablation.md').read_text().splitlines()
            if line.startswith('| `')]
    assert len(rows) == 2 and rows[0].endswith('| blind |')
    assert rows[0].startswith(f'| `{blind}` |')
    assert len(json.loads((experiment / 'ablation.json').read_text())['runs']) == 2
    assert not (experiment / 'run_02' / 'ablation_mujoco.json').exists()
    assert '2 run(s): ' in out
    table = (experiment / 'ablation.md').read_text()
    lose = sum(loses_a_third(json.loads((run / 'ablation_mujoco.json').read_text())['worlds'])
               for run in (blind, sensing))
    assert f'{lose} of 2 lose at least a third of their median fitness' in table


def test_a_run_folder_alone_gets_its_record_and_no_table(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _run(tmp_path / 'experiment' / 'run_00', SIDEWINDER, [3])
    code, out, err = analyze(['--ablation', str(run), '--workers', '1'], capsys)
    assert code == 0, err
    assert json.loads((run / 'ablation_mujoco.json').read_text())['worlds'][0]['world'] == 3
    assert not (run.parent / 'ablation.md').exists() and f'| `{run}` |' in out


def test_bad_folders_exit_2_and_write_nothing(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    refused(['--ablation', str(tmp_path / 'nothing')], capsys, 'nothing', 'no such directory')
    (tmp_path / 'empty').mkdir()
    refused(['--ablation', str(tmp_path / 'empty')], capsys, 'empty', 'not a run folder')
    experiment = tmp_path / 'experiment'
    good = _run(experiment / 'run_00', SIDEWINDER, [1])
    broken = _run(experiment / 'run_01', SIDEWINDER, [1])
    (broken / 'robust.json').write_text('{"seeds": [1]}')
    refused(['--ablation', str(experiment)], capsys, 'run_01/robust.json', 'engine')
    (broken / 'robust.json').write_text('{"seeds": [1], "engine": "mujoco", "perturbation_')
    refused(['--ablation', str(experiment)], capsys, 'run_01/robust.json', 'not valid JSON')
    (broken / 'robust.json').write_text(json.dumps(
        {'seeds': ['1'], 'engine': 'mujoco', 'perturbation_set': 'default'}))
    refused(['--ablation', str(experiment)], capsys, 'run_01/robust.json', 'seeds')
    # A damaged second run stops the whole ablation before the first is written.
    assert not (good / 'ablation_mujoco.json').exists()
    assert not (experiment / 'ablation.md').exists()
    under_way = _run(tmp_path / 'under_way' / 'run_00', SIDEWINDER, None)
    refused(['--ablation', str(under_way.parent)], capsys, 'no finished run')
    refused(['--ablation', str(good), '--out', str(tmp_path / 'out')], capsys, '--out')
    refused(['--ablation', str(good), '--genome', str(good / 'best.json')], capsys, '--genome')
    refused(['--ablation', str(good), '--workers', '0'], capsys, '--workers 0')
    assert not (tmp_path / 'out').exists() and not (good / 'ablation_mujoco.json').exists()
