#!/usr/bin/env python3
"""Hold a controller file against the worlds no search saw, and say which of issue 33's goals
it meets.

    .venv/bin/python scripts/steered_checks.py CONTROLLER.json [...] --out DIR [--workers 2]

For each controller (a steered gait or a GP genome), through ``evaluate`` as a user runs it:

- on MuJoCo and PyBullet, the nominal corridor and the 8 worlds of ``--perturb 8 --seed 100``
  (default set), then the same with the range finders blinded (``--ablate-lrf``);
- on ODE, the nominal corridor (and blinded);
- on every engine, the nominal held-out corridors: ``corridor_narrow``, ``corridor_sharp``,
  ``corridor_s``, ``corridor_right``, ``corridor_wide`` (other widths, bends and step places;
  no search uses them).

The goals: a median of at least 150 and a worst world of at least 120 on MuJoCo and on PyBullet;
at least 150 nominal on ODE; blinded, the median over the same worlds falls by at least a
third on both engines. Worlds that blow up in their first period, before a command can move the
body (PyBullet's squeezed starts, ``docs/transfer-and-steering.md``), score 0 whatever the
controller; the table gives the worst of the other worlds too, in brackets, and the goal stays
the worst of all 8. ``DIR/checks.json`` holds every figure, ``DIR/checks.md`` the table, one
row per controller. Nothing is written until every trial has run.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
EVALUATE = REPO / '.venv' / 'bin' / 'evaluate'
ENGINES = ('mujoco', 'pybullet')
HELD_OUT = ('corridor_narrow', 'corridor_sharp', 'corridor_s', 'corridor_right', 'corridor_wide')
SEED, WORLDS = 100, 8


def _evaluate(path: str, *options: str) -> dict[str, Any]:
    command = [str(EVALUATE), '--genome', path, '--json', *options]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.exit(f'steered_checks: {" ".join(command)} failed: {done.stderr.strip()}')
    return json.loads(done.stdout.strip().splitlines()[-1])


def _perturbed(path: str, engine: str, workers: int, ablate: bool) -> dict[str, Any]:
    options = ['--engine', engine, '--scene', 'corridor', '--perturb', str(WORLDS), '--seed',
               str(SEED), '--workers', str(workers)] + (['--ablate-lrf'] if ablate else [])
    data = _evaluate(path, *options)
    at_start = data['blew_up_at_start']
    playable = [f for seed, f in zip(data['seeds'], data['fitness'], strict=True)
                if seed not in at_start]
    return {'nominal': data['nominal_fitness'], 'median': data['median'], 'min': data['min'],
            'fitness': data['fitness'], 'blew_up': data['blew_up'],
            'blew_up_at_start': at_start, 'playable_min': min(playable, default=None)}


def check(path: str, workers: int) -> dict[str, Any]:
    started = time.monotonic()
    result: dict[str, Any] = {'controller': path, 'engines': {}, 'held_out': {}}
    for engine in ENGINES:
        print(f'{path}: {engine}, {WORLDS} worlds of seed {SEED}, seeing and blinded',
              file=sys.stderr, flush=True)
        result['engines'][engine] = {'seeing': _perturbed(path, engine, workers, False),
                                     'blinded': _perturbed(path, engine, workers, True)}
    print(f'{path}: ode, nominal; held-out corridors on every engine', file=sys.stderr,
          flush=True)
    ode = ('--engine', 'ode', '--scene', 'corridor')
    result['ode'] = {'nominal': _evaluate(path, *ode)['fitness'],
                     'blinded': _evaluate(path, *ode, '--ablate-lrf')['fitness']}
    for scene in HELD_OUT:
        result['held_out'][scene] = {engine: _evaluate(path, '--engine', engine, '--scene',
                                                       scene)['fitness']
                                     for engine in (*ENGINES, 'ode')}
    goals = {}
    for engine in ENGINES:
        seeing, blinded = (result['engines'][engine][k] for k in ('seeing', 'blinded'))
        goals[f'{engine}_median_150'] = seeing['median'] >= 150
        goals[f'{engine}_worst_120'] = seeing['min'] >= 120
        goals[f'{engine}_blinded_third_lower'] = blinded['median'] <= seeing['median'] * 2 / 3
    goals['ode_nominal_150'] = result['ode']['nominal'] >= 150
    result['goals'] = goals
    result['all_goals'] = all(goals.values())
    result['seconds'] = round(time.monotonic() - started, 1)
    return result


def _table(results: list[dict[str, Any]]) -> str:
    head = ('| controller | MuJoCo median / worst (blinded median) | PyBullet median / worst '
            '(blinded median) | ODE nominal (blinded) | held-out corridors, median over '
            'engines: ' + ', '.join(HELD_OUT) + ' | goals met |\n| --- | --- | --- | --- | --- '
            '| --- |\n')
    rows = []
    for r in results:
        cells = []
        for engine in ENGINES:
            s, b = r['engines'][engine]['seeing'], r['engines'][engine]['blinded']
            playable = s.get('playable_min')
            lost = len(s.get('blew_up_at_start', ()))
            worst = (f"{s['min']:.1f}" if not lost or playable is None else
                     f"{s['min']:.1f} [{playable:.1f} without the {lost} lost at the start]")
            cells.append(f"{s['median']:.1f} / {worst} ({b['median']:.1f})")
        held = ', '.join(f'{statistics.median(v.values()):.1f}' for v in r['held_out'].values())
        met = sum(r['goals'].values())
        rows.append(f"| `{r['controller']}` | {cells[0]} | {cells[1]} | "
                    f"{r['ode']['nominal']:.1f} ({r['ode']['blinded']:.1f}) | {held} | "
                    f"{met} of {len(r['goals'])}{' (all)' if r['all_goals'] else ''} |")
    return head + '\n'.join(rows) + '\n'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('controllers', nargs='+', help='controller files (steered or genome)')
    parser.add_argument('--out', required=True, help='folder for checks.json and checks.md')
    parser.add_argument('--workers', type=int, default=2, help='parallel trials (default 2)')
    options = parser.parse_args(argv)
    for path in options.controllers:
        if not Path(path).is_file():
            print(f'steered_checks: {path}: no such file', file=sys.stderr)
            return 2
    results = [check(path, options.workers) for path in options.controllers]
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    code = subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short', 'HEAD'],
                          capture_output=True, text=True, check=False).stdout.strip()
    record = {'command': 'scripts/steered_checks.py ' + ' '.join(argv or sys.argv[1:]),
              'code': code, 'seed': SEED, 'worlds': WORLDS, 'held_out': list(HELD_OUT),
              'results': results}
    (out / 'checks.json').write_text(json.dumps(record, indent=1) + '\n')
    (out / 'checks.md').write_text(_table(results))
    print(_table(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
