"""The run-folder format's reader (evolution.stats.read_generations): what the evolver writes
reads back as written, and every kind of damage is refused naming the file and the line; the
plot of an experiment reads its tables through it."""
from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.evolution import plot
from snakebot_ros.evolution.stats import (GENERATIONS_FILE, GenerationStats, RunFileError,
                                          read_generations, write_generations)
from snakebot_ros.sim.fitness import REACHED_FITNESS

ROWS = [GenerationStats(0, 12.5, 4.0, 3.5, 21, 20, 1.25),
        GenerationStats(1, 30.25, 9.0, 8.0, 25, 14, 0.75, blew_up=1),
        GenerationStats(2, 151.5, 40.0, 33.0, 31, 14, 0.5, failed=2)]


def _table(path: Path, rows: list[GenerationStats] = ROWS) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_generations(path, rows)
    return path


def test_what_the_evolver_writes_reads_back(tmp_path: Path) -> None:
    columns = read_generations(_table(tmp_path / GENERATIONS_FILE))
    assert columns['generation'].tolist() == [0, 1, 2]
    assert columns['best'].tolist() == [12.5, 30.25, 151.5]
    assert columns['mean'].tolist() == [4.0, 9.0, 40.0]
    assert columns['median'].tolist() == [3.5, 8.0, 33.0]
    assert columns['evaluations'].tolist() == [20, 14, 14]


def test_a_table_of_other_columns_reads_its_generations_and_best(tmp_path: Path) -> None:
    # A CMA-ES baseline's table: other columns besides, none of evaluations.
    path = tmp_path / GENERATIONS_FILE
    path.write_text('generation,restart,best,mean,sigma,stop\n0,0,1.5,1.0,0.25,\n'
                    '1,0,2.5,1.5,0.2,tolx\n')
    columns = read_generations(path)
    assert columns['best'].tolist() == [1.5, 2.5]
    assert np.isnan(columns['evaluations']).all() and np.isnan(columns['median']).all()


def _damaged(text: str) -> str:
    lines = text.splitlines(keepends=True)
    return ''.join(lines[:2] + lines[3:])  # generation 1 lost


@pytest.mark.parametrize(('damage', 'words'), [
    # The last row lost its end: '151.500000' became '151.', which would read as 151.0.
    (lambda text: text[:text.rindex('151.5') + 4], ('cut off in line 4', 'lost its end')),
    (lambda text: text[:10], ('cut off in line 1',)),
    (lambda text: '', ('empty',)),
    (lambda text: text.splitlines(keepends=True)[0], ('no generations',)),
    (lambda text: text.replace('best,', 'top,', 1), ("column 'best' missing",)),
    (lambda text: text.replace(',25,14,', ',25,', 1), ('line 3', '8 fields, the header has 9')),
    (lambda text: text.replace('30.250000', '30.25e', 1), ('line 3', 'column best',
                                                           'not a number')),
    (lambda text: text.replace('30.250000', 'nan', 1), ('line 3', 'column best', 'not finite')),
    (lambda text: text.replace(',25,14,', ',25.5,14,', 1), ('line 3', 'column best_size',
                                                            'not an integer')),
    (lambda text: text.replace(',25,14,', ',-25,14,', 1), ('line 3', 'negative')),
    (_damaged, ('line 3', 'column generation: 2, expected 1')),
    (lambda text: text + '\n', ('line 5', '0 fields')),
    (lambda text: text.replace('generation,best,mean', 'generation,best,best', 1),
     ('line 1', 'named twice')),
])
def test_damage_is_refused_naming_the_file_and_the_line(
        tmp_path: Path, damage: Callable[[str], str], words: tuple[str, ...]) -> None:
    path = _table(tmp_path / GENERATIONS_FILE)
    path.write_text(damage(path.read_text()))
    with pytest.raises(RunFileError) as refused:
        read_generations(path)
    message = str(refused.value)
    assert message.startswith(str(path)) and '\n' not in message
    for word in words:
        assert word in message, message


@pytest.mark.parametrize(('record', 'refused'), [
    ({'stop': 'stagnation', 'generations': 4}, 'the table lost its end'),
    ({'stop': 'generations', 'generations': 2}, 'one of them was changed'),
    ({'stop': 'stagnation', 'generations': 3}, ''),
    ({'stop': '', 'generations': 4}, ''),  # under way: run.json is written after the table
    ({'generations': 'four'}, ''),  # a damaged record is its own readers' to report
])
def test_a_table_cut_at_a_line_end_is_caught_by_the_run_s_record(
        tmp_path: Path, record: dict[str, object], refused: str) -> None:
    path = _table(tmp_path / GENERATIONS_FILE)  # three generations, every line whole
    (tmp_path / 'run.json').write_text(json.dumps(record))
    if not refused:
        assert read_generations(path)['generation'].tolist() == [0, 1, 2]
        return
    with pytest.raises(RunFileError) as error:
        read_generations(path)
    message = str(error.value)
    assert message.startswith(str(path)) and 'run.json' in message and refused in message
    assert f'ended after {record["generations"]}' in message


def _experiment(directory: Path, success_fitness: float | None = 120.0) -> Path:
    for run in range(2):
        _table(directory / f'run_{run:02d}' / GENERATIONS_FILE)
    config = {} if success_fitness is None else {'success_fitness': success_fitness}
    (directory / 'experiment.json').write_text(json.dumps({'config': config}))
    return directory


def test_the_plot_refuses_a_cut_off_table_and_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = _experiment(tmp_path / 'exp')
    png = tmp_path / 'out' / 'best.png'
    assert plot.main([str(experiment), str(png)]) == 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    png.unlink()
    table = experiment / 'run_01' / GENERATIONS_FILE
    text = table.read_text()
    table.write_text(text[:text.rindex('151.5') + 4])  # its last best reads '151.'
    assert plot.main([str(experiment), str(png)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'plot: {table}: cut off in line 4'), lines
    assert not png.exists()
    with pytest.raises(RunFileError, match='cut off'):
        plot.read_best(table)


def test_the_plot_draws_the_experiments_own_success_fitness(tmp_path: Path) -> None:
    assert plot.success_fitness(_experiment(tmp_path / 'own')) == 120.0
    # Without one recorded: the fitness of a bot that reached the scene's goal (150).
    assert plot.success_fitness(_experiment(tmp_path / 'none', None)) == REACHED_FITNESS
    assert plot.success_fitness(tmp_path / 'none' / 'run_00') == REACHED_FITNESS
    # A finished experiment of an earlier version: its summary.json's configuration.
    older = _experiment(tmp_path / 'older', None)
    (older / 'experiment.json').unlink()
    (older / 'summary.json').write_text(json.dumps({'config': {'success_fitness': 90}}))
    assert plot.success_fitness(older) == 90.0
    bad = _experiment(tmp_path / 'bad', math.inf)
    with pytest.raises(RunFileError, match='success_fitness'):
        plot.success_fitness(bad)
    (bad / 'experiment.json').write_text('{"config": ')
    with pytest.raises(RunFileError, match='experiment.json: unreadable'):
        plot.success_fitness(bad)
