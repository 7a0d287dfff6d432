"""The run-folder format's reader (evolution.stats.read_generations): what the evolver writes
reads back as written, and every kind of damage is refused naming the file and the line."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.evolution.stats import (GENERATIONS_FILE, GenerationStats, RunFileError,
                                          read_generations, write_generations)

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
