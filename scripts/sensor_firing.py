#!/usr/bin/env python3
"""Do an evolved bot's range finders ever fire? A sensor that never fires holds "nothing".

SPEC 2 fires segment i's sensor when the actual angle of joint max(i, 1)'s horizontal (lifting)
actuator rises through the genome's ``threshold_deg``. A gait whose lifting joints never reach
that angle never fires its sensors: its ``lrf`` terminal reads 0 all trial, however its trees
use it, and holding ``lrf`` at 0 changes nothing. For each genome this replays its trial in the
nominal corridor (full trace) and reports whether its trees use ``lrf``, its firing angle, the
range its trigger joints' lifting angles span, how many of the 15 sensors fired at least once,
and the share of segment-periods with a reading held (``lrf`` > 0; rays are cast only as far
as the genome's range):

    .venv/bin/python scripts/sensor_firing.py --out results/evolution/sensor_firing \\
        results/evolution/paper/run_*/best.json results/evolution/improved/run_0[0-4]/best.json

Writes ``sensor_firing.md`` and ``sensor_firing.json`` in ``--out``. Exit status 2 for a
genome it cannot read or an existing ``--out``.
"""
from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.files import script_command, write_report
from snakebot_ros.genome import GenomeError, load_genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.sensing.lrf import trigger_joint_index
from snakebot_ros.sim.trial import run_trial

PROG = 'sensor_firing'


def firing(job: tuple[str, str, int]) -> dict[str, Any]:
    """The sensor activity of one genome's nominal corridor trial."""
    path, engine, periods = job
    genome = load_genome(Path(path))
    trial = TrialConfig(scene='corridor', periods=periods, physics=PhysicsConfig(engine=engine))
    result = run_trial(genome, trial)
    trace = result.trace
    n = trace.held_lrf.shape[1]
    lifting = trace.joint_angles[:, :trial.robot.n_joints][:, trigger_joint_index(n)]
    held = trace.held_lrf
    return {
        'genome': path, 'fitness': result.fitness,
        'uses_lrf': bool(uses(genome.horizontal, 'lrf') or uses(genome.vertical, 'lrf')),
        'threshold_deg': genome.lrf.threshold_deg, 'range_cm': genome.lrf.range_cm,
        'lifting_deg': [math.degrees(float(lifting.min())), math.degrees(float(lifting.max()))],
        'sensors_fired': int(trace.fired.any(axis=0).sum()), 'sensors': n,
        'held_share': float(np.isfinite(held).mean()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('genomes', nargs='+', type=Path)
    parser.add_argument('--engine', default='mujoco', choices=['mujoco', 'pybullet'])
    parser.add_argument('--duration', type=float, default=20.0, metavar='SECONDS')
    parser.add_argument('--workers', type=int, default=1)
    parser.add_argument('--out', type=Path, required=True, help='new output directory')
    args = parser.parse_args(argv)
    try:
        if args.out.exists():
            raise ValueError(f'--out {args.out}: exists; give a new directory')
        if not 0 < args.duration <= 3600 or args.workers < 1:
            raise ValueError('expected 0 < --duration <= 3600 and --workers >= 1')
        for path in args.genomes:
            load_genome(path)
    except (OSError, GenomeError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    periods = max(1, round(args.duration / TrialConfig().period_s))
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(firing, [(str(p), args.engine, periods) for p in args.genomes]))
    silent = [r for r in rows if r['sensors_fired'] == 0]
    lines = [f'Sensor activity in the nominal corridor ({args.engine}, {args.duration:g} s): '
             f'{len(silent)} of {len(rows)} genomes never fire a sensor.', '',
             '| genome | fitness | trees use `lrf` | firing angle (deg) | lifting angles of the '
             'trigger joints (deg) | sensors fired | share held |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    lines += [f'| `{r["genome"]}` | {r["fitness"]:.1f} | {"yes" if r["uses_lrf"] else "no"} | '
              f'{r["threshold_deg"]:.1f} | {r["lifting_deg"][0]:.1f} to {r["lifting_deg"][1]:.1f}'
              f' | {r["sensors_fired"]} of {r["sensors"]} | {r["held_share"]:.2f} |'
              for r in rows]
    args.out.mkdir(parents=True)
    write_report(args.out, 'sensor_firing.md', lines, 'sensor_firing.json', {
        'command': script_command(PROG, argv),
        'engine': args.engine, 'duration_s': args.duration, 'genomes': rows})
    print('\n'.join(lines), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
