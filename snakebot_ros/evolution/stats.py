"""What a run and an experiment write: per-generation statistics and the summary across runs.

Every file is written atomically (a temporary file in the same directory, flushed, then
``os.replace``), so a reader, or a run resumed after a kill, sees an old file or a whole new one.
Numbers are written with fixed precision so that two runs with equal results write equal bytes.
"""
from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.files import write_json, write_text

if TYPE_CHECKING:
    from snakebot_ros.genome import Genome

GENERATION_COLUMNS = ('generation', 'best', 'mean', 'median', 'best_size', 'evaluations',
                      'seconds', 'blew_up', 'failed')
"""Header of ``generations.csv``; ``seconds`` is the only column that varies between
identical runs."""
SUMMARY_COLUMNS = ('run', 'seed', 'generations', 'stop', 'best', 'best_generation', 'best_size',
                   'success', 'success_generation', 'evaluations', 'seconds')
"""Header of ``summary.csv``: one row per run."""


@dataclass(frozen=True)
class GenerationStats:
    """One row of ``generations.csv``."""

    generation: int
    best: float
    """Best fitness of the generation."""
    mean: float
    median: float
    best_size: int
    """Nodes of both trees of the generation's best genome."""
    evaluations: int
    """Trials simulated for the generation (elites and repeats of known genomes are not)."""
    seconds: float
    """Wall time of the generation. Seconds."""
    blew_up: int = 0
    """Trials of the generation whose physics blew up (scored 0)."""
    failed: int = 0
    """Trials that failed twice (scored 0)."""

    @classmethod
    def of(cls, generation: int, fitness: Sequence[float], best_size: int, evaluations: int,
           seconds: float, blew_up: int = 0, failed: int = 0) -> GenerationStats:
        """Statistics of a generation's fitness values."""
        values = np.asarray(fitness, dtype=float)
        return cls(generation, float(values.max()), float(values.mean()),
                   float(np.median(values)), best_size, evaluations, seconds, blew_up, failed)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form (for the checkpoint)."""
        return {name: getattr(self, name) for name in GENERATION_COLUMNS}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GenerationStats:
        """Inverse of ``to_dict``."""
        return cls(int(data['generation']), float(data['best']), float(data['mean']),
                   float(data['median']), int(data['best_size']), int(data['evaluations']),
                   float(data['seconds']), int(data['blew_up']), int(data['failed']))

    def csv_row(self) -> list[str]:
        """The row's cells, with fixed precision."""
        return [str(self.generation), f'{self.best:.6f}', f'{self.mean:.6f}',
                f'{self.median:.6f}', str(self.best_size), str(self.evaluations),
                f'{self.seconds:.3f}', str(self.blew_up), str(self.failed)]


def _csv(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def write_generations(path: Path, rows: Sequence[GenerationStats]) -> None:
    """Write ``generations.csv`` from all rows so far (rewritten whole, atomically)."""
    write_text(path, _csv(GENERATION_COLUMNS, [row.csv_row() for row in rows]))


@dataclass(frozen=True)
class RunSummary:
    """One run's outcome: a row of ``summary.csv``."""

    run: int
    seed: int
    generations: int
    """Generations evaluated."""
    stop: str
    """Why the run ended: ``generations`` or ``stagnation``."""
    best: float
    best_generation: int
    """Generation in which the run's best genome first appeared."""
    best_size: int
    success: bool
    """Best fitness reached the success fitness within the success generations."""
    success_generation: int | None
    """First generation whose best reached the success fitness, if any."""
    evaluations: int
    seconds: float

    @classmethod
    def of(cls, *, run: int, seed: int, stop: str, best: Genome, best_generation: int,
           rows: Sequence[GenerationStats], success_fitness: float,
           success_generations: int | None = None) -> RunSummary:
        """A run's row from its generations: a success is a generation whose best reached
        ``success_fitness`` (before ``success_generations``, when given)."""
        reached = [row.generation for row in rows if row.best >= success_fitness
                   and (success_generations is None or row.generation < success_generations)]
        return cls(run=run, seed=seed, generations=len(rows), stop=stop,
                   best=float(best.fitness or 0.0), best_generation=best_generation,
                   best_size=best.size, success=bool(reached),
                   success_generation=reached[0] if reached else None,
                   evaluations=sum(row.evaluations for row in rows),
                   seconds=sum(row.seconds for row in rows))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form."""
        return {name: getattr(self, name) for name in SUMMARY_COLUMNS}

    def csv_row(self) -> list[str]:
        """The row's cells, with fixed precision."""
        reached = '' if self.success_generation is None else str(self.success_generation)
        return [str(self.run), str(self.seed), str(self.generations), self.stop,
                f'{self.best:.6f}', str(self.best_generation), str(self.best_size),
                str(self.success).lower(), reached, str(self.evaluations), f'{self.seconds:.3f}']


def write_summary(directory: Path, summaries: Sequence[RunSummary], *,
                  config: dict[str, Any], success_fitness: float,
                  success_generations: int,
                  extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``summary.csv`` and ``summary.json`` of an experiment; return the JSON object."""
    ordered = sorted(summaries, key=lambda summary: summary.run)
    write_text(directory / 'summary.csv',
               _csv(SUMMARY_COLUMNS, [summary.csv_row() for summary in ordered]))
    best = max(ordered, key=lambda summary: (summary.best, -summary.run))
    # A run has at most ``generations``: a longer window (the quick preset keeps the paper's
    # 40 for at most 20) would describe generations no run has.
    generations = config.get('generations')
    within = (min(success_generations, generations) if isinstance(generations, int)
              else success_generations)
    data = {
        'runs': len(ordered),
        'successes': sum(summary.success for summary in ordered),
        'success_rule': f'best fitness >= {success_fitness:g} within {within} generations',
        'best': {'run': best.run, 'seed': best.seed, 'fitness': best.best,
                 'generation': best.best_generation, 'genome': f'run_{best.run:02d}/best.json'},
        'mean_best': float(np.mean([summary.best for summary in ordered])),
        'evaluations': sum(summary.evaluations for summary in ordered),
        'per_run': [summary.to_dict() for summary in ordered],
        'config': config,
        **(extra or {}),
    }
    write_json(directory / 'summary.json', data)
    return data
