"""scripts/world_paths.py: a genome's paths in perturbed worlds on both engines."""
from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import pytest

from tests.conftest import load_script
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.perturb import load_perturbation_set, world_seeds
from snakebot_ros.sim.robust import perturbed_trials
from snakebot_ros.sim.trial import run_trial

ROOT = Path(__file__).resolve().parents[1]
GENOME = ROOT / 'genomes' / 'sidewinder.json'


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('world_paths')


def test_paths_are_the_trials_of_each_world_on_each_engine(script: ModuleType,
                                                           tmp_path: Path) -> None:
    genome = load_genome(GENOME)
    perturbations = load_perturbation_set('default')
    seeds = world_seeds(3, 2)
    found = script.paths(genome, 'open', ['mujoco', 'pybullet'], perturbations, seeds, 2,
                         duration_s=1.0)
    assert list(found) == ['mujoco', 'pybullet']
    for engine, trials in found.items():
        assert [t['world'] for t in trials] == ['nominal', *seeds]
        base = TrialConfig(scene='open', periods=25, physics=PhysicsConfig(engine=engine))
        for trial, config in zip(trials, [base, *perturbed_trials(base, perturbations, seeds)],
                                 strict=True):
            result = run_trial(genome, config)
            assert trial['fitness'] == result.fitness
            assert result.trace is not None
            assert (trial['com'] == result.trace.com[:, :2]).all()
            assert trial['final'].shape == (15, 2)
    png = tmp_path / 'paths.png'
    script.draw(found, script.load_scene('open', length_m=TrialConfig().robot.length_m),
                'test', png)
    assert png.stat().st_size > 10_000


def test_the_command_line_writes_the_picture_and_the_scores(script: ModuleType,
                                                            tmp_path: Path) -> None:
    png = tmp_path / 'out' / 'paths.png'
    args = ['--genome', str(GENOME), '--scene', 'open', '--worlds', '1', '--engines', 'mujoco',
            '--duration', '0.4', '--workers', '1', '--out', str(png)]
    assert script.main(args) == 0
    record = json.loads(png.with_suffix('.json').read_text(encoding='utf-8'))
    assert [t['world'] for t in record['engines']['mujoco']] == ['nominal', 0]
    before = png.read_bytes()
    assert script.main(args) == 2  # an existing picture is not overwritten
    assert png.read_bytes() == before


@pytest.mark.parametrize(('args', 'words'), [
    (['--genome', 'nosuch.json'], 'no such genome file'),
    (['--genome', str(GENOME), '--engines', 'bullet3'], '--engines'),
    (['--genome', str(GENOME), '--perturb-set', 'nosuch'], 'nosuch'),
    (['--genome', str(GENOME), '--worlds', '-1'], '--worlds -1'),
    (['--genome', str(GENOME), '--seed', '-1'], '--seed -1'),
    (['--genome', str(GENOME), '--workers', '0'], '--workers 0'),
])
def test_bad_input_is_refused_with_status_2(script: ModuleType, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str],
                                            args: list[str], words: str) -> None:
    png = tmp_path / 'paths.png'
    assert script.main([*args, '--out', str(png)]) == 2
    assert words in capsys.readouterr().err
    assert not png.exists()
