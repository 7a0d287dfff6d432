"""A genome's fitness over perturbed worlds: the distribution a result on a real robot would be
drawn from (SPEC section 8).

One nominal trial says how a genome does in one exact world; a chaotic body in a corridor can
score 150 there and 20 after a change of mass of one part in a billion. :func:`robust_score`
runs the genome in worlds drawn from a perturbation set, in parallel on an executor, and
summarises the distribution: median, 10th percentile, share reaching the end.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.config import TrialConfig, WorldVariation
from snakebot_ros.perturb import PerturbationSet, world_to_dict
from snakebot_ros.sim.fitness import REACHED_FITNESS

if TYPE_CHECKING:
    from snakebot_ros.evolution.executors import Executor
    from snakebot_ros.sim.controllers.base import ControllerSpec

ROBUST_SUCCESS_WORLDS = 8
"""Fewest perturbed worlds a robust success is judged on (SPEC section 8)."""


@dataclass(frozen=True)
class RobustScore:
    """Fitness of one genome over perturbed worlds."""

    fitness: tuple[float, ...]
    """One per world, in the order of ``seeds``."""
    seeds: tuple[int, ...]
    """The seed of each world."""
    blew_up: int
    """Worlds whose trial blew up (scored 0)."""
    set_name: str
    engine: str
    fitness_reading: str = 'displacement'
    """Which reading ``fitness`` is (the trials' ``fitness_reading``)."""
    fitness_displacement: tuple[float, ...] = ()
    """Each world's displacement reading (SPEC 5), in the order of ``seeds``."""
    fitness_path: tuple[float, ...] = ()
    """Each world's path reading (SPEC 10), likewise."""
    blew_up_at_start: tuple[int, ...] = dataclasses.field(default=(), compare=False)
    """The seeds of the worlds whose trial blew up in its first control period, before a servo
    could turn by more than a few degrees: the start itself throws the body (pressed into the
    walls of a narrowed start pair, on PyBullet). Not part of the record."""

    @property
    def median(self) -> float:
        """Median fitness over the worlds."""
        return float(np.median(self.fitness))

    @property
    def p10(self) -> float:
        """10th percentile of the fitness over the worlds."""
        return float(np.percentile(self.fitness, 10))

    @property
    def reached_share(self) -> float:
        """Share of the worlds in which the bot reached the end (fitness 150)."""
        return float(np.mean([f >= REACHED_FITNESS for f in self.fitness]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``evaluate --perturb --json`` prints)."""
        return {'worlds': len(self.fitness), 'perturbation_set': self.set_name,
                'engine': self.engine, 'median': round(self.median, 6),
                'p10': round(self.p10, 6), 'reached_share': self.reached_share,
                'mean': round(float(np.mean(self.fitness)), 6),
                'min': round(min(self.fitness), 6), 'max': round(max(self.fitness), 6),
                'blew_up': self.blew_up, 'seeds': list(self.seeds),
                'fitness': [round(f, 6) for f in self.fitness],
                # Only a non-default reading adds its fields: records of displacement-scored
                # genomes stay as they were.
                **(self.readings() if self.fitness_reading != 'displacement' else {})}

    def readings(self) -> dict[str, Any]:
        """Both readings' medians and per-world values, and which one ``fitness`` is."""
        data: dict[str, Any] = {'fitness_reading': self.fitness_reading}
        for name, values in (('displacement', self.fitness_displacement),
                             ('path', self.fitness_path)):
            data[f'median_{name}'] = round(float(np.median(values)), 6) if values else None
            data[f'fitness_{name}'] = [round(f, 6) for f in values]
        return data


def keeping_damage(config: TrialConfig, world: WorldVariation) -> WorldVariation:
    """``world`` (a world drawn from a perturbation set) with the damage of ``config``'s own
    world kept: the limp and stuck actuators of a damaged run, or that a genome records, hold
    in every perturbed world of it (a drawn world's own damage, were a set to draw any, too)."""
    def union(drawn: tuple[int, ...], kept: tuple[int, ...]) -> tuple[int, ...]:
        return tuple(sorted({*drawn, *kept}))

    return dataclasses.replace(
        world, limp_actuators=union(world.limp_actuators, config.world.limp_actuators),
        stuck_actuators=union(world.stuck_actuators, config.world.stuck_actuators))


def perturbed_world(config: TrialConfig, perturbations: PerturbationSet,
                    seed: int) -> TrialConfig:
    """``config`` in the world ``seed`` draws from ``perturbations``, its damage kept."""
    return dataclasses.replace(config, world=keeping_damage(
        config, perturbations.draw(seed, config.robot)))


def perturbed_trials(config: TrialConfig, perturbations: PerturbationSet,
                     seeds: Sequence[int]) -> list[TrialConfig]:
    """``config`` in the world each seed draws from ``perturbations``, its damage kept
    (:func:`perturbed_world`)."""
    return [perturbed_world(config, perturbations, seed) for seed in seeds]


def on_engines(worlds: Sequence[TrialConfig], engines: Sequence[str]) -> list[TrialConfig]:
    """World ``j`` on ``engines[j % len(engines)]`` (robust mode across engines); ``worlds``
    unchanged when no engines are named."""
    if not engines:
        return list(worlds)
    return [dataclasses.replace(world, physics=dataclasses.replace(
        world.physics, engine=engines[j % len(engines)])) for j, world in enumerate(worlds)]


def robust_score(genome: ControllerSpec, config: TrialConfig, perturbations: PerturbationSet,
                 seeds: Sequence[int], executor: Executor) -> RobustScore:
    """Score ``genome`` in the world of every seed, on ``executor``'s workers."""
    trials = perturbed_trials(config, perturbations, seeds)
    outcomes = executor.map([genome] * len(trials), trials)
    return RobustScore(fitness=tuple(o.fitness for o in outcomes), seeds=tuple(seeds),
                       blew_up=sum(o.blew_up or o.failed for o in outcomes),
                       set_name=perturbations.name, engine=config.physics.engine,
                       fitness_reading=config.fitness_reading,
                       fitness_displacement=tuple(o.fitness_displacement for o in outcomes),
                       fitness_path=tuple(o.fitness_path for o in outcomes),
                       blew_up_at_start=tuple(seed for seed, o in zip(seeds, outcomes, strict=True)
                                              if o.blew_up and o.periods == 1))


def describe_world(config: TrialConfig) -> dict[str, Any]:
    """The world of a trial configuration, as recorded with results."""
    return world_to_dict(config.world)
