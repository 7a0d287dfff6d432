"""``analyze --screen``: the readings screen's counts, intervals and paired comparison."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from snakebot_ros.analysis.screen import fisher_exact, median_interval, sign_test
from snakebot_ros.cli.analyze import main

ARMS = {'faithful': {}, 'time_steps': {'time_unit': 'step'},
        'incremental': {'open_stage': 6}}


def _arm(root: Path, name: str, options: dict[str, object], bests: list[float],
         *, success: list[bool] | None = None, unfinished: int = 0) -> None:
    folder = root / name
    folder.mkdir(parents=True)
    record = {'time_unit': 'second', 'mutation_per': 'offspring', 'selection': 'copy',
              'open_stage': 0, 'population': 100, 'generations': 20, 'engine': 'mujoco',
              'seed': 0, 'runs': len(bests) + unfinished, **options}
    (folder / 'experiment.json').write_text(json.dumps({'options': record}))
    for seed, best in enumerate(bests):
        run = folder / f'run_{seed:02d}'
        run.mkdir()
        (run / 'run.json').write_text(json.dumps({'seed': seed, 'best_fitness': best,
                                                  'evaluations': 1000 + seed}))
        (run / 'robust.json').write_text(json.dumps({
            'median': best / 2, 'robust_success': bool(success and success[seed])}))
    for extra in range(unfinished):  # started, not finished: no robust.json
        run = folder / f'run_{len(bests) + extra:02d}'
        run.mkdir()
        (run / 'run.json').write_text(json.dumps({'seed': len(bests) + extra,
                                                  'best_fitness': 1.0, 'evaluations': 5}))


def test_the_median_interval_is_the_order_statistics_that_cover_95_percent() -> None:
    values = [float(v) for v in range(10, 0, -1)]
    assert median_interval(values) == (2.0, 9.0)  # coverage 1 - 2 * 11 / 1024 = 0.979
    assert median_interval(values[:5]) is None  # five runs cannot give 95 %
    assert median_interval([float(v) for v in range(6)]) == (0.0, 5.0)  # 1 - 2 / 64


def test_the_sign_test_is_exact_and_two_sided() -> None:
    assert sign_test(10, 0) == pytest.approx(2 / 1024)
    assert sign_test(5, 5) == 1.0
    assert sign_test(0, 0) == 1.0
    assert sign_test(8, 2) == pytest.approx(2 * (1 + 10 + 45) / 1024)


def test_fisher_s_test_is_exact_and_two_sided() -> None:
    # 2 of 8 against 0 of 20: with two hits in all, the table seen has C(8, 2) / C(28, 2) = 2 / 27
    # and the other two are likelier.
    assert fisher_exact(2, 8, 0, 20) == pytest.approx(2 / 27)
    assert fisher_exact(0, 20, 14, 20) == pytest.approx(3.3403815e-6)  # the paper's 14 of 20
    assert fisher_exact(3, 10, 3, 10) == 1.0 and fisher_exact(0, 0, 0, 0) == 1.0
    assert fisher_exact(5, 5, 0, 5) == pytest.approx(2 / 252)


def test_the_screen_counts_each_arm_against_the_faithful_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    faithful = [60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0, 140.0, 150.0]
    _arm(tmp_path, 'faithful', {}, faithful)
    steps = [b + 10 for b in faithful[:8]] + [200.0, 160.0]
    _arm(tmp_path, 'time_steps', {'time_unit': 'step'}, steps,
         success=[False] * 9 + [True])
    _arm(tmp_path, 'incremental', {'open_stage': 6}, [10.0, 20.0], unfinished=8)
    assert main(['--screen', str(tmp_path)]) == 0
    data = json.loads((tmp_path / 'screen.json').read_text())
    rows = {row['arm']: row for row in data['arms']}
    assert [row['arm'] for row in data['arms']] == ['faithful', 'incremental', 'time_steps']
    assert rows['faithful']['reached_150'] == 1 and rows['faithful']['median_best'] == 105.0
    assert rows['faithful']['median_best_interval'] == [70.0, 140.0]
    steps_row = rows['time_steps']
    assert steps_row['reading'] == '--time-unit step'
    assert (steps_row['reached_150'], steps_row['robust_successes']) == (2, 1)
    assert (steps_row['better'], steps_row['worse']) == (10, 0)
    assert steps_row['sign_test_p'] == pytest.approx(2 / 1024)
    incremental = rows['incremental']
    assert (incremental['finished'], incremental['under_way']) == (2, 8)
    assert incremental['median_best_interval'] is None
    assert (incremental['better'], incremental['worse']) == (0, 2)
    table = (tmp_path / 'screen.md').read_text()
    assert '| time_steps | --time-unit step | 10 of 10 | 2 | 1 | 1 |' in table
    assert steps_row['reached_fisher_p'] == 1.0  # 2 of 10 against faithful's 1 of 10
    assert '| incremental | --open-stage 6 | 2 of 10 |' in table
    assert '| 10 / 0 of 10 | 0.002 |' in table
    # The perturbed medians (here half the bests) are compared seed for seed too.
    assert steps_row['median_perturbed'] == 57.5 and rows['faithful']['median_perturbed'] == 52.5
    assert (steps_row['perturbed_better'], steps_row['perturbed_worse']) == (10, 0)
    assert rows['faithful']['median_perturbed_interval'] == [35.0, 70.0]
    assert '| 52.5 (35.0-70.0) | - | - |' in table
    assert '| 57.5 (40.0-80.0) | 10 / 0 of 10 | 0.002 |' in table
    assert (tmp_path / 'screen.png').stat().st_size > 10_000
    assert 'time_steps' in capsys.readouterr().out


def test_a_screen_without_its_faithful_arm_or_with_a_damaged_file_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _arm(tmp_path, 'time_steps', {'time_unit': 'step'}, [1.0])
    with pytest.raises(SystemExit) as stop:
        main(['--screen', str(tmp_path)])
    assert stop.value.code == 2
    assert 'no faithful/ arm' in capsys.readouterr().err
    _arm(tmp_path, 'faithful', {}, [1.0])
    (tmp_path / 'faithful' / 'run_00' / 'run.json').write_text('{"seed": 0, "best_fitness": '
                                                               '"high", "evaluations": 3}')
    with pytest.raises(SystemExit) as stop:
        main(['--screen', str(tmp_path)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert 'faithful/run_00/run.json' in err and 'best_fitness' in err
    assert not (tmp_path / 'screen.md').exists()
    with pytest.raises(SystemExit) as stop:
        main(['--screen', str(tmp_path), '--out', str(tmp_path / 'x')])
    assert stop.value.code == 2


def test_whole_experiments_are_compared_seed_for_seed_with_the_first(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paper = [60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0, 140.0, 150.0]
    _arm(tmp_path, 'paper', {'preset': 'paper'}, paper)
    _arm(tmp_path, 'paper_ode', {'preset': 'paper', 'engine': 'ode'},
         [b - 20 for b in paper[:7]] + [200.0], unfinished=2)
    out = tmp_path / 'out'
    assert main(['--compare', str(tmp_path / 'paper'), str(tmp_path / 'paper_ode'),
                 '--out', str(out)]) == 0
    rows = json.loads((out / 'comparison.json').read_text())['experiments']
    assert [(row['arm'], row['reference']) for row in rows] == [('paper', True),
                                                                ('paper_ode', False)]
    ode = rows[1]
    assert ode['reading'] == 'paper preset, ode, 100 x 20'
    assert (ode['finished'], ode['under_way'], ode['reached_150']) == (8, 2, 1)
    assert (ode['paired_with_reference'], ode['better'], ode['worse']) == (8, 1, 7)
    assert ode['sign_test_p'] == pytest.approx(2 * 9 / 256)
    table = (out / 'comparison.md').read_text()
    assert '| experiment | setup |' in table and 'better / worse than paper' in table
    assert '| paper_ode | paper preset, ode, 100 x 20 | 8 of 10 | 1 | 1 | 0 |' in table
    assert '| 1 / 7 of 8 | 0.07 |' in table
    assert (out / 'comparison.png').stat().st_size > 10_000
    assert 'paper_ode' in capsys.readouterr().out
    # These are 100 x 20: not the paper's scale, so no test against its 14 of 20.
    assert json.loads((out / 'comparison.json').read_text())['against_the_paper_fisher_p'] == {}
    assert "Against the paper's" not in table
    # Once more into the same folder: it is an earlier comparison, so it is replaced.
    assert main(['--compare', str(tmp_path / 'paper'), str(tmp_path / 'paper_ode'),
                 '--out', str(out)]) == 0


def test_experiments_at_the_paper_s_scale_are_tested_against_its_14_of_20(
        tmp_path: Path) -> None:
    scale = {'population': 200, 'generations': 40}
    _arm(tmp_path, 'paper', {'preset': 'paper', **scale}, [100.0] * 20)
    _arm(tmp_path, 'paper_steps', {'preset': 'paper_steps', **scale},
         [200.0, 180.0] + [90.0] * 6, unfinished=12)
    _arm(tmp_path, 'open', {**scale, 'scene': 'open'}, [200.0] * 3)  # another measure of 150
    _arm(tmp_path, 'robust', {**scale, 'robust_worlds': 3}, [200.0] * 3)  # a mean of 3 worlds
    _arm(tmp_path, 'limp', {**scale, 'limp': [4]}, [200.0] * 3)  # a damaged robot
    _arm(tmp_path, 'none_yet', scale, [], unfinished=20)
    out = tmp_path / 'out'
    assert main(['--compare', *(str(tmp_path / name) for name in (
        'paper', 'paper_steps', 'open', 'robust', 'limp', 'none_yet')), '--out', str(out)]) == 0
    rows = {row['arm']: row for row in
            json.loads((out / 'comparison.json').read_text())['experiments']}
    assert rows['none_yet']['reached_fisher_p'] is None  # no finished run: nothing to test
    line = next(line for line in (out / 'comparison.md').read_text().splitlines()
                if line.startswith('| none_yet |'))
    assert '| 0 of 20 | 0 | - |' in line
    found = json.loads((out / 'comparison.json').read_text())['against_the_paper_fisher_p']
    assert set(found) == {'paper', 'paper_steps'}
    assert found['paper'] == pytest.approx(fisher_exact(0, 20, 14, 20))
    assert found['paper_steps'] == pytest.approx(fisher_exact(2, 8, 14, 20))
    assert ("Against the paper's 14 of 20 (its Table 1; Fisher's exact test): paper 0 of 20, "
            f"p = {found['paper']:.2g}; paper_steps 2 of 8, p = {found['paper_steps']:.2g}."
            ) in (out / 'comparison.md').read_text()


@pytest.mark.parametrize('case', ['one experiment', 'same names', 'foreign out', 'no folder'])
def test_a_comparison_that_cannot_be_made_is_refused_before_writing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    _arm(tmp_path / 'a', 'paper', {}, [1.0])
    _arm(tmp_path / 'b', 'paper', {}, [2.0])
    out = tmp_path / 'out'
    folders = {'one experiment': [tmp_path / 'a' / 'paper'],
               'same names': [tmp_path / 'a' / 'paper', tmp_path / 'b' / 'paper'],
               'foreign out': [tmp_path / 'a' / 'paper', tmp_path / 'b' / 'paper'],
               'no folder': [tmp_path / 'a' / 'paper', tmp_path / 'missing']}[case]
    if case == 'foreign out':
        (tmp_path / 'b' / 'paper').rename(tmp_path / 'b' / 'paper_ode')
        folders[1] = tmp_path / 'b' / 'paper_ode'
        out.mkdir()
        (out / 'notes.txt').write_text('mine')
    with pytest.raises(SystemExit) as stop:
        main(['--compare', *map(str, folders), '--out', str(out)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert {'one experiment': 'at least one other', 'same names': 'also named paper',
            'foreign out': 'did not write', 'no folder': 'missing'}[case] in err
    assert not (out / 'comparison.md').exists()
    if case == 'foreign out':
        assert (out / 'notes.txt').read_text() == 'mine'
