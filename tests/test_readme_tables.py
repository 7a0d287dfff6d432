"""scripts/readme_tables.py: the results tables of the README and docs/ agree with the committed
results."""
from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import pytest

from tests.conftest import REPO, load_script


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('readme_tables')


def test_the_written_tables_are_the_results(script: ModuleType) -> None:
    assert script.check() == []
    # Each table is checked in the file it lives in: the headline in the README.
    assert script.tables_in(REPO / 'README.md') == ['comparison']
    assert script.tables_in(REPO / 'docs' / 'evolution-and-presets.md') == ['gp-bests']


def test_a_changed_number_is_found(script: ModuleType, tmp_path: Path) -> None:
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    row = next(line for line in text.split('\n') if line.startswith('| `paper` preset: '))
    readme = tmp_path / 'README.md'
    readme.write_text(text.replace(row, row.replace('20 of 20', '19 of 20', 1)),
                      encoding='utf-8')
    found = script.differences(readme, names=['comparison'])
    assert len(found) == 1 and '19 of 20' in found[0]


def test_a_changed_number_in_docs_is_found(script: ModuleType, tmp_path: Path) -> None:
    text = (REPO / 'docs' / 'evolution-and-presets.md').read_text(encoding='utf-8')
    row = next(line for line in text.split('\n') if line.startswith('| `improved` ('))
    changed = row.replace(' | 20 | ', ' | 19 | ', 1)
    assert changed != row
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'evolution-and-presets.md').write_text(text.replace(row, changed),
                                                               encoding='utf-8')
    (tmp_path / 'README.md').write_text((REPO / 'README.md').read_text(encoding='utf-8'),
                                        encoding='utf-8')
    found = [item for name, home in script.HOMES.items()
             for item in script.differences(tmp_path / home, REPO, [name])]
    assert len(found) == 1 and 'gp-bests' in found[0] and '| 19 |' in found[0]


def _run(folder: Path, stop: str, best: float, median: float | None, other: float | None) -> None:
    folder.mkdir(parents=True)
    (folder / 'checkpoint.json').write_text(json.dumps(
        {'seed': 0, 'generation': 5, 'stop': stop, 'best': {'fitness': best}}))
    if median is not None:
        (folder / 'robust.json').write_text(json.dumps({'median': median, 'p10': 0.0}))
    if other is not None:
        (folder / 'other_engine.json').write_text(json.dumps({'fitness': other}))


def _results(repo: Path, script: ModuleType) -> None:
    """A checkout whose experiments and baselines the table names: `paper` finished, with one
    run of 1; `improved` under way, one run of 2 finished; `paper_ode` under way, none finished
    yet; `paper_steps` started, no run folder yet; the screen with two arms of two runs, three
    finished."""
    for name, planned in (('paper', 1), ('improved', 2), ('paper_ode', 20), ('paper_steps', 20)):
        folder = repo / 'results' / 'evolution' / name
        folder.mkdir(parents=True)
        (folder / 'experiment.json').write_text(json.dumps({'options': {'runs': planned}}))
    _run(repo / 'results/evolution/paper/run_00', 'generations', 160.0, 155.0, 151.0)
    _run(repo / 'results/evolution/improved/run_00', 'stagnation', 90.0, 80.0, 50.0)
    _run(repo / 'results/evolution/improved/run_01', '', 40.0, None, None)
    _run(repo / 'results/evolution/paper_ode/run_00', '', 30.0, None, None)
    # The path reading on MuJoCo: one run finished, read both ways by analyze --readings.
    path = repo / 'results/evolution/paper_path_mujoco'
    _run(path / 'run_00', 'generations', 200.0, 170.0, 160.0)
    _run(path / 'run_01', 'generations', 190.0, 165.0, 150.0)
    (path / 'readings').mkdir()
    (path / 'readings' / 'readings.json').write_text(json.dumps({'runs': [{
        'run': 'results/evolution/paper_path_mujoco/run_00',
        'fitness': {'displacement': 20.0, 'path': 200.0},
        'perturbed_median': {'displacement': 150.0, 'path': 170.0},
        'other_engines': {'ode': {'displacement': 151.0, 'path': 160.0},
                          'pybullet': {'displacement': 149.0, 'path': 165.0}}}, {
        'run': 'results/evolution/paper_path_mujoco/run_01',
        'fitness': {'displacement': 155.0, 'path': 190.0},
        'perturbed_median': {'displacement': 152.0, 'path': 165.0},
        'other_engines': {'ode': {'displacement': 150.0, 'path': 160.0},
                          'pybullet': {'displacement': 151.0, 'path': 165.0}}}]}))
    screen = repo / 'results/evolution/screen_mujoco'
    for arm in ('faithful', 'time_steps'):
        (screen / arm).mkdir(parents=True)
        (screen / arm / 'experiment.json').write_text(json.dumps({'options': {'runs': 2}}))
    _run(screen / 'faithful/run_00', 'generations', 70.0, 20.0, 10.0)
    _run(screen / 'faithful/run_01', 'stagnation', 160.0, 40.0, 30.0)
    _run(screen / 'time_steps/run_00', 'generations', 100.0, 60.0, 5.0)
    _run(screen / 'time_steps/run_01', '', 20.0, None, None)
    diagnosed = {'speed_cm_s': 20.0, 'max_rate_deg_s': 0.0, 'rate_limit_binding_share': None,
                 'travelling_wave': {'horizontal': False, 'vertical': False},
                 'uses_lrf': True, 'sensors_fired': 0, 'blind_fitness': 70.0,
                 'best_fitness': 70.0, 'wall_contacts': {'left': 3, 'right': 1, 'back': 0}}
    (repo / 'results/evolution/paper/diagnostics.json').write_text(
        json.dumps({'runs': [diagnosed]}))
    (repo / 'results/evolution/paper/ablation.json').write_text(
        json.dumps({'runs': [{'verdict': 'blind'}]}))
    (repo / 'results/evolution/improved/diagnostics.json').write_text(json.dumps({'runs': [
        diagnosed | {'max_rate_deg_s': 60.0, 'rate_limit_binding_share': 0.5,
                     'blind_fitness': 50.0, 'speed_cm_s': 10.0}]}))
    for row in script.ROWS:
        if row.kind == 'baseline':
            folder = repo / row.folder
            folder.mkdir(parents=True)
            (folder / 'summary.json').write_text(json.dumps({
                'options': {'robust_worlds': 4},
                'runs': [{'seed': 0, 'trials': 100, 'best_fitness': 120.0,
                          'perturbed_median': 100.0, 'other_engine_fitness': 30.0,
                          'robust_success': False}]}))


def test_rows_counts_and_an_experiment_under_way(script: ModuleType, tmp_path: Path) -> None:
    _results(tmp_path, script)
    lines = [line for line, _ in script.comparison_rows(tmp_path)]
    paper = next(line for line in lines if line.startswith('| `paper` preset:'))
    assert '| 1 of 1 | 1 of 1 | 1 of 1 | 160.0 (run 00; 155.0, 151.0) |' in paper
    # A command that writes the folder names it; a row whose command does not names it.
    assert '(`results/evolution/paper/`)' not in paper
    walls = next(line for line in lines if line.startswith('| `paper_walls`'))
    assert '(`results/evolution/paper_walls/`) | `evolver --preset paper_walls --out DIR`' in walls
    # Runs selected by path are counted by displacement too: run 00 neither reached 150 there
    # nor is robust (one other engine below 150); run 01 is both.
    path = next(line for line in lines if line.startswith('| `paper_path` at 100'))
    assert '| 2 of 10 finished (under way) | 2 of 2; 1 by displacement | 2 of 2; 1 by ' \
        'displacement |' in path
    on_ode = next(line for line in lines if line.startswith('| `paper_path`: '))
    assert '| 0 of 20 finished | - | - |' in on_ode
    # A run finished since the readings were made: the count says how many were read, and a
    # row read of a run no longer there is not counted.
    _run(tmp_path / 'results/evolution/paper_path_mujoco/run_02', 'generations', 180.0, 160.0,
         155.0)
    path = next(line for line, _ in script.comparison_rows(tmp_path)
                if line.startswith('| `paper_path` at 100'))
    assert '| 3 of 3; 1 of 2 read by displacement | 3 of 3; 1 of 2 read by displacement |' \
        in path
    for name in ('checkpoint.json', 'robust.json', 'other_engine.json'):
        (tmp_path / 'results/evolution/paper_path_mujoco/run_01' / name).unlink()
    path = next(line for line, _ in script.comparison_rows(tmp_path)
                if line.startswith('| `paper_path` at 100'))
    assert '| 2 of 2; 0 of 1 read by displacement | 2 of 2; 0 of 1 read by displacement |' \
        in path
    ode = next(line for line in lines if line.startswith('| `paper` on ODE'))
    assert '| 0 of 20 finished | - |' in ode
    steps = next(line for line in lines if line.startswith('| `paper_steps`:'))
    assert '| 0 of 20 finished | - |' in steps
    screen = next(line for line in lines if line.startswith('| readings screen'))
    assert ('| 3 of 4 finished (under way) | 1 of 3 | 0 of 3 | 160.0 (faithful run_01; 40.0, '
            '30.0) | 20.0-60.0 (40.0) | 5.0-30.0 (10.0) |') in screen
    improved = next(line for line in lines if line.startswith('| `improved`'))
    assert '| 1 of 2 finished (under way) | 0 of 1 | 0 of 1 | 90.0 (run 00; 80.0, 50.0) |' \
        in improved
    baseline = next(line for line in lines if line.startswith('| CMA-ES, the same family'))
    assert '| 1 × 400 trials | 0 of 1 | 0 of 1 | 120.0 (seed 0; 100.0, 30.0) |' in baseline

    bests = [line for line, _ in script.gp_bests_rows(tmp_path)]
    assert '| 1 | 20.0-20.0 (20.0) | (no limit) | 1 | 0 | 1 | 1 | blind: 1 | 4-4 (4) |' \
        in bests[2]
    assert '| 1 of 2 (under way) | 10.0-10.0 (10.0) | 50-50 % (50 %) | 1 | 0 | 1 | 0 | - |' \
        in bests[3]

    readme = tmp_path / 'README.md'
    readme.write_text('# x\n\n<!-- comparison -->\n<!-- /comparison -->\n\nafter\n',
                      encoding='utf-8')
    docs = tmp_path / 'docs' / 'evolution-and-presets.md'
    docs.parent.mkdir()
    docs.write_text('# y\n\n<!-- gp-bests -->\n<!-- /gp-bests -->\n\nafter\n', encoding='utf-8')
    assert len(script.check(tmp_path)) == 2  # empty tables, one in each file
    script.write(repo=tmp_path)
    assert script.check(tmp_path) == []
    assert readme.read_text(encoding='utf-8').endswith('<!-- /comparison -->\n\nafter\n')
    assert docs.read_text(encoding='utf-8').endswith('<!-- /gp-bests -->\n\nafter\n')
    assert '<!-- gp-bests -->' not in readme.read_text(encoding='utf-8')
    # A number of the experiment under way may lag; the finished one's may not.
    text = readme.read_text(encoding='utf-8')
    readme.write_text(text.replace('90.0 (run 00', '85.0 (run 00'), encoding='utf-8')
    assert script.check(tmp_path) == []
    readme.write_text(text.replace('160.0 (run 00', '150.0 (run 00'), encoding='utf-8')
    assert len(script.check(tmp_path)) == 1
    # A file that lost its markers: nothing is written anywhere.
    docs.write_text('# y, no markers\n', encoding='utf-8')
    with pytest.raises(script.TableError, match='gp-bests'):
        script.write(repo=tmp_path)
    assert readme.read_text(encoding='utf-8') == text.replace('160.0 (run 00', '150.0 (run 00')


def test_bad_input_exits_2_naming_the_file(script: ModuleType, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert script.main(['--check', str(tmp_path / 'missing.md')]) == 2
    assert 'missing.md' in capsys.readouterr().err
    plain = tmp_path / 'plain.md'
    plain.write_text('# no markers\n', encoding='utf-8')
    assert script.main(['--check', str(plain)]) == 2
    assert 'plain.md' in capsys.readouterr().err and plain.read_text() == '# no markers\n'
