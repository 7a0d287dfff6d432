"""Every option checked before any work (issue 32): one line on stderr, exit status 2, nothing
written or run: world seeds (-1 is the nominal world everywhere), ports, contradictory options,
damaged bag metadata."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from snakebot_ros import bags
from snakebot_ros.cli.analyze import main as analyze_main
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES

SIDEWINDER = str(GENOMES / 'sidewinder.json')
QUICK = ['--genome', SIDEWINDER, '--scene', 'open', '--duration', '0.4']


def _evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', *args],
                          capture_output=True, text=True, timeout=300)


def _refused(done: subprocess.CompletedProcess[str], *words: str) -> None:
    assert done.returncode == 2, done.stderr
    assert done.stdout == ''  # no trial was run, nothing printed
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('evaluate: error: '), done.stderr
    for word in words:
        assert word in lines[0], done.stderr


def test_world_minus_one_is_the_nominal_world_as_for_sim_node() -> None:
    nominal = _evaluate(*QUICK, '--json')
    minus_one = _evaluate(*QUICK, '--world', '-1', '--json')
    assert minus_one.returncode == 0, minus_one.stderr
    assert json.loads(minus_one.stdout) == json.loads(nominal.stdout)
    _refused(_evaluate(*QUICK, '--world', '-2'), '--world -2', 'nominal')


def test_perturb_and_world_together_are_refused() -> None:
    _refused(_evaluate(*QUICK, '--perturb', '2', '--world', '3'), '--perturb', '--world')


def test_a_port_out_of_range_is_refused_before_the_trial() -> None:
    _refused(_evaluate(*QUICK, '--foxglove', '99999'), '--foxglove 99999', '65535')
    _refused(_evaluate(*QUICK, '--foxglove', '-3'), '--foxglove -3')


def test_a_busy_port_is_found_before_the_trial() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        _refused(_evaluate(*QUICK, '--foxglove', str(port)), f'--foxglove {port}',
                 'free port')


def test_a_bag_whose_metadata_is_cut_off_is_one_line_naming_the_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = load_genome(SIDEWINDER)
    config = TrialConfig(periods=10, scene='open')
    bag = tmp_path / 'trial'
    bags.write_trial_bag(bag, run_trial(genome, config), genome=genome, config=config)
    metadata = bag / 'metadata.yaml'
    text = metadata.read_text()
    metadata.write_text(text[:len(text) // 2])
    try:
        code = analyze_main([str(bag), '--out', str(tmp_path / 'analysis')])
    except SystemExit as stop:
        code = int(stop.code or 0)
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert str(metadata) in err and 'damaged bag metadata' in err
    assert not (tmp_path / 'analysis').exists()


def test_the_evolver_node_checks_its_port_before_planning(tmp_path: Path) -> None:
    out = tmp_path / 'experiment'
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.ros.evolver_node', '--preset',
                           'quick', '--foxglove', '99999', '--out', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [done.stderr.strip()]
    assert '--foxglove 99999' in done.stderr and 'Traceback' not in done.stderr
    assert not out.exists()


def test_seeds_below_the_nominal_world_are_refused_by_analyze_and_the_launchers(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from snakebot_ros.ros import launching

    out = tmp_path / 'transfer'
    with pytest.raises(SystemExit) as stop:
        analyze_main(['--transfer', SIDEWINDER, '--seed', '-1', '--out', str(out)])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.splitlines() == [err.strip()] and '--seed -1' in err
    assert not out.exists()
    # The launch file and its twin share the arguments' check: -1 is the nominal world.
    assert launching.PairLaunch.from_arguments({'world': '-1'}).world == '-1'
    with pytest.raises(ValueError, match='-1 for the nominal world'):
        launching.PairLaunch.from_arguments({'world': '-2'})


@pytest.mark.parametrize('extra, named', [
    (['--seed', '5'], '--seed'),
    (['--workers', '2'], '--workers'),
    (['--perturb-set', 'model'], '--perturb-set'),
])
def test_an_option_of_perturbed_trials_alone_is_refused_not_ignored(extra: list[str],
                                                                    named: str) -> None:
    _refused(_evaluate(*QUICK, *extra), named, '--perturb')


def test_the_options_of_perturbed_trials_still_go_together() -> None:
    done = _evaluate(*QUICK, '--world', '3', '--perturb-set', 'model', '--json')
    assert done.returncode == 0, done.stderr
    done = _evaluate(*QUICK, '--perturb', '1', '--seed', '2', '--workers', '1', '--json')
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['seeds'] == [2000]
