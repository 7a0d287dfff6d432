"""Genetic operators on the genome triple (paper section 2.2.3, SPEC section 6).

The genome is a linear chromosome of three LRF alleles plus two prefix trees (``gp.tree``).
Every operator is a pure function of its inputs and a ``numpy.random.Generator``: the same
generator state gives the same offspring, whatever process runs it.

Choices the paper leaves open, and what is done here:

- initialisation is ramped half-and-half over depths ``init_min_depth`` ... ``init_max_depth``;
  both trees of an individual share its depth and method; duplicates are redrawn;
- grow picks among functions and terminal kinds alike (a numeric constant is one kind);
- a crossover makes one offspring: the first parent receives material from the second;
- crossover types are "function node" and "terminal node"; the receiving point is drawn
  uniformly among the nodes of the first parent's tree whose type also occurs in the donor's
  tree (terminals always do), the donated subtree uniformly among the donor's nodes of that type;
- on the LRF chromosome a single-point crossover cuts after the first or the second allele;
- an offspring over ``max_nodes`` or ``max_depth`` is refused and the receiving parent is kept,
  as in Koza's GP; a subtree mutation that would exceed them leaves the tree unchanged;
- an allele mutation redraws the allele uniformly within its range;
- with the wall terminals option (``EvolutionConfig.walls``, stamped on every genome of
  generation 0) ``wall_offset`` and ``wall_heading`` are two more terminal kinds, drawn as
  often as ``lrf``, by random trees and by the subtrees mutation grows in a genome that has
  the option; without it the draws are exactly the paper grammar's.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from snakebot_ros.evolution.config import EvolutionConfig, OperatorConfig
from snakebot_ros.evolution.families import gait_family
from snakebot_ros.genome import Genome, LrfGenes, lrf_bounds
from snakebot_ros.gp.tree import (FUNCTIONS, WALL_TERMINALS, Node, Tree, arity, depth,
                                  subtree_end, to_sexpr)

COMPONENTS = ('lrf', 'horizontal', 'vertical')
"""The three parts of a genome, in the order crossover and mutation draw them."""
ALLELES = ('orientation_deg', 'range_cm', 'threshold_deg')
"""The LRF chromosome's alleles, in order."""

_FUNCTION_NAMES = tuple(FUNCTIONS)
_CONSTANT = 'constant'
# Terminal kinds a tree may hold; 'constant' stands for a random number in the constant range.
_HORIZONTAL_TERMINALS = ('time', 'segment_id', 'lrf', 'pi', _CONSTANT)
_VERTICAL_TERMINALS = (*_HORIZONTAL_TERMINALS, 'adf')

_WAVE_FAMILY = gait_family('wave')
GenomeKey = tuple[str, str, str]
"""Identity of a genome for the fitness cache: exact texts of its alleles and trees."""


def genome_key(genome: Genome) -> GenomeKey:
    """Exact identity of what a trial depends on: alleles (as hex floats) and both trees.

    Two genomes with the same key get the same fitness (trials are deterministic), so the key
    is what lets elites and copies skip their trial; fitness and provenance are left out.
    """
    lrf = ' '.join(float(getattr(genome.lrf, name)).hex() for name in ALLELES)
    if genome.max_rate_deg_s is not None:
        lrf += f' rate {float(genome.max_rate_deg_s).hex()}'
    if genome.walls is not None:
        lrf += f' walls {genome.walls!r}'
    return lrf, to_sexpr(genome.horizontal), to_sexpr(genome.vertical)


def _terminal(rng: np.random.Generator, kinds: Sequence[str], ops: OperatorConfig) -> Node:
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == _CONSTANT:
        return float(rng.uniform(ops.constant_low, ops.constant_high))
    return kind


def random_tree(rng: np.random.Generator, max_depth: int, *, full: bool, allow_adf: bool,
                ops: OperatorConfig, walls: bool = False) -> Tree:
    """A random tree of depth at most ``max_depth`` by Koza's full or grow method.

    Full puts functions on every level above ``max_depth`` and terminals on it; grow draws each
    node below the root among functions and terminal kinds alike, so branches end early. The
    root is a function whenever ``max_depth`` allows one. ``adf`` is a terminal only when
    ``allow_adf`` (the vertical tree), the wall terminals only with ``walls``.
    """
    kinds = _VERTICAL_TERMINALS if allow_adf else _HORIZONTAL_TERMINALS
    if walls:
        kinds = (*kinds, *WALL_TERMINALS)
    p_function = len(_FUNCTION_NAMES) / (len(_FUNCTION_NAMES) + len(kinds))
    nodes: list[Node] = []
    # Depths of the nodes still to draw, the next one on top: children of one call share a
    # depth, so prefix order only needs a stack.
    pending = [1]
    while pending:
        level = pending.pop()
        if level < max_depth and (full or level == 1 or rng.random() < p_function):
            name = _FUNCTION_NAMES[int(rng.integers(len(_FUNCTION_NAMES)))]
            nodes.append(name)
            pending.extend([level + 1] * FUNCTIONS[name])
        else:
            nodes.append(_terminal(rng, kinds, ops))
    return tuple(nodes)


def random_lrf(rng: np.random.Generator, max_range_cm: float) -> LrfGenes:
    """An LRF chromosome with each allele uniform within its range."""
    bounds = lrf_bounds(max_range_cm)
    return LrfGenes(**{name: float(rng.uniform(*bounds[name])) for name in ALLELES})


def initial_population(rng: np.random.Generator, config: EvolutionConfig) -> list[Genome]:
    """Generation 0 by ramped half-and-half, without duplicate genomes.

    Individual i uses depth ``init_min_depth + i % ramp`` and the full method for even
    ``i // ramp``, grow for odd, for both of its trees. A duplicate is redrawn (at most 50
    times, for tiny ramps that cannot give enough distinct individuals).
    """
    ops = config.operators
    ramp = ops.init_max_depth - ops.init_min_depth + 1
    population: list[Genome] = []
    seen: set[GenomeKey] = set()
    walls = config.walls is not None
    for index in range(config.population):
        tree_depth = ops.init_min_depth + index % ramp
        full = (index // ramp) % 2 == 0
        for _ in range(50):
            genome = Genome(
                lrf=random_lrf(rng, config.max_range_cm),
                horizontal=random_tree(rng, tree_depth, full=full, allow_adf=False, ops=ops,
                                       walls=walls),
                vertical=random_tree(rng, tree_depth, full=full, allow_adf=True, ops=ops,
                                     walls=walls))
            if genome_key(genome) not in seen:
                break
        seen.add(genome_key(genome))
        population.append(genome)
    # Drawn after the ramped trees, so that without wave seeds the draws are Table 1's.
    seeds = int(round(ops.wave_seeds * config.population))
    for index in range(config.population - seeds, config.population):
        population[index] = wave_genome(rng, config.max_range_cm)
    return with_rate_limit(population, config)


def with_rate_limit(population: list[Genome], config: EvolutionConfig) -> list[Genome]:
    """Generation 0 with the configuration's command rate limit, time unit, fitness reading
    and wall terminals option stamped on every genome (all offspring inherit them);
    unchanged when the configuration sets none of them."""
    changes: dict[str, Any] = {}
    if config.walls is not None:
        changes['walls'] = config.walls
    if config.max_rate_deg_s:
        changes['max_rate_deg_s'] = config.max_rate_deg_s
    if config.time_unit != 'second':
        changes['time_unit'] = config.time_unit
    if config.fitness_reading != 'displacement':
        changes['fitness_reading'] = config.fitness_reading
    if not changes:
        return population
    return [dataclasses.replace(genome, **changes) for genome in population]


def wave_genome(rng: np.random.Generator, max_range_cm: float) -> Genome:
    """A travelling wave in both trees, the ``wave`` gait family
    (:mod:`snakebot_ros.evolution.families`): ``A cos(w t + k i)`` lifting and
    ``B sin(w t + k i)`` bending, with random amplitudes (A of either sign, which sets the
    direction, and at least 0.1), frequency and phase per segment, and a random LRF."""
    a = float(rng.uniform(0.1, 0.9)) * (1.0 if rng.random() < 0.5 else -1.0)
    b, w, k = (float(rng.uniform(lo, hi)) for lo, hi in ((0.1, 0.9), (1.0, 6.0), (0.2, 1.2)))
    return _WAVE_FAMILY.genome_of({'amp_h': a, 'amp_v': b, 'omega': w, 'k': k},
                                  lrf=random_lrf(rng, max_range_cm))


def tournament(rng: np.random.Generator, fitness: Sequence[float], size: int = 2) -> int:
    """Index of the fittest of ``size`` individuals drawn uniformly with replacement.

    A tie goes to the one drawn first, so the winner depends on the draws alone.
    """
    drawn = rng.integers(len(fitness), size=size)
    best = int(drawn[0])
    for index in drawn[1:]:
        if fitness[int(index)] > fitness[best]:
            best = int(index)
    return best


def elite_indices(fitness: Sequence[float], count: int) -> list[int]:
    """Indices of the ``count`` fittest individuals, best first, ties to the lower index."""
    return sorted(range(len(fitness)), key=lambda i: (-fitness[i], i))[:count]


def _is_function(node: Node) -> bool:
    return arity(node) > 0


def _within(tree: Tree, ops: OperatorConfig) -> bool:
    return len(tree) <= ops.max_nodes and depth(tree) <= ops.max_depth


def _with_tree(genome: Genome, component: str, tree: Tree) -> Genome:
    if component == 'horizontal':
        return dataclasses.replace(genome, horizontal=tree)
    return dataclasses.replace(genome, vertical=tree)


def crossover_trees(receiver: Tree, donor: Tree, rng: np.random.Generator,
                    ops: OperatorConfig) -> Tree:
    """Strongly typed subtree crossover: a subtree of ``donor`` replaces one of ``receiver``.

    Both points are nodes of the same type (function or terminal); the receiving point is
    uniform among the receiver's nodes whose type the donor also has. An offspring over the
    size or depth limits is refused: ``receiver`` is returned unchanged.
    """
    donor_types = {_is_function(node) for node in donor}
    points = [i for i, node in enumerate(receiver) if _is_function(node) in donor_types]
    point = points[int(rng.integers(len(points)))]
    kind = _is_function(receiver[point])
    sources = [j for j, node in enumerate(donor) if _is_function(node) == kind]
    source = sources[int(rng.integers(len(sources)))]
    child = (receiver[:point] + donor[source:subtree_end(donor, source)]
             + receiver[subtree_end(receiver, point):])
    return child if _within(child, ops) else receiver


def crossover(first: Genome, second: Genome, rng: np.random.Generator,
              ops: OperatorConfig) -> Genome:
    """Single-point crossover of two genomes into one offspring (fitness unknown).

    The component is drawn uniformly among the LRF chromosome and the two trees; only that
    component changes, and only with the same component of ``second``, so ``adf`` (absent from
    every horizontal tree) never enters a horizontal tree.
    """
    component = COMPONENTS[int(rng.integers(len(COMPONENTS)))]
    child = dataclasses.replace(first, fitness=None, provenance=None)
    if component == 'lrf':
        cut = int(rng.integers(1, len(ALLELES)))
        values = {name: getattr(first.lrf if i < cut else second.lrf, name)
                  for i, name in enumerate(ALLELES)}
        return dataclasses.replace(child, lrf=LrfGenes(**values))
    tree = crossover_trees(getattr(first, component), getattr(second, component), rng, ops)
    return _with_tree(child, component, tree)


def mutate(genome: Genome, rng: np.random.Generator, ops: OperatorConfig,
           max_range_cm: float) -> Genome:
    """One random mutation: an LRF allele redrawn in its range, or a subtree replaced.

    The component is drawn uniformly among the three; a subtree's replacement is grown to a
    depth drawn in 1 ... ``mutation_max_depth``, with ``adf`` only in the vertical tree. A
    replacement that would break the size or depth limits leaves the tree as it was.
    """
    component = COMPONENTS[int(rng.integers(len(COMPONENTS)))]
    child = dataclasses.replace(genome, fitness=None, provenance=None)
    if component == 'lrf':
        name = ALLELES[int(rng.integers(len(ALLELES)))]
        value = float(rng.uniform(*lrf_bounds(max_range_cm)[name]))
        return dataclasses.replace(child, lrf=dataclasses.replace(genome.lrf, **{name: value}))
    tree: Tree = getattr(genome, component)
    return _with_tree(child, component,
                      _replace_subtree(tree, int(rng.integers(len(tree))), component, rng, ops,
                                       genome.walls is not None))


def _replace_subtree(tree: Tree, point: int, component: str, rng: np.random.Generator,
                     ops: OperatorConfig, walls: bool) -> Tree:
    """``tree`` with the subtree at ``point`` replaced by a grown one (unchanged if that would
    break the size or depth limits); the wall terminals among its terminals with ``walls``."""
    grown = random_tree(rng, int(rng.integers(1, ops.mutation_max_depth + 1)), full=False,
                        allow_adf=component == 'vertical', ops=ops, walls=walls)
    mutated = tree[:point] + grown + tree[subtree_end(tree, point):]
    return mutated if _within(mutated, ops) else tree


def mutate_per_node(genome: Genome, rng: np.random.Generator, ops: OperatorConfig,
                    max_range_cm: float) -> Genome:
    """Mutation read per node: every allele is redrawn, and every node is the root of a new
    subtree, each with probability ``mutation_rate``, independently. Within a tree the points
    are taken from the last to the first, so a replaced subtree is never mutated again."""
    child = dataclasses.replace(genome, fitness=None, provenance=None)
    alleles = [name for name in ALLELES if rng.random() < ops.mutation_rate]
    if alleles:
        bounds = lrf_bounds(max_range_cm)
        child = dataclasses.replace(child, lrf=dataclasses.replace(
            child.lrf, **{name: float(rng.uniform(*bounds[name])) for name in alleles}))
    for component in ('horizontal', 'vertical'):
        tree: Tree = getattr(child, component)
        points = np.flatnonzero(rng.random(len(tree)) < ops.mutation_rate)
        for point in points[::-1]:
            tree = _replace_subtree(tree, int(point), component, rng, ops,
                                    genome.walls is not None)
        child = _with_tree(child, component, tree)
    return child


def jitter_constants(genome: Genome, rng: np.random.Generator) -> Genome:
    """Every numeric constant of one tree (drawn uniformly of the two) nudged by a Gaussian of
    10 % of its size plus 0.05; the structure is unchanged."""
    component = ('horizontal', 'vertical')[int(rng.integers(2))]
    tree: Tree = getattr(genome, component)
    nudged = tuple(float(node + rng.normal(0.0, 0.1 * abs(node) + 0.05))
                   if isinstance(node, float) else node for node in tree)
    return _with_tree(dataclasses.replace(genome, fitness=None, provenance=None), component,
                      nudged)


def _changed(before: Genome, after: Genome) -> str:
    """Which components an operator changed, for the offspring's record."""
    parts = [name for name in COMPONENTS if getattr(before, name) != getattr(after, name)]
    return ','.join(parts) or 'nothing'


def _offspring(population: Sequence[Genome], fitness: Sequence[float],
               rng: np.random.Generator, config: EvolutionConfig) -> Genome:
    ops = config.operators
    made: list[str] = []
    if rng.random() < ops.crossover_fraction:
        first = population[tournament(rng, fitness, ops.tournament_size)]
        second = population[tournament(rng, fitness, ops.tournament_size)]
        child = crossover(first, second, rng, ops)
        made.append(f'crossover({_changed(first, child)})')
    else:
        winner = population[tournament(rng, fitness, ops.tournament_size)]
        child = dataclasses.replace(winner, fitness=None, provenance=None)
        made.append('copy')
    if ops.mutation_per == 'node':
        before, child = child, mutate_per_node(child, rng, ops, config.max_range_cm)
        if genome_key(before) != genome_key(child):
            made.append(f'mutation({_changed(before, child)})')
    elif rng.random() < ops.mutation_rate:
        before, child = child, mutate(child, rng, ops, config.max_range_cm)
        made.append(f'mutation({_changed(before, child)})')
    if ops.constant_jitter and rng.random() < ops.constant_jitter:
        before, child = child, jitter_constants(child, rng)
        made.append(f'jitter({_changed(before, child)})')
    # What made the offspring: not part of its identity (nor of any trial), kept for analysis.
    return dataclasses.replace(child, provenance={'operators': ' + '.join(made)})


def breed(population: Sequence[Genome], fitness: Sequence[float], rng: np.random.Generator,
          config: EvolutionConfig) -> list[Genome]:
    """The next generation: the elite unchanged (fitness kept), then bred offspring.

    Each of the ``population - elite`` offspring is, with probability ``crossover_fraction``,
    the crossover of two binary-tournament winners, otherwise a copy of one winner; then, with
    probability ``mutation_rate``, it is mutated once (per node with ``mutation_per='node'``;
    and with ``constant_jitter`` its constants are nudged). The ``selection`` reading
    ``mating_pool`` holds the tournaments among the best ``selection_ratio`` of the population;
    ``generation_gap`` keeps the best ``1 - selection_ratio`` (fitness kept) and breeds the
    rest. With ``reject_duplicates`` an offspring already among the parents or
    the offspring so far is bred again, up to 20 times. Offspring carry no fitness.
    """
    ops = config.operators
    elite = [population[i] for i in elite_indices(fitness, config.elite)]
    count = config.population - config.elite
    parents, parent_fitness = population, fitness
    if ops.selection == 'generation_gap':
        # Only the worst share is replaced; the rest survive with their fitness.
        count = max(1, round(ops.selection_ratio * config.population))
        elite = [population[i] for i in elite_indices(fitness, config.population - count)]
    elif ops.selection == 'mating_pool':
        pool = elite_indices(fitness, max(2, round(ops.selection_ratio * config.population)))
        parents = [population[i] for i in pool]
        parent_fitness = [fitness[i] for i in pool]
    offspring: list[Genome] = []
    seen = {genome_key(genome) for genome in population} if ops.reject_duplicates else set()
    for _ in range(count):
        child = _offspring(parents, parent_fitness, rng, config)
        if ops.reject_duplicates:
            for _ in range(20):
                if genome_key(child) not in seen:
                    break
                child = _offspring(parents, parent_fitness, rng, config)
            seen.add(genome_key(child))
        offspring.append(child)
    return elite + offspring
