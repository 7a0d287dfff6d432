"""Parallel evaluation of genomes behind one small interface, on local processes or on Ray.

An executor maps a list of genomes to their trial outcomes, in order. Each worker owns one
physics engine, created when the worker starts and reused for all its trials (the world is
rebuilt per trial, so trials stay deterministic). Only plain configuration and genomes cross a
process boundary. A worker that dies is replaced and its trial retried once; a trial that fails
twice (a dead worker or an exception) scores 0, is marked ``failed`` and is logged.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import multiprocessing
import os
import socket
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from types import TracebackType
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.gp.tree import to_sexpr
from snakebot_ros.physics.engine import PhysicsEngine, make_engine
from snakebot_ros.scene import Scene

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

LOG = logging.getLogger('snakebot_ros.evolution')
ATTEMPTS = 2
"""Tries per trial: the first, and one retry after a failure."""


class ExecutorError(RuntimeError):
    """An executor that cannot start (Ray missing or its cluster unreachable)."""


@dataclass(frozen=True)
class TrialOutcome:
    """What a worker reports for one genome."""

    fitness: float
    blew_up: bool = False
    """The physics blew up; the trial scored 0 (a legitimate result, reported)."""
    failed: bool = False
    """The trial could not be run (exception or dead worker), twice; scored 0."""
    message: str = ''
    """Why it blew up or failed."""
    seconds: float = 0.0
    """Wall time the worker spent on the trial (for benchmarks, not part of any result).
    Seconds."""
    cpu_seconds: float = 0.0
    """CPU time of the worker process for the trial, unaffected by other load. Seconds."""
    fitness_displacement: float = 0.0
    """The trial's displacement reading (SPEC 5), whichever reading ``fitness`` is; 0 for a
    blow-up or a failure, and for a summary over worlds."""
    fitness_path: float = 0.0
    """The trial's path reading (SPEC 10), likewise."""
    periods: int = 0
    """For a blow-up, the control periods run up to it, the one that blew up included (1: it
    blew up before any command could move the body); 0 otherwise."""


TrialFunction = Callable[[PhysicsEngine, 'ControllerSpec', TrialConfig], TrialOutcome]
"""What a worker runs per genome, given its engine; replaceable for tests."""
DoneCallback = Callable[[int, TrialOutcome], None]
"""Called in the driver with (index, outcome) as each trial finishes, in completion order."""

_SCENES: dict[tuple[str, float], Scene] = {}


def simulate(engine: PhysicsEngine, genome: ControllerSpec, trial: TrialConfig, *,
             ablate_lrf: bool = False) -> TrialOutcome:
    """One trial of ``genome`` on the worker's engine (its range finders blinded with
    ``ablate_lrf``, as ``run_trial`` blinds them); a blown-up trial scores 0, whatever it
    reports as distance.

    The trial's physics watchdog (``sim.watchdog``) ends a trial that is not believable motion:
    NaN, a segment far away, the centre of mass faster than 3 m/s or higher than 0.3 m, a
    segment through or over a wall. Evolution rewards distance by any means, and a solver
    explosion that flings the body is the easiest distance there is, so the score of such a
    trial is never trusted here either.
    """
    from snakebot_ros.scene import load_scene
    from snakebot_ros.sim import trial as trial_module
    key = (trial.scene, trial.robot.length_m)
    if key not in _SCENES:
        _SCENES[key] = load_scene(trial.scene, length_m=trial.robot.length_m)
    result = trial_module.run_trial(genome, trial, engine=engine, scene=_SCENES[key],
                                    full_trace=False, ablate_lrf=ablate_lrf)
    if result.blew_up:
        return TrialOutcome(0.0, blew_up=True, message=result.blow_up_reason,
                            periods=result.periods)
    if not math.isfinite(result.fitness):
        return TrialOutcome(0.0, blew_up=True, message='non-finite fitness')
    return TrialOutcome(float(result.fitness),
                        fitness_displacement=float(result.fitness_displacement),
                        fitness_path=float(result.fitness_path))


def simulate_blinded(engine: PhysicsEngine, genome: ControllerSpec,
                     trial: TrialConfig) -> TrialOutcome:
    """:func:`simulate` with the range finders blinded: the trial function of
    ``evaluate --perturb N --ablate-lrf``."""
    return simulate(engine, genome, trial, ablate_lrf=True)


def run_one(trial_function: TrialFunction, engine: PhysicsEngine, genome: ControllerSpec,
            trial: TrialConfig) -> TrialOutcome:
    """Run a trial in a worker, turning an exception into a failed outcome and timing it."""
    start, start_cpu = time.perf_counter(), time.process_time()
    try:
        outcome = trial_function(engine, genome, trial)
    except Exception as error:  # noqa: BLE001 - any failure of one trial is reported, not fatal
        outcome = TrialOutcome(0.0, failed=True, message=f'{type(error).__name__}: {error}')
    return dataclasses.replace(outcome, seconds=time.perf_counter() - start,
                               cpu_seconds=time.process_time() - start_cpu)


class WorkerEngines:
    """A worker's engines: one of each kind a trial asks for, created on first use and reused
    (the world is rebuilt per trial, so reuse never changes a result)."""

    def __init__(self) -> None:
        self._engines: dict[str, PhysicsEngine] = {}

    def for_trial(self, trial: TrialConfig) -> PhysicsEngine:
        """The engine that ``trial`` runs on."""
        name = trial.physics.engine
        if name not in self._engines:
            self._engines[name] = make_engine(name)
        return self._engines[name]


class Executor(Protocol):
    """Evaluates genomes in parallel; ``map`` returns outcomes in the order of ``genomes``."""

    @property
    def workers(self) -> int:
        """Trials that run at once."""

    def map(self, genomes: Sequence[ControllerSpec],
            trial: TrialConfig | Sequence[TrialConfig], *,
            on_done: DoneCallback | None = None) -> list[TrialOutcome]:
        """Outcomes of one trial of each genome, in order; never raises for a failed trial.
        ``trial`` is one configuration for all, or one per genome (perturbed worlds)."""

    def close(self) -> None:
        """Stop the workers."""


def by_engine(fitness: Sequence[float], engines: Sequence[str],
              summary: Callable[[list[float]], Any] = np.mean) -> dict[str, float]:
    """Each engine's ``summary`` (mean by default) of the fitness of its worlds."""
    grouped: dict[str, list[float]] = {}
    for value, engine in zip(fitness, engines, strict=True):
        grouped.setdefault(engine, []).append(value)
    return {engine: float(summary(values)) for engine, values in grouped.items()}


def _worst_engine_mean(fitness: Sequence[float], engines: Sequence[str]) -> float:
    """The lowest of the engines' mean fitness (one engine: the mean)."""
    return min(by_engine(fitness, engines).values())


ROBUST_STATISTICS: dict[str, Callable[[Sequence[float], Sequence[str]], float]] = {
    'mean': lambda fitness, engines: float(np.mean(fitness)),
    'min': lambda fitness, engines: float(np.min(fitness)),
    'engine_min': _worst_engine_mean}
"""How robust scoring sums up a genome's fitness over its worlds (given each world's engine):
the mean; the worst world (a gait must then work in every one, on every engine); or the worst
engine's mean (with ``robust_engines``: neither engine can carry a gait the other fails)."""


def score_over_worlds(executor: Executor, genomes: Sequence[ControllerSpec],
                      worlds: Sequence[TrialConfig], *, statistic: str = 'mean',
                      on_done: DoneCallback | None = None) -> list[TrialOutcome]:
    """Each genome's trial in every one of ``worlds``, as one outcome per genome: the
    ``statistic`` (:data:`ROBUST_STATISTICS`) of its fitness, blown up if any world blew up,
    failed if every world failed (robust scoring)."""
    summary = ROBUST_STATISTICS[statistic]
    k = len(worlds)
    engines = [world.physics.engine for world in worlds]
    flat = executor.map([genome for genome in genomes for _ in range(k)],
                        list(worlds) * len(genomes), on_done=on_done)
    outcomes = []
    for i in range(len(genomes)):
        mine = flat[i * k:(i + 1) * k]
        outcomes.append(TrialOutcome(
            summary([o.fitness for o in mine], engines), blew_up=any(o.blew_up for o in mine),
            failed=all(o.failed for o in mine), seconds=sum(o.seconds for o in mine),
            cpu_seconds=sum(o.cpu_seconds for o in mine)))
    return outcomes


def per_genome(genomes: Sequence[ControllerSpec],
               trial: TrialConfig | Sequence[TrialConfig]) -> list[TrialConfig]:
    """One trial configuration per genome."""
    if isinstance(trial, TrialConfig):
        return [trial] * len(genomes)
    trials = list(trial)
    if len(trials) != len(genomes):
        raise ValueError(f'{len(genomes)} genomes but {len(trials)} trial configurations')
    return trials


class _Retries:
    """Bookkeeping shared by both executors: what to run next and what failed how often."""

    def __init__(self, genomes: Sequence[ControllerSpec], on_done: DoneCallback | None) -> None:
        self.genomes = genomes
        self.queue: deque[int] = deque(range(len(genomes)))
        self.results: list[TrialOutcome | None] = [None] * len(genomes)
        self.failures = [0] * len(genomes)
        self.on_done = on_done

    def done(self, index: int, outcome: TrialOutcome) -> None:
        if outcome.failed:
            self.failed(index, outcome.message)
            return
        self.results[index] = outcome
        if self.on_done is not None:
            self.on_done(index, outcome)

    def failed(self, index: int, message: str) -> None:
        self.failures[index] += 1
        if self.failures[index] < ATTEMPTS:
            LOG.warning('trial %d failed (%s); retrying it once', index, message)
            # Retried first, so that a generation never waits on a trial left to the end.
            self.queue.appendleft(index)
            return
        # The genome itself goes to the log, so that the failure can be reproduced.
        genome = self.genomes[index]
        if isinstance(genome, Genome):
            LOG.warning('trial %d failed twice (%s); it scores 0: lrf %s horizontal %s '
                        'vertical %s', index, message, genome.lrf.to_dict(),
                        to_sexpr(genome.horizontal), to_sexpr(genome.vertical))
        else:
            LOG.warning('trial %d failed twice (%s); it scores 0: %s', index, message,
                        json.dumps(genome.to_dict()))
        outcome = TrialOutcome(0.0, failed=True, message=message)
        self.results[index] = outcome
        if self.on_done is not None:
            self.on_done(index, outcome)

    def outcomes(self) -> list[TrialOutcome]:
        assert all(result is not None for result in self.results)
        return [result for result in self.results if result is not None]


# -- local processes ----------------------------------------------------------------------------
def _silence_output() -> None:
    # PyBullet prints a line per world build straight to the C streams; in a worker that would
    # scribble over the driver's progress bar. Failures travel back as messages instead.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)


def _worker_main(connection: Connection, trial_function: TrialFunction, quiet: bool) -> None:
    """A worker process: create the engine, then run trials until told to stop."""
    if quiet:
        _silence_output()
    engines = WorkerEngines()
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return  # the driver is gone (killed or closed): nothing left to do
        if message is None:
            return
        index, genome, trial = message
        outcome = run_one(trial_function, engines.for_trial(trial), genome, trial)
        try:
            connection.send((index, outcome))
        except (BrokenPipeError, OSError):
            return


@dataclass
class _Process:
    process: Any
    connection: Connection
    task: int | None = None


class ProcessExecutor:
    """A pool of local worker processes, each with its own physics engine.

    Workers are started with ``spawn``: a fresh interpreter holds no physics client, lock or
    thread of the driver. Each worker runs one trial at a time over its own pipe, so when one
    dies the driver knows exactly which trial it was running.
    """

    def __init__(self, workers: int | None = None, *,
                 trial_function: TrialFunction = simulate, quiet: bool = True) -> None:
        count = (os.cpu_count() or 1) if workers is None else workers
        if count < 1:
            raise ValueError(f'--workers must be at least 1, got {count}')
        self._context = multiprocessing.get_context('spawn')
        self._trial_function = trial_function
        self._quiet = quiet
        self._pool = [self._start() for _ in range(count)]
        self.replaced = 0
        """Workers that died and were replaced, over the executor's life."""

    @property
    def workers(self) -> int:
        """Worker processes."""
        return len(self._pool)

    def _start(self) -> _Process:
        mine, theirs = self._context.Pipe()
        process = self._context.Process(
            target=_worker_main, args=(theirs, self._trial_function, self._quiet), daemon=True)
        process.start()
        theirs.close()
        return _Process(process, mine)

    def _replace(self, slot: int) -> None:
        old = self._pool[slot]
        old.connection.close()
        old.process.join(timeout=5)
        LOG.warning('worker %d died (exit code %s); starting a new one', old.process.pid,
                    old.process.exitcode)
        self.replaced += 1
        self._pool[slot] = self._start()

    def map(self, genomes: Sequence[ControllerSpec],
            trial: TrialConfig | Sequence[TrialConfig], *,
            on_done: DoneCallback | None = None) -> list[TrialOutcome]:
        """Outcomes of one trial of each genome, in order (see ``Executor``)."""
        trials = per_genome(genomes, trial)
        book = _Retries(genomes, on_done)
        while True:
            for slot, worker in enumerate(self._pool):
                if worker.task is None and book.queue:
                    index = book.queue.popleft()
                    try:
                        worker.connection.send((index, genomes[index], trials[index]))
                        worker.task = index
                    except (BrokenPipeError, OSError):
                        book.queue.appendleft(index)
                        self._replace(slot)
            busy = [slot for slot, worker in enumerate(self._pool) if worker.task is not None]
            if not busy:
                return book.outcomes()
            handles: list[Any] = []
            for slot in busy:
                handles += [self._pool[slot].connection, self._pool[slot].process.sentinel]
            wait(handles)
            for slot in busy:
                self._collect(slot, book)

    def _collect(self, slot: int, book: _Retries) -> None:
        worker = self._pool[slot]
        index = worker.task
        assert index is not None
        try:
            # A result that arrived just before the worker exited is still a result.
            if worker.connection.poll():
                received, outcome = worker.connection.recv()
                worker.task = None
                book.done(received, outcome)
                if not worker.process.is_alive():
                    self._replace(slot)
                return
        except (EOFError, OSError):
            pass
        if worker.process.is_alive():
            return
        worker.task = None
        self._replace(slot)
        book.failed(index, f'worker died with exit code {worker.process.exitcode}')

    def close(self) -> None:
        """Ask every worker to stop, then make sure it did."""
        for worker in self._pool:
            try:
                worker.connection.send(None)
            except (BrokenPipeError, OSError):
                pass
        for worker in self._pool:
            worker.process.join(timeout=5)
            if worker.process.is_alive():
                worker.process.terminate()
                worker.process.join(timeout=5)
            worker.connection.close()
        self._pool = []

    def __enter__(self) -> ProcessExecutor:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()


# -- Ray ----------------------------------------------------------------------------------------
class RayWorker:
    """A Ray actor's state: one engine, created when the actor starts."""

    def __init__(self, trial_function: TrialFunction) -> None:
        self._trial_function = trial_function
        self._engines = WorkerEngines()

    def run(self, index: int, genome: ControllerSpec,
            trial: TrialConfig) -> tuple[int, TrialOutcome]:
        """One trial, tagged with its index."""
        return index, run_one(self._trial_function, self._engines.for_trial(trial), genome, trial)

    def pid(self) -> int:
        """The actor's process id (tests kill it to check the retry)."""
        return os.getpid()


def check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """Fail fast, with ``ExecutorError``, when a ``host:port`` Ray address does not answer.

    ``ray.init`` would otherwise keep retrying for a minute or more. ``auto`` and ``local``
    are left to Ray, which answers those quickly.
    """
    if address in ('auto', 'local'):
        return
    target = address.split('://', 1)[-1]
    host, _, port = target.rpartition(':')
    if not host or not port.isdigit():
        raise ExecutorError(f'--ray-address {address!r}: expected HOST:PORT, ray://HOST:PORT, '
                            'auto or local')
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as error:
        raise ExecutorError(f'--ray-address {address}: cannot reach the Ray cluster '
                            f'({error.strerror or error})') from None


class RayExecutor:
    """Ray actors, one engine in each: local by default, a cluster with ``address``.

    If Ray is already initialised (a test, a notebook) that session is used and left running;
    otherwise the executor starts one (local with ``workers`` CPUs, or connected to
    ``address``) and shuts it down on ``close``. ``workers`` defaults to the cluster's CPUs.
    """

    def __init__(self, workers: int | None = None, *, address: str | None = None,
                 trial_function: TrialFunction = simulate) -> None:
        try:
            import ray
        except ImportError:
            raise ExecutorError("--executor ray needs Ray: pip install 'snakebot_ros[ray]'") \
                from None
        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            if address is not None:
                check_reachable(address)
            options: dict[str, Any] = {'include_dashboard': False, 'log_to_driver': False}
            if address is None:
                options['num_cpus'] = workers or os.cpu_count() or 1
            try:
                ray.init(address=address, **options)
            except Exception as error:  # noqa: BLE001 - Ray raises many kinds; all mean "no"
                where = 'a local Ray' if address is None else f'Ray at {address}'
                raise ExecutorError(f'--executor ray: cannot start {where} ({error})') \
                    from None
            self._owns = True
        count = workers or max(1, int(ray.cluster_resources().get('CPU', 1)))
        self._actor = ray.remote(num_cpus=1, max_restarts=0)(RayWorker)
        self._trial_function = trial_function
        self._actors = [self._new_actor() for _ in range(count)]
        self.replaced = 0
        """Actors that died and were replaced."""

    def _new_actor(self) -> Any:
        return self._actor.remote(self._trial_function)

    @property
    def workers(self) -> int:
        """Actors."""
        return len(self._actors)

    def actor_pids(self) -> list[int]:
        """Process ids of the actors."""
        return list(self._ray.get([actor.pid.remote() for actor in self._actors]))

    def map(self, genomes: Sequence[ControllerSpec],
            trial: TrialConfig | Sequence[TrialConfig], *,
            on_done: DoneCallback | None = None) -> list[TrialOutcome]:
        """Outcomes of one trial of each genome, in order (see ``Executor``)."""
        ray = self._ray
        trials = per_genome(genomes, trial)
        book = _Retries(genomes, on_done)
        # One genome in the object store per trial is plenty: they are a few kilobytes.
        running: dict[Any, tuple[int, int]] = {}  # object ref -> (actor slot, trial index)
        idle = list(range(len(self._actors)))
        while True:
            while idle and book.queue:
                slot, index = idle.pop(0), book.queue.popleft()
                ref = self._actors[slot].run.remote(index, genomes[index], trials[index])
                running[ref] = (slot, index)
            if not running:
                return book.outcomes()
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                slot, index = running.pop(ref)
                try:
                    received, outcome = ray.get(ref)
                except ray.exceptions.RayActorError as error:
                    # The first line says why (killed, out of memory, failed to start).
                    why = str(error).strip().splitlines()[0][:200] if str(error) else ''
                    LOG.warning('Ray actor died (%s: %s); starting a new one',
                                type(error).__name__, why)
                    self._actors[slot] = self._new_actor()
                    self.replaced += 1
                    book.failed(index, f'Ray actor died ({type(error).__name__})')
                except ray.exceptions.RayError as error:
                    book.failed(index, f'{type(error).__name__}: {error}')
                else:
                    book.done(received, outcome)
                idle.append(slot)

    def close(self) -> None:
        """Stop the actors, and Ray itself if this executor started it."""
        for actor in self._actors:
            self._ray.kill(actor)
        self._actors = []
        if self._owns:
            self._ray.shutdown()

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()


def make_executor(kind: str, workers: int | None = None, *, address: str | None = None,
                  trial_function: TrialFunction = simulate) -> ProcessExecutor | RayExecutor:
    """``process`` or ``ray`` executor; ``ExecutorError`` if it cannot start."""
    if kind == 'process':
        if address is not None:
            raise ExecutorError('--ray-address needs --executor ray')
        return ProcessExecutor(workers, trial_function=trial_function)
    if kind == 'ray':
        return RayExecutor(workers, address=address, trial_function=trial_function)
    raise ExecutorError(f'--executor: unknown executor {kind!r}; choose process or ray')
