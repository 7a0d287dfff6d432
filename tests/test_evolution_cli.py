"""The ``evolver`` executable end to end: outputs, kill-and-resume identity, and bad input.

Each case runs the real command in a subprocess with tiny populations and short trials.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial
from snakebot_ros.evolution.config import EVOLUTION_TRIAL

REPO = Path(__file__).resolve().parents[1]
SMALL = ['--population', '6', '--generations', '3', '--trial-periods', '30', '--runs', '2',
         '--seed', '5']
PERIODS = 30


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), *filter(None, [env.get('PYTHONPATH')])])
    return env


def command(*args: str) -> list[str]:
    return [sys.executable, '-m', 'snakebot_ros.cli.evolver', *args]


def evolver(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command(*args), capture_output=True, text=True, timeout=timeout,
                          env=environment(), cwd=REPO, stdin=subprocess.DEVNULL)


def without_seconds(path: Path) -> list[list[str]]:
    lines = [line.split(',') for line in path.read_text().splitlines()]
    keep = [i for i, name in enumerate(lines[0]) if name != 'seconds']
    return [[cells[i] for i in keep] for cells in lines]


def snapshot(directory: Path) -> dict[str, str]:
    return {str(path.relative_to(directory)): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(directory.rglob('*')) if path.is_file()}


@pytest.fixture(scope='module')
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted experiment of two runs, on two workers."""
    out = tmp_path_factory.mktemp('full') / 'experiment'
    result = evolver(*SMALL, '--workers', '2', '--out', str(out))
    assert result.returncode == 0, result.stderr
    return out


def test_an_experiment_writes_its_statistics_and_genomes(finished: Path) -> None:
    for name in ('experiment.json', 'summary.csv', 'summary.json'):
        assert (finished / name).is_file()
    summary = json.loads((finished / 'summary.json').read_text())
    assert summary['runs'] == 2 and summary['successes'] == 0  # 1.2 s trials cannot reach 150
    # The rule is that of these runs of at most 3 generations, not of the paper's 40.
    assert summary['success_rule'] == 'best fitness >= 150 within 3 generations'
    trial = dataclasses.replace(EVOLUTION_TRIAL, periods=PERIODS)
    for run in (0, 1):
        directory = finished / f'run_{run:02d}'
        rows = without_seconds(directory / 'generations.csv')
        assert rows[0] == ['generation', 'best', 'mean', 'median', 'best_size', 'evaluations',
                           'blew_up', 'failed']
        assert [row[0] for row in rows[1:]] == ['0', '1', '2']
        config = json.loads((directory / 'config.json').read_text())
        assert (config['run'], config['seed']) == (run, 5 + run)
        # Which code made the run: this checkout's commit.
        head = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], cwd=REPO,
                              capture_output=True, text=True, check=True).stdout.strip()
        assert config['code'].startswith(f'git {head}')
        assert json.loads((finished / 'experiment.json').read_text())['code'] == config['code']
        for generation in range(3):
            best = load_genome(directory / f'best_gen_{generation:03d}.json')
            assert best.provenance is not None
            recorded = {key: value for key, value in best.provenance.items()
                        if key != 'operators'}  # what made it, for bred genomes
            assert recorded == {'run': run, 'generation': generation, 'seed': 5 + run,
                                'engine': 'mujoco'}
            assert generation > 0 or 'operators' not in best.provenance
            assert best.fitness == pytest.approx(float(rows[1 + generation][1]), abs=1e-6)
        best = load_genome(directory / 'best.json')
        assert best.provenance is not None and best.provenance['seed'] == 5 + run
        # The recorded fitness is that of a real trial of the saved genome.
        assert run_trial(best, trial).fitness == best.fitness
        assert best.fitness == pytest.approx(float(rows[-1][1]), abs=1e-6)
        # The first transfer check: the best genome scored on each other engine, the lower
        # score on top.
        other = json.loads((directory / 'other_engine.json').read_text())
        assert other['evolved_engine'] == 'mujoco' and set(other['engines']) == {'pybullet',
                                                                                 'ode'}
        for engine, score in other['engines'].items():
            assert score['scored_in_evolution'] is False  # single trials on MuJoCo only
            assert score['fitness'] == run_trial(best, on(trial, engine)).fitness
        assert other['fitness'] == min(s['fitness'] for s in other['engines'].values())
        assert other['engines'][other['engine']]['fitness'] == other['fitness']
    assert [set(entry['engines']) for entry in summary['other_engine']] == [{'pybullet',
                                                                             'ode'}] * 2
    # The robust check: the best genome over 8 perturbed worlds, and the success count.
    for run in range(2):
        robust = json.loads((finished / f'run_{run:02d}' / 'robust.json').read_text())
        assert robust['worlds'] == 8 and robust['seeds'][0] == (5 + run) * 1000
        assert robust['robust_success'] is False
        # ... and the same 8 worlds on each other engine.
        best = load_genome(finished / f'run_{run:02d}' / 'best.json')
        world = load_perturbation_set().draw(robust['seeds'][3], trial.robot)
        for engine, elsewhere in robust['other_engines_perturbed'].items():
            assert elsewhere['engine'] == engine and len(elsewhere['fitness']) == 8
            assert elsewhere['fitness'][3] == pytest.approx(run_trial(best, dataclasses.replace(
                on(trial, engine), world=world)).fitness, abs=1e-6)
        assert robust['other_engine_perturbed'] == robust['other_engines_perturbed'][
            robust['other_engine']]
    assert summary['robust_successes'] == 0 and 'median' in summary['robust_success_rule']


def on(trial: TrialConfig, engine: str) -> TrialConfig:
    """``trial`` on another engine."""
    return dataclasses.replace(trial, physics=dataclasses.replace(trial.physics, engine=engine))


def test_plain_log_lines_when_stdout_is_not_a_terminal(tmp_path: Path) -> None:
    result = evolver('--population', '5', '--generations', '2', '--trial-periods', '10',
                     '--workers', '1', '--out', str(tmp_path / 'x'))
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith('run 00 gen')]
    assert len(lines) == 2
    assert all('best' in line and 'mean' in line and 'trials/s' in line and 'left' in line
               for line in lines)
    assert '\x1b[' not in result.stdout  # no terminal control codes in a log
    # No run reached 150: the last line says what to look at and try next.
    last = result.stdout.splitlines()[-1]
    assert last.startswith('evolver: next: watch the best bot with `analyze --genome ')
    assert '--preset paper' in last and 'docs/evolution-and-presets.md' in last


def test_a_killed_experiment_resumes_to_the_identical_result(finished: Path,
                                                             tmp_path: Path) -> None:
    out = tmp_path / 'killed'
    process = subprocess.Popen(command(*SMALL, '--workers', '1', '--out', str(out)),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               stdin=subprocess.DEVNULL, env=environment(), cwd=REPO,
                               start_new_session=True)
    checkpoint = out / 'run_00' / 'checkpoint.json'
    deadline = time.monotonic() + 60
    try:
        while not checkpoint.exists() and process.poll() is None:
            assert time.monotonic() < deadline, 'no checkpoint within a minute'
            time.sleep(0.005)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # its workers, should any be left
        except ProcessLookupError:
            pass
    assert process.returncode == -signal.SIGKILL
    # Killed mid-way: the experiment was not finished.
    assert not (out / 'summary.json').exists()
    assert json.loads(checkpoint.read_text())['stop'] == ''
    result = evolver('--resume', '--out', str(out), '--workers', '2')
    assert result.returncode == 0, result.stderr
    for run in ('run_00', 'run_01'):
        assert (without_seconds(out / run / 'generations.csv')
                == without_seconds(finished / run / 'generations.csv'))
        names = ['best.json', *(f'best_gen_{generation:03d}.json' for generation in range(3))]
        for name in names:
            assert (out / run / name).read_bytes() == (finished / run / name).read_bytes()
    assert without_seconds(out / 'summary.csv') == without_seconds(finished / 'summary.csv')
    assert not list(out.rglob('*.tmp'))  # no half-written file survives


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def check_refused(result: subprocess.CompletedProcess[str], words: str) -> None:
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith('evolver: error: ') and words in lines[0], lines[0]


@pytest.mark.parametrize(('args', 'words'), [
    (['--population', '3'], 'larger than the elite'),
    (['--population', '4'], 'larger than the elite'),
    (['--generations', '0'], '--generations 0'),
    (['--preset', 'fast'], "unknown preset 'fast'"),
    (['--population', 'many'], "invalid int value: 'many'"),
    (['--workers', '0'], '--workers 0'),
    (['--executor', 'mpi'], "unknown executor 'mpi'"),
    (['--max-rate', '0.5'], '--max-rate 0.5: expected 0 (no limit) or 1 to 1000 deg/s'),
    (['--robust', '2', '--perturb-set', 'nosuch'], 'nosuch'),
    (['--robust', '2', '--robust-engines', 'mujoco,bullet3'], "unknown engine 'bullet3'"),
    (['--robust', '1', '--robust-engines', 'mujoco,pybullet'], 'needs --robust 2 or more'),
    (['--robust', '2', '--robust-engines', 'mujoco,mujoco'], 'named twice'),
    (['--robust', '2', '--robust-statistic', 'median'], '--robust-statistic: expected one of'),
    (['--holdout', '-1'], '--holdout -1'),
    (['--holdout', '4', '--holdout-set', 'nosuch'], 'nosuch'),
])
def test_bad_options_are_refused_before_anything_is_written(args: list[str], words: str,
                                                            tmp_path: Path) -> None:
    out = tmp_path / 'new'
    check_refused(evolver(*args, '--out', str(out)), words)
    assert not out.exists()


def test_an_unreachable_ray_cluster_fails_fast(tmp_path: Path) -> None:
    pytest.importorskip('ray')
    out = tmp_path / 'new'
    start = time.monotonic()
    result = evolver('--executor', 'ray', '--ray-address', f'127.0.0.1:{free_port()}',
                     '--out', str(out), timeout=60)
    check_refused(result, 'cannot reach the Ray cluster')
    assert time.monotonic() - start < 30
    assert not out.exists()


def test_another_experiment_in_out_is_never_overwritten(finished: Path) -> None:
    before = snapshot(finished)
    check_refused(evolver('--population', '7', '--out', str(finished)),
                  'already holds another experiment; pass --resume')
    check_refused(evolver(*SMALL, '--out', str(finished)), 'already holds another experiment')
    # Resuming with different options would not continue the same experiment.
    check_refused(evolver('--resume', '--population', '7', '--out', str(finished)),
                  "--population 7 differs from the experiment's 6")
    check_refused(evolver('--resume', '--generations', '0', '--out', str(finished)),
                  '--generations 0 differs')
    assert snapshot(finished) == before
    # Resuming a finished experiment changes nothing but the summary's timing-free content.
    result = evolver('--resume', '--out', str(finished), '--workers', '1')
    assert result.returncode == 0, result.stderr
    after = snapshot(finished)
    assert {k: v for k, v in after.items() if not k.startswith('summary')} == {
        k: v for k, v in before.items() if not k.startswith('summary')}


def test_resume_needs_a_checkpoint(tmp_path: Path) -> None:
    empty = tmp_path / 'empty'
    empty.mkdir()
    check_refused(evolver('--resume', '--out', str(empty)), 'holds no experiment')
    check_refused(evolver('--resume', '--out', str(tmp_path / 'missing')), 'holds no experiment')
    assert not (tmp_path / 'missing').exists()
    started = tmp_path / 'started'
    started.mkdir()
    record = {'format': 'snakebot-evolution/1', 'options': {
        'preset': 'quick', 'runs': 1, 'seed': 0, 'population': 6, 'generations': 2,
        'trial_periods': 10}, 'config': {}}
    (started / 'experiment.json').write_text(json.dumps(record))
    before = snapshot(started)
    check_refused(evolver('--resume', '--out', str(started)), 'holds no checkpoint')
    assert snapshot(started) == before
    other = tmp_path / 'other'
    other.mkdir()
    (other / 'notes.txt').write_text('mine')
    refused = evolver('--out', str(other))
    check_refused(refused, 'already holds files that are not an experiment')
    assert '--resume' not in refused.stderr  # there is nothing to resume
    assert (other / 'notes.txt').read_text() == 'mine'


def test_a_damaged_experiment_is_refused_in_one_line_naming_the_file(
        finished: Path, tmp_path: Path) -> None:
    cut = tmp_path / 'cut'
    shutil.copytree(finished, cut)
    checkpoint = cut / 'run_01' / 'checkpoint.json'
    checkpoint.write_bytes(checkpoint.read_bytes()[:-200])  # it lost its last bytes
    before = snapshot(cut)
    check_refused(evolver('--resume', '--out', str(cut), '--workers', '1'),
                  f'{checkpoint}: damaged checkpoint, not valid JSON')
    checkpoint.write_text('[]')
    check_refused(evolver('--resume', '--out', str(cut), '--workers', '1'),
                  f'{checkpoint}: unreadable checkpoint (not a JSON object)')
    checkpoint.write_text('{"format": "snakebot-evolution-checkpoint/1"}')
    check_refused(evolver('--resume', '--out', str(cut), '--workers', '1'),
                  f"{checkpoint}: damaged checkpoint (no 'run' field)")
    after = snapshot(cut)
    assert after.pop('run_01/checkpoint.json') and before.pop('run_01/checkpoint.json')
    assert after == before  # nothing was written
    mangled = tmp_path / 'mangled'
    shutil.copytree(finished, mangled)
    record = json.loads((mangled / 'experiment.json').read_text())
    record['options']['population'] = 'six'
    (mangled / 'experiment.json').write_text(json.dumps(record))
    before = snapshot(mangled)
    check_refused(evolver('--resume', '--out', str(mangled), '--workers', '1'),
                  f"{mangled / 'experiment.json'} is unreadable (options.population: 'six' is "
                  'not an integer)')
    record['options']['population'] = 3  # fewer than the elite
    (mangled / 'experiment.json').write_text(json.dumps(record))
    check_refused(evolver('--resume', '--out', str(mangled), '--workers', '1'),
                  f"the options recorded in {mangled / 'experiment.json'} cannot run")
    assert {k: v for k, v in snapshot(mangled).items() if k != 'experiment.json'} == {
        k: v for k, v in before.items() if k != 'experiment.json'}


def test_the_plot_of_best_fitness_is_a_png(finished: Path, tmp_path: Path) -> None:
    from snakebot_ros.evolution.plot import plot_best_fitness, read_best
    png = tmp_path / 'best.png'
    plot_best_fitness(finished, png)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    generations, best = read_best(finished / 'run_00' / 'generations.csv')
    assert generations == [0, 1, 2] and best == sorted(best)


def test_a_copy_other_than_the_one_pythonpath_names_is_refused(tmp_path: Path) -> None:
    # PYTHONPATH names a frozen copy, but `python -m` from the checkout imports the checkout:
    # a long run would follow every edit of the working tree. Nothing is written.
    frozen = tmp_path / 'frozen' / 'snakebot_ros'
    frozen.mkdir(parents=True)
    (frozen / '__init__.py').write_text('', encoding='utf-8')
    out = tmp_path / 'out'
    done = subprocess.run(command(*SMALL, '--out', str(out)), capture_output=True, text=True,
                          timeout=120, env={**os.environ, 'PYTHONPATH': str(frozen.parent)},
                          cwd=REPO, stdin=subprocess.DEVNULL)
    assert done.returncode == 2, done.stderr
    assert f'PYTHONPATH names {frozen}' in done.stderr and 'python -P' in done.stderr
    assert not out.exists()
