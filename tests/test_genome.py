"""The genome file: round trips, and every refusal naming its field and its source."""
from __future__ import annotations

import copy
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros.config import RobotConfig
from snakebot_ros.genome import (
    DEFAULT_MAX_RANGE_CM,
    FORMAT,
    Genome,
    GenomeError,
    LrfGenes,
    genome_from_dict,
    load_genome,
    lrf_bounds,
    save_genome,
)
from snakebot_ros.gp.tree import Tree, parse, to_sexpr
from tests.gp_support import random_tree as _random_tree

SPEC_EXAMPLE: dict[str, Any] = {
    'format': 'snakebot-genome/1',
    'lrf': {'orientation_deg': 51.0, 'range_cm': 45.0, 'threshold_deg': 31.0},
    'horizontal': '(* 0.5 (cos (+ (* 3.5 time) (* 0.5 segment_id))))',
    'vertical': '(* 0.9 (sin (+ (* 3.5 time) (* 0.5 segment_id))))',
    'fitness': 123.4,
    'provenance': {'run': 3, 'generation': 17, 'seed': 3},
}


def random_tree(rng: np.random.Generator, max_depth: int, terminals: tuple[str, ...]) -> Tree:
    """Constants drawn from [0, 2], as the SPEC's random constants."""
    return _random_tree(rng, max_depth, terminals, low=0.0, high=2.0)


def random_genome(rng: np.random.Generator) -> Genome:
    bounds = lrf_bounds()
    lrf = LrfGenes(**{name: float(rng.uniform(low, high))
                      for name, (low, high) in bounds.items()})
    return Genome(
        lrf=lrf,
        horizontal=random_tree(rng, 8, ('time', 'segment_id', 'lrf', 'pi')),
        vertical=random_tree(rng, 8, ('time', 'segment_id', 'lrf', 'pi', 'adf')),
        fitness=float(rng.uniform(0, 200)) if rng.random() < 0.5 else None,
        provenance={'run': int(rng.integers(20)), 'history': [1.5, None, 'x', {'a': True}]}
        if rng.random() < 0.5 else None,
        max_rate_deg_s=float(rng.uniform(1, 1000)) if rng.random() < 0.5 else None)


def test_spec_example_is_read_as_written() -> None:
    genome = genome_from_dict(SPEC_EXAMPLE)
    assert genome.lrf == LrfGenes(orientation_deg=51.0, range_cm=45.0, threshold_deg=31.0)
    assert genome.horizontal == parse(SPEC_EXAMPLE['horizontal'], field='h', allow_adf=False)
    assert genome.fitness == 123.4
    assert genome.provenance == {'run': 3, 'generation': 17, 'seed': 3}
    assert genome.size == 20
    assert genome.to_dict() == SPEC_EXAMPLE


def test_spec_example_round_trips_through_a_file(tmp_path: Path) -> None:
    genome = genome_from_dict(SPEC_EXAMPLE)
    path = tmp_path / 'example.json'
    save_genome(genome, path)
    assert load_genome(path) == genome
    text = path.read_text(encoding='utf-8')
    assert json.loads(text) == SPEC_EXAMPLE
    assert '\n  "format": "snakebot-genome/1",' in text  # indented, for people and diffs
    assert os.listdir(tmp_path) == ['example.json']


@pytest.mark.parametrize('seed', range(15))
def test_random_genomes_round_trip_through_a_file(tmp_path: Path, seed: int) -> None:
    genome = random_genome(np.random.default_rng(seed))
    path = tmp_path / f'g{seed}.json'
    save_genome(genome, str(path))
    back = load_genome(path)
    assert back == genome
    assert hash(back) == hash(genome)
    assert genome_from_dict(json.loads(path.read_text())) == genome


def test_optional_fields_may_be_absent_or_null() -> None:
    data = {key: value for key, value in SPEC_EXAMPLE.items()
            if key not in ('fitness', 'provenance')}
    genome = genome_from_dict(data)
    assert genome.fitness is None and genome.provenance is None
    assert 'fitness' not in genome.to_dict() and 'provenance' not in genome.to_dict()
    assert genome_from_dict({**data, 'fitness': None, 'provenance': None}) == genome
    assert genome_from_dict({**data, 'fitness': 150}).fitness == 150.0


def test_range_limit_follows_the_body_length() -> None:
    # The default limit is the default robot's length, of one source: RobotConfig (69 cm, 14
    # spacings of 4.5 cm and two radii of 3 cm).
    assert DEFAULT_MAX_RANGE_CM == RobotConfig().length_m * 100.0 == 69.0
    data = copy.deepcopy(SPEC_EXAMPLE)
    data['lrf']['range_cm'] = 69.0
    assert genome_from_dict(data).lrf.range_cm == 69.0
    data['lrf']['range_cm'] = 80
    with pytest.raises(GenomeError, match='lrf.range_cm'):
        genome_from_dict(data)
    assert genome_from_dict(data, max_range_cm=100.0).lrf.range_cm == 80.0


def test_bounds() -> None:
    assert lrf_bounds() == {'orientation_deg': (-180.0, 180.0), 'range_cm': (5.0, 69.0),
                            'threshold_deg': (-55.0, 55.0)}
    assert lrf_bounds(66.0)['range_cm'] == (5.0, 66.0)


Edit = Callable[[dict[str, Any]], object]


def _set(path: str, value: object) -> Edit:
    def edit(data: dict[str, Any]) -> object:
        keys = path.split('.')
        target = data
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
        return data
    return edit


def _drop(path: str) -> Edit:
    def edit(data: dict[str, Any]) -> object:
        keys = path.split('.')
        target = data
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]
        return data
    return edit


def _deep(levels: int) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for _ in range(levels):
        nested = {'x': nested}
    return nested


def _cyclic() -> dict[str, Any]:
    loop: dict[str, Any] = {}
    loop['self'] = loop
    return loop


def _too_many_nodes(data: dict[str, Any]) -> object:
    # A balanced sum of 1001 leaves has 2001 nodes and depth 11: only the size is wrong.
    leaves = ['time'] * 1001
    while len(leaves) > 1:
        pairs = [f'(+ {a} {b})' for a, b in zip(leaves[::2], leaves[1::2], strict=False)]
        leaves = pairs + (leaves[-1:] if len(leaves) % 2 else [])
    data['horizontal'] = leaves[0]
    return data


REFUSALS: list[tuple[str, Edit, str, str]] = [
    ('not an object', lambda data: [data], 'genome', 'must be a JSON object, got an array'),
    ('missing format', _drop('format'), 'format', 'missing'),
    ('other format', _set('format', 'snakebot-genome/2'), 'format',
     "unsupported format 'snakebot-genome/2'"),
    ('format not a string', _set('format', 1), 'format', 'unsupported format 1'),
    ('unknown field', _set('colour', 'green'), 'colour', "unknown field 'colour'; allowed:"),
    ('unknown fields', lambda data: {**data, 'b': 1, 'a': 2}, 'a', "unknown fields 'a', 'b'"),
    ('missing lrf', _drop('lrf'), 'lrf', 'missing'),
    ('missing horizontal', _drop('horizontal'), 'horizontal', 'missing'),
    ('missing vertical', _drop('vertical'), 'vertical', 'missing'),
    ('lrf not an object', _set('lrf', [51, 45, 31]), 'lrf', 'must be an object'),
    ('missing range', _drop('lrf.range_cm'), 'lrf.range_cm', 'missing'),
    ('unknown lrf field', _set('lrf.gain', 2.0), 'lrf.gain', "unknown LRF field 'gain'"),
    ('range as a string', _set('lrf.range_cm', '45'), 'lrf.range_cm',
     "must be a number, got a string '45'"),
    ('range as a boolean', _set('lrf.range_cm', True), 'lrf.range_cm',
     'must be a number, got a boolean'),
    ('range null', _set('lrf.range_cm', None), 'lrf.range_cm', 'must be a number, got null'),
    ('range NaN', _set('lrf.range_cm', float('nan')), 'lrf.range_cm', 'must be finite'),
    ('range infinite', _set('lrf.range_cm', float('inf')), 'lrf.range_cm', 'must be finite'),
    ('range huge integer', _set('lrf.range_cm', 10 ** 400), 'lrf.range_cm', 'out of range'),
    ('range too short', _set('lrf.range_cm', 4.9), 'lrf.range_cm',
     'must be in [5, 69] cm, got 4.9'),
    ('range too long', _set('lrf.range_cm', 69.5), 'lrf.range_cm', 'must be in [5, 69] cm'),
    ('orientation too high', _set('lrf.orientation_deg', 180.5), 'lrf.orientation_deg',
     'must be in [-180, 180] degrees'),
    ('orientation too low', _set('lrf.orientation_deg', -181), 'lrf.orientation_deg',
     'must be in [-180, 180] degrees'),
    ('threshold too high', _set('lrf.threshold_deg', 55.01), 'lrf.threshold_deg',
     'must be in [-55, 55] degrees'),
    ('threshold too low', _set('lrf.threshold_deg', -56), 'lrf.threshold_deg',
     'must be in [-55, 55] degrees'),
    ('adf in horizontal', _set('horizontal', '(* 0.5 adf)'), 'horizontal',
     "'adf' at token 4 is not allowed here"),
    ('horizontal not a string', _set('horizontal', ['*', 0.5, 'time']), 'horizontal',
     'must be a string holding an S-expression, got an array'),
    ('unknown name', _set('vertical', '(* 0.5 (tan time))'), 'vertical',
     "unknown name 'tan' at token 5"),
    ('wrong arity', _set('vertical', '(sin time 1)'), 'vertical', 'too many arguments'),
    ('unbalanced', _set('horizontal', '(sin time'), 'horizontal', 'unbalanced'),
    ('code', _set('horizontal', "__import__('os').system('rm -rf /')"), 'horizontal',
     "unknown name '__import__'"),
    ('empty tree', _set('vertical', ''), 'vertical', 'empty expression'),
    ('too many nodes', _too_many_nodes, 'horizontal', 'more than 2000 nodes'),
    ('too deep', _set('vertical', '(sin ' * 64 + 'time' + ')' * 64), 'vertical',
     'deeper than 64'),
    ('fitness as a string', _set('fitness', '123.4'), 'fitness', 'must be a number'),
    ('fitness NaN', _set('fitness', float('nan')), 'fitness', 'must be finite'),
    ('fitness boolean', _set('fitness', False), 'fitness', 'got a boolean'),
    ('provenance not an object', _set('provenance', [3, 17]), 'provenance',
     'must be an object, got an array'),
    ('provenance NaN', _set('provenance.score', float('nan')), 'provenance.score',
     'must be finite'),
    ('provenance not JSON', _set('provenance.seeds', {1, 2}), 'provenance.seeds',
     'must be plain JSON, got set'),
    ('provenance key', _set('provenance', {3: 'run'}), 'provenance', 'keys must be strings'),
    ('provenance too deep', _set('provenance', _deep(40)), 'provenance' + '.x' * 33,
     'nested deeper than 32 levels'),
    ('provenance cyclic', _set('provenance', _cyclic()), 'provenance' + '.self' * 33,
     'nested deeper than 32 levels'),
    ('controller not an object', _set('controller', 60), 'controller',
     'must be an object with max_rate_deg_s, time_unit or walls, got int'),
    ('controller unknown field', _set('controller', {'max_rate_deg_s': 60, 'gain': 1}),
     'controller.gain', 'unknown field; allowed: max_rate_deg_s, time_unit'),
    ('controller empty', _set('controller', {}), 'controller', 'an empty object'),
    ('controller time unit', _set('controller', {'time_unit': 'hour'}), 'controller.time_unit',
     "expected one of second, step, got 'hour'"),
    ('controller rate string', _set('controller', {'max_rate_deg_s': '60'}),
     'controller.max_rate_deg_s', 'must be a number, got a string'),
    ('controller rate zero', _set('controller', {'max_rate_deg_s': 0}),
     'controller.max_rate_deg_s', '0 deg/s is outside [1, 1000]'),
    ('controller rate huge', _set('controller', {'max_rate_deg_s': 1e4}),
     'controller.max_rate_deg_s', 'outside [1, 1000]'),
]


@pytest.mark.parametrize('edit, field, fragment', [case[1:] for case in REFUSALS],
                         ids=[case[0] for case in REFUSALS])
def test_refusals_name_field_problem_and_source(edit: Edit, field: str, fragment: str) -> None:
    data = edit(copy.deepcopy(SPEC_EXAMPLE))
    with pytest.raises(GenomeError) as caught:
        genome_from_dict(data, source='genomes/bad.json')
    assert caught.value.field == field
    assert fragment in caught.value.message
    assert str(caught.value) == f'genomes/bad.json: {field}: {caught.value.message}'


def _write(tmp_path: Path, content: str | bytes) -> Path:
    path = tmp_path / 'genome.json'
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding='utf-8')
    return path


@pytest.mark.parametrize('content, fragment', [
    ('{\n  "format": \n}', 'not JSON: Expecting value at line 3 column 1'),
    ('', 'not JSON: Expecting value at line 1 column 1'),
    ('[1, 2]', 'a genome file holds one JSON object, got an array'),
    ('"(* 0.5 time)"', 'got a string'),
    (b'{"format": "\xff"}', 'not UTF-8 text'),
    ('{"lrf": 1, "lrf": 2}', "duplicate key 'lrf'"),
    ('[' * 100_000, 'nested too deeply'),
])
def test_unreadable_files_are_named(tmp_path: Path, content: str | bytes, fragment: str) -> None:
    path = _write(tmp_path, content)
    with pytest.raises(GenomeError) as caught:
        load_genome(path)
    assert caught.value.field == str(path)
    assert fragment in caught.value.message


def test_missing_file_and_directory_are_named(tmp_path: Path) -> None:
    with pytest.raises(GenomeError, match='no such genome file') as caught:
        load_genome(tmp_path / 'absent.json')
    assert caught.value.field == str(tmp_path / 'absent.json')
    with pytest.raises(GenomeError, match='cannot read') as caught:
        load_genome(tmp_path)
    assert caught.value.field == str(tmp_path)


def test_field_errors_in_a_file_name_the_file(tmp_path: Path) -> None:
    # Python's json reads NaN; the genome check must still refuse it, naming file and field.
    text = json.dumps(SPEC_EXAMPLE).replace('45.0', 'NaN')
    path = _write(tmp_path, text)
    with pytest.raises(GenomeError) as caught:
        load_genome(path)
    assert caught.value.field == 'lrf.range_cm'
    assert str(caught.value).startswith(f'{path}: lrf.range_cm: must be finite')


def test_save_refuses_a_genome_it_could_not_read_back(tmp_path: Path) -> None:
    path = tmp_path / 'genome.json'
    save_genome(genome_from_dict(SPEC_EXAMPLE), path)
    before = path.read_bytes()
    bad_tree = Genome(lrf=LrfGenes(0.0, 30.0, 0.0), horizontal=('*', 2.0, 'adf'),
                      vertical=('time',))
    bad_range = Genome(lrf=LrfGenes(0.0, 300.0, 0.0), horizontal=('time',), vertical=('time',))
    for genome, field in ((bad_tree, 'horizontal'), (bad_range, 'lrf.range_cm')):
        with pytest.raises(GenomeError) as caught:
            save_genome(genome, path)
        assert caught.value.field == field
        assert str(path) in str(caught.value)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ['genome.json']


def test_a_failed_replace_leaves_the_old_file_and_no_litter(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / 'genome.json'
    save_genome(genome_from_dict(SPEC_EXAMPLE), path)
    before = path.read_bytes()

    def broken_replace(source: object, target: object) -> None:
        raise OSError('disk full')
    monkeypatch.setattr(os, 'replace', broken_replace)
    other = Genome(lrf=LrfGenes(0.0, 30.0, 0.0), horizontal=('time',), vertical=('pi',))
    with pytest.raises(OSError, match='disk full'):
        save_genome(other, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ['genome.json']


def test_save_overwrites_and_writes_canonical_trees(tmp_path: Path) -> None:
    path = tmp_path / 'genome.json'
    save_genome(genome_from_dict(SPEC_EXAMPLE), path)
    genome = Genome(lrf=LrfGenes(-180.0, 5.0, 55.0), horizontal=('-', -1.5, 'lrf'),
                    vertical=('cos', np.float64(0.1)), fitness=0.0)
    save_genome(genome, path)
    data = json.loads(path.read_text())
    assert data['horizontal'] == '(- -1.5 lrf)' == to_sexpr(genome.horizontal)
    assert data['vertical'] == '(cos 0.1)'
    assert data['format'] == FORMAT and data['fitness'] == 0.0
    assert load_genome(path) == genome


def test_provenance_is_copied_not_shared() -> None:
    data = copy.deepcopy(SPEC_EXAMPLE)
    genome = genome_from_dict(data)
    data['provenance']['run'] = 99
    assert genome.provenance == {'run': 3, 'generation': 17, 'seed': 3}


def test_a_rate_limit_is_kept_with_the_genome(tmp_path: Path) -> None:
    genome = genome_from_dict({**SPEC_EXAMPLE, 'controller': {'max_rate_deg_s': 60}})
    assert genome.max_rate_deg_s == 60.0
    assert genome.to_dict()['controller'] == {'max_rate_deg_s': 60.0}
    # Absent means no limit, and the file says nothing about it.
    assert genome_from_dict(SPEC_EXAMPLE).max_rate_deg_s is None
    assert 'controller' not in genome_from_dict(SPEC_EXAMPLE).to_dict()
    save_genome(genome, tmp_path / 'rated.json')
    assert load_genome(tmp_path / 'rated.json') == genome
