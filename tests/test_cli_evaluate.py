"""``evaluate`` from a user's seat: summaries, JSON, and clear refusals with exit status 2."""
from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import GENOMES, REPO

GOOD = json.loads((GENOMES / 'sidewinder.json').read_text())


def evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', *args],
                          capture_output=True, text=True, timeout=120)


def test_json_output_is_one_object() -> None:
    done = evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--duration', '1', '--json')
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)  # stdout holds the JSON object and nothing else
    for key in ('fitness', 'distance_cm', 'reached_end', 'wall_contacts'):
        assert key in summary
    # The shipped sidewinder records the open plane it was made for: evaluate replays it there.
    assert summary['periods'] == 25 and summary['scene'] == 'open'


def test_readable_summary() -> None:
    done = evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--duration', '0.4',
                    '--scene', 'open')
    assert done.returncode == 0, done.stderr
    assert 'fitness' in done.stdout and 'cm/s' in done.stdout


def _write(tmp_path: Path, content: object) -> Path:
    path = tmp_path / 'g.json'
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


@pytest.mark.parametrize('content,fragment', [
    ('{not json', 'not JSON'),
    ({k: v for k, v in GOOD.items() if k != 'vertical'}, 'vertical'),
    ({**GOOD, 'horizontal': '(* 2 frobnicate)'}, 'frobnicate'),
    ({**GOOD, 'horizontal': '(sin 1 2)'}, 'horizontal'),
    ({**GOOD, 'horizontal': '(+ adf 1)'}, 'adf'),
    ({**GOOD, 'lrf': {**GOOD['lrf'], 'range_cm': 500}}, 'range_cm'),
    ({**GOOD, 'vertical': '(+ ' * 70 + '1' + ' 1)' * 70}, 'vertical'),
    ({**GOOD, 'horizontal': "__import__('os').system('true')"}, 'horizontal'),
])
def test_bad_genomes_exit_2_with_a_message(tmp_path: Path, content: object,
                                           fragment: str) -> None:
    path = _write(tmp_path, content)
    done = evaluate('--genome', str(path), '--duration', '0.1')
    assert done.returncode == 2
    assert 'Traceback' not in done.stderr
    assert fragment in done.stderr
    assert done.stdout == ''


def test_missing_genome_and_bad_scene(tmp_path: Path) -> None:
    done = evaluate('--genome', str(tmp_path / 'absent.json'))
    assert done.returncode == 2 and 'absent.json' in done.stderr
    scene = tmp_path / 'scene.json'
    scene.write_text('{"format": "snakebot-scene/1", "goal_distance": "far"}')
    done = evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--scene', str(scene))
    assert done.returncode == 2 and 'goal_distance' in done.stderr
    done = evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'moon')
    assert done.returncode == 2 and 'moon' in done.stderr


def test_the_mujoco_engine_is_one_option_away_and_deterministic() -> None:
    args = ['--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--engine',
            'mujoco', '--duration', '4', '--json']
    first, second = (evaluate(*args) for _ in range(2))
    assert first.returncode == 0, first.stderr
    assert first.stdout == second.stdout
    summary = json.loads(first.stdout)
    assert summary['engine'] == 'mujoco' and summary['distance_cm'] > 40
    pybullet = json.loads(evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open',
                              '--duration', '4', '--json').stdout)
    assert pybullet['engine'] == 'pybullet'  # the default, as SPEC 8 asks
    bad = evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--engine', 'bullet3')
    assert bad.returncode == 2 and "unknown engine 'bullet3'" in bad.stderr


def test_a_reader_that_goes_away_gets_no_traceback() -> None:
    # `evaluate ... | head -1`: the pipe closes before the report is written.
    process = subprocess.Popen([sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
                                str(GENOMES / 'sidewinder.json'), '--duration', '0.2'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()
    errors = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141
    assert 'Traceback' not in errors


def test_the_engine_comes_from_the_genomes_provenance_unless_given(tmp_path: Path) -> None:
    genome = _write(tmp_path, {**GOOD, 'provenance': {**GOOD['provenance'], 'engine': 'mujoco'}})
    args = ['--genome', str(genome), '--scene', 'open', '--duration', '0.4']
    told = evaluate(*args, '--json')
    assert told.returncode == 0, told.stderr
    assert json.loads(told.stdout)['engine'] == 'mujoco'
    assert 'genome records' not in told.stderr  # --json keeps the streams quiet
    plain = evaluate(*args)
    assert plain.returncode == 0, plain.stderr
    assert plain.stderr.splitlines() == [
        'evaluate: engine mujoco, as the genome records (--engine to change)']
    assert '(mujoco)' in plain.stdout
    chosen = evaluate(*args, '--engine', 'pybullet', '--json')
    assert chosen.returncode == 0, chosen.stderr
    assert json.loads(chosen.stdout)['engine'] == 'pybullet'
    assert 'genome records' not in chosen.stderr
    # A genome that records no engine runs on PyBullet, without a word about it.
    default = evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open',
                       '--duration', '0.4')
    assert default.returncode == 0, default.stderr
    assert '(pybullet)' in default.stdout and 'genome records' not in default.stderr


SHIPPED_SCENES = sorted(path.stem for path in (REPO / 'snakebot_ros/data/scenes').glob('*.json'))
SHIPPED_SETS = sorted(path.stem for path in
                      (REPO / 'snakebot_ros/data/perturbations').glob('*.json'))


def _help_of(command: str) -> str:
    if command == 'sim_node':
        pytest.importorskip('rclpy')
        from snakebot_ros.ros.sim_node import build_parser
    else:
        build_parser = importlib.import_module(f'snakebot_ros.cli.{command}').build_parser
    return ' '.join(build_parser().format_help().split())  # argparse wraps the lines


@pytest.mark.parametrize('command', ['evaluate', 'evolver', 'analyze', 'sim_node'])
def test_every_shipped_scene_and_perturbation_set_is_in_the_help(command: str) -> None:
    assert len(SHIPPED_SCENES) > 2 and len(SHIPPED_SETS) > 1
    text = _help_of(command)
    for option, shipped in (('--scene SCENE ', SHIPPED_SCENES),
                            ('--perturb-set FILE ', SHIPPED_SETS)):
        start = text.index(option)
        listed = text[start:text.index('JSON file', start)]
        assert [name for name in shipped if f"'{name}'" in listed] == shipped, listed


def test_an_unknown_scene_or_set_is_refused_listing_the_shipped_ones() -> None:
    genome = str(GENOMES / 'sidewinder.json')
    done = evaluate('--genome', genome, '--scene', 'moon', '--duration', '0.1')
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith('evaluate: error: moon: unknown scene')
    assert all(name in lines[0] for name in SHIPPED_SCENES), lines[0]
    done = evaluate('--genome', genome, '--world', '1', '--perturb-set', 'nosuch',
                    '--duration', '0.1')
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith('evaluate: error: nosuch: unknown perturbation set')
    assert all(name in lines[0] for name in SHIPPED_SETS), lines[0]
    done = evaluate('--genome', genome, '--scene', 'moon.json', '--duration', '0.1')
    assert done.returncode == 2 and 'moon.json: no such scene file' in done.stderr
    assert all(name in done.stderr for name in SHIPPED_SCENES)


def test_the_summary_says_what_150_means_in_the_scene() -> None:
    genome = str(GENOMES / 'sidewinder.json')
    done = evaluate('--genome', genome, '--scene', 'open', '--duration', '0.4')
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert '(150 = 7 L of planar displacement in 0.4 s)' in lines[2]
    assert lines[4].split() in (['reached', '7', 'L', 'no'], ['reached', '7', 'L', 'yes'])
    assert 'corridor' not in done.stdout
    done = evaluate('--genome', genome, '--scene', 'open_x', '--duration', '0.4')
    assert '(150 = 7 L of travel along +X in 0.4 s)' in done.stdout, done.stderr
    # The corridor's summary is the paper's: its end, in the paper's 20 s trial.
    from snakebot_ros.cli.evaluate import format_summary
    from snakebot_ros.config import TrialConfig
    from snakebot_ros.genome import load_genome
    from snakebot_ros.scene import load_scene
    from snakebot_ros.sim.trial import run_trial
    config = TrialConfig()
    result = run_trial(load_genome(genome), TrialConfig(periods=5))
    corridor = load_scene('corridor', length_m=config.robot.length_m)
    text = format_summary(result, genome, scene=corridor, config=config)
    assert '(150 = end of the corridor in 20 s)' in text and '\nreached end   no\n' in text
