"""``analyze --paths``: a genome's paths in perturbed worlds on several engines."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from snakebot_ros.analysis.world_paths import draw, paths
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.perturb import load_perturbation_set, world_seeds
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.robust import perturbed_trials
from snakebot_ros.sim.trial import run_trial
from tests.analyze_support import analyze, refused
from tests.conftest import GENOMES

GENOME = GENOMES / 'sidewinder.json'


def test_paths_are_the_trials_of_each_world_on_each_engine(tmp_path: Path) -> None:
    genome = load_genome(GENOME)
    perturbations = load_perturbation_set('default')
    seeds = world_seeds(3, 2)
    base = TrialConfig(scene='open', periods=25)
    found = paths(genome, base, ['mujoco', 'pybullet'], perturbations, seeds, 2)
    assert list(found) == ['mujoco', 'pybullet']
    for engine, trials in found.items():
        assert [t['world'] for t in trials] == ['nominal', *seeds]
        nominal = dataclasses.replace(base, physics=PhysicsConfig(engine=engine))
        for trial, config in zip(trials, [nominal, *perturbed_trials(nominal, perturbations,
                                                                     seeds)], strict=True):
            result = run_trial(genome, config)
            assert trial['fitness'] == result.fitness
            assert result.trace is not None
            assert (trial['com'] == result.trace.com[:, :2]).all()
            assert trial['final'].shape == (15, 2)
    png = tmp_path / 'paths.png'
    draw(found, load_scene('open', length_m=base.robot.length_m), 'test', png)
    assert png.stat().st_size > 10_000


def test_the_command_line_writes_the_picture_and_the_scores(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / 'out' / 'paths.png'
    argv = ['--paths', str(GENOME), '--scene', 'open', '--worlds', '1', '--engines', 'mujoco',
            '--duration', '0.4', '--workers', '1', '--out', str(png)]
    code, printed, err = analyze(argv, capsys)
    assert code == 0, err
    record = json.loads(png.with_suffix('.json').read_text(encoding='utf-8'))
    assert [t['world'] for t in record['engines']['mujoco']] == ['nominal', 0]
    assert record['scene'] == 'open' and record['seeds'] == [0]
    assert printed.startswith('mujoco: nominal ') and png.stat().st_size > 10_000
    before = png.read_bytes()
    refused(argv, capsys, str(png), 'exists')  # an existing picture is not overwritten
    assert png.read_bytes() == before


@pytest.mark.parametrize(('args', 'words'), [
    (['--paths', 'nosuch.json'], 'no such genome file'),
    (['--paths', str(GENOME), '--engines', 'bullet3'], '--engines'),
    (['--paths', str(GENOME), '--perturb-set', 'nosuch'], 'nosuch'),
    (['--paths', str(GENOME), '--scene', 'nosuch'], 'nosuch'),
    (['--paths', str(GENOME), '--worlds', '-1'], '--worlds -1'),
    (['--paths', str(GENOME), '--seed', '-1'], '--seed -1'),
    (['--paths', str(GENOME), '--workers', '0'], '--workers 0'),
    (['--paths', str(GENOME), '--genome', str(GENOME)], '--genome'),
    (['--transfer', str(GENOME), '--engines', 'mujoco'], '--engines goes with --paths'),
    (['--paths', str(GENOME), '--transfer', str(GENOME)], '--transfer and --paths'),
])
def test_bad_input_is_refused_with_status_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            args: list[str], words: str) -> None:
    png = tmp_path / 'paths.png'
    refused([*args, '--out', str(png)], capsys, words)
    assert not png.exists()


def test_only_a_png_is_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refused(['--paths', str(GENOME), '--out', str(tmp_path / 'paths.txt')], capsys, '.png')
    assert not list(tmp_path.iterdir())
