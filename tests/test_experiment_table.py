"""scripts/experiment_table.py: the results table of an experiment from its run folders."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / 'scripts' / 'experiment_table.py'


@pytest.fixture(scope='module')
def script() -> ModuleType:
    spec = importlib.util.spec_from_file_location('experiment_table', SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules['experiment_table'] = module
    spec.loader.exec_module(module)
    return module


def _run(directory: Path, seed: int, generation: int, stop: str, fitness: float,
         other: float | None = None, median: float | None = None) -> None:
    directory.mkdir(parents=True)
    (directory / 'checkpoint.json').write_text(json.dumps({
        'seed': seed, 'generation': generation, 'stop': stop, 'best': {'fitness': fitness}}))
    if other is not None:
        (directory / 'other_engine.json').write_text(json.dumps({'fitness': other}))
    if median is not None:
        (directory / 'robust.json').write_text(json.dumps({'median': median, 'p10': 1.0}))


def test_rows_and_counts(script: ModuleType, tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:
    _run(tmp_path / 'run_00', 0, 26, 'stagnation', 151.0, other=160.0, median=155.0)
    _run(tmp_path / 'run_01', 1, 39, 'generations', 152.0, other=12.0, median=155.0)
    _run(tmp_path / 'run_02', 2, 3, '', 40.0)  # under way
    assert script.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert '| 00 | 0 | 27 (stagnation) | 151.00 | 160.00 | 155.00 / 1.00 |' in out
    assert '| 02 | 2 | 4 so far | 40.00 | - | - |' in out
    assert '2 run(s) finished; 2 reached 150 (single trial); 1 robust success(es)' in out
    assert script.main([str(tmp_path / 'missing')]) == 2


def test_an_other_engine_seen_in_evolution_is_marked(script: ModuleType, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    _run(tmp_path / 'run_00', 0, 9, 'generations', 100.0, other=90.0, median=99.0)
    other = tmp_path / 'run_00' / 'other_engine.json'
    other.write_text(json.dumps({'fitness': 90.0, 'scored_in_evolution': True}))
    assert script.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert '| 100.00 | 90.00 * |' in out and 'its nominal world is unseen' in out
