"""Throughput of evolution: trials per second on 1 and 2 workers, and overhead of a generation.

Run: ``python benchmarks/evolution_throughput.py [--trials N] [--periods K] [--engines E ...]``.
Everything is measured in this one run, on the same genomes, for each engine (MuJoCo, evolution's
default, and PyBullet), and printed as ratios:

- trials/s of the process executor with 1 and with 2 workers on the same ``N`` random genomes
  (workers are started and warmed up before the clock starts);
- parallel efficiency = rate(2) / (2 x rate(1));
- overhead of a generation = 1 - (worker time spent inside trials) / (workers x wall time of
  the generation), measured over bred generations of a real run: selection, variation,
  bookkeeping, transfer, file writing and workers idle at the generation's tail all count;
- the projected wall time of the ``paper`` preset on 2 workers, for each engine: an upper bound
  (every offspring simulated) and the likely figure, with the share of offspring that needed a
  trial in the overhead run (copies and genomes already scored are not simulated again);
- with ``--trials-of EXPERIMENT_DIR``, the same projection at the trial counts that experiment's
  finished runs recorded (``run.json``: runs that stopped on stagnation scored fewer trials
  than the 40-generation figure assumes), for the engine it ran on.

The rates are measured on random genomes (a generation 0), whose folded bodies make more
contacts than evolved gaits, so the projections lean high. The figures go to stdout; a line per
measurement, with the time left, to stderr.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from snakebot_ros.evolution.config import EvolutionConfig  # noqa: E402
from snakebot_ros.evolution.executors import ProcessExecutor, TrialOutcome  # noqa: E402
from snakebot_ros.evolution.operators import initial_population  # noqa: E402
from snakebot_ros.evolution.progress import Countdown  # noqa: E402
from snakebot_ros.evolution.run import generation_rng, read_run_record, run_evolution  # noqa: E402
from snakebot_ros.evolution.stats import GenerationStats  # noqa: E402
from snakebot_ros.genome import Genome  # noqa: E402

ENGINE_COST = {'pybullet': 4.0, 'mujoco': 1.0, 'ode': 1.3}
"""A random genome's trial on each engine relative to MuJoCo: the weights of the time-left
estimate."""


def rate(workers: int, genomes: Sequence[Genome],
         config: EvolutionConfig) -> tuple[float, float]:
    """Trials per second of ``workers`` warmed-up workers on ``genomes``, and the mean CPU
    seconds of a trial (what the rate would be on idle cores: workers / CPU seconds)."""
    with ProcessExecutor(workers) as executor:
        executor.map(genomes[:workers], config.trial)  # start-up and first build off the clock
        start = time.perf_counter()
        outcomes = executor.map(genomes, config.trial)
        elapsed = time.perf_counter() - start
    return len(genomes) / elapsed, sum(o.cpu_seconds for o in outcomes) / len(outcomes)


class _Timer:
    """Progress sink that times generations and sums the workers' trial time."""

    def __init__(self) -> None:
        self.marks: list[float] = []
        self.busy: list[float] = [0.0]

    def generation_started(self, run: int, generation: int, trials: int,
                           known: Sequence[float], trials_after: int) -> None:
        """Nothing to do."""

    def trial_done(self, outcome: TrialOutcome) -> None:
        """Add the trial's worker time."""
        self.busy[-1] += outcome.seconds

    def generation_done(self, run: int, stats: GenerationStats, stop: str) -> None:
        """Mark the end of a generation, files written."""
        self.marks.append(time.perf_counter())
        self.busy.append(0.0)


def overhead(config: EvolutionConfig, workers: int) -> tuple[float, int, float]:
    """Overhead fraction of the bred generations of a short real run, the generations
    measured, and the share of bred offspring that needed a trial."""
    timer = _Timer()
    with ProcessExecutor(workers) as executor, tempfile.TemporaryDirectory() as directory:
        state = run_evolution(config, 0, Path(directory), executor, progress=timer)
    # Generation g (g >= 1) runs from the end of g - 1 to its own end: breeding included.
    wall = sum(b - a for a, b in zip(timer.marks, timer.marks[1:], strict=False))
    busy = sum(timer.busy[1:len(timer.marks)])
    bred = state.rows[1:]
    simulated = (sum(row.evaluations for row in bred)
                 / max(1, len(bred) * (config.population - config.elite)))
    return 1.0 - busy / (workers * wall), len(bred), simulated


def recorded_trials(experiment: Path) -> tuple[str, list[int]]:
    """The engine of an experiment folder and the trials each of its finished runs scored."""
    described = experiment / 'experiment.json'
    try:
        engine = json.loads(described.read_text(encoding='utf-8'))['options']['engine']
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise SystemExit(f'evolution_throughput: {described}: no options.engine ({error!r})'
                         ) from None
    counts = []
    for run in sorted(experiment.glob('run_*')):
        record = read_run_record(run)
        if record is not None and record.get('stop'):
            counts.append(int(record['evaluations']))
    return str(engine), counts


def main() -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=32, help='genomes per rate measurement')
    parser.add_argument('--periods', type=int, default=500, help='control periods per trial')
    parser.add_argument('--generations', type=int, default=3,
                        help='generations of the overhead run (the first is not measured)')
    parser.add_argument('--engines', nargs='+', default=['mujoco', 'pybullet'])
    parser.add_argument('--trials-of', nargs='+', type=Path, default=[], metavar='DIR',
                        help='experiment folders whose recorded trial counts to project too')
    args = parser.parse_args()
    recorded = [(folder, *recorded_trials(folder)) for folder in args.trials_of]
    for folder, engine, _ in recorded:
        if engine not in args.engines:
            parser.error(f'--trials-of {folder}: it ran on {engine}; add it to --engines')
    paper_trials = 20 * (200 + 39 * (200 - 4))
    # Per engine: the 1-worker rate, the 2-worker rate, the overhead run (in trials per
    # worker), weighted by the engine's cost of a trial.
    stages = [(engine, stage, ENGINE_COST.get(engine, 1.0) * trials) for engine in args.engines
              for stage, trials in (('1 worker', args.trials), ('2 workers', args.trials / 2),
                                    ('overhead run', args.generations * args.trials / 2))]
    print(f'evolution_throughput: {len(stages)} measurements ({", ".join(args.engines)}: '
          f'{args.trials} trials of {args.periods} periods on 1 and on 2 workers, then '
          f'{args.generations} generations of {args.trials}); the time left follows each one',
          file=sys.stderr, flush=True)
    countdown = Countdown('evolution_throughput', [weight for *_, weight in stages])
    for engine in args.engines:
        base = EvolutionConfig(population=args.trials, generations=args.generations, runs=1)
        physics = dataclasses.replace(base.trial.physics, engine=engine)
        config = dataclasses.replace(base, trial=dataclasses.replace(
            base.trial, periods=args.periods, physics=physics))
        genomes = initial_population(generation_rng(12345, 0), config)
        one, cpu_one = rate(1, genomes, config)
        countdown.step(f'{engine}: {one:.2f} trials/s on 1 worker')
        two, cpu_two = rate(2, genomes, config)
        countdown.step(f'{engine}: {two:.2f} trials/s on 2 workers')
        fraction, measured, simulated = overhead(config, 2)
        countdown.step(f'{engine}: overhead run')
        print(f'== {engine}: trials of {config.trial.duration_s:g} s on {len(genomes)} random '
              'genomes')
        print(f'1 worker   {one:6.3f} trials/s  ({1 / one:.3f} s per trial, {cpu_one:.3f} '
              'CPU s)')
        print(f'2 workers  {two:6.3f} trials/s  ({cpu_two:.3f} CPU s per trial; a CPU-s per '
              'trial above the 1-worker one means the cores were shared or throttled)')
        print(f'speed-up   {two / one:6.3f} x   parallel efficiency {two / (2 * one):6.1%}')
        # A worker's wall time per trial beyond its CPU time is time it waited for a core:
        # other processes on the machine, not this code.
        waited_one = 1 - cpu_one * one
        waited_two = 1 - cpu_two * two / 2
        print(f'work per trial, 1 vs 2 workers: {cpu_one / cpu_two:6.1%} (CPU-time '
              f'efficiency); workers waiting for a core: {waited_one:.1%} (1 worker), '
              f'{waited_two:.1%} (2)')
        print(f'overhead of a generation (2 workers, {measured} bred generations of '
              f'{config.population}): {fraction:6.1%} of its wall time; {simulated:.0%} of '
              'bred offspring needed a trial')
        idle = 2 / cpu_one * (1 - fraction)
        likely = 20 * (200 + 39 * (200 - 4) * simulated)
        print(f'projected paper preset on 2 workers (20 runs x <= 40 generations x 200, '
              f'<= {paper_trials} trials, likely {likely:.0f}): at the measured rate <= '
              f'{paper_trials / two / 3600:.1f} h, likely {likely / two / 3600:.1f} h; on two '
              f'idle cores ({idle:.2f} trials/s) <= {paper_trials / idle / 3600:.1f} h, likely '
              f'{likely / idle / 3600:.1f} h')
        for folder, used, counts in recorded:
            if used != engine or not counts:
                continue
            twenty = 20 * sum(counts) / len(counts)
            print(f'at the trial counts of {folder} ({len(counts)} finished runs, '
                  f'{sum(counts) / len(counts):.0f} trials a run, {twenty:.0f} for 20 runs): '
                  f'{twenty / two / 3600:.1f} h at the measured rate, '
                  f'{twenty / idle / 3600:.1f} h on two idle cores')
    return 0


if __name__ == '__main__':
    sys.exit(main())
