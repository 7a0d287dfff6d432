"""Cost of a trial on each engine, against bare stepping of the same motions, measured in one run.

For each genome (the shipped open-loop sidewinder, a sensing one, and ``--random N`` random
genomes of a generation 0 timed together; with ``--walls`` the sidewinder steered by the wall
terminals too, whose loop runs the wall estimator and reads every ray every period) and each
engine, prints the
wall time of a 20 s trial in the corridor in evolution's loop (``full_trace=False``: only the
sensors that fire are read) and with the full trace (every reading and contact, as ``evaluate``
records), and of bare stepping of the same model for the same number of physics steps with the
same servo commands replayed (PyBullet: the same targets through its servos; MuJoCo: the same
actuator controls, so the body makes exactly the same motions) and nothing else done. Times
are the process's CPU time (one thread), so that waiting for a core another job holds is not
counted; each figure is the best of ``--repeat`` interleaved runs. Ratios:
trial / bare (the overhead of everything but physics; goal 1.10), MuJoCo / PyBullet for the
same genome (goal 0.2) and ODE / MuJoCo (goal 1.5). ODE's bare stepping replays the same
targets through its servos, as PyBullet's does. Run:

    .venv/bin/python benchmarks/trial_speed.py [--scene corridor] [--repeat 5] [--walls]

The figures go to stdout; a line per measurement, with the time left, to stderr.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from snakebot_ros.analysis.validation import SENSING
from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig
from snakebot_ros.evolution.progress import Countdown
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.gp.tree import parse, to_sexpr
from snakebot_ros.physics.engine import PhysicsEngine, make_engine
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.trial import run_trial

REPO = Path(__file__).resolve().parents[1]
ENGINE_COST = {'pybullet': 3.0, 'mujoco': 1.0, 'ode': 1.3}
"""A trial's cost on each engine relative to MuJoCo (``results/speed/trial_speed.txt``): the
weights of the time-left estimate."""


def genomes() -> dict[str, Genome]:
    """The open-loop sidewinder and the same gait with the lifting wave scaled by the sensor
    (the horizontal tree of the validation studies' reference ``sensing`` gait)."""
    sidewinder = load_genome(REPO / 'genomes' / 'sidewinder.json')
    sensing = replace(sidewinder, horizontal=parse(SENSING[0], field='horizontal',
                                                   allow_adf=False))
    return {'sidewinder (open loop)': sidewinder, 'sensing': sensing}


def walls_genome() -> Genome:
    """The open-loop sidewinder with ``0.2 wall_offset`` added to its lifting wave and the wall
    terminals option's defaults (``controller.walls``): the cost of the wall estimator."""
    from snakebot_ros.genome import WallTerminals
    sidewinder = load_genome(REPO / 'genomes' / 'sidewinder.json')
    horizontal = parse(f'(+ (* 0.2 wall_offset) {to_sexpr(sidewinder.horizontal)})',
                       field='horizontal', allow_adf=False, allow_walls=True)
    return replace(sidewinder, horizontal=horizontal, walls=WallTerminals(),
                   lrf=replace(sidewinder.lrf, range_cm=69.0))


def random_genomes(count: int) -> list[Genome]:
    """The first ``count`` genomes of a generation 0 of Table 1 (seed 12345), whose folded
    bodies make more contacts than gaits do."""
    from snakebot_ros.evolution.config import PAPER
    from snakebot_ros.evolution.operators import initial_population
    from snakebot_ros.evolution.run import generation_rng
    return initial_population(generation_rng(12345, 0), PAPER)[:count]


def bare_stepping(engine: PhysicsEngine, config: TrialConfig, scene: Scene,
                  commands: np.ndarray) -> float:
    """Seconds to replay ``commands`` with nothing but the engine's own calls."""
    engine.build(config.robot, config.physics, scene, config.period_s)
    if config.physics.engine == 'mujoco':
        import mujoco
        model, data = engine.model, engine.data  # type: ignore[attr-defined]
        substeps = round(config.period_s / model.opt.timestep)
        controls = []
        for command in commands:  # the controls the servos get, recorded once
            engine.apply_commands(command)
            controls.append(data.ctrl.copy())
            engine.step_period()
        engine.build(config.robot, config.physics, scene, config.period_s)
        start = time.process_time()
        for control in controls:
            data.ctrl[:] = control
            mujoco.mj_step(model, data, nstep=substeps)
        return time.process_time() - start
    start = time.process_time()
    for command in commands:
        engine.apply_commands(command)
        engine.step_period()
    return time.process_time() - start


def main() -> None:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--scene', default='corridor')
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--random', type=int, default=4, metavar='N',
                        help='random genomes of a generation 0, timed together (default 4)')
    parser.add_argument('--walls', action='store_true',
                        help='also time a genome steered by the wall terminals')
    args = parser.parse_args()
    base = TrialConfig(scene=args.scene)
    scene = load_scene(args.scene, length_m=base.robot.length_m)
    engines = {name: make_engine(name) for name in ENGINES}
    configs = {name: replace(base, physics=replace(PhysicsConfig(), engine=name))
               for name in ENGINES}
    best: dict[tuple[str, str, str], float] = {}
    fitness: dict[tuple[str, str], float] = {}
    groups = {name: [genome] for name, genome in genomes().items()}
    if args.walls:
        groups['wall terminals (the sidewinder + 0.2 wall_offset)'] = [walls_genome()]
    if args.random:
        groups[f'random (generation 0 of Table 1, {args.random} genomes together; fitness: '
               'their mean)'] = random_genomes(args.random)
    plan = [(repeat, gname, name) for repeat in range(args.repeat) for gname in groups
            for name in ENGINES]
    print(f'trial_speed: {len(plan)} measurements ({args.repeat} repeats x '
          f'{len(groups)} genome groups x {len(ENGINES)} engines), each three trials a genome; '
          'the time left follows each one', file=sys.stderr, flush=True)
    countdown = Countdown('trial_speed', [ENGINE_COST.get(name, 1.0) * len(groups[gname])
                                          for _, gname, name in plan])
    for repeat in range(args.repeat):
        for gname, members in groups.items():
            for name in ENGINES:
                engine, config = engines[name], configs[name]
                times = dict.fromkeys(('evolution loop', 'full trace', 'bare stepping'), 0.0)
                scores = []
                for genome in members:
                    start = time.process_time()
                    fast = run_trial(genome, config, engine=engine, scene=scene,
                                     full_trace=False)
                    times['evolution loop'] += time.process_time() - start
                    start = time.process_time()
                    full = run_trial(genome, config, engine=engine, scene=scene)
                    times['full trace'] += time.process_time() - start
                    assert full.trace is not None and fast.fitness == full.fitness
                    times['bare stepping'] += bare_stepping(engine, config, scene,
                                                            full.trace.commands)
                    scores.append(full.fitness)
                fitness[(gname, name)] = sum(scores) / len(scores)
                for what, seconds in times.items():
                    key = (gname, name, what)
                    best[key] = min(best.get(key, float('inf')), seconds)
                countdown.step(f'repeat {repeat + 1}, {gname}, {name}')
    physics = PhysicsConfig()
    steps = {'pybullet': base.periods * physics.substeps,
             'mujoco': base.periods * round(base.period_s / physics.mujoco.timestep_s),
             'ode': base.periods * round(base.period_s / physics.ode.timestep_s)}
    print(f'scene {args.scene}, {base.periods} periods of {base.period_s * 1000:g} ms; CPU s, '
          f'best of {args.repeat} interleaved runs; ' + ', '.join(
              f'{name} {steps[name]} steps' for name in ENGINES))
    for gname, members in groups.items():
        print(f'\n{gname}')
        for name in ENGINES:
            loop, full, bare = (best[(gname, name, w)] for w in
                                ('evolution loop', 'full trace', 'bare stepping'))
            per_step = 1e6 * bare / (steps[name] * len(members))
            print(f'  {name:<9} fitness {fitness[(gname, name)]:7.2f}   evolution loop '
                  f'{loop:6.3f} s   full trace {full:6.3f} s   bare {bare:6.3f} s '
                  f'({per_step:5.1f} us/step)   loop/bare {loop / bare:5.3f}'
                  f'   full/bare {full / bare:5.3f}')
        ratio = best[(gname, 'mujoco', 'evolution loop')] / best[(gname, 'pybullet',
                                                                   'evolution loop')]
        ratio_full = best[(gname, 'mujoco', 'full trace')] / best[(gname, 'pybullet',
                                                                    'full trace')]
        print(f'  MuJoCo / PyBullet: evolution loop {ratio:.3f}, full trace {ratio_full:.3f}')
        ode = best[(gname, 'ode', 'evolution loop')] / best[(gname, 'mujoco', 'evolution loop')]
        ode_full = best[(gname, 'ode', 'full trace')] / best[(gname, 'mujoco', 'full trace')]
        print(f'  ODE / MuJoCo: evolution loop {ode:.3f}, full trace {ode_full:.3f}')


if __name__ == '__main__':
    main()
