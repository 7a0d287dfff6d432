"""scripts/sensor_firing.py: whether an evolved bot's range finders ever fire."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import ModuleType

import pytest

from tests.conftest import load_script
from snakebot_ros.genome import LrfGenes, load_genome, save_genome

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def script() -> ModuleType:
    return load_script('sensor_firing')


def test_a_firing_angle_the_lifting_joints_never_reach_never_fires(script: ModuleType,
                                                                   tmp_path: Path) -> None:
    shipped = load_genome(ROOT / 'genomes' / 'sidewinder.json')
    paths = []
    # The shipped sidewinder lifts its joints by at most 0.5 rad (29 degrees).
    for threshold in (0.0, 50.0):
        genome = dataclasses.replace(shipped, lrf=LrfGenes(shipped.lrf.orientation_deg,
                                                           shipped.lrf.range_cm, threshold))
        paths.append(tmp_path / f'threshold_{threshold:g}.json')
        save_genome(genome, paths[-1])
    out = tmp_path / 'out'
    assert script.main([*map(str, paths), '--duration', '3', '--out', str(out)]) == 0
    low, high = json.loads((out / 'sensor_firing.json').read_text())['genomes']
    assert low['sensors_fired'] == 15 and low['held_share'] > 0
    assert high['sensors_fired'] == 0 and high['held_share'] == 0.0
    assert high['lifting_deg'][1] < 50.0 < 55.0
    assert '1 of 2 genomes never fire a sensor' in (out / 'sensor_firing.md').read_text()


def test_bad_input_is_refused(script: ModuleType, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / 'broken.json'
    broken.write_text('{}')
    assert script.main([str(broken), '--out', str(tmp_path / 'o')]) == 2
    assert 'broken.json' in capsys.readouterr().err and not (tmp_path / 'o').exists()
    assert script.main([str(ROOT / 'genomes' / 'sidewinder.json'), '--out', str(tmp_path)]) == 2
    assert 'exists' in capsys.readouterr().err
