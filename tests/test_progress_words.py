"""A word where there is a wait: the evolver's re-scoring after its last generation, the
``--resume`` command after Ctrl-C, the benchmarks' progress and time left, where
``evaluate --record`` put the bag, and that ``--ablate-lrf`` held the sensors' terminal at 0.
Everything as a user runs it, with tiny populations and short trials."""
from __future__ import annotations

import io
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from snakebot_ros.evolution.progress import Countdown
from tests.conftest import GENOMES, REPO

TINY = ['--population', '5', '--generations', '2', '--trial-periods', '10', '--runs', '1',
        '--workers', '1']


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), *filter(None, [env.get('PYTHONPATH')])])
    return env


def _evolver(*args: str) -> list[str]:
    return [sys.executable, '-m', 'snakebot_ros.cli.evolver', *args]


def test_the_evolver_says_what_it_scores_after_the_last_generation(tmp_path: Path) -> None:
    done = subprocess.run(_evolver(*TINY, '--out', str(tmp_path / 'x')), capture_output=True,
                          text=True, cwd=REPO, env=_env(), timeout=300,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    last_generation = max(i for i, line in enumerate(lines) if line.startswith('run 00 gen'))
    after = lines[last_generation + 1:]
    assert after[0].startswith('evolver: run 00: scoring the best (fitness ')
    assert after[0].endswith('on mujoco) on pybullet and ode, one nominal trial each')
    assert after[1] == ("evolver: run 00: scoring the best in 8 perturbed worlds of the "
                        "'default' set on mujoco, pybullet, ode (24 trials)")
    assert 'reached' in after[2]
    # A resumed, finished experiment does no such work again, and says none.
    again = subprocess.run(_evolver('--out', str(tmp_path / 'x'), '--resume'),
                           capture_output=True, text=True, cwd=REPO, env=_env(), timeout=300,
                           stdin=subprocess.DEVNULL)
    assert again.returncode == 0, again.stderr
    assert 'scoring the best' not in again.stdout


def _ctrl_c_as_in_a_terminal() -> None:
    # A pytest-xdist worker ignores SIGINT, and a child inherits an ignored signal (Python
    # then installs no KeyboardInterrupt for it): give the evolver a terminal's default.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_prints_the_command_that_resumes(tmp_path: Path) -> None:
    out = tmp_path / 'stopped'
    # Many generations of a tiny run: the interrupt comes well before the end.
    process = subprocess.Popen(
        _evolver('--population', '5', '--generations', '60', '--trial-periods', '10',
                 '--runs', '2', '--workers', '1', '--out', str(out)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=_env(),
        stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=_ctrl_c_as_in_a_terminal)
    try:
        assert process.stdout is not None
        for line in process.stdout:
            if line.startswith('run 00 gen 001'):
                break
        os.killpg(process.pid, signal.SIGINT)  # Ctrl-C reaches the whole group
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, err
    lines = err.splitlines()
    hint = lines.index('evolver: interrupted; the generations written are kept. Resume with:')
    resume = lines[hint + 1].strip()
    assert shlex.split(resume) == _evolver('--out', str(out), '--resume', '--workers', '1')
    assert 'Traceback' not in err
    # The command does what it says: the experiment goes on to its end.
    done = subprocess.run(shlex.split(resume), capture_output=True, text=True, cwd=REPO,
                          env=_env(), timeout=600, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert (out / 'summary.json').is_file() and 'resuming 2 run(s)' in done.stdout


def test_ctrl_c_before_the_first_generation_says_there_is_nothing_to_resume(
        tmp_path: Path) -> None:
    from snakebot_ros.cli.evolver import build_parser, interrupted_hint

    args = build_parser().parse_args(['--out', str(tmp_path / 'new')])
    assert interrupted_hint(args) == (
        'evolver: interrupted before the first generation was written: nothing to resume; '
        f'remove {tmp_path / "new"} and start again')


def test_a_countdown_tells_the_time_left_by_the_weights_done() -> None:
    stream = io.StringIO()
    countdown = Countdown('bench', [1.0, 3.0], stream=stream)
    assert countdown.left_s() is None
    time.sleep(0.2)
    countdown.step('first')
    left = countdown.left_s()
    assert left is not None and 0.55 < left < 1.2  # three times the first step's 0.2 s
    countdown.step('second')
    lines = stream.getvalue().splitlines()
    assert re.fullmatch(r'bench: \[1/2\] first \(0:00:00 so far, about 0:00:01 left\)',
                        lines[0]), lines
    assert lines[1].startswith('bench: [2/2] second (') and lines[1].endswith(
        'about 0:00:00 left)')


def test_a_benchmark_prints_its_plan_and_a_line_per_measurement() -> None:
    done = subprocess.run([sys.executable, 'benchmarks/trial_speed.py', '--repeat', '1',
                           '--random', '0'],
                          capture_output=True, text=True, cwd=REPO, env=_env(), timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith('trial_speed: ')]
    assert lines[0] == ('trial_speed: 6 measurements (1 repeats x 2 genome groups x 3 engines), '
                        'each three trials a genome; the time left follows each one')
    steps = lines[1:]
    assert [line.split(']')[0] for line in steps] == [f'trial_speed: [{k}/6' for k in
                                                       range(1, 7)]
    assert steps[0].startswith('trial_speed: [1/6] repeat 1, sidewinder (open loop), pybullet (')
    assert all(re.search(r'so far, about \d:\d\d:\d\d left\)$', line) for line in steps)
    assert 'trial_speed' not in done.stdout and 'MuJoCo / PyBullet' in done.stdout


def test_make_bench_announces_its_length_and_each_benchmark() -> None:
    done = subprocess.run(['make', '-n', 'bench'], capture_output=True, text=True, cwd=REPO,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert ('make bench: 3 benchmarks (trial_speed evolution_throughput ros_lockstep), about 4 '
            'min on two idle cores') in done.stdout
    assert 'make bench: [$n/3] benchmarks/$name.py' in done.stdout


def _evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
                           str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--duration',
                           '0.4', *args], capture_output=True, text=True, cwd=REPO,
                          timeout=300)


def test_evaluate_says_where_the_bag_went_and_that_the_lrf_was_held_at_0(
        tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    done = _evaluate('--record', str(bag))
    assert done.returncode == 0, done.stderr
    assert (f'evaluate: trial recorded in the bag {bag} (rosbag2, MCAP): `analyze {bag}` draws '
            'it') in done.stderr.splitlines()
    assert (bag / 'metadata.yaml').is_file()
    done = _evaluate('--ablate-lrf', '--json')
    assert done.returncode == 0, done.stderr
    json.loads(done.stdout)  # stdout stays one JSON object
    assert ("evaluate: --ablate-lrf: the expressions' lrf terminal is held at 0 in this trial "
            '(the sensors still fire and are recorded)') in done.stderr.splitlines()
    assert 'held at 0' not in _evaluate().stderr
