"""What each lever of a steered gait does to where it goes (``analyze --levers S.json``).

A steered gait steers by moving its levers (``taper``, ``arc``, ``lift_taper``, ``phase``) by
its feedback ``u`` in [-1, 1]. A lever steers only if pushing it one way turns the body one way
and pushing it the other way turns it the other way, in every world and on every engine. A
lever too strong for its gait spins the body whichever way it is pushed; a gait the walls
carry may not care. So each lever the gait uses (or each ``--lever NAME=VALUE`` given) is
measured alone: the feedback is held at u = -1, 0 and +1 for the whole trial, on the open plane
by default, in the nominal world and N perturbed ones of each engine. Of each trial it keeps
the heading (the direction of the centre of mass's displacement over the trial's second half,
degrees from +X) and the speed (its displacement over the whole trial). A lever's *turn* at a
push is the heading there less the heading at u = 0.

A lever **steers** when, in every world on every engine, its two pushes turn the body by at
least :data:`MIN_TURN_DEG` in opposite directions, and the push u = +1 turns it the same way
everywhere: the sign a feedback gain must have is then one sign. The table gives per engine the
median turn at each push, the speed at u = 0 and what a push costs of it, and the verdict.
"""
from __future__ import annotations

import dataclasses
import math
import os
import statistics
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.analysis.png import save_png
from snakebot_ros.config import TrialConfig
from snakebot_ros.perturb import PerturbationSet
from snakebot_ros.sim.controllers.steered import LEVERS, SteeredController, SteeredGait
from snakebot_ros.sim.robust import perturbed_trials
from snakebot_ros.sim.trial import run_controller

PUSHES = (-1.0, 0.0, 1.0)
"""The feedback values each lever is held at."""
MIN_TURN_DEG = 2.0
"""A push that turns the body by less than this is no turn (chaos alone moves a heading by a
degree or so between neighbouring worlds)."""
TABLE_FILE, JSON_FILE, FIGURE_FILE = 'levers.md', 'levers.json', 'levers.png'


def _wrap(angle_deg: float) -> float:
    """An angle in (-180, 180]."""
    return -((-angle_deg + 180.0) % 360.0 - 180.0)


def lever_gait(gait: SteeredGait, lever: str, value: float) -> SteeredGait:
    """``gait`` with ``lever`` at ``value`` and every other lever at 0."""
    return dataclasses.replace(gait, levers={name: (value if name == lever else 0.0)
                                             for name in LEVERS})


def one_push(gait: SteeredGait, trial: TrialConfig, u: float) -> dict[str, Any]:
    """One trial of ``gait`` with its feedback held at ``u``: heading, speed, blow-up."""
    result = run_controller(SteeredController(gait, trial, held_feedback=u), trial,
                            full_trace=False)
    trace = result.trace
    assert trace is not None
    com = trace.com[:result.periods + 1, :2]
    late = com[-1] - com[len(com) // 2]
    seconds = max(result.periods * trial.period_s, 1e-9)
    return {'heading_deg': float(np.degrees(np.arctan2(late[1], late[0]))),
            'speed_cm_s': float(100.0 * np.linalg.norm(com[-1] - com[0]) / seconds),
            'blew_up': bool(result.blew_up)}


def levers_used(gait: SteeredGait, overrides: Mapping[str, float]) -> dict[str, float]:
    """The levers to measure and at what value: those the gait moves (non-zero), or the
    ``overrides`` alone when given."""
    if overrides:
        return dict(overrides)
    return {name: gait.lever(name) for name in LEVERS if gait.lever(name) != 0.0}


def measure(gait: SteeredGait, base: TrialConfig, engines: Sequence[str],
            perturbations: PerturbationSet, seeds: Sequence[int], levers: Mapping[str, float],
            workers: int | None = None) -> dict[str, Any]:
    """Every push of every lever in every world of every engine (the nominal world first)."""
    jobs: list[tuple[SteeredGait, TrialConfig, float]] = []
    keys: list[tuple[str, str, int, float]] = []
    for engine in engines:
        nominal = dataclasses.replace(base, physics=dataclasses.replace(base.physics,
                                                                        engine=engine))
        worlds = [nominal, *perturbed_trials(nominal, perturbations, seeds)]
        for lever, value in levers.items():
            pushed = lever_gait(gait, lever, value)
            for index, world in enumerate(worlds):
                for u in PUSHES:
                    jobs.append((pushed, world, u))
                    keys.append((engine, lever, index, u))
    with ProcessPoolExecutor(workers or os.cpu_count() or 1) as pool:
        outcomes = list(pool.map(one_push, *zip(*jobs, strict=True)))
    found: dict[str, dict[str, list[dict[float, dict[str, Any]]]]] = {
        engine: {lever: [{} for _ in range(len(seeds) + 1)] for lever in levers}
        for engine in engines}
    for (engine, lever, index, u), outcome in zip(keys, outcomes, strict=True):
        found[engine][lever][index][u] = outcome
    worlds_named: list[str | int] = ['nominal', *seeds]
    return {engine: {lever: [_turns(world, pushes[world_index])
                             for world_index, world in enumerate(worlds_named)]
                     for lever, pushes in by_lever.items()}
            for engine, by_lever in found.items()}


def _turns(world: str | int, pushes: dict[float, dict[str, Any]]) -> dict[str, Any]:
    """One world's pushes of one lever: the turns at u = -1 and +1, the speeds."""
    rest = pushes[0.0]['heading_deg']
    return {'world': world,
            'turn_minus_deg': _wrap(pushes[-1.0]['heading_deg'] - rest),
            'turn_plus_deg': _wrap(pushes[1.0]['heading_deg'] - rest),
            'speed_cm_s': {str(u): pushes[u]['speed_cm_s'] for u in PUSHES},
            'blew_up': any(pushes[u]['blew_up'] for u in PUSHES)}


def _opposite(minus: float, plus: float) -> bool:
    """Whether two turns go opposite ways, each by at least :data:`MIN_TURN_DEG`."""
    return ((minus <= -MIN_TURN_DEG and plus >= MIN_TURN_DEG)
            or (plus <= -MIN_TURN_DEG and minus >= MIN_TURN_DEG))


def verdict(worlds: Sequence[dict[str, Any]]) -> tuple[bool, str]:
    """Whether the lever steers in all of ``worlds`` (any engines), and why not."""
    if any(w['blew_up'] for w in worlds):
        return False, 'a push blew up'
    opposite = [w for w in worlds if _opposite(w['turn_minus_deg'], w['turn_plus_deg'])]
    if len(opposite) < len(worlds):
        return False, (f'its pushes turn the body opposite ways in {len(opposite)} of '
                       f'{len(worlds)} worlds')
    signs = {math.copysign(1.0, w['turn_plus_deg']) for w in worlds}
    if len(signs) > 1:
        return False, 'u = +1 turns it left in some worlds and right in others'
    return True, f"steers: u = +1 turns it {'left' if signs == {1.0} else 'right'}"


def summary(found: Mapping[str, Mapping[str, Sequence[dict[str, Any]]]],
            levers: Mapping[str, float]) -> dict[str, Any]:
    """Per lever: per engine the median turns and speeds, and the verdict over all engines."""
    out: dict[str, Any] = {}
    for lever, value in levers.items():
        every = [w for engine in found for w in found[engine][lever]]
        steers, why = verdict(every)
        engines = {}
        for engine, by_lever in found.items():
            worlds = by_lever[lever]
            rest = statistics.median(w['speed_cm_s']['0.0'] for w in worlds)
            pushed = statistics.median(min(w['speed_cm_s']['-1.0'], w['speed_cm_s']['1.0'])
                                       for w in worlds)
            engines[engine] = {
                'turn_minus_deg': statistics.median(w['turn_minus_deg'] for w in worlds),
                'turn_plus_deg': statistics.median(w['turn_plus_deg'] for w in worlds),
                'speed_cm_s': rest, 'slower_push_speed_cm_s': pushed}
        out[lever] = {'value': value, 'steers': steers, 'verdict': why, 'engines': engines}
    return out


def table_lines(summed: Mapping[str, Any], command: str, seconds: float) -> list[str]:
    """The Markdown table of :func:`summary`."""
    engines = list(next(iter(summed.values()))['engines']) if summed else []
    head = ' | '.join(f'{engine}: turn at u = -1 / +1 (median, deg); speed at 0, slower push '
                      '(cm/s)' for engine in engines)
    lines = [f'Made by `{command}`: each lever alone, the feedback held at -1, 0 and +1 for '
             f'{seconds:g} s; a turn is the heading over the second half less the one at u = 0.',
             '', f'| lever (value) | {head} | verdict |',
             '| --- | ' + ' | '.join('---' for _ in engines) + ' | --- |']
    for lever, row in summed.items():
        cells = [f"{e['turn_minus_deg']:+.0f} / {e['turn_plus_deg']:+.0f}; "
                 f"{e['speed_cm_s']:.1f}, {e['slower_push_speed_cm_s']:.1f}"
                 for e in row['engines'].values()]
        lines.append(f"| `{lever}` ({row['value']:g}) | " + ' | '.join(cells)
                     + f" | {row['verdict']} |")
    return lines


def draw(found: Mapping[str, Mapping[str, Sequence[dict[str, Any]]]], png: Path,
         title: str) -> Path:
    """One panel per lever: each world's turn at u = -1 against its turn at u = +1, a colour
    per engine. A lever that steers puts every point in the top-left or the bottom-right
    quadrant (the pushes turn opposite ways), all in the same one."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    levers = list(next(iter(found.values())))
    figure, axes = plt.subplots(1, len(levers), figsize=(4.2 * len(levers), 4.2), squeeze=False)
    for axis, lever in zip(axes[0], levers, strict=True):
        reach = 10.0
        for engine, by_lever in found.items():
            worlds = by_lever[lever]
            x = [w['turn_minus_deg'] for w in worlds]
            y = [w['turn_plus_deg'] for w in worlds]
            reach = max(reach, *map(abs, x), *map(abs, y))
            axis.scatter(x, y, label=engine, s=22)
        reach *= 1.1
        axis.fill_between([-reach, 0], 0, reach, color='tab:green', alpha=0.08)
        axis.fill_between([0, reach], -reach, 0, color='tab:green', alpha=0.08)
        axis.axhline(0, color='grey', lw=0.6)
        axis.axvline(0, color='grey', lw=0.6)
        axis.set(xlim=(-reach, reach), ylim=(-reach, reach), title=lever,
                 xlabel='turn at u = -1 (deg)', ylabel='turn at u = +1 (deg)')
        axis.set_aspect('equal')
        axis.legend(fontsize=7)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    return save_png(figure, png, 80)
