"""What the model-validation studies (``studies/*.py``) share: one trial worker, the reference
gaits, a process pool with progress, and the convergence tables and figure.

A study is a list of :class:`Job`: a genome, the whole trial configuration it runs in (scene,
physics settings, robot, perturbed world), the labels that name it in the study's table, and
the quantities to measure (:data:`QUANTITIES`). :func:`run_job` runs one trial through
:func:`snakebot_ros.sim.trial.run_trial` and returns one row, the labels then the quantities, in
that order (a study's CSV columns); :func:`run_jobs` runs a list on a process pool, rows in the
order of the jobs. Only genomes and plain configuration cross the process boundary; each worker
process keeps one engine of each kind and the scenes it has read (a world is rebuilt per trial,
so reusing them never changes a result).

The convergence studies score every reference gait at a fine reference setting and at the
settings under study, and compare each with the reference; :func:`chaos_floor` is the
reference with every segment's mass changed by one part in a billion, which no setting can be
expected to beat: the gait of a chained body is chaotic.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.executors import WorkerEngines
from snakebot_ros.evolution.families import FIXED_LRF, gait_family
from snakebot_ros.evolution.progress import format_duration
from snakebot_ros.genome import Genome, LrfGenes
from snakebot_ros.gp.tree import parse
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.result import TrialResult
from snakebot_ros.sim.trial import Trace, run_trial

Row = dict[str, Any]
"""One trial's row: the job's labels, then its measured quantities."""
Measure = tuple[str | tuple[str, str], ...]
"""What a job measures, in column order: quantities of :data:`QUANTITIES`, each under its own
name or, as ``(column, quantity)``, under another."""

STRONG = 90.0
"""Reference fitness from which a gait counts as strong: one that sidewinds freely, where chaos
barely matters (its error is reported in %); the others are marginal, stuck against a wall or
not, and flip on any perturbation."""
CHAOS_MASS_SCALE = 1 + 1e-9
"""The chaos floor's change of every segment's mass."""

REFERENCE_LRF = LrfGenes(orientation_deg=0.0, range_cm=40.0, threshold_deg=10.0)
"""The LRF chromosome of the reference gaits (only ``sensing`` reads it)."""
REFERENCE_WAVES: dict[str, tuple[float, float, float, float]] = {
    f'{"+" if ah > 0 else "-"}{av}/{w}/{k}': (ah, av, w, k)
    for ah in (0.3, -0.3) for av in (0.4, 0.5) for w, k in ((4.0, 0.6), (3.0, 0.5))
}
"""The open-loop reference sidewinders by name: (lifting amplitude, rad, whose sign sets the
direction of travel; bending amplitude, rad; frequency, rad/s; phase per segment, rad)."""
SENSING = ('(* (+ 0.2 (* 0.3 lrf)) (cos (+ (* 3.5 time) (* 0.6 segment_id))))',
           '(* 0.5 (sin (+ (* 3.5 time) (* 0.6 segment_id))))')
"""The reference gait that uses its sensors: horizontal and vertical trees."""


def wave(horizontal_rad: float, vertical_rad: float, omega_rad_s: float, phase_rad: float, *,
         lrf: LrfGenes = FIXED_LRF, max_rate_deg_s: float | None = None) -> Genome:
    """The travelling sidewinder ``h cos(w t + k i)`` lifting, ``v sin(w t + k i)`` bending: a
    point of the ``wave`` gait family (any numbers, not only its searched ranges), its
    commands rate-limited to ``max_rate_deg_s`` (None: no limit)."""
    return gait_family('wave').genome_of(
        {'amp_h': horizontal_rad, 'amp_v': vertical_rad, 'omega': omega_rad_s, 'k': phase_rad},
        lrf=lrf, max_rate_deg_s=max_rate_deg_s or 0.0)


def reference_genomes() -> dict[str, Genome]:
    """The reference gaits by name: the sidewinders of :data:`REFERENCE_WAVES` of both
    directions and of two frequencies, wavelengths and amplitudes, and ``sensing``."""
    found = {name: wave(*numbers, lrf=REFERENCE_LRF) for name, numbers in REFERENCE_WAVES.items()}
    found['sensing'] = Genome(REFERENCE_LRF,
                              parse(SENSING[0], field='horizontal', allow_adf=False),
                              parse(SENSING[1], field='vertical', allow_adf=True))
    return found


def chaos_floor(config: TrialConfig) -> TrialConfig:
    """``config`` with every segment's mass scaled by :data:`CHAOS_MASS_SCALE`."""
    return replace(config, robot=replace(config.robot,
                                         mass_kg=config.robot.mass_kg * CHAOS_MASS_SCALE))


@dataclass(frozen=True)
class Measured:
    """What a quantity is computed from: one trial's result and its cost."""

    result: TrialResult
    config: TrialConfig
    seconds: float
    """Wall time of the trial. Seconds."""
    cpu_seconds: float
    """CPU time of the worker process for the trial, unaffected by other load. Seconds."""

    def shift(self) -> np.ndarray:
        """Displacement of the centre of mass on the plane over the trial (up to the period a
        blown-up trial blew up). Metres."""
        com = self.trace().com
        return com[min(self.result.periods, len(com) - 1), :2] - com[0, :2]

    def trace(self) -> Trace:
        """The trial's trace (:func:`run_trial` always records one)."""
        assert self.result.trace is not None
        return self.result.trace


def _max_period_speed(m: Measured) -> float:
    angles = m.trace().joint_angles
    speed = (np.abs(np.diff(angles, axis=0)).max() / m.config.period_s if len(angles) > 1
             else 0.0)
    return math.degrees(speed)


def _max_angle(m: Measured) -> float:
    angles = m.trace().joint_angles
    return math.degrees(float(np.abs(angles).max())) if len(angles) else 0.0


def _heading(m: Measured) -> float:
    # A blown-up trial has no heading (its score is 0): NaN, left out of the spreads.
    if m.result.blew_up:
        return float('nan')
    shift = m.shift()
    return math.degrees(math.atan2(shift[1], shift[0]))


QUANTITIES: dict[str, Callable[[Measured], Any]] = {
    'fitness': lambda m: m.result.fitness,
    'distance_cm': lambda m: m.result.distance_cm,
    'blew_up': lambda m: m.result.blew_up,
    'seconds': lambda m: m.seconds,
    'cpu_seconds': lambda m: m.cpu_seconds,
    'max_period_speed_deg_s': _max_period_speed,
    'max_angle_deg': _max_angle,
    'heading_deg': _heading,
    'displacement_cm': lambda m: float(100 * np.hypot(*m.shift())),
    'wall_contacts': lambda m: sum(m.result.wall_contacts.get(s, 0) for s in ('left', 'right')),
    'joint_angles': lambda m: m.trace().joint_angles,
}
"""What a job can measure, by name: the fitness; the scene's distance (cm); whether the physics
blew up; the trial's wall and CPU time (s); the fastest joint motion of any period (deg/s: the
servos' limit is 100) and the largest joint angle reached (deg, the stops are at 55); the
heading of the centre of mass's displacement on the plane (degrees from +X, NaN for a blown-up
trial) and its length (cm); the wall contacts on either side (needs the full trace); the (K, 28)
joint-angle trace (rad)."""


@dataclass(frozen=True)
class Job:
    """One trial of a study, and what its row holds."""

    genome: Genome
    config: TrialConfig
    """The whole trial: scene, physics settings, robot, world."""
    labels: Mapping[str, Any] = field(default_factory=dict)
    """The row's first columns, in order: what the trial is (gait, scene, setting, ...)."""
    measure: Measure = ('fitness',)
    """The row's next columns (:data:`Measure`)."""
    full_trace: bool = True
    """Read every sensor and wall contact each period (``run_trial``'s ``full_trace``); the
    motion and the fitness are the same without."""

    def __post_init__(self) -> None:
        unknown = [q for q in self.measure
                   if (q if isinstance(q, str) else q[1]) not in QUANTITIES]
        if unknown:
            raise ValueError(f'unknown quantity {unknown[0]!r}; choose from '
                             + ', '.join(QUANTITIES))


def grid_jobs(genomes: Mapping[str, Genome], scenes: Sequence[str], settings: Sequence[Any],
              config: Callable[[str, Any], TrialConfig],
              labels: Callable[[Any], Mapping[str, Any]], measure: Measure, *,
              full_trace: bool = True) -> list[Job]:
    """Every genome in every scene at every setting, in that nesting: ``config(scene,
    setting)`` is the trial, the labels are ``gait`` and ``scene`` then ``labels(setting)``."""
    return [Job(genome, config(scene, setting),
                labels={'gait': gait, 'scene': scene, **labels(setting)}, measure=measure,
                full_trace=full_trace)
            for gait, genome in genomes.items() for scene in scenes for setting in settings]


_ENGINES: dict[int, WorkerEngines] = {}
_SCENES: dict[tuple[str, float], Scene] = {}


def _engines() -> WorkerEngines:
    # Keyed by process: a forked worker builds its own engines, never the parent's.
    return _ENGINES.setdefault(os.getpid(), WorkerEngines())


def run_job(job: Job) -> Row:
    """Run ``job``'s trial on this process's engine and return its row."""
    config = job.config
    key = (config.scene, config.robot.length_m)
    if key not in _SCENES:
        _SCENES[key] = load_scene(config.scene, length_m=config.robot.length_m)
    engine = _engines().for_trial(config)
    start, start_cpu = time.perf_counter(), time.process_time()
    result = run_trial(job.genome, config, engine=engine, scene=_SCENES[key],
                       full_trace=job.full_trace)
    measured = Measured(result, config, time.perf_counter() - start,
                        time.process_time() - start_cpu)
    row: Row = dict(job.labels)
    for entry in job.measure:
        column, quantity = (entry, entry) if isinstance(entry, str) else entry
        row[column] = QUANTITIES[quantity](measured)
    return row


class _Progress:
    """Trials done, time spent and time left: rich's bar on a terminal, else a line every tenth
    of the work (for logs and pipes)."""

    def __init__(self, total: int, stream: TextIO) -> None:
        self.total, self.stream, self.done = total, stream, 0
        self.start = time.perf_counter()
        self._shown = 0
        self._bar: Any = None
        if stream.isatty():
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)
            # No redirection of stdout and stderr: the pool's workers fork while it runs.
            self._bar = Progress(
                TextColumn('{task.description}'), BarColumn(), MofNCompleteColumn(),
                TimeElapsedColumn(), TextColumn('left'), TimeRemainingColumn(),
                console=Console(file=stream), redirect_stdout=False, redirect_stderr=False)
            self._task = self._bar.add_task('trials', total=total)
            self._bar.start()

    def step(self) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update(self._task, advance=1)
            return
        tenth = self.done * 10 // max(self.total, 1)
        if tenth == self._shown and self.done < self.total:
            return
        self._shown = tenth
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.done * (self.total - self.done)
        print(f'{self.done}/{self.total} trials, {format_duration(elapsed)} elapsed, '
              f'{format_duration(left)} left', file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


def run_jobs(jobs: Sequence[Job], *, workers: int,
             progress: TextIO | None = sys.stderr) -> list[Row]:
    """The rows of ``jobs``, in their order, from ``workers`` processes (1: this one), with
    the progress written to ``progress`` (None: nothing)."""
    meter = _Progress(len(jobs), progress) if progress is not None and jobs else None
    try:
        if workers <= 1:
            rows = []
            for job in jobs:
                rows.append(run_job(job))
                if meter:
                    meter.step()
            return rows
        found: list[Row | None] = [None] * len(jobs)
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
            for future in as_completed(futures):
                found[futures[future]] = future.result()
                if meter:
                    meter.step()
        return [row for row in found if row is not None]
    finally:
        if meter:
            meter.close()


def study_parser(description: str, *, out: str | None) -> argparse.ArgumentParser:
    """A study's command line: ``--out`` (the folder of its outputs, by default ``out``; None:
    required) and ``--workers`` (processes that run trials, by default one per CPU)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument('--out', type=Path, default=None if out is None else Path(out),
                        required=out is None)
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    return parser


def write_text(lines: Sequence[str], path: Path) -> None:
    """``lines`` as a text file (with a final newline), and printed."""
    text = '\n'.join(lines) + '\n'
    print(text, end='')
    path.write_text(text, encoding='utf-8')


def write_csv(rows: Sequence[Row], path: Path) -> None:
    """``rows`` as CSV, the columns those of the first row."""
    with open(path, 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


GaitScene = tuple[Any, Any]
"""A reference gait in one scene: the row's (``gait``, ``scene``)."""


def reference_fitness(rows: Iterable[Row], is_reference: Callable[[Row], bool]
                      ) -> dict[GaitScene, float]:
    """The fitness of each gait in each scene at the reference setting."""
    return {(r['gait'], r['scene']): float(r['fitness']) for r in rows if is_reference(r)}


def add_abs_error(rows: Iterable[Row], reference: Mapping[GaitScene, float]) -> None:
    """Give every row its ``abs_error``: |fitness - the reference's|."""
    for r in rows:
        r['abs_error'] = abs(float(r['fitness']) - reference[(r['gait'], r['scene'])])


def strong_gaits(reference: Mapping[GaitScene, float]) -> set[GaitScene]:
    """The gaits whose reference fitness is at least :data:`STRONG`."""
    return {key for key, value in reference.items() if value >= STRONG}


@dataclass(frozen=True)
class SettingErrors:
    """How one setting's fitness compares with the reference's, over the gaits and scenes."""

    mean_abs: float
    max_abs: float
    bias: float
    """Mean signed error."""
    strong_pct: float
    """Largest relative error on the strong gaits, % (NaN without one)."""
    seconds: float
    """Mean cost of a trial (the column ``seconds_key``). Seconds."""
    max_speed_deg_s: float
    """Fastest joint motion of any period of any trial. Degrees per second."""
    blow_ups: int


def setting_errors(rows: Sequence[Row], reference: Mapping[GaitScene, float],
                   strong: set[GaitScene], *, seconds_key: str = 'seconds') -> SettingErrors:
    """The errors of one setting's ``rows`` (which carry ``abs_error``) against
    ``reference``."""
    errors = [float(r['abs_error']) for r in rows]
    signed = [float(r['fitness']) - reference[(r['gait'], r['scene'])] for r in rows]
    strong_pct = [100 * abs(float(r['fitness']) / reference[(r['gait'], r['scene'])] - 1)
                  for r in rows if (r['gait'], r['scene']) in strong]
    return SettingErrors(
        mean_abs=float(np.mean(errors)), max_abs=max(errors), bias=float(np.mean(signed)),
        strong_pct=max(strong_pct, default=float('nan')),
        seconds=float(np.mean([float(r[seconds_key]) for r in rows])),
        max_speed_deg_s=max(float(r['max_period_speed_deg_s']) for r in rows),
        blow_ups=sum(bool(r['blew_up']) for r in rows))


def plot_convergence(series: Mapping[str, Sequence[tuple[float, float, float]]], floor: float,
                     title: str, path: Path) -> None:
    """Mean fitness error against the step and against the cost of a trial, one line per
    series of (step in ms, mean error, seconds per trial), with the chaos floor."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for ax in (ax1, ax2):
        ax.axhline(floor, color='grey', ls='--', label='chaos floor (mass x (1+1e-9))')
    for (name, points), marker in zip(series.items(), 'os^v', strict=False):
        ax1.plot([p[0] for p in points], [p[1] for p in points], marker=marker, label=name)
        ax2.plot([p[2] for p in points], [p[1] for p in points], marker=marker, label=name)
    ax1.set_xscale('log')
    ax1.set_xlabel('physics step (ms)')
    ax2.set_xlabel('wall time per 20 s trial (s)')
    for ax in (ax1, ax2):
        ax.set_ylabel('mean |fitness - reference|')
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ['CHAOS_MASS_SCALE', 'QUANTITIES', 'REFERENCE_LRF', 'REFERENCE_WAVES', 'SENSING',
           'STRONG', 'Job', 'Measure', 'Measured', 'Row', 'SettingErrors', 'add_abs_error',
           'chaos_floor', 'grid_jobs', 'plot_convergence', 'reference_fitness',
           'reference_genomes', 'run_job', 'run_jobs', 'setting_errors', 'strong_gaits',
           'study_parser', 'wave', 'write_csv', 'write_text']
