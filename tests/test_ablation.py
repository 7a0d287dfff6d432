"""scripts/ablation.py: a run's best with and without its sensors, in its own worlds."""
from __future__ import annotations

import csv
import json
from pathlib import Path
from types import ModuleType

import pytest

from snakebot_ros.genome import genome_from_dict, save_genome
from tests.conftest import REPO, load_script

SIDEWINDER = json.loads((REPO / 'genomes' / 'sidewinder.json').read_text())['horizontal']


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('ablation')


def _run(directory: Path, horizontal: str, seeds: list[int]) -> Path:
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
    (directory / 'robust.json').write_text(json.dumps(
        {'seeds': seeds, 'engine': 'mujoco', 'perturbation_set': 'default'}))
    return directory


def test_verdicts_follow_the_analysis_rules(script: ModuleType) -> None:
    def world(fitness: float, blind: float, contacts: int) -> dict[str, float]:
        return {'fitness': fitness, 'fitness_lrf_held_at_0': blind, 'wall_contacts': contacts}
    assert script.verdict([world(50, 50, 9)] * 3) == 'blind'
    assert script.verdict([world(50, 49, 9)] * 3) == 'sensors change it, no gain'
    assert script.verdict([world(50, 30, 9)] * 3) == 'sensor user'
    assert script.verdict([world(50, 30, 0), world(50, 30, 1), world(50, 30, 9)]) == \
        'contactless sensor user'
    # A loss in the median world, not in one lucky world, counts.
    assert script.verdict([world(90, 10, 0), world(50, 50, 0), world(50, 50, 0)]) == \
        'sensors change it, no gain'


def test_a_blind_and_a_sensing_best_in_their_worlds(script: ModuleType, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    blind = _run(tmp_path / 'run_00', SIDEWINDER, [7000, 7001])
    # Bending driven by the range finders alone: without them the body stays straight.
    sensing = _run(tmp_path / 'run_01', '(* 3.0 (sin (+ lrf (* 4.0 time))))', [7000])
    under_way = tmp_path / 'run_02'
    under_way.mkdir()
    (under_way / 'generations.csv').write_text('generation,best\n')
    table = tmp_path / 'table'
    assert script.main([str(blind), str(sensing), str(under_way), '--table', str(table)]) == 0
    captured = capsys.readouterr()
    assert 'run_02: not finished' in captured.err
    record = json.loads((blind / 'ablation_mujoco.json').read_text())
    assert [w['world'] for w in record['worlds']] == [7000, 7001]
    assert record['verdict'] == 'blind' and record['uses_lrf'] is False
    assert all(w['fitness'] == w['fitness_lrf_held_at_0'] for w in record['worlds'])
    other = json.loads((sensing / 'ablation_mujoco.json').read_text())
    assert other['uses_lrf'] is True and other['worlds'][0]['sensors_fired'] > 0
    assert other['worlds'][0]['fitness'] != other['worlds'][0]['fitness_lrf_held_at_0']
    rows = [line for line in (table / 'ablation.md').read_text().splitlines()
            if line.startswith('| `')]
    assert len(rows) == 2 and rows[0].endswith('| blind |')
    assert len(json.loads((table / 'ablation.json').read_text())['runs']) == 2


def test_bad_folders_exit_2(script: ModuleType, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    assert script.main([str(tmp_path / 'nothing')]) == 2
    assert 'not a run folder' in capsys.readouterr().err
    broken = _run(tmp_path / 'run_00', SIDEWINDER, [1])
    (broken / 'robust.json').write_text('{"seeds": [1]}')
    assert script.main([str(broken)]) == 2
    assert 'without seeds, engine and perturbation_set' in capsys.readouterr().err
    assert not (broken / 'ablation_mujoco.json').exists()
