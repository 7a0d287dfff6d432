"""The run-folder format: the names of the files a run and an experiment write, the
per-generation statistics (written, and read back checked) and the summary across runs.

This module is the one home of that format: the evolver (:mod:`snakebot_ros.evolution.run`,
:mod:`snakebot_ros.evolution.cmaes`) writes with its names and writers, and whoever reads a run
folder (``analyze``, :mod:`snakebot_ros.evolution.plot`) reads ``generations.csv`` with
:func:`read_generations`, which checks it as a genome file is checked: damage is a
:class:`RunFileError` naming the file and the line or column, never a number made up.

Layout under an experiment directory (``run_00`` is run 0)::

    experiment.json          options and resolved configuration (what --resume checks)
    summary.csv, summary.json  one row per run, written once all runs have ended
    run_00/config.json       configuration, run index and seed
    run_00/generations.csv   one row per generation (GENERATION_COLUMNS)
    run_00/best_gen_000.json best genome of each generation, with provenance
    run_00/best.json         best genome of the run, with provenance {run, generation, seed}
    run_00/checkpoint.json   population and bookkeeping after the last completed generation
    run_00/run.json          the run's status: generations, why it stopped, its best
    run_00/other_engine.json, run_00/robust.json   the finished run's best re-scored
    run_00/trials.csv        a CMA-ES run's candidates, one a row
    run_00/adaptation.json, run_00/adaptation.png   how a run started from another recovered

(``--holdout`` adds ``selected.json`` and ``holdout.json``: :mod:`snakebot_ros.evolution.holdout`.)

Every file is written atomically (a temporary file in the same directory, flushed, then
``os.replace``), so a reader, or a run resumed after a kill, sees an old file or a whole new one.
Numbers are written with fixed precision so that two runs with equal results write equal bytes.
"""
from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.files import write_json, write_text

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

EXPERIMENT_FILE = 'experiment.json'
"""An experiment's options and resolved configuration."""
SUMMARY_CSV_FILE = 'summary.csv'
SUMMARY_FILE = 'summary.json'
"""What the evolver writes into an experiment folder once all its runs have ended."""
RUN_FOLDER_GLOB = 'run_*'
"""The run folders of an experiment folder (:func:`run_folder_name`)."""
RUN_CONFIG_FILE = 'config.json'
"""A run's configuration, index, seed and code."""
GENERATIONS_FILE = 'generations.csv'
"""One row per generation: :data:`GENERATION_COLUMNS`."""
BEST_FILE = 'best.json'
"""The best genome of a run."""
BEST_OF_GENERATION_GLOB = 'best_gen_*.json'
"""The best genome of each generation (:func:`best_of_generation_file`)."""
CHECKPOINT_FILE = 'checkpoint.json'
"""The whole state of a run after its last generation, for ``--resume`` (kept out of git)."""
RUN_FILE = 'run.json'
"""A run's status in a few lines (seed, generations, why it stopped, its best): what a
curated result keeps of the checkpoint."""
OTHER_ENGINE_FILE = 'other_engine.json'
"""A finished run's best genome scored in the other engine."""
ROBUST_FILE = 'robust.json'
"""A finished run's best genome scored in perturbed worlds."""
TRIALS_FILE = 'trials.csv'
"""One row per candidate of a CMA-ES run: its fitness and its family's numbers."""
HOLDOUT_FILE = 'holdout.json'
"""Every candidate's holdout scores, the choice, and the selected genome's checks."""
SELECTED_FILE = 'selected.json'
"""The run's genome chosen on the holdout worlds (``--holdout``)."""
ADAPTATION_FILE = 'adaptation.json'
ADAPTATION_PLOT_FILE = 'adaptation.png'
"""How a run started from another's best (``--resume-from``) recovered from a change."""


def run_folder_name(run: int) -> str:
    """The folder of run ``run`` (0-based) in an experiment folder: ``run_00``."""
    return f'run_{run:02d}'


def best_of_generation_file(generation: int) -> str:
    """The file of a generation's best genome in a run folder: ``best_gen_000.json``."""
    return f'best_gen_{generation:03d}.json'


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


class RunFileError(ValueError):
    """A run-folder file that cannot be read back as written; the message starts with the
    path and names the line and the column at fault."""


REQUIRED_COLUMNS = ('generation', 'best')
"""Columns without which a ``generations.csv`` is not one (a CMA-ES baseline's table, of
other columns, has them too)."""
OPTIONAL_COLUMNS = ('mean', 'median', 'evaluations')
"""Columns :func:`read_generations` returns as NaN when a table has none; ``evaluations``
counts the trials a generation needed."""
_INTEGER_COLUMNS = frozenset(('generation', 'best_size', 'evaluations', 'blew_up', 'failed'))


def _cell(text: str, path: Path, line: int, column: str) -> float:
    """A checked cell of one of :data:`GENERATION_COLUMNS`."""
    if column in _INTEGER_COLUMNS:
        try:
            value = int(text)
        except ValueError:
            raise RunFileError(f'{path} line {line}: column {column}: {text!r} is not an '
                               'integer') from None
        if value < 0:
            raise RunFileError(f'{path} line {line}: column {column}: {value} is negative')
        return float(value)
    try:
        number = float(text)
    except ValueError:
        raise RunFileError(f'{path} line {line}: column {column}: {text!r} is not a '
                           'number') from None
    if not math.isfinite(number):
        raise RunFileError(f'{path} line {line}: column {column}: {text!r} is not finite')
    return number


def read_generations(path: Path) -> dict[str, np.ndarray]:
    """The columns of a run's ``generations.csv`` as arrays: :data:`REQUIRED_COLUMNS` and
    :data:`OPTIONAL_COLUMNS` (NaN where the table has none), all checked.

    The evolver rewrites the file whole, atomically, one row a generation from 0 on, every row
    ending in a newline; so a file that does not end in one lost its end afterwards (its last
    number may be cut: ``9.`` of ``9.5``), and a row of other fields than the header, a
    generation out of order or a cell of one of :data:`GENERATION_COLUMNS` that is not of its
    kind was changed. Each is a :class:`RunFileError` naming the file and the line (and the
    column), as is a file that cannot be read, has no such columns or no row; and so is a table
    of another number of rows than the ``run.json`` beside it counts, once that says the run
    has ended (a table cut at a line's end).
    """
    # run.json first: the evolver writes it after the table, so a record read before the table
    # that says the run has ended was written after the table's last change.
    ended = _ended_after(path.parent / RUN_FILE)
    try:
        with open(path, encoding='utf-8', newline='') as stream:
            text = stream.read()
        table = list(csv.reader(io.StringIO(text, newline='')))
    except OSError as exc:
        raise RunFileError(f'{path}: cannot read ({exc.strerror or exc})') from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise RunFileError(f'{path}: not a CSV table ({exc})') from None
    if not table:
        raise RunFileError(f'{path}: empty (no header)')
    if not text.endswith(('\n', '\r')):
        raise RunFileError(f'{path}: cut off in line {len(table)} (the file lost its end: '
                           'the evolver ends every line with a newline)')
    header, rows = table[0], table[1:]
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        raise RunFileError(f'{path}: not a generations table: column {missing[0]!r} missing')
    if len(set(header)) != len(header):
        raise RunFileError(f'{path} line 1: a column named twice')
    if not rows:
        raise RunFileError(f'{path}: no generations recorded')
    checked = [(index, name) for index, name in enumerate(header) if name in GENERATION_COLUMNS]
    columns: dict[str, list[float]] = {name: [] for name in header if name in GENERATION_COLUMNS}
    for line, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise RunFileError(f'{path} line {line}: {len(row)} fields, the header has '
                               f'{len(header)}')
        for index, name in checked:
            columns[name].append(_cell(row[index], path, line, name))
        generation = int(columns['generation'][-1])
        if generation != line - 2:
            raise RunFileError(f'{path} line {line}: column generation: {generation}, expected '
                               f'{line - 2} (the rows are generations 0, 1, 2, ... in order)')
    if ended is not None and ended != len(rows):
        why = 'the table lost its end' if ended > len(rows) else 'one of them was changed'
        raise RunFileError(f'{path}: {len(rows)} generations, but {RUN_FILE} beside it says the '
                           f'run ended after {ended} ({why})')
    nothing = [math.nan] * len(rows)
    return {name: np.asarray(columns.get(name, nothing), dtype=float)
            for name in (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS)}


def _ended_after(path: Path) -> int | None:
    """The generations of a run that has ended, as its ``run.json`` beside the table counts
    them; None while the run goes on (the evolver writes the table first, then ``run.json``)
    or without a readable record (whose damage the readers of the record report)."""
    try:
        record = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or not record.get('stop'):
        return None
    generations = record.get('generations')
    return generations if isinstance(generations, int) and not isinstance(generations,
                                                                              bool) else None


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
    def of(cls, *, run: int, seed: int, stop: str, best: ControllerSpec, best_generation: int,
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
    write_text(directory / SUMMARY_CSV_FILE,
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
                 'generation': best.best_generation,
                 'genome': f'{run_folder_name(best.run)}/{BEST_FILE}'},
        'mean_best': float(np.mean([summary.best for summary in ordered])),
        'evaluations': sum(summary.evaluations for summary in ordered),
        'per_run': [summary.to_dict() for summary in ordered],
        'config': config,
        **(extra or {}),
    }
    write_json(directory / SUMMARY_FILE, data)
    return data
