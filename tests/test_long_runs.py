"""scripts/long_runs.py: one-run experiments mapped onto the committed runs, checked, bundled."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from snakebot_ros.evolution.run import RUN_FORMAT
from tests.conftest import assert_drawn, load_script

long_runs = load_script('long_runs')
HEADER = 'generation,best,mean,median,best_size,evaluations,seconds,blew_up,failed\n'


def _record(stop: str) -> str:
    """A ``run.json`` of a run that ended with ``stop`` (``''``: under way)."""
    return json.dumps({'format': RUN_FORMAT, 'run': 0, 'seed': 0, 'generations': 12,
                       'stop': stop, 'best_fitness': 35.2, 'best_generation': 3,
                       'evaluations': 2000})


def _csv(path: Path, rows: list[str]) -> None:
    path.write_text(HEADER + ''.join(f'{row}\n' for row in rows), encoding='utf-8')


def test_every_committed_run_is_one_of_the_planned_runs() -> None:
    planned = {run.committed for run in long_runs.all_runs()}
    committed = {run for experiment in long_runs.EXPERIMENTS
                 for run in (long_runs.RESULTS / experiment.name).glob('**/run_*')}
    assert len(committed) > 50 and committed <= planned


def test_the_committed_generations_must_begin_the_new_run(tmp_path: Path) -> None:
    committed, new = tmp_path / 'old.csv', tmp_path / 'new.csv'
    _csv(committed, ['0,23.1,2.8,1.6,52,100,72.7,0,0', '1,32.0,4.5,3.3,35,84,73.8,0,0'])
    # The wall time differs, and the new run has gone further: the same run.
    _csv(new, ['0,23.1,2.8,1.6,52,100,33.5,0,0', '1,32.0,4.5,3.3,35,84,32.0,0,0',
               '2,32.0,7.3,5.2,35,78,28.1,0,0'])
    long_runs.check_prefix(committed, new)
    _csv(new, ['0,23.1,2.8,1.6,52,100,33.5,0,0', '1,33.0,4.5,3.3,35,84,32.0,0,0'])
    with pytest.raises(long_runs.SyncError, match='line 3 is 1,33.0.*not the same run'):
        long_runs.check_prefix(committed, new)


def test_a_run_under_way_leaves_a_bundle_that_restores_it(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(long_runs, 'RESULTS', tmp_path / 'results')
    work = tmp_path / 'work'
    # The ODE experiment, without the diagnosis of a finished run (these files are not a run).
    run = long_runs.Run(dataclasses.replace(long_runs.EXPERIMENTS[1], evidence=False), None, 6)
    folder = run.work(work)
    (folder / 'run_00').mkdir(parents=True)
    (folder / 'experiment.json').write_text('{"runs": 1}', encoding='utf-8')
    (folder / 'run_00' / 'checkpoint.json').write_text('{"generation": 1}', encoding='utf-8')
    _csv(folder / 'run_00' / 'generations.csv', ['0,35.2,4.4,3.0,19,200,602.8,1,0'])
    assert long_runs.sync_run(run, work) == 'under way'
    assert (run.committed / 'generations.csv').is_file()
    assert not (run.committed / 'checkpoint.json').exists()  # only in the bundle
    elsewhere = tmp_path / 'next_session'
    monkeypatch.setattr(long_runs, 'EXPERIMENTS', ())  # no worktrees to make here
    monkeypatch.setattr(long_runs, 'all_runs', lambda: iter([run]))
    long_runs.restore(elsewhere)
    restored = run.work(elsewhere)
    assert json.loads((restored / 'run_00' / 'checkpoint.json').read_text()) == {'generation': 1}
    assert '--resume' in run.command(elsewhere)
    # A run that has written its stop but not yet its re-scoring in perturbed worlds is still
    # under way: its bundle stays. Once robust.json is there, the bundle goes.
    (folder / 'run_00' / 'run.json').write_text(_record('generations'), encoding='utf-8')
    assert long_runs.sync_run(run, work) == 'under way'
    assert (run.committed / long_runs.BUNDLE).exists()
    (folder / 'run_00' / 'robust.json').write_text('{}', encoding='utf-8')
    assert long_runs.sync_run(run, work) == 'finished'
    assert not (run.committed / long_runs.BUNDLE).exists()
    assert long_runs.finished(run.committed)


def test_the_experiments_take_turns(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(long_runs, 'finished', lambda folder: False)  # nothing run yet
    runs = long_runs.pending(tmp_path)
    assert len(runs) == 60 + 20 + 20 + 20 + 10 + 5 + 5 + 10
    assert [run.experiment.name for run in runs[:9]] == [
        'screen_mujoco', 'paper_ode', 'paper_steps', 'paper_path_ode', 'paper_path_mujoco',
        'steered_search', 'steered_search_fast', 'paper_walls', 'screen_mujoco']
    only = long_runs.pending(tmp_path, 'paper_steps')
    assert [run.seed for run in only] == list(range(20))


def _the_only_run(root: Path, monkeypatch: pytest.MonkeyPatch) -> Any:
    """The first paper_steps run, made the only one ``start`` has to go (its folder's parent
    made), with nothing committed for it: whatever the checkout's results/ holds, the run is
    as new."""
    monkeypatch.setattr(long_runs, 'RESULTS', root / 'results')
    steps = next(e for e in long_runs.EXPERIMENTS if e.name == 'paper_steps')
    run = long_runs.Run(steps, None, 0)
    monkeypatch.setattr(long_runs, 'pending', lambda root, only=None: [run])
    run.work(root).parent.mkdir(parents=True, exist_ok=True)
    return run


def test_a_run_finished_by_another_starter_is_not_started_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = _the_only_run(tmp_path, monkeypatch)
    done = run.work(tmp_path) / 'run_00'
    done.mkdir(parents=True)
    (done / 'run.json').write_text(_record('stagnation'), encoding='utf-8')
    (done / 'robust.json').write_text('{}', encoding='utf-8')

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError('a finished run was started again')

    monkeypatch.setattr(long_runs.subprocess, 'run', never)
    assert long_runs.start(tmp_path, 1) == 0
    assert f'{run.label}: finished already' in capsys.readouterr().out


def test_a_lock_left_by_a_dead_starter_does_not_hold_its_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = _the_only_run(tmp_path, monkeypatch)
    Path(f'{run.work(tmp_path)}.lock').write_text('', encoding='utf-8')  # its holder died
    started: list[object] = []
    monkeypatch.setattr(long_runs.subprocess, 'run',
                        lambda *a, **k: started.append(a) or subprocess.CompletedProcess(a, 0))
    assert long_runs.start(tmp_path, 1) == 0
    assert len(started) == 1
    assert 'held by another process' not in capsys.readouterr().out


def test_a_run_a_live_process_holds_is_left_to_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = _the_only_run(tmp_path, monkeypatch)
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import fcntl, sys, time; f = open(sys.argv[1], "a"); '
         'fcntl.flock(f, fcntl.LOCK_EX); print("held", flush=True); time.sleep(60)',
         f'{run.work(tmp_path)}.lock'], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == 'held'

        def never(*args: object, **kwargs: object) -> None:
            raise AssertionError('a run another process holds was started')

        monkeypatch.setattr(long_runs.subprocess, 'run', never)
        assert long_runs.start(tmp_path, 1) == 0
        assert f'{run.label}: held by another process' in capsys.readouterr().out
    finally:
        holder.kill()
        holder.wait()


def test_the_evolver_holds_its_runs_lock_after_its_starter_is_gone(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = _the_only_run(tmp_path, monkeypatch)
    lock = Path(f'{run.work(tmp_path)}.lock')
    real_run = subprocess.run
    seen: list[str] = []

    def evolver(command: list[str], **kwargs: object) -> object:
        # The evolver's process must have the locked file open: a flock lasts as long as any
        # process holds the open file, so then the lock outlives a killed starter. The probe
        # is that process: it has the lock's file among its descriptors, and once it has
        # closed the rest, a fresh open of the file still cannot be locked.
        fds = kwargs.get('pass_fds', ())
        assert isinstance(fds, tuple)
        probe = ('import fcntl, os, sys\nlock = os.stat(sys.argv[1]).st_ino\n'
                 'mine = [int(fd) for fd in sys.argv[2:] if os.fstat(int(fd)).st_ino == lock]\n'
                 'fresh = open(sys.argv[1], "a")\n'
                 'try:\n    fcntl.flock(fresh, fcntl.LOCK_EX | fcntl.LOCK_NB)\n'
                 '    held = False\nexcept BlockingIOError:\n    held = True\n'
                 'print(bool(mine) and held)')
        seen.append(real_run([sys.executable, '-c', probe, str(lock), *map(str, fds)],
                             capture_output=True, text=True, pass_fds=fds).stdout.strip())
        return subprocess.CompletedProcess(command, 0)

    monkeypatch.setattr(long_runs.subprocess, 'run', evolver)
    assert long_runs.start(tmp_path, 1) == 0
    assert seen == ['True']


def test_the_evolver_a_run_gets_is_its_worktrees_not_the_checkouts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A stand-in worktree whose evolver says where it is; the starter runs from the checkout
    # (the tests' working folder), which has an evolver of its own.
    run = _the_only_run(tmp_path, monkeypatch)
    worktree = tmp_path / 'worktree'
    cli = worktree / 'snakebot_ros' / 'cli'
    cli.mkdir(parents=True)
    for package in (cli.parent, cli):
        (package / '__init__.py').write_text('', encoding='utf-8')
    (cli / 'evolver.py').write_text('print("worktree evolver", __file__)\n', encoding='utf-8')
    experiment = dataclasses.replace(run.experiment, worktree=worktree)
    monkeypatch.setattr(long_runs, 'pending',
                        lambda root, only=None: [long_runs.Run(experiment, None, 0)])
    monkeypatch.setattr(long_runs.Run, 'command', lambda self, root: [
        sys.executable, '-m', 'snakebot_ros.cli.evolver', '--help'])
    assert Path.cwd().resolve() != worktree.resolve()
    assert long_runs.start(tmp_path, 1) == 0
    log = Path(f'{run.work(tmp_path)}.log').read_text(encoding='utf-8')
    assert f'worktree evolver {cli / "evolver.py"}' in log, log


def test_a_finished_run_is_diagnosed_under_its_name_in_results(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tests.analyze_support import evolve_tiny

    source = evolve_tiny(tmp_path / 'work' / 'experiment') / 'run_00'
    monkeypatch.setattr(long_runs, 'REPO', tmp_path)
    target = tmp_path / 'results' / 'evolution' / 'paper_ode' / 'run_07'
    long_runs.diagnose(source, target)
    report = json.loads((source / 'diagnostics.json').read_text())
    assert report['run'] == 'results/evolution/paper_ode/run_07'  # not the working folder
    assert report['best_fitness'] == report['recorded_fitness']
    assert_drawn(source / 'diagnostics.png')


def test_a_run_of_code_without_run_json_gets_its_record_from_the_checkpoint(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The frozen commit of paper_ode writes no run.json: the run must still count as finished,
    # and results/ get the record its checkpoint holds.
    from tests.analyze_support import evolve_tiny

    steps = next(e for e in long_runs.EXPERIMENTS if e.name == 'paper_steps')
    run = long_runs.Run(dataclasses.replace(steps, evidence=False), None, 0)
    monkeypatch.setattr(long_runs, 'RESULTS', tmp_path / 'results')
    source = evolve_tiny(run.work(tmp_path)) / 'run_00'
    written = json.loads((source / 'run.json').read_text())
    (source / 'run.json').unlink()
    assert long_runs.finished(source)
    assert long_runs.sync_run(run, tmp_path) == 'finished'
    record = json.loads((run.committed / 'run.json').read_text())
    assert record == written
    assert not (run.committed / long_runs.BUNDLE).exists()


def test_the_experiments_table_names_each_run_by_its_committed_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tests.analyze_support import evolve_tiny

    source = evolve_tiny(tmp_path / 'work' / 'experiment') / 'run_00'
    monkeypatch.setattr(long_runs, 'REPO', tmp_path)
    experiment = tmp_path / 'results' / 'evolution' / 'paper_ode'
    long_runs.diagnose(source, experiment / 'run_03')
    record = json.loads((source / 'diagnostics.json').read_text())
    record['run'] = str(source)  # as records made before the renaming say
    (experiment / 'run_03').mkdir(parents=True)
    (experiment / 'run_03' / 'diagnostics.json').write_text(json.dumps(record))
    long_runs.evidence_tables(experiment)
    rows = json.loads((experiment / 'diagnostics.json').read_text())['runs']
    assert [row['run'] for row in rows] == ['results/evolution/paper_ode/run_03']
    table = (experiment / 'diagnostics.md').read_text()
    assert '`results/evolution/paper_ode/run_03`' in table and str(source) not in table


@pytest.mark.parametrize('checkpointed', [False, True])
def test_a_run_resumes_from_its_checkpoint_and_starts_afresh_without_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, checkpointed: bool) -> None:
    run = _the_only_run(tmp_path, monkeypatch)
    out = run.work(tmp_path)
    (out / 'run_00').mkdir(parents=True)
    (out / 'experiment.json').write_text('{"runs": 1}', encoding='utf-8')
    (out / 'run_00' / 'config.json').write_text('{}', encoding='utf-8')
    if checkpointed:
        (out / 'run_00' / 'checkpoint.json').write_text('{"generation": 3}', encoding='utf-8')
    commands: list[list[str]] = []

    def record(command: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
        # Cut off before its first generation, the folder goes: the evolver would refuse a
        # used folder without --resume. A checkpoint is never thrown away.
        assert out.exists() == checkpointed
        commands.append(command)
        return subprocess.CompletedProcess(command, 0)

    monkeypatch.setattr(long_runs.subprocess, 'run', record)
    assert long_runs.start(tmp_path, 1) == 0
    assert len(commands) == 1 and (commands[0][-1] == '--resume') == checkpointed
    if checkpointed:
        assert json.loads((out / 'run_00' / 'checkpoint.json').read_text()) == {'generation': 3}


def test_the_lock_folder_of_an_earlier_starter_does_not_stop_a_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = _the_only_run(tmp_path, monkeypatch)
    Path(f'{run.work(tmp_path)}.lock').mkdir()  # what the script made before it used flock
    started: list[object] = []
    monkeypatch.setattr(long_runs.subprocess, 'run',
                        lambda *a, **k: started.append(a) or subprocess.CompletedProcess(a, 0))
    assert long_runs.start(tmp_path, 1) == 0
    assert len(started) == 1 and Path(f'{run.work(tmp_path)}.lock').is_file()


def test_the_record_is_copied_before_the_table() -> None:
    # The evolver writes the table, then run.json: copied the other way round, a run that ends
    # during a sync never pairs a short table with a record that says it has ended.
    files = list(long_runs.SMALL_FILES)
    assert files.index('run.json') < files.index('generations.csv')
