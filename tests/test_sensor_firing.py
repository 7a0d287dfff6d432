"""``analyze --sensor-firing``: whether an evolved bot's range finders ever fire."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from snakebot_ros.genome import LrfGenes, load_genome, save_genome
from tests.analyze_support import analyze, refused
from tests.conftest import GENOMES


def test_a_firing_angle_the_lifting_joints_never_reach_never_fires(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shipped = load_genome(GENOMES / 'sidewinder.json')
    paths = []
    # The shipped sidewinder lifts its joints by at most 0.5 rad (29 degrees).
    for threshold in (0.0, 50.0):
        genome = dataclasses.replace(shipped, lrf=LrfGenes(shipped.lrf.orientation_deg,
                                                           shipped.lrf.range_cm, threshold))
        paths.append(tmp_path / f'threshold_{threshold:g}.json')
        save_genome(genome, paths[-1])
    out = tmp_path / 'out'
    # In the corridor, though the sidewinder records the open plane.
    argv = ['--sensor-firing', *map(str, paths), '--duration', '3', '--workers', '2',
            '--scene', 'corridor', '--out', str(out)]
    code, printed, err = analyze(argv, capsys)
    assert code == 0, err
    record = json.loads((out / 'sensor_firing.json').read_text())
    assert record['engine'] == 'mujoco' and record['scene'] == 'corridor'
    assert record['duration_s'] == 3.0 and record['command'] == 'analyze ' + ' '.join(argv)
    low, high = record['genomes']
    assert low['sensors_fired'] == 15 and low['held_share'] > 0
    assert high['sensors_fired'] == 0 and high['held_share'] == 0.0
    assert high['lifting_deg'][1] < 50.0 < 55.0
    table = (out / 'sensor_firing.md').read_text()
    assert table.startswith('Sensor activity in the nominal corridor (mujoco, 3 s): 1 of 2 '
                            'genomes never fire a sensor.')
    assert f'report: {out / "sensor_firing.md"}' in printed
    # An analysis may write its own folder again.
    assert analyze(argv, capsys)[0] == 0


def test_bad_input_is_refused_and_nothing_is_written(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / 'broken.json'
    broken.write_text('{}')
    out = tmp_path / 'o'
    good = str(GENOMES / 'sidewinder.json')
    refused(['--sensor-firing', good, str(broken), '--out', str(out)], capsys, 'broken.json')
    refused(['--sensor-firing', good, '--engine', 'bullet', '--out', str(out)], capsys,
            'bullet')
    refused(['--sensor-firing', good, '--scene', 'nosuch', '--out', str(out)], capsys,
            'nosuch')
    refused(['--sensor-firing', good, '--duration', '0', '--out', str(out)], capsys,
            '--duration')
    assert not out.exists()
    (tmp_path / 'notes.txt').write_text('mine')
    refused(['--sensor-firing', good, '--out', str(tmp_path)], capsys, str(tmp_path),
            'did not write')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['broken.json', 'notes.txt']
