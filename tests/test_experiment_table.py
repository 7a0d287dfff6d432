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


def _baseline(directory: Path, runs: list[tuple[float, float]]) -> Path:
    directory.mkdir(parents=True)
    (directory / 'summary.json').write_text(json.dumps({
        'options': {'scene': 'corridor'},
        'runs': [{'trials': 7844, 'best_fitness': best, 'perturbed_median': median}
                 for best, median in runs]}))
    return directory


def test_runs_are_compared_with_a_baseline_run_for_run(script: ModuleType, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'experiment'
    _run(experiment / 'run_00', 0, 39, 'generations', 140.0, other=10.0, median=90.0)
    _run(experiment / 'run_01', 1, 20, 'stagnation', 100.0, other=10.0, median=30.0)
    _run(experiment / 'run_02', 2, 3, '', 200.0)  # under way: not compared
    baseline = _baseline(tmp_path / 'cma', [(148.2, 18.3), (130.5, 84.2), (126.0, 102.3)])
    assert script.main([str(experiment), '--baseline', str(baseline)]) == 0
    out = capsys.readouterr().out
    assert ('(3 CMA-ES runs of 7844 candidates, scene corridor): of 2 finished runs, by best '
            'fitness 0 beat its best run (148.2), 1 its median (130.5), 1 its weakest run '
            '(126.0); by perturbed median, of 2, 0 beat its best run (102.3), 1 its median '
            '(84.2), 2 its weakest run (18.3).') in out
    # Two baseline runs: the median is their mean.
    pair = _baseline(tmp_path / 'pair', [(100.0, 50.0), (140.0, 100.0)])
    assert script.main([str(experiment), '--baseline', str(pair)]) == 0
    assert '1 its median (120.0)' in capsys.readouterr().out
    assert script.main([str(experiment), '--baseline', str(tmp_path / 'none')]) == 2
    assert 'no summary.json' in capsys.readouterr().err
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'summary.json').write_text(json.dumps({'runs': [{'trials': 1}]}))
    assert script.main([str(experiment), '--baseline', str(broken)]) == 2
    assert 'without best_fitness' in capsys.readouterr().err


def test_the_table_is_written_into_a_readme_between_its_markers(
        script: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'experiment'
    _run(experiment / 'run_00', 0, 39, 'generations', 140.0, other=10.0, median=90.0)
    readme = experiment / 'README.md'
    readme.write_text('# An experiment\n\n<!-- table -->\nold\n<!-- /table -->\n\nNotes.\n')
    assert script.main([str(experiment), '--readme', str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith('# An experiment\n\n<!-- table -->\n| run | seed |')
    assert '| 00 | 0 | 40 (generations) | 140.00 | 10.00 | 90.00 / 1.00 |' in text
    assert '\nold\n' not in text
    assert text.endswith('0 robust success(es) (perturbed median and other engine both at '
                         'least 150).\n<!-- /table -->\n\nNotes.\n')
    capsys.readouterr()
    plain = tmp_path / 'plain.md'
    plain.write_text('no markers\n')
    assert script.main([str(experiment), '--readme', str(plain)]) == 2
    assert 'plain.md' in capsys.readouterr().err and plain.read_text() == 'no markers\n'
