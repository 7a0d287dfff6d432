"""A run's status (``run.json``): written every generation beside the checkpoint, read back by
the analysis and the tables, and the same when taken from an older folder's checkpoint."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from snakebot_ros.analysis.runs import run_finished
from snakebot_ros.evolution.config import EVOLUTION_TRIAL, ConfigError, EvolutionConfig
from snakebot_ros.evolution.executors import ProcessExecutor
from snakebot_ros.evolution.run import (CHECKPOINT_FILE, RUN_FILE, read_run_record,
                                        run_evolution)

CONFIG = EvolutionConfig(population=8, generations=3, runs=1, seed=4,
                         trial=dataclasses.replace(EVOLUTION_TRIAL, periods=20))


def test_the_status_follows_the_run_and_matches_its_checkpoint(tmp_path: Path) -> None:
    with ProcessExecutor(1) as executor:
        state = run_evolution(CONFIG, 0, tmp_path, executor, stop_after=2)
        record = read_run_record(tmp_path)
        assert record is not None
        assert (record['seed'], record['generations'], record['stop']) == (4, 2, '')
        assert record['best_fitness'] == state.best.fitness
        assert record['evaluations'] == sum(row.evaluations for row in state.rows)
        assert not run_finished(tmp_path)
        state = run_evolution(CONFIG, 0, tmp_path, executor)
    record = read_run_record(tmp_path)
    assert record is not None and record['generations'] == 3
    assert record['stop'] == 'generations' and run_finished(tmp_path)
    # An older folder with only its checkpoint gives the same status.
    (tmp_path / RUN_FILE).unlink()
    assert read_run_record(tmp_path) == record
    # Neither file: no status; a damaged one: one message naming the file and the field.
    (tmp_path / CHECKPOINT_FILE).unlink()
    assert read_run_record(tmp_path) is None
    (tmp_path / RUN_FILE).write_text(json.dumps({**record, 'generations': 'three'}))
    with pytest.raises(ConfigError, match=r'run\.json: generations must be int'):
        read_run_record(tmp_path)
    (tmp_path / RUN_FILE).write_text('{"format": "snakebot-run/1"')
    with pytest.raises(ConfigError, match=r'run\.json: unreadable'):
        read_run_record(tmp_path)
