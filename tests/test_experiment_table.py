"""``analyze --table``: the results table of an experiment from its run folders."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.analyze_support import analyze, refused


def _run(directory: Path, seed: int, generation: int, stop: str, fitness: float,
         other: float | None = None, median: float | None = None) -> None:
    directory.mkdir(parents=True)
    (directory / 'checkpoint.json').write_text(json.dumps({
        'seed': seed, 'generation': generation, 'stop': stop, 'best': {'fitness': fitness}}))
    if other is not None:
        (directory / 'other_engine.json').write_text(json.dumps({'fitness': other}))
    if median is not None:
        (directory / 'robust.json').write_text(json.dumps({'median': median, 'p10': 1.0}))


def test_rows_and_counts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _run(tmp_path / 'run_00', 0, 26, 'stagnation', 151.0, other=160.0, median=155.0)
    _run(tmp_path / 'run_01', 1, 39, 'generations', 152.0, other=12.0, median=155.0)
    _run(tmp_path / 'run_02', 2, 3, '', 40.0)  # under way
    code, out, err = analyze(['--table', str(tmp_path)], capsys)
    assert code == 0, err
    assert '| 00 | 0 | 27 (stagnation) | 151.00 | 160.00 | 155.00 / 1.00 |' in out
    assert '| 02 | 2 | 4 so far | 40.00 | - | - |' in out
    assert '2 run(s) finished; 2 reached 150 (single trial); 1 robust success(es)' in out
    written = (tmp_path / 'table.md').read_text()
    assert out.startswith(written) and out.endswith(f'table: {tmp_path / "table.md"}\n')
    refused(['--table', str(tmp_path / 'missing')], capsys, 'missing', 'no such directory')
    (tmp_path / 'empty').mkdir()
    refused(['--table', str(tmp_path / 'empty')], capsys, 'empty', 'no run_* folder')


def test_an_other_engine_seen_in_evolution_is_marked(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    _run(tmp_path / 'run_00', 0, 9, 'generations', 100.0, other=90.0, median=99.0)
    other = tmp_path / 'run_00' / 'other_engine.json'
    other.write_text(json.dumps({'fitness': 90.0, 'scored_in_evolution': True}))
    code, out, _ = analyze(['--table', str(tmp_path)], capsys)
    assert code == 0 and '| 100.00 | 90.00 * |' in out and 'its nominal world is unseen' in out


def _baseline(directory: Path, runs: list[tuple[float, float]]) -> Path:
    directory.mkdir(parents=True)
    (directory / 'summary.json').write_text(json.dumps({
        'options': {'scene': 'corridor'},
        'runs': [{'trials': 7844, 'best_fitness': best, 'perturbed_median': median}
                 for best, median in runs]}))
    return directory


def test_runs_are_compared_with_a_baseline_run_for_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'experiment'
    _run(experiment / 'run_00', 0, 39, 'generations', 140.0, other=10.0, median=90.0)
    _run(experiment / 'run_01', 1, 20, 'stagnation', 100.0, other=10.0, median=30.0)
    _run(experiment / 'run_02', 2, 3, '', 200.0)  # under way: not compared
    baseline = _baseline(tmp_path / 'cma', [(148.2, 18.3), (130.5, 84.2), (126.0, 102.3)])
    code, out, _ = analyze(['--table', str(experiment), '--baseline', str(baseline)], capsys)
    assert code == 0
    assert ('(3 CMA-ES runs of 7844 candidates, scene corridor): of 2 finished runs, by best '
            'fitness 0 beat its best run (148.2), 1 its median (130.5), 1 its weakest run '
            '(126.0); by perturbed median, of 2, 0 beat its best run (102.3), 1 its median '
            '(84.2), 2 its weakest run (18.3).') in out
    # Two baseline runs: the median is their mean.
    pair = _baseline(tmp_path / 'pair', [(100.0, 50.0), (140.0, 100.0)])
    code, out, _ = analyze(['--table', str(experiment), '--baseline', str(pair)], capsys)
    assert code == 0 and '1 its median (120.0)' in out
    before = (experiment / 'table.md').read_text()
    refused(['--table', str(experiment), '--baseline', str(tmp_path / 'none')], capsys,
            'none', 'no summary.json')
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'summary.json').write_text(json.dumps({'runs': [{'trials': 1}]}))
    refused(['--table', str(experiment), '--baseline', str(broken)], capsys,
            'broken/summary.json', 'without best_fitness')
    assert (experiment / 'table.md').read_text() == before  # nothing overwritten
    refused(['--diagnose', str(experiment), '--baseline', str(pair)], capsys,
            '--baseline goes with --table')


def test_the_table_is_written_into_a_readme_between_its_markers(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'experiment'
    _run(experiment / 'run_00', 0, 39, 'generations', 140.0, other=10.0, median=90.0)
    readme = experiment / 'README.md'
    readme.write_text('# An experiment\n\n<!-- table -->\nold\n<!-- /table -->\n\nNotes.\n')
    code, out, _ = analyze(['--table', str(experiment)], capsys)
    assert code == 0 and out.endswith(f'table: {experiment / "table.md"}, {readme}\n')
    text = readme.read_text()
    assert text.startswith('# An experiment\n\n<!-- table -->\n| run | seed |')
    assert '| 00 | 0 | 40 (generations) | 140.00 | 10.00 | 90.00 / 1.00 |' in text
    assert '\nold\n' not in text
    assert text.endswith('0 robust success(es) (perturbed median and other engine both at '
                         'least 150).\n<!-- /table -->\n\nNotes.\n')
    # A README without the closing line: neither it nor table.md is written.
    (experiment / 'table.md').unlink()
    readme.write_text('# An experiment\n<!-- table -->\nold\n')
    refused(['--table', str(experiment)], capsys, 'README.md', '<!-- /table -->')
    assert readme.read_text() == '# An experiment\n<!-- table -->\nold\n'
    assert not (experiment / 'table.md').exists()
    # A README without markers is left alone.
    readme.write_text('no markers\n')
    assert analyze(['--table', str(experiment)], capsys)[0] == 0
    assert readme.read_text() == 'no markers\n' and (experiment / 'table.md').is_file()


def test_a_damaged_record_names_its_file_and_field(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    _run(tmp_path / 'run_00', 0, 39, 'generations', 140.0, other=10.0, median=90.0)
    (tmp_path / 'run_00' / 'robust.json').write_text(json.dumps({'median': 'high', 'p10': 1}))
    refused(['--table', str(tmp_path)], capsys, 'run_00/robust.json', 'median')
    (tmp_path / 'run_00' / 'robust.json').write_text(json.dumps({'median': 1, 'p10': 1}))
    (tmp_path / 'run_00' / 'run.json').write_text('{"format": "snakebot-run/1", "run": 0')
    refused(['--table', str(tmp_path)], capsys, 'run_00/run.json')
    assert not (tmp_path / 'table.md').exists()
