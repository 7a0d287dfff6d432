"""A run is a pure function of its configuration and seed: same result for 1 and 2 workers, for
the process pool and Ray, and despite workers dying mid-trial. Real physics, short trials."""
from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
from collections.abc import Iterator
from typing import TYPE_CHECKING
from pathlib import Path

import pytest

from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.config import EvolutionConfig
from snakebot_ros.evolution.executors import (Executor, ProcessExecutor, TrialOutcome,
                                              simulate)
from snakebot_ros.evolution.operators import genome_key, initial_population
from snakebot_ros.evolution.run import generation_rng, run_evolution
from snakebot_ros.genome import Genome
from snakebot_ros.physics.engine import PhysicsEngine

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

REPO = Path(__file__).resolve().parents[1]
CONFIG = EvolutionConfig(population=8, generations=3, runs=1, seed=3,
                         trial=dataclasses.replace(TrialConfig(), periods=40))
MARKERS = 'SNAKEBOT_TEST_MARKERS'


def result_of(executor: Executor, directory: Path) -> dict[str, object]:
    """What must not depend on the executor: statistics (minus seconds), genomes, fitness."""
    state = run_evolution(CONFIG, 0, directory, executor)
    csv = (directory / 'generations.csv').read_text().splitlines()
    header = csv[0].split(',')
    keep = [i for i, name in enumerate(header) if name != 'seconds']
    rows = [[line.split(',')[i] for i in keep] for line in csv]
    return {'rows': rows, 'best': (directory / 'best.json').read_bytes(),
            'population': [(genome_key(g), g.fitness) for g in state.population]}


@pytest.fixture(scope='module')
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    with ProcessExecutor(1) as executor:
        return result_of(executor, tmp_path_factory.mktemp('one'))


def test_run_evolves_and_skips_known_genomes(reference: dict[str, object]) -> None:
    rows = reference['rows']
    assert isinstance(rows, list) and len(rows) == 1 + CONFIG.generations
    best = [float(row[1]) for row in rows[1:]]
    assert best == sorted(best)  # the elite is kept, so the best never drops
    evaluations = [int(row[5]) for row in rows[1:]]
    assert evaluations[0] == CONFIG.population
    # Bred generations never re-simulate the elite.
    assert all(count <= CONFIG.population - CONFIG.elite for count in evaluations[1:])


def test_two_workers_give_the_same_run_as_one(reference: dict[str, object],
                                              tmp_path: Path) -> None:
    with ProcessExecutor(2) as executor:
        assert result_of(executor, tmp_path) == reference


@pytest.fixture(scope='module')
def ray_session() -> Iterator[object]:
    ray = pytest.importorskip('ray')
    with pytest.MonkeyPatch.context() as patch:
        # Ray's workers import the package, and this module's trial functions, the way the
        # driver does: from the checkout.
        patch.setenv('PYTHONPATH', os.pathsep.join(
            [str(REPO), str(REPO / 'tests'), *filter(None, [os.environ.get('PYTHONPATH')])]))
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            yield ray
        finally:
            ray.shutdown()


def test_ray_in_local_mode_gives_the_same_run_as_the_process_pool(
        ray_session: object, reference: dict[str, object], tmp_path: Path) -> None:
    from snakebot_ros.evolution.executors import RayExecutor
    with RayExecutor(2) as executor:
        assert executor.workers == 2
        assert result_of(executor, tmp_path) == reference


def test_ray_and_the_process_pool_give_the_same_mujoco_run(ray_session: object,
                                                          tmp_path: Path) -> None:
    from snakebot_ros.evolution.executors import RayExecutor
    config = dataclasses.replace(CONFIG, trial=dataclasses.replace(
        CONFIG.trial, physics=dataclasses.replace(CONFIG.trial.physics, engine='mujoco')))

    def run(executor: Executor, directory: Path) -> object:
        state = run_evolution(config, 0, directory, executor)
        return [(genome_key(g), g.fitness) for g in state.population]

    with ProcessExecutor(2) as processes:
        expected = run(processes, tmp_path / 'processes')
    with RayExecutor(2) as actors:
        assert run(actors, tmp_path / 'ray') == expected


# -- dying workers --------------------------------------------------------------------------
def _marker(genome: Genome) -> Path:
    digest = hashlib.sha256(repr(genome_key(genome)).encode()).hexdigest()[:16]
    return Path(os.environ[MARKERS]) / digest


def dies_once(engine: PhysicsEngine, genome: ControllerSpec,
              trial: TrialConfig) -> TrialOutcome:
    """Kill the worker the first time it sees a genome with a `sin` at the root of its
    horizontal tree; simulate normally otherwise."""
    assert isinstance(genome, Genome)
    if genome.horizontal[0] == 'sin' and not _marker(genome).exists():
        _marker(genome).touch()
        os._exit(17)
    return simulate(engine, genome, trial)


def always_dies(engine: PhysicsEngine, genome: ControllerSpec,
                trial: TrialConfig) -> TrialOutcome:
    """Kill the worker every time on a `sin`-rooted horizontal tree."""
    assert isinstance(genome, Genome)
    if genome.horizontal[0] == 'sin':
        os._exit(18)
    return simulate(engine, genome, trial)


def always_raises(engine: PhysicsEngine, genome: ControllerSpec,
                  trial: TrialConfig) -> TrialOutcome:
    """Raise on a `sin`-rooted horizontal tree."""
    assert isinstance(genome, Genome)
    if genome.horizontal[0] == 'sin':
        raise RuntimeError('solver exploded')
    return simulate(engine, genome, trial)


def victims() -> tuple[list[Genome], list[int]]:
    config = dataclasses.replace(CONFIG, population=24)
    genomes = initial_population(generation_rng(0, 0), config)[:12]
    doomed = [i for i, g in enumerate(genomes) if g.horizontal[0] == 'sin']
    assert 0 < len(doomed) < len(genomes)
    return genomes, doomed


def test_a_dead_worker_is_replaced_and_its_trial_retried(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setenv(MARKERS, str(tmp_path))
    genomes, doomed = victims()
    with ProcessExecutor(2) as executor:
        expected = [o.fitness for o in executor.map(genomes, CONFIG.trial)]
    with caplog.at_level(logging.WARNING), ProcessExecutor(2, trial_function=dies_once) as ex:
        outcomes = ex.map(genomes, CONFIG.trial)
        assert ex.replaced == len(doomed)
        # The pool is whole again: it still runs trials on both workers.
        assert len(ex.map(genomes[:2], CONFIG.trial)) == 2
    assert [o.fitness for o in outcomes] == expected
    assert not any(o.failed for o in outcomes)
    assert 'retrying' in caplog.text


def test_a_trial_failing_twice_scores_zero_and_is_logged(
        caplog: pytest.LogCaptureFixture) -> None:
    genomes, doomed = victims()
    for function in (always_dies, always_raises):
        caplog.clear()
        with caplog.at_level(logging.WARNING), ProcessExecutor(2, trial_function=function) as ex:
            outcomes = ex.map(genomes, CONFIG.trial)
        for index, outcome in enumerate(outcomes):
            assert outcome.failed == (index in doomed)
            if index in doomed:
                assert outcome.fitness == 0.0
        assert caplog.text.count('failed twice') == len(doomed)
    assert 'solver exploded' in caplog.text


def test_a_dead_ray_actor_is_replaced_and_its_trial_retried(ray_session: object,
                                                            tmp_path: Path) -> None:
    from snakebot_ros.evolution.executors import RayExecutor
    genomes, doomed = victims()
    genomes = genomes[:max(doomed) + 1]
    with ProcessExecutor(1) as executor:
        expected = [o.fitness for o in executor.map(genomes, CONFIG.trial)]
    with RayExecutor(2, trial_function=_ray_dies_once(str(tmp_path))) as executor:
        outcomes = executor.map(genomes, CONFIG.trial)
        assert executor.replaced == len(doomed)
    assert [o.fitness for o in outcomes] == expected


class _ray_dies_once:  # noqa: N801 - used like a function
    """`dies_once` with the marker directory carried along: Ray's workers were started with
    the environment of ``ray.init``, before the test chose its directory."""

    def __init__(self, directory: str) -> None:
        self.directory = directory

    def __call__(self, engine: PhysicsEngine, genome: ControllerSpec,
                 trial: TrialConfig) -> TrialOutcome:
        os.environ[MARKERS] = self.directory
        return dies_once(engine, genome, trial)


def test_a_blown_up_trial_scores_zero_whatever_its_distance(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A solver explosion that throws the bot far must not be rewarded as locomotion."""
    from snakebot_ros.physics.pybullet_engine import PyBulletEngine
    from snakebot_ros.sim import trial as trial_module
    genome = victims()[0][0]
    engine = PyBulletEngine()
    try:
        honest = simulate(engine, genome, CONFIG.trial)
        assert not honest.blew_up
        assert honest.fitness == trial_module.run_trial(genome, CONFIG.trial).fitness
        real = trial_module.run_trial

        def flung(*args: object, **kwargs: object) -> trial_module.TrialResult:
            result = real(*args, **kwargs)  # type: ignore[arg-type]
            return dataclasses.replace(result, fitness=result.fitness + 500.0, blew_up=True,
                                       blow_up_reason='implausible physics: 5 m/s')

        monkeypatch.setattr(trial_module, 'run_trial', flung)
        outcome = simulate(engine, genome, CONFIG.trial)
    finally:
        engine.close()
    assert outcome.blew_up and outcome.fitness == 0.0
    assert outcome.message == 'implausible physics: 5 m/s'


def never_runs(engine: PhysicsEngine, genome: ControllerSpec,
               trial: TrialConfig) -> TrialOutcome:
    """A trial that cannot run at all, as after a broken install."""
    raise RuntimeError('broken install')


def test_a_generation_whose_trials_cannot_run_stops_the_run(tmp_path: Path) -> None:
    from snakebot_ros.evolution.run import ExperimentError
    with ProcessExecutor(2, trial_function=never_runs) as executor, \
            pytest.raises(ExperimentError, match='broken install'):
        run_evolution(CONFIG, 0, tmp_path, executor)
    # Nothing that looks like a result was written: no generation was completed.
    assert not (tmp_path / 'checkpoint.json').exists()
