"""Progress of an experiment: a rich bar per generation on a terminal, plain lines otherwise.

Both show, per generation, the best and mean fitness, the trials per second and an estimate of
the time left in the whole experiment (an upper bound: a run may stop early on stagnation).
"""
from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any, TextIO

from snakebot_ros.evolution.executors import TrialOutcome
from snakebot_ros.evolution.stats import GenerationStats


def format_duration(seconds: float | None) -> str:
    """``H:MM:SS``, or ``?`` before anything was measured."""
    if seconds is None:
        return '?'
    whole = int(round(seconds))
    return f'{whole // 3600}:{whole // 60 % 60:02d}:{whole % 60:02d}'


class Countdown:
    """Progress of a long script made of known steps (a benchmark's measurements): one line per
    step done, on stderr, with the time so far and an estimate of the time left.

    Steps may differ in cost: each has a weight (its expected cost relative to the others, such
    as an engine's relative speed), and the time left is the time so far per unit of weight
    done, times the weight still to do.
    """

    def __init__(self, what: str, weights: Sequence[float], stream: TextIO | None = None) -> None:
        self.what = what
        self._weights = [float(weight) for weight in weights]
        self._done = 0
        self._stream = stream
        self._start = time.perf_counter()

    def left_s(self) -> float | None:
        """Seconds left at the pace so far; None before the first step."""
        done = sum(self._weights[:self._done])
        if not done:
            return None
        elapsed = time.perf_counter() - self._start
        return elapsed / done * sum(self._weights[self._done:])

    def step(self, text: str) -> None:
        """One more step is done: print ``what: [k/n] text`` with the times."""
        self._done = min(self._done + 1, len(self._weights))
        elapsed = time.perf_counter() - self._start
        print(f'{self.what}: [{self._done}/{len(self._weights)}] {text} '
              f'({format_duration(elapsed)} so far, about {format_duration(self.left_s())} '
              'left)', file=self._stream or sys.stderr, flush=True)


class _Rate:
    """Trials per second over the session, and the time left at that rate."""

    def __init__(self) -> None:
        self.trials = 0
        self.busy_s = 0.0
        self._since: float | None = None
        self.trials_after = 0
        self.pending = 0

    def start(self, trials: int, trials_after: int) -> None:
        self._since = time.perf_counter()
        self.pending = trials
        self.trials_after = trials_after

    def done(self) -> None:
        self.trials += 1
        self.pending -= 1

    def stop(self) -> None:
        if self._since is not None:
            self.busy_s += time.perf_counter() - self._since
            self._since = None

    def per_second(self) -> float | None:
        elapsed = self.busy_s + (0.0 if self._since is None else
                                 time.perf_counter() - self._since)
        return self.trials / elapsed if self.trials and elapsed > 0 else None

    def left_s(self) -> float | None:
        rate = self.per_second()
        return None if rate is None else (self.pending + self.trials_after) / rate


class PlainProgress:
    """One log line per finished generation, for logs and pipes."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self._stream = stream or sys.stdout
        self._rate = _Rate()
        self._generations = 0

    def generation_started(self, run: int, generation: int, trials: int,
                           known: Sequence[float], trials_after: int) -> None:
        """Remember the work ahead for the time estimate."""
        self._rate.start(trials, trials_after)

    def trial_done(self, outcome: TrialOutcome) -> None:
        """Count a trial."""
        self._rate.done()

    def generation_done(self, run: int, stats: GenerationStats, stop: str) -> None:
        """Print the generation's line."""
        self._rate.stop()
        rate = self._rate.per_second()
        line = (f'run {run:02d} gen {stats.generation:03d}  best {stats.best:8.2f}  mean '
                f'{stats.mean:8.2f}  size {stats.best_size:4d}  trials {stats.evaluations:4d}  '
                f'{0.0 if rate is None else rate:.2f} trials/s  {stats.seconds:.1f} s  left '
                f'<= {format_duration(self._rate.left_s())}')
        if stats.blew_up or stats.failed:
            line += f'  blew_up {stats.blew_up} failed {stats.failed}'
        if stop:
            line += f'  [run ends: {stop}]'
        print(line, file=self._stream, flush=True)

    def note(self, text: str) -> None:
        """A line of its own: what the experiment does between generations."""
        print(text, file=self._stream, flush=True)


class RichProgress:
    """A rich progress bar per generation, kept on screen when the generation is done."""

    def __init__(self) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )
        self._progress = Progress(
            TextColumn('run {task.fields[run]:02d} gen {task.fields[generation]:03d}'),
            BarColumn(bar_width=16), MofNCompleteColumn(),
            TextColumn('best {task.fields[best]:8.2f} mean {task.fields[mean]:8.2f}'),
            TextColumn('{task.fields[rate]} trials/s'), TimeElapsedColumn(),
            TextColumn('left <= {task.fields[left]}'))
        self._progress.start()
        self._rate = _Rate()
        self._task: Any = None
        self._values: list[float] = []

    def _fields(self) -> dict[str, Any]:
        rate = self._rate.per_second()
        values = self._values or [0.0]
        return {'best': max(values), 'mean': sum(values) / len(values),
                'rate': '?' if rate is None else f'{rate:.2f}',
                'left': format_duration(self._rate.left_s())}

    def generation_started(self, run: int, generation: int, trials: int,
                           known: Sequence[float], trials_after: int) -> None:
        """Open the generation's bar."""
        self._rate.start(trials, trials_after)
        self._values = list(known)
        fields: dict[str, Any] = {'run': run, 'generation': generation, **self._fields()}
        # A generation made only of known genomes shows as a full bar.
        self._task = self._progress.add_task('', total=max(trials, 1),
                                             completed=0 if trials else 1, **fields)

    def trial_done(self, outcome: TrialOutcome) -> None:
        """Advance the bar."""
        self._rate.done()
        self._values.append(outcome.fitness)
        self._progress.update(self._task, advance=1, **self._fields())

    def generation_done(self, run: int, stats: GenerationStats, stop: str) -> None:
        """Freeze the bar on the generation's final numbers."""
        self._rate.stop()
        fields = self._fields()
        fields.update(best=stats.best, mean=stats.mean)
        self._progress.update(self._task, **fields)
        if stop:
            self._progress.console.print(f'run {run:02d} ends after generation '
                                         f'{stats.generation} ({stop}), best {stats.best:.2f}')

    def note(self, text: str) -> None:
        """A line of its own above the bars: what the experiment does between generations."""
        self._progress.console.print(text, highlight=False, markup=False)

    def close(self) -> None:
        """Leave the terminal as it was."""
        self._progress.stop()
