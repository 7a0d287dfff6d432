#!/usr/bin/env python3
"""Keep the long experiments of ``results/evolution/`` going across sessions on this machine.

Eight committed experiments take more CPU than one session has: the paper preset on ODE
(``paper_ode``, 20 runs of 200 x 40), the readings screen on MuJoCo (``screen_mujoco``,
6 arms of 10 runs of 100 x 20), the screen's best reading at full scale (``paper_steps``,
20 runs of 200 x 40 on MuJoCo), the path-length reading (``paper_path_ode``, 20 runs of
200 x 40 on ODE; ``paper_path_mujoco``, 10 runs of 100 x 20 on MuJoCo), the steered
controller's searches (``steered_search`` and ``steered_search_fast``, 5 CMA-ES seeds of 300
candidates each, from two start gaits) and the GP with the
wall estimator's terminals (``paper_walls``, 10 runs of 200 x 40 on MuJoCo). Each runs in a
frozen worktree of the commit that made its first runs, so that every run of an experiment
comes from the same code. A run is a pure function of its configuration and seed, so run K
of an experiment is made as a one-run experiment of seed K (``evolver --runs 1 --seed K
...``) in ``WORK/EXPERIMENT/[ARM/]seed_KK``;
that is what lets a session start the unfinished runs without the checkpoints of the finished
ones.

    scripts/long_runs.py status              # what is finished, under way, not started
    scripts/long_runs.py restore             # worktrees, and the committed resume bundles
    nohup scripts/long_runs.py start &       # every unfinished run, SLOTS at a time
    nohup scripts/long_runs.py start --only paper_steps --slots 1 &   # one experiment's
    scripts/long_runs.py sync                # small files (and resume bundles) into results/

``sync`` copies a run's small files into ``results/evolution/EXPERIMENT/[ARM/]run_KK`` after
checking that the generations already committed there are the first generations of the new
run, column for column (the wall time aside): a one-run experiment that did not repeat what
was committed is refused (exit 2) and nothing is copied. A run still under way also leaves
``resume.tar.gz`` there (its experiment record, checkpoint and best-of-generation files, tens
of kB), because nothing outside the checkout survives from one session to the next here;
``restore`` unpacks it into the working folder and ``start`` resumes from it. A finished run's
bundle is removed. Then ``sync`` remakes each experiment's tables and the seed-for-seed
comparison of the full-scale experiments (``results/evolution/full_scale``).
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import io
import itertools
import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / 'results' / 'evolution'
WORK = Path('/work/runs')
PYTHON = REPO / '.venv' / 'bin' / 'python'
ANALYZE = REPO / '.venv' / 'bin' / 'analyze'
SMALL_FILES = ('run.json', 'best.json', 'config.json', 'generations.csv', 'other_engine.json',
               'robust.json', 'diagnostics.json', 'diagnostics.png', 'ablation_ode.json',
               'ablation_mujoco.json', 'ablation_pybullet.json')
"""In the order they are copied: ``run.json`` before ``generations.csv``, the reverse of the
order the evolver writes them, so that a run copied as it ends never pairs a short table with a
record that says it has ended."""
BUNDLE = 'resume.tar.gz'
FULL_SCALE = ('paper', 'paper_ode', 'paper_steps')
"""The full-scale experiments (20 runs of 200 x 40, seeds 0 to 19), compared seed for seed with
the first by ``analyze --compare`` into ``results/evolution/FULL_SCALE_OUT`` at every sync."""
FULL_SCALE_OUT = 'full_scale'


@dataclass(frozen=True)
class Experiment:
    name: str
    commit: str
    worktree: Path
    args: tuple[str, ...]
    runs: int
    arms: dict[str, tuple[str, ...]] | None = None
    nice: int = 0
    evidence: bool = False
    """Whether a finished run is diagnosed (``analyze --diagnose``, which reads its checkpoint
    and best-of-generation files) in its working folder before it is copied, and its sensors
    ablated (``analyze --ablation``) once copied; the experiment's two tables are then made
    from the runs' records."""


EXPERIMENTS = (
    Experiment('screen_mujoco', 'ed17845', Path('/work/wt-screen'),
               ('--preset', 'paper', '--engine', 'mujoco', '--population', '100',
                '--generations', '20', '--workers', '1'), 10,
               arms={'faithful': (), 'time_steps': ('--time-unit', 'step'),
                     'mutation_per_node': ('--mutation-per', 'node'),
                     'mating_pool': ('--selection', 'mating_pool'),
                     'generation_gap': ('--selection', 'generation_gap'),
                     'incremental': ('--open-stage', '6')}),
    Experiment('paper_ode', '58d1ff5', Path('/work/wt-ode-paper'),
               ('--preset', 'paper', '--engine', 'ode', '--workers', '1'), 20, nice=5,
               evidence=True),
    Experiment('paper_steps', '9d93ada', Path('/work/wt-paper-steps'),
               ('--preset', 'paper_steps', '--engine', 'mujoco', '--workers', '1'), 20,
               evidence=True),
    # Issue 31: the paper's experiment under the path-length reading on its engine, and the
    # cross-check on MuJoCo at the readings screen's scale.
    Experiment('paper_path_ode', '411484f', Path('/work/wt-path-runs'),
               ('--preset', 'paper_path', '--engine', 'ode', '--workers', '1'), 20,
               evidence=True),
    Experiment('paper_path_mujoco', '411484f', Path('/work/wt-path-runs'),
               ('--preset', 'paper_path', '--engine', 'mujoco', '--population', '100',
                '--generations', '20', '--workers', '1'), 10, evidence=True),
    # Issue 33: CMA-ES over the steered family with the wall estimator in the loop, from the
    # wall estimator's steered gait, scored by the worse engine's mean over 2 MuJoCo and 2
    # PyBullet worlds of the 'corridors' set (other widths and bends), fresh each generation.
    Experiment('steered_search', 'e20b2dc', Path('/work/wt-steered-runs'),
               ('--method', 'cmaes', '--family', 'steered', '--start-from',
                'results/wall_estimator/steered.json', '--scene', 'corridor', '--budget', '300',
                '--sigma0', '0.06', '--robust', '4', '--perturb-set', 'corridors',
                '--robust-engines', 'mujoco,pybullet', '--robust-statistic', 'engine_min',
                '--workers', '1'), 5),
    # The same search from the open plane's fastest robust gait (27.7 cm/s on MuJoCo's open
    # plane against 22.8 for the gait above; 179 along +X without walls) under the same
    # estimator, gains and levers, with a rate limit of 100 deg/s.
    Experiment('steered_search_fast', '3f33bf7', Path('/work/wt-steered-fast-runs'),
               ('--method', 'cmaes', '--family', 'steered', '--start-from',
                'results/evolution/steered_search_fast/start.json', '--scene', 'corridor',
                '--budget', '300', '--sigma0', '0.06', '--robust', '4', '--perturb-set',
                'corridors', '--robust-engines', 'mujoco,pybullet', '--robust-statistic',
                'engine_min', '--workers', '1'), 5),
    # Issue 33's GP arm: the paper's experiment with the wall estimator's offset and heading
    # as two more terminals, 10 runs at the paper's budget on MuJoCo.
    Experiment('paper_walls', 'ddeb366', Path('/work/wt-walls-runs'),
               ('--preset', 'paper_walls', '--engine', 'mujoco', '--workers', '1'), 10,
               evidence=True),
)


@dataclass(frozen=True)
class Run:
    experiment: Experiment
    arm: str | None
    seed: int

    @property
    def label(self) -> str:
        return '/'.join(p for p in (self.experiment.name, self.arm, f'run_{self.seed:02d}') if p)

    @property
    def committed(self) -> Path:
        base = RESULTS / self.experiment.name
        return (base / self.arm if self.arm else base) / f'run_{self.seed:02d}'

    def work(self, root: Path) -> Path:
        base = root / self.experiment.name
        return (base / self.arm if self.arm else base) / f'seed_{self.seed:02d}'

    def started(self, root: Path) -> bool:
        """Whether the run has a checkpoint to resume from (its first generation is done)."""
        return (self.work(root) / 'run_00' / 'checkpoint.json').is_file()

    def command(self, root: Path) -> list[str]:
        extra = self.experiment.arms[self.arm] if self.arm and self.experiment.arms else ()
        out = self.work(root)
        resume = ['--resume'] if self.started(root) else []
        return [str(PYTHON), '-m', 'snakebot_ros.cli.evolver', '--runs', '1', '--seed',
                str(self.seed), *self.experiment.args, *extra, '--out', str(out), *resume]


def all_runs() -> Iterator[Run]:
    """Every run, the arms of an experiment interleaved seed by seed (so that they stay level)."""
    for experiment in EXPERIMENTS:
        for seed in range(experiment.runs):
            for arm in (experiment.arms or {None: ()}):
                yield Run(experiment, arm, seed)


def run_record(folder: Path) -> dict[str, Any] | None:
    """The run's status: its ``run.json``, or, from code older than ``run.json`` (the frozen
    commit of ``paper_ode``), the same fields from its checkpoint; None without either, or
    with one that is damaged."""
    from snakebot_ros.evolution.config import ConfigError
    from snakebot_ros.evolution.run import read_run_record
    try:
        return read_run_record(folder)
    except ConfigError:  # a damaged record is no evidence that the run ended
        return None


def finished(folder: Path) -> bool:
    """Whether ``folder`` holds a run record that says the run stopped, and the last file the
    evolver writes for an ended run (``robust.json``, after ``run.json`` and
    ``other_engine.json``): a sync between the two must not take the run for finished."""
    record = run_record(folder)
    return bool(record and record.get('stop')) and (folder / 'robust.json').is_file()


class SyncError(Exception):
    pass


def _rows(path: Path) -> list[list[str]]:
    lines = path.read_text(encoding='utf-8').splitlines()
    header = lines[0].split(',')
    keep = [i for i, name in enumerate(header) if name != 'seconds']
    return [[cells[i] for i in keep] for cells in (line.split(',') for line in lines)]


def check_prefix(committed: Path, new: Path) -> None:
    """The committed generations must be the first generations of the new run."""
    if not committed.is_file():
        return
    old, fresh = _rows(committed), _rows(new)
    if len(fresh) < len(old):
        return  # the new run has not caught up yet: checked at a later sync
    for number, (a, b) in enumerate(zip(old, fresh, strict=False)):
        if a != b:
            raise SyncError(f'{new}: line {number + 1} is {",".join(b)}, but the committed '
                            f'{committed} has {",".join(a)}: not the same run')


def bundle(folder: Path) -> bytes:
    """The resume state of a one-run experiment folder, as a gzipped tar."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode='w:gz') as tar:
        for path in sorted([folder / 'experiment.json', *sorted((folder / 'run_00').iterdir())]):
            if path.is_file():
                info = tar.gettarinfo(str(path), arcname=str(path.relative_to(folder)))
                info.mtime, info.uid, info.gid, info.uname, info.gname = 0, 0, 0, '', ''
                with path.open('rb') as handle:
                    tar.addfile(info, handle)
    return buffer.getvalue()


def sync_run(run: Run, root: Path) -> str | None:
    """Copy one run's small files into results/; what was done, or None if nothing to do."""
    source = run.work(root) / 'run_00'
    if not (source / 'generations.csv').is_file():
        return None
    target = run.committed
    check_prefix(target / 'generations.csv', source / 'generations.csv')
    done = finished(source)
    if done and run.experiment.evidence and not (source / 'diagnostics.json').is_file():
        diagnose(source, target)
    target.mkdir(parents=True, exist_ok=True)
    if not (source / 'run.json').is_file():  # code that writes none: from the checkpoint
        from snakebot_ros.files import write_json
        record = run_record(source)
        if record is not None:
            write_json(target / 'run.json', record)
    for name in SMALL_FILES:
        if (source / name).is_file():
            shutil.copyfile(source / name, target / name)
    if done:
        (target / BUNDLE).unlink(missing_ok=True)
    else:
        (target / BUNDLE).write_bytes(bundle(run.work(root)))
    if done and run.experiment.evidence and not list(target.glob('ablation_*.json')):
        subprocess.run([str(ANALYZE), '--ablation', str(target.relative_to(REPO))],
                       check=True, stdout=subprocess.DEVNULL, cwd=REPO)
    return 'finished' if done else 'under way'


def sync(root: Path) -> int:
    try:
        for run in all_runs():
            state = sync_run(run, root)
            if state:
                print(f'{run.label}: {state}')
    except SyncError as error:
        print(f'long_runs sync: {error}', file=sys.stderr)
        return 2
    for experiment in EXPERIMENTS:
        if experiment.evidence:
            evidence_tables(RESULTS / experiment.name)
        if experiment.arms:
            subprocess.run([str(ANALYZE), '--screen', committed(experiment.name)],
                           check=True, stdout=subprocess.DEVNULL, cwd=REPO)
        elif list((RESULTS / experiment.name).glob('run_*')):
            subprocess.run([str(ANALYZE), '--table', committed(experiment.name)],
                           check=True, stdout=subprocess.DEVNULL, cwd=REPO)
    subprocess.run([str(ANALYZE), '--compare', *map(committed, FULL_SCALE), '--out',
                    committed(FULL_SCALE_OUT)], check=True, stdout=subprocess.DEVNULL, cwd=REPO)
    return 0


def committed(name: str) -> str:
    """An experiment's folder as the tables it makes name it: relative to the checkout."""
    return str((RESULTS / name).relative_to(REPO))


def diagnose(source: Path, target: Path) -> None:
    """``analyze --diagnose`` of a finished run in its working folder (which holds the
    checkpoint and best-of-generation files it reads), the run named by its folder in results/
    rather than by the working folder of this machine."""
    from snakebot_ros.analysis import diagnostics

    diagnosis = diagnostics.diagnose(source)
    diagnosis.report['run'] = str(target.relative_to(REPO))
    diagnostics.write_run(diagnosis, source)


def evidence_tables(experiment: Path) -> None:
    """The experiment's ``diagnostics.md``/``.json`` and ``ablation.md``/``.json`` from its
    runs' records (``diagnostics.json``, ``ablation_ENGINE.json``), each row named by the
    committed folder its record sits in: records made before runs were diagnosed under their
    results/ name still carry the working folder of the machine that made them."""
    from snakebot_ros.analysis import ablation, diagnostics
    from snakebot_ros.files import write_report
    for module, pattern, command in (
            (diagnostics, f'run_*/{diagnostics.JSON_FILE}',
             'analyze --diagnose WORKING_FOLDER/run_00 of each run, scripts/long_runs.py sync'),
            (ablation, 'run_*/ablation_*.json',
             f'analyze --ablation {experiment.relative_to(REPO)}/run_XX of each run, '
             'scripts/long_runs.py sync')):
        rows = [{**json.loads(path.read_text(encoding='utf-8')),
                 'run': str(path.parent.relative_to(REPO))}
                for path in sorted(experiment.glob(pattern))]
        if rows:
            write_report(experiment, module.TABLE_FILE, module.table_lines(rows, command),
                         module.JSON_FILE, {'command': command, 'runs': rows})


def restore(root: Path) -> int:
    for experiment in EXPERIMENTS:
        if not experiment.worktree.exists():
            subprocess.run(['git', '-C', str(REPO), 'worktree', 'add', '--detach',
                            str(experiment.worktree), experiment.commit], check=True)
        if not list((experiment.worktree / 'snakebot_ros' / 'physics').glob('_odesim*.so')):
            subprocess.run([str(PYTHON), 'setup.py', 'build_ext', '--inplace'],
                           cwd=experiment.worktree, check=True, stdout=subprocess.DEVNULL)
    for run in all_runs():
        packed = run.committed / BUNDLE
        out = run.work(root)
        if packed.is_file() and not (out / 'experiment.json').is_file():
            out.mkdir(parents=True, exist_ok=True)
            with tarfile.open(packed, 'r:gz') as tar:
                tar.extractall(out, filter='data')
            print(f'{run.label}: restored into {out}')
    return 0


def pending(root: Path, only: str | None = None) -> list[Run]:
    """The unfinished runs, the experiments taking turns (so that each one goes on)."""
    queues = [[run for run in all_runs() if run.experiment == experiment
               and not finished(run.committed) and not finished(run.work(root) / 'run_00')]
              for experiment in EXPERIMENTS if only is None or experiment.name == only]
    return [run for turn in itertools.zip_longest(*queues) for run in turn if run is not None]


def start(root: Path, slots: int, only: str | None = None) -> int:
    """Every unfinished run (of ``only``, if given), ``slots`` at a time, the experiments
    taking turns; a log per run. A run another live process holds (an ``flock`` on its
    ``.lock`` file) is left to it; a lock left by a process that died holds nothing."""
    runs = pending(root, only)
    print(f'{len(runs)} run(s) to go', flush=True)

    def go(run: Run) -> None:
        out = run.work(root)
        out.parent.mkdir(parents=True, exist_ok=True)
        # flock, not a marker file: the kernel lets go when the holder dies, so a session
        # cut off mid-run leaves no stale lock behind. The evolver inherits the lock, so a
        # starter killed while its runs go on does not free them for a second starter.
        lock_path = Path(f'{out}.lock')
        if lock_path.is_dir():  # the marker folder of an earlier version of this script
            with contextlib.suppress(FileNotFoundError):  # or another starter's doing
                lock_path.rmdir()
        with open(lock_path, 'a', encoding='utf-8') as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                print(f'{run.label}: held by another process ({lock.name})', flush=True)
                return
            if finished(out / 'run_00') or finished(run.committed):  # by another starter
                print(f'{run.label}: finished already', flush=True)
                return
            if out.exists() and not run.started(root):
                shutil.rmtree(out)  # cut off before its first generation: nothing to keep
            print(f'{time.strftime("%H:%M:%S")} start {run.label}', flush=True)
            # The worktree's code, whatever folder the starter runs in: `python -m` puts its
            # working folder first on the import path, ahead of PYTHONPATH.
            env = {**os.environ, 'PYTHONPATH': str(run.experiment.worktree)}
            with open(f'{out}.log', 'a', encoding='utf-8') as log:
                code = subprocess.run(['nice', '-n', str(run.experiment.nice),
                                       *run.command(root)], stdout=log,
                                      stderr=subprocess.STDOUT, env=env,
                                      cwd=run.experiment.worktree,
                                      pass_fds=(lock.fileno(),)).returncode
            print(f'{time.strftime("%H:%M:%S")} end {run.label} (exit {code})', flush=True)

    with ThreadPoolExecutor(slots) as pool:
        list(pool.map(go, runs))
    return 0


def status(root: Path) -> int:
    for run in all_runs():
        if finished(run.committed):
            state = 'finished'
        elif (run.work(root) / 'run_00' / 'generations.csv').is_file():
            rows = len(_rows(run.work(root) / 'run_00' / 'generations.csv')) - 1
            state = f'under way ({rows} generations)'
        elif (run.committed / BUNDLE).is_file():
            state = 'to restore'
        else:
            state = 'not started'
        print(f'{run.label}: {state}')
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('action', choices=('status', 'restore', 'start', 'sync'))
    parser.add_argument('--work', type=Path, default=WORK, help='working folder (checkpoints)')
    parser.add_argument('--slots', type=int, default=4, help='runs at a time (start)')
    parser.add_argument('--only', choices=[e.name for e in EXPERIMENTS], default=None,
                        help='start the runs of this experiment only')
    options = parser.parse_args(argv)
    if options.action == 'start':
        return start(options.work, options.slots, options.only)
    return {'status': status, 'restore': restore, 'sync': sync}[options.action](options.work)


if __name__ == '__main__':
    sys.exit(main())
