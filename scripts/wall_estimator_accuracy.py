#!/usr/bin/env python3
"""How well the wall estimator knows where the body is: its estimate against the truth.

A steered gait (``--controller``, a ``snakebot-steered/1`` file) runs in the corridor on MuJoCo
in the nominal world and in worlds 0-7 of each ``--sets`` perturbation set (``default``: the
range finders' noise and dropouts, the start placed by hand, ...; ``imu``: the same worlds with
an imperfect IMU). Each period the controller's estimate (``sensing.walls``: from the joint
angles, the raw readings and the IMU alone) is recorded beside the truth, which only this
evaluation reads from the simulator: the centre of mass's offset from the corridor's centre
line, its direction of motion over the estimator's window, and the IMU segment's yaw.

    .venv/bin/python scripts/wall_estimator_accuracy.py --out results/wall_estimator

Writes ``accuracy.png`` (estimate against truth), ``accuracy.csv`` (one row per world),
``accuracy.json`` (the same with the command, the code's version and the wall time) in
``--out``, and prints the table. Exit status 2 for bad options.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.files import code_version, script_command, write_json
from snakebot_ros.genome import GenomeError
from snakebot_ros.perturb import PerturbationError, load_perturbation_set
from snakebot_ros.sim.controllers import Observation
from snakebot_ros.sim.controllers.steered import SteeredController, load_steered
from snakebot_ros.sim.trial import run_trial
from snakebot_ros.sim.world import SimWorld

PROG = 'wall_estimator_accuracy'
REPO = Path(__file__).resolve().parent.parent
DEFAULT_CONTROLLER = REPO / 'results' / 'wall_estimator' / 'steered.json'


def centre_line(corridor: tuple[tuple[float, float, float, float], ...], x_m: float) -> float:
    """The corridor's centre line at ``x_m`` (the pair there; the end pairs beyond). Metres."""
    for _, x_end, right, left in corridor:
        if x_m <= x_end:
            return (right + left) / 2
    return (corridor[-1][2] + corridor[-1][3]) / 2


def record_world(controller_path: Path, config: TrialConfig) -> dict[str, Any]:
    """One trial: per period the estimate and the truth, and the trial's fitness."""
    gait = load_steered(controller_path)
    rows: list[tuple[float, ...]] = []
    coms: list[np.ndarray] = []

    def observe(obs: Observation, controller: Any, world: SimWorld) -> None:
        assert isinstance(controller, SteeredController) and controller.estimate is not None
        state = world.state
        com = state.positions.mean(axis=0)
        coms.append(com)
        window = controller.estimator.settings.window_periods
        heading = math.nan
        if len(coms) > window:
            step = com - coms[-1 - window]
            heading = math.atan2(step[1], step[0]) if math.hypot(step[0], step[1]) > 0.01 \
                else math.nan
        axis = state.rotations[gait.imu_segment][:, 0]
        estimate = controller.estimate
        rows.append((com[1] - centre_line(world.scene.corridor, com[0]), estimate.offset_m,
                     heading, estimate.heading_rad if len(coms) > window else math.nan,
                     math.atan2(axis[1], axis[0]), estimate.yaw_rad, estimate.walls_seen))

    result = run_trial(gait, config, observe=observe)
    table = np.array(rows)
    return {'fitness': result.fitness, 'blew_up': result.blew_up, 'table': table}


def summary(name: str, fitness: float, table: np.ndarray) -> dict[str, Any]:
    """The errors of one world's estimates (offset in cm, angles in degrees)."""
    offset_error = table[:, 1] - table[:, 0]
    heading = np.isfinite(table[:, 2]) & np.isfinite(table[:, 3])
    heading_error = np.degrees(np.angle(np.exp(1j * (table[heading, 3] - table[heading, 2]))))
    yaw_error = np.degrees(np.angle(np.exp(1j * (table[:, 5] - table[:, 4]))))
    spread = float(np.var(table[:, 0]))
    return {
        'world': name, 'fitness': round(fitness, 3), 'periods': len(table),
        'offset_rms_cm': round(100 * float(np.sqrt(np.mean(offset_error ** 2))), 3),
        'offset_p90_cm': round(100 * float(np.percentile(np.abs(offset_error), 90)), 3),
        'offset_r2': round(1 - float(np.mean(offset_error ** 2)) / spread, 3) if spread else None,
        'true_offset_range_cm': round(100 * float(np.ptp(table[:, 0])), 2),
        'zero_estimate_rms_cm': round(100 * float(np.sqrt(np.mean(table[:, 0] ** 2))), 3),
        'heading_rms_deg': round(float(np.sqrt(np.mean(heading_error ** 2))), 2)
        if heading.any() else None,
        'zero_heading_rms_deg': round(float(np.degrees(np.sqrt(np.mean(
            table[heading, 2] ** 2)))), 2) if heading.any() else None,
        'yaw_rms_deg': round(float(np.sqrt(np.mean(yaw_error ** 2))), 3),
        'two_walls_share': round(float(np.mean(table[:, 6] == 2)), 3),
        'no_wall_share': round(float(np.mean(table[:, 6] == 0)), 3)}


def figure(worlds: list[tuple[str, np.ndarray]], rows: list[dict[str, Any]], path: Path,
           period_s: float) -> None:
    """Estimate against truth: two worlds over time, all worlds' offsets, per-world errors."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    worst = max(range(1, len(worlds)), key=lambda i: rows[i]['offset_rms_cm'],
                default=0)
    for ax, index in ((axes[0, 0], 0), (axes[0, 1], worst)):
        name, table = worlds[index]
        t = np.arange(len(table)) * period_s
        ax.plot(t, 100 * table[:, 0], color='black', label='true offset')
        ax.plot(t, 100 * table[:, 1], color='tab:red', lw=1, label='estimated offset')
        twin = ax.twinx()
        twin.plot(t, np.degrees(table[:, 2]), color='tab:gray', lw=0.8, ls='--',
                  label='true heading')
        twin.plot(t, np.degrees(table[:, 3]), color='tab:blue', lw=0.8, ls='--',
                  label='estimated heading')
        twin.set_ylabel('heading (deg)')
        ax.set_xlabel('time (s)')
        ax.set_ylabel('offset left of the centre line (cm)')
        ax.set_title(f'{name}: offset RMS error {rows[index]["offset_rms_cm"]:.2f} cm, '
                     f'fitness {rows[index]["fitness"]:.1f}', fontsize=10)
        lines = ax.get_legend_handles_labels()
        more = twin.get_legend_handles_labels()
        ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8, loc='upper left')
    ax = axes[1, 0]
    for name, table in worlds:  # every fourth period: the file stays small
        ax.scatter(100 * table[::4, 0], 100 * table[::4, 1], s=2, alpha=0.5, label=name)
    low = 100 * min(min(t[:, 0].min(), t[:, 1].min()) for _, t in worlds)
    high = 100 * max(max(t[:, 0].max(), t[:, 1].max()) for _, t in worlds)
    ax.plot([low, high], [low, high], color='black', lw=0.8)
    ax.set_xlabel('true offset (cm)')
    ax.set_ylabel('estimated offset (cm)')
    ax.set_title('every fourth period of every world', fontsize=10)
    ax.legend(fontsize=6, markerscale=4, ncol=2)
    ax = axes[1, 1]
    names = [row['world'] for row in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [row['offset_rms_cm'] for row in rows], 0.4, label='offset RMS (cm)')
    ax.bar(x + 0.2, [row['heading_rms_deg'] or 0.0 for row in rows], 0.4,
           label='heading RMS (deg)')
    ax.set_xticks(x, names, rotation=60, fontsize=7, ha='right')
    ax.set_title('error per world', fontsize=10)
    ax.legend(fontsize=8)
    fig.suptitle('Wall estimator (joint angles + IMU + raw ranges) against the truth from the '
                 'simulator, corridor', fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=64)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('--controller', type=Path, default=DEFAULT_CONTROLLER,
                        help='a steered gait file (default: the one beside the results)')
    parser.add_argument('--sets', nargs='+', default=['default', 'imu'],
                        help='perturbation sets whose worlds 0-7 are measured')
    parser.add_argument('--worlds', type=int, default=8, help='worlds per set (default 8)')
    parser.add_argument('--engine', default='mujoco')
    parser.add_argument('--out', type=Path, required=True, help='output directory')
    args = parser.parse_args(argv)
    try:
        load_steered(args.controller)
        sets = [load_perturbation_set(name) for name in args.sets]
        if not 1 <= args.worlds <= 100:
            raise ValueError(f'--worlds {args.worlds}: expected 1 to 100')
    except (GenomeError, PerturbationError, ValueError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    began = time.monotonic()
    base = TrialConfig(physics=PhysicsConfig(engine=args.engine))
    trials = [('nominal', base)] + [
        (f'{s.name} {seed}', replace(base, world=s.draw(seed))) for s in sets
        for seed in range(args.worlds)]
    worlds, rows = [], []
    for name, config in trials:
        recorded = record_world(args.controller, config)
        worlds.append((name, recorded['table']))
        rows.append(summary(name, recorded['fitness'], recorded['table']))
        print(f'{PROG}: {name}: ' + ', '.join(f'{k} {v}' for k, v in rows[-1].items()
                                              if k != 'world'), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    figure(worlds, rows, args.out / 'accuracy.png', base.period_s)
    with (args.out / 'accuracy.csv').open('w', newline='', encoding='utf-8') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    pooled = np.concatenate([table for _, table in worlds])
    write_json(args.out / 'accuracy.json', {
        'command': script_command(PROG, argv), 'code': code_version(),
        'controller': str(args.controller.relative_to(REPO) if args.controller.is_absolute()
                          and args.controller.is_relative_to(REPO) else args.controller),
        'engine': args.engine, 'worlds': rows,
        'pooled': summary('all worlds', float('nan'), pooled) | {'fitness': None},
        'seconds': round(time.monotonic() - began, 1)})
    return 0


if __name__ == '__main__':
    sys.exit(main())
