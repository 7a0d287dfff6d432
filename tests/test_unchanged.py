"""The guard of the speed work: a short experiment of the paper's operators gives, bit for bit,
what the code of commit 89aca6f gave, on each engine.

``tests/data/unchanged/ENGINE/`` was written by that commit (the command is in its README):
per run the generation table, every generation's best genome, the run's best, its re-scoring on
the other engines and in 8 perturbed worlds, and the final population with every fitness. The
experiment is run again here with the same options and every result compared: the fitness
statistics and the best's size of each generation, each genome file byte for byte, each
individual of the last population. Only what a generation cost may differ: its wall time,
and its trials and blow-ups, which count the trials run (a fitness cache that knows more
genomes runs fewer), never more than the base code ran.
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

STORED = REPO / 'tests' / 'data' / 'unchanged'
OPTIONS = ('--preset', 'paper', '--population', '16', '--generations', '4',
           '--trial-periods', '50', '--runs', '2', '--workers', '2')
"""The experiment of the stored copy (its README): 2 runs of 16 x 4 generations of 2 s."""
RESULT_COLUMNS = ('generation', 'best', 'mean', 'median', 'best_size')
COST_COLUMNS = ('evaluations', 'blew_up', 'failed')
"""Counts of the trials run: at most the base code's."""
ENGINES = ('mujoco', 'ode', 'pybullet')


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline='', encoding='utf-8') as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope='module', params=ENGINES)
def rerun(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
          ) -> tuple[str, Path]:
    """The stored experiment made again on one engine, by this checkout's evolver."""
    engine = request.param
    out = tmp_path_factory.mktemp(f'unchanged_{engine}') / 'experiment'
    result = subprocess.run(
        [sys.executable, '-P', '-m', 'snakebot_ros.cli.evolver', *OPTIONS, '--engine', engine,
         '--out', str(out)], capture_output=True, text=True, timeout=600, cwd=REPO,
        env={**os.environ, 'PYTHONPATH': str(REPO)}, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    return engine, out


def _runs(engine: str) -> list[Path]:
    runs = sorted((STORED / engine).glob('run_*'))
    assert len(runs) == 2, f'{STORED / engine}: the stored copy is missing'
    return runs


def test_every_generation_gives_the_stored_statistics(rerun: tuple[str, Path]) -> None:
    engine, out = rerun
    for stored in _runs(engine):
        old, new = _rows(stored / 'generations.csv'), _rows(out / stored.name / 'generations.csv')
        assert len(new) == len(old), f'{engine} {stored.name}: generations'
        for before, after in zip(old, new, strict=True):
            assert {c: after[c] for c in RESULT_COLUMNS} == \
                {c: before[c] for c in RESULT_COLUMNS}, f'{engine} {stored.name}'
            for column in COST_COLUMNS:
                assert int(after[column]) <= int(before[column]), (engine, stored.name, column)


def test_every_best_genome_and_rescoring_is_the_stored_file(rerun: tuple[str, Path]) -> None:
    engine, out = rerun
    for stored in _runs(engine):
        names = sorted(path.name for path in stored.glob('*.json') if path.name !=
                       'population.json')
        assert 'best.json' in names and 'robust.json' in names and len(names) == 7
        for name in names:
            made = out / stored.name / name
            assert made.read_bytes() == (stored / name).read_bytes(), \
                f'{engine} {stored.name}/{name} differs from the stored copy'


def test_the_last_population_is_the_stored_one(rerun: tuple[str, Path]) -> None:
    engine, out = rerun
    for stored in _runs(engine):
        population = json.loads((stored / 'population.json').read_text(encoding='utf-8'))
        checkpoint = json.loads((out / stored.name / 'checkpoint.json').read_text(
            encoding='utf-8'))
        assert checkpoint['population'] == population, f'{engine} {stored.name}'
        # Not a vacuous comparison: the population is whole and scored.
        assert len(population) == 16 and all(g['fitness'] is not None for g in population)
