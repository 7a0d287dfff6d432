"""Generations per hour of the paper preset at this checkout against a base commit, side by side.

Run: ``python benchmarks/evolution_speedup.py [--base COMMIT] [--engines mujoco ode]
[--population 200] [--generations 4] [--seeds 0 1] [--workers 2]``.

The same short paper-preset evolution (one run per seed, Table 1's operators, 20 s trials in
the corridor) is made by the evolver of this checkout and by that of ``--base``, checked out
in a ``git worktree`` (its ODE extension built there), one after the other on the same
machine, in ABBA order per seed so that a drift of the machine's load falls on both. For each
engine it prints:

- the generation time of each side (the sum of ``generations.csv``'s ``seconds``: breeding,
  the trials and the run's files; not the start-up or the re-scoring of the run's best), the
  evolver processes' CPU time (workers included), and their ratios: generations per hour of
  this checkout over the base's;
- the trials each side ran in the bred generations, and the share of bred offspring that
  needed one (the fitness cache's doing);
- whether the two sides made the same experiment: every ``generations.csv`` result column and
  every best-of-generation genome, bit for bit (the cost columns aside);
- the paper's experiment (20 runs of 200 x <= 40) projected from the committed throughput of
  the base (``results/speed/``'s idle-core projection, given with ``--base-hours``) divided by
  the measured ratio.
"""
from __future__ import annotations

import argparse
import csv
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PYTHON = Path(sys.executable)
RESULT_COLUMNS = ('generation', 'best', 'mean', 'median', 'best_size')


@dataclass
class Side:
    """One evolver's measurements summed over the seeds."""

    name: str
    tree: Path
    generation_s: float = 0.0
    cpu_s: float = 0.0
    wall_s: float = 0.0
    bred_trials: int = 0
    bred_offspring: int = 0


def worktree(commit: str, path: Path) -> Path:
    """A detached worktree of ``commit`` at ``path`` with its ODE extension built."""
    if not (path / '.git').exists():
        subprocess.run(['git', '-C', str(REPO), 'worktree', 'add', '--detach', str(path),
                        commit], check=True, stdout=subprocess.DEVNULL)
    if not list((path / 'snakebot_ros' / 'physics').glob('_odesim*.so')):
        subprocess.run([str(PYTHON), 'setup.py', 'build_ext', '--inplace'], cwd=path,
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return path


def evolve(side: Side, engine: str, seed: int, args: argparse.Namespace,
           out: Path) -> list[dict[str, str]]:
    """One run of ``side``'s evolver; its generation rows (and the side's sums updated)."""
    command = [str(PYTHON), '-P', '-m', 'snakebot_ros.cli.evolver', '--preset', 'paper',
               '--runs', '1', '--seed', str(seed), '--population', str(args.population),
               '--generations', str(args.generations), '--engine', engine,
               '--workers', str(args.workers), '--out', str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, cwd=side.tree, check=True, stdout=subprocess.DEVNULL,
                   env={**os.environ, 'PYTHONPATH': str(side.tree)}, stdin=subprocess.DEVNULL)
    side.wall_s += time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    side.cpu_s += (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with (out / 'run_00' / 'generations.csv').open(newline='', encoding='utf-8') as handle:
        rows = list(csv.DictReader(handle))
    side.generation_s += sum(float(row['seconds']) for row in rows)
    side.bred_trials += sum(int(row['evaluations']) for row in rows[1:])
    side.bred_offspring += (len(rows) - 1) * (args.population - 4)
    return rows


def same_experiment(base: Path, this: Path, base_rows: list[dict[str, str]],
                    rows: list[dict[str, str]]) -> bool:
    """Whether two runs gave the same results: result columns and best-of-generation files."""
    if [{c: r[c] for c in RESULT_COLUMNS} for r in base_rows] != \
            [{c: r[c] for c in RESULT_COLUMNS} for r in rows]:
        return False
    names = sorted(p.name for p in (base / 'run_00').glob('best_gen_*.json'))
    return bool(names) and all((base / 'run_00' / name).read_bytes()
                               == (this / 'run_00' / name).read_bytes()
                               for name in [*names, 'best.json'])


def main() -> int:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--base', default='89aca6f', help='the commit to compare with')
    parser.add_argument('--engines', nargs='+', default=['mujoco', 'ode'])
    parser.add_argument('--population', type=int, default=200)
    parser.add_argument('--generations', type=int, default=4)
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1])
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--base-hours', nargs='*', default=['mujoco=6.1', 'ode=6.0'],
                        metavar='ENGINE=H', help="the base's projected hours of the paper's "
                        'experiment on two idle cores (results/speed/)')
    parser.add_argument('--worktree', type=Path, default=None,
                        help='where the base is checked out (default: under /tmp)')
    args = parser.parse_args()
    base_hours = dict(item.split('=') for item in args.base_hours)
    commit = subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short', args.base],
                            check=True, capture_output=True, text=True).stdout.strip()
    here = subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short', 'HEAD'],
                          check=True, capture_output=True, text=True).stdout.strip()
    if subprocess.run(['git', '-C', str(REPO), 'status', '--porcelain', '--untracked-files=no'],
                      check=True, capture_output=True, text=True).stdout.strip():
        here += '+changes'  # what runs is the working tree, not the commit alone
    tree = worktree(commit, args.worktree or Path(tempfile.gettempdir()) / f'snakebot-{commit}')
    print(f'base {commit} (worktree {tree}) against this checkout ({here}); paper preset, '
          f'population {args.population}, {args.generations} generations, seeds '
          f'{args.seeds}, {args.workers} workers')
    for engine in args.engines:
        base, this = Side(commit, tree), Side(here, REPO)
        identical = True
        with tempfile.TemporaryDirectory() as scratch:
            for index, seed in enumerate(args.seeds):
                order = (base, this) if index % 2 == 0 else (this, base)
                made = {}
                for side in order:
                    out = Path(scratch) / f'{side.name}_{engine}_{seed}'
                    made[side.name] = (out, evolve(side, engine, seed, args, out))
                    print(f'  {engine} seed {seed} {side.name}: {side.generation_s:.1f} s of '
                          'generations so far', flush=True)
                identical &= same_experiment(made[commit][0], made[here][0], made[commit][1],
                                             made[here][1])
        ratio = base.generation_s / this.generation_s
        cpu_ratio = base.cpu_s / this.cpu_s
        print(f'== {engine}')
        for side in (base, this):
            print(f'  {side.name:>8}: generations {side.generation_s:8.1f} s   CPU '
                  f'{side.cpu_s:8.1f} s   wall {side.wall_s:8.1f} s   bred trials '
                  f'{side.bred_trials} of {side.bred_offspring} offspring '
                  f'({side.bred_trials / side.bred_offspring:.0%})')
        print(f'  generations per hour, this / base: {ratio:.3f} x (CPU time: '
              f'{cpu_ratio:.3f} x); trials of bred generations, this / base: '
              f'{this.bred_trials / base.bred_trials:.3f}')
        print(f'  same generations.csv results and best genomes: '
              f'{"yes" if identical else "NO"}')
        if engine in base_hours:
            hours = float(base_hours[engine])
            print(f"  the paper's experiment on two idle cores: {hours:.1f} h at {commit} "
                  f'(results/speed/), projected {hours / ratio:.1f} h here')
    return 0


if __name__ == '__main__':
    sys.exit(main())
