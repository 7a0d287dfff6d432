#!/usr/bin/env python3
"""What do the range finders see in the corridor? Walls, the ground, the body, or nothing.

A sensor law can steer away from a wall only if some segment's ray sees that wall, and sees it
more as the body strays toward it. For an open-loop genome (its motion does not depend on what
the sensors read), this replays its trial in the nominal world and ``--worlds`` perturbed ones
and, every period, casts every segment's ray for each of several mounting angles
(``--orientations``, degrees about the segment's axis; 0 points along world +X at rest, 90 up)
at ``--range``. Each hit is classed by where it lands: the ground (within 1 cm of it), a wall
(within 1 cm of a wall's inner face), the body (anything else), or nothing in range.

For each angle it reports the share of readings of each class, and the correlation, over all
periods and worlds, between the centre of mass's offset to the left of the corridor's centre
line and the wall proximity (``1 - d / range`` of a wall hit, 0 otherwise) seen by the head's
three segments and by the tail's three. A steering signal needs a clear correlation of opposite
signs at the two ends. The same is reported for the wall readings sampled and held at a few
firing angles, as a genome's sensors hold theirs. Writes ``signal.md`` and ``signal.json`` in
``--out``:

    .venv/bin/python scripts/lrf_wall_signal.py --genome results/baselines/open_x_from_open_\\
        engine_min_300/seed_1/best.json --out results/steering_oracle/lrf_signal
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import steering_oracle as oracle  # noqa: E402

from snakebot_ros.config import PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.files import script_command, write_report  # noqa: E402
from snakebot_ros.genome import Genome, GenomeError, load_genome  # noqa: E402
from snakebot_ros.gp.evaluate import GaitProgram  # noqa: E402
from snakebot_ros.gp.tree import uses  # noqa: E402
from snakebot_ros.perturb import load_perturbation_set, world_seeds  # noqa: E402
from snakebot_ros.physics.engine import make_engine  # noqa: E402
from snakebot_ros.scene import load_scene, with_width_scale  # noqa: E402
from snakebot_ros.sensing.lrf import (LrfMounting, SampleAndHold, proximity,  # noqa: E402
                                      readings_from_fractions, sensor_rays)
from snakebot_ros.sim.robust import perturbed_trials  # noqa: E402

PROG = 'lrf_wall_signal'
CLASSES = ('wall', 'ground', 'body', 'nothing')
NEAR_M = 0.01
ENDS = 3
"""Segments counted as the head (the first three) and as the tail (the last three)."""
THRESHOLDS_DEG = (-40.0, -20.0, 0.0, 20.0, 40.0)
"""Firing angles at which the wall readings are also sampled and held, as a genome's sensors
are (SPEC 2): a reading taken at one phase of the cycle may carry a clearer signal."""


def wall_faces(scene: Any) -> list[tuple[float, float, float, int]]:
    """Inner faces of the side walls: (x from, x to, y of the face, +1 left / -1 right)."""
    faces = []
    for box in scene.boxes:
        if box.side not in ('left', 'right'):
            continue
        (cx, cy, _), (hx, hy, _) = box.centre_m, box.half_extents_m
        sign = 1 if box.side == 'left' else -1
        faces.append((cx - hx, cx + hx, cy - sign * hy, sign))
    return faces


def classify(points: np.ndarray, hit: np.ndarray, faces: list[tuple[float, float, float, int]]
             ) -> np.ndarray:
    """Class index (CLASSES) of each ray's hit point (n, 3)."""
    kind = np.full(len(points), CLASSES.index('nothing'))
    near_wall = np.zeros(len(points), dtype=bool)
    for x0, x1, y, _ in faces:
        near_wall |= ((points[:, 0] >= x0 - NEAR_M) & (points[:, 0] <= x1 + NEAR_M)
                      & (np.abs(points[:, 1] - y) <= NEAR_M))
    kind[hit] = CLASSES.index('body')
    kind[hit & (points[:, 2] <= NEAR_M)] = CLASSES.index('ground')
    kind[hit & near_wall] = CLASSES.index('wall')
    return kind


def replay(job: tuple[Genome, TrialConfig, list[float], float]) -> dict[str, Any]:
    """One trial of the genome, every orientation's rays cast every period."""
    genome, trial, orientations, range_cm = job
    robot = trial.robot
    scene = with_width_scale(load_scene(trial.scene, length_m=robot.length_m),
                             trial.world.corridor_width_scale)
    faces = wall_faces(scene)
    mountings = [LrfMounting.from_genes(o, range_cm, robot.radius_m) for o in orientations]
    program = GaitProgram(genome.horizontal, genome.vertical, n_joints=robot.n_joints,
                          period_ns=trial.period_ns, periods=trial.periods,
                          limit_rad=robot.joint_limit_rad,
                          time_unit=genome.time_unit)
    engine = make_engine(trial.physics.engine)
    kinds = np.zeros((len(orientations), trial.periods, robot.n_segments), dtype=np.int8)
    walls = np.zeros((len(orientations), trial.periods, robot.n_segments))
    held = np.zeros((len(orientations), len(THRESHOLDS_DEG), trial.periods, robot.n_segments))
    samplers = [[SampleAndHold(robot.n_segments, np.radians(t)) for t in THRESHOLDS_DEG]
                for _ in orientations]
    offsets = np.zeros(trial.periods)
    try:
        engine.build(robot, trial.physics, scene, trial.period_s, trial.world)
        state = engine.read_state()
        zeros = np.zeros(robot.n_joints)
        pending = [np.zeros(2 * robot.n_joints)] * trial.world.delay_periods
        for k in range(trial.periods):
            com = state.positions.mean(axis=0)
            offsets[k] = com[1] - oracle.centre_y(com[0], robot.length_m)
            for j, mounting in enumerate(mountings):
                starts, ends, _ = sensor_rays(state.positions, state.rotations, mounting)
                hits = engine.cast_rays(starts, ends)
                points = starts + (ends - starts) * hits.fractions[:, None]
                kinds[j, k] = classify(points, hits.hit, faces)
                reading = readings_from_fractions(hits.fractions, hits.hit, mounting)
                seen = kinds[j, k] == CLASSES.index('wall')
                walls[j, k] = np.where(seen, 1.0 - np.fmin(reading, mounting.range_m)
                                       / mounting.range_m, 0.0)
                wall_only = np.where(seen, reading, np.inf)
                for t, sampler in enumerate(samplers[j]):
                    sampler.update(wall_only, state.joint_angles[:robot.n_joints])
                    held[j, t, k] = proximity(sampler.held_m, mounting.range_m)
            horizontal, vertical = program.commands(k, zeros)
            command = np.concatenate([horizontal, vertical])
            if pending:  # the world's actuation delay, as in a trial
                pending.append(command)
                command = pending.pop(0)
            engine.apply_commands(command)
            engine.step_period()
            state = engine.read_state()
            if not np.isfinite(state.positions).all():
                break
    finally:
        engine.close()
    return {'engine': trial.physics.engine, 'kinds': kinds, 'walls': walls, 'held': held,
            'offsets': offsets,
            'final_com': state.positions.mean(axis=0)}


def correlation(signal: np.ndarray, offsets: np.ndarray) -> float:
    """Pearson's r, 0 where either side is constant."""
    if signal.std() == 0 or offsets.std() == 0:
        return 0.0
    return float(np.corrcoef(signal, offsets)[0, 1])


def strongest(by_threshold: dict[str, float]) -> tuple[str, float]:
    """The firing angle whose held signal follows the offset most, and its r."""
    return max(by_threshold.items(), key=lambda item: abs(item[1]))


def summarise(found: list[dict[str, Any]], orientations: list[float]) -> list[dict[str, Any]]:
    """Per engine and orientation: class shares and the ends' correlations with the offset."""
    rows = []
    for engine in dict.fromkeys(f['engine'] for f in found):
        trials = [f for f in found if f['engine'] == engine]
        offsets = np.concatenate([f['offsets'] for f in trials])
        for j, orientation in enumerate(orientations):
            kinds = np.concatenate([f['kinds'][j] for f in trials])
            walls = np.concatenate([f['walls'][j] for f in trials])
            row: dict[str, Any] = {'engine': engine, 'orientation_deg': orientation}
            for index, name in enumerate(CLASSES):
                row[f'{name}_share'] = float(np.mean(kinds == index))
            for end, columns in (('head', slice(0, ENDS)), ('tail', slice(-ENDS, None))):
                row[f'{end}_correlation'] = correlation(walls[:, columns].mean(axis=1), offsets)
                row[f'{end}_held_correlation'] = {
                    f'{threshold:g}': correlation(np.concatenate(
                        [f['held'][j, t] for f in trials])[:, columns].mean(axis=1), offsets)
                    for t, threshold in enumerate(THRESHOLDS_DEG)}
            rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('--genome', type=Path, required=True)
    parser.add_argument('--orientations', type=float, nargs='+',
                        default=[0.0, 30.0, 150.0, 180.0, -30.0, -150.0])
    parser.add_argument('--range', type=float, default=69.0, metavar='CM')
    parser.add_argument('--worlds', type=int, default=4)
    oracle.add_common(parser, 20.0)
    args = parser.parse_args(argv)
    try:
        periods = oracle.check_common(args)
        if args.worlds < 0:
            raise ValueError(f'--worlds {args.worlds}: expected 0 or more')
        if not 5.0 <= args.range <= 69.0:
            raise ValueError(f'--range {args.range}: expected 5 to 69 cm (SPEC 2)')
        genome = load_genome(args.genome)
        if uses(genome.horizontal, 'lrf') or uses(genome.vertical, 'lrf') or \
                genome.max_rate_deg_s is not None:
            raise ValueError(f'{args.genome}: expected an open-loop genome without a rate limit '
                             '(its motion must not depend on what the sensors read)')
    except (OSError, ValueError, GenomeError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    perturbations = load_perturbation_set('default')
    jobs = []
    for engine in oracle.ENGINES:
        base = TrialConfig(scene='corridor', periods=periods,
                           physics=PhysicsConfig(engine=engine))
        jobs += [(genome, t, args.orientations, args.range)
                 for t in [base, *perturbed_trials(base, perturbations,
                                                   world_seeds(0, args.worlds))]]
    with ProcessPoolExecutor(args.workers) as pool:
        found = list(pool.map(replay, jobs))
    rows = summarise(found, args.orientations)
    lines = [f'What the rays of `{args.genome}` hit in the corridor (nominal world and '
             'default-set '
             f'worlds 0-{args.worlds - 1}, range {args.range:g} cm), and how the wall proximity '
             'seen at each end follows the lateral offset of the centre of mass.', '',
             ' "Held": the same readings sampled and held at the firing angle (of those tried: '
             + ', '.join(f'{t:g}' for t in THRESHOLDS_DEG) + ' degrees) whose held signal '
             'follows the offset most.', '',
             '| engine | orientation (deg) | wall | ground | body | nothing | head vs offset | '
             'tail vs offset | held: head (angle) | held: tail (angle) |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        lines.append(f"| {r['engine']} | {r['orientation_deg']:g} | "
                     + ' | '.join(f"{r[c + '_share']:.2f}" for c in CLASSES)
                     + f" | {r['head_correlation']:+.2f} | {r['tail_correlation']:+.2f} | "
                     + ' | '.join('{1:+.2f} ({0})'.format(*strongest(r[f'{end}_held_correlation']))
                                  for end in ('head', 'tail')) + ' |')
    args.out.mkdir(parents=True)
    write_report(args.out, 'signal.md', lines, 'signal.json', {
        'command': script_command(PROG, argv),
        'rows': rows})
    print('\n'.join(lines), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
