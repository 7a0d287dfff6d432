"""Contracts of the genetic operators: types, bounds, the ADF rule, elitism and seeding."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from snakebot_ros.evolution.config import (PAPER, PRESETS, ConfigError, EvolutionConfig,
                                           OperatorConfig, resolve)
from snakebot_ros.evolution.operators import (ALLELES, breed, crossover, crossover_trees,
                                              elite_indices, genome_key, initial_population,
                                              mutate, random_tree, tournament)
from snakebot_ros.genome import Genome, LrfGenes, load_genome, lrf_bounds
from snakebot_ros.gp.tree import FUNCTIONS, arity, depth, parse, uses, validate

from tests.conftest import GENOMES  # noqa: E402

OPS = OperatorConfig()
CONFIG = EvolutionConfig(population=40, generations=3, runs=1)
MAX_RANGE = CONFIG.max_range_cm


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def population(seed: int = 0, size: int = 40) -> list[Genome]:
    return initial_population(rng(seed), dataclasses.replace(CONFIG, population=size))


def check_genome(genome: Genome, ops: OperatorConfig = OPS) -> None:
    validate(genome.horizontal, field='horizontal', allow_adf=False)
    validate(genome.vertical, field='vertical', allow_adf=True)
    for tree in (genome.horizontal, genome.vertical):
        assert len(tree) <= ops.max_nodes
        assert depth(tree) <= ops.max_depth
    for name, (low, high) in lrf_bounds(MAX_RANGE).items():
        assert low <= getattr(genome.lrf, name) <= high


@pytest.mark.parametrize('full', [True, False])
def test_random_trees_are_valid_and_within_depth(full: bool) -> None:
    generator = rng(1)
    for max_depth in range(1, 8):
        for _ in range(30):
            tree = random_tree(generator, max_depth, full=full, allow_adf=False, ops=OPS)
            validate(tree, field='t', allow_adf=False)
            assert not uses(tree, 'adf')
            if full:
                assert depth(tree) == max_depth
            else:
                assert depth(tree) <= max_depth
            constants = [node for node in tree if isinstance(node, float)]
            assert all(OPS.constant_low <= value <= OPS.constant_high for value in constants)


def test_initial_population_is_ramped_distinct_and_in_range() -> None:
    individuals = population(size=40)
    assert len({genome_key(genome) for genome in individuals}) == 40
    depths = {depth(genome.horizontal) for genome in individuals}
    assert depths == set(range(OPS.init_min_depth, OPS.init_max_depth + 1))
    for genome in individuals:
        check_genome(genome)
        assert genome.fitness is None
    sizes = [genome.size for genome in individuals]
    # Trees stay in the range of the paper's evolved ~200-node genomes, not far beyond.
    assert max(sizes) <= 2 * 63
    assert any(uses(genome.vertical, 'adf') for genome in individuals)


def test_initial_population_is_seeded() -> None:
    assert population(5) == population(5)
    assert population(5) != population(6)


def test_tournament_returns_the_fitter_of_two_seeded_draws() -> None:
    fitness = [float(value) for value in rng(2).permutation(20)]
    for seed in range(50):
        drawn = rng(seed).integers(len(fitness), size=2)
        winner = tournament(rng(seed), fitness, 2)
        assert winner in drawn
        assert fitness[winner] == max(fitness[int(i)] for i in drawn)


def test_elite_indices_are_the_best_with_stable_ties() -> None:
    assert elite_indices([1.0, 5.0, 3.0, 5.0, 0.0], 3) == [1, 3, 2]


def node_type(node: object) -> bool:
    return arity(node) > 0  # type: ignore[arg-type]


def test_tree_crossover_swaps_only_nodes_of_the_same_type() -> None:
    generator = rng(3)
    donor = parse('(+ (sin time) (* lrf 1.5))', field='d', allow_adf=False)
    # A lone terminal can only receive a terminal: the child is one of the donor's leaves.
    for _ in range(50):
        child = crossover_trees(('segment_id',), donor, generator, OPS)
        assert len(child) == 1 and child[0] in ('time', 'lrf', 1.5)
    # A donor that is a lone terminal can only replace a terminal: the size never changes.
    receiver = parse('(- (cos segment_id) (/ pi time))', field='r', allow_adf=False)
    for _ in range(50):
        child = crossover_trees(receiver, ('lrf',), generator, OPS)
        assert len(child) == len(receiver)
        assert [node_type(node) for node in child] == [node_type(node) for node in receiver]


def test_genome_crossover_changes_one_component_and_keeps_adf_out_of_horizontal() -> None:
    generator = rng(4)
    individuals = population(7, size=30)
    adf_heavy = parse('(+ adf (* adf (sin adf)))', field='v', allow_adf=True)
    changed = {'lrf': 0, 'horizontal': 0, 'vertical': 0}
    for trial in range(600):
        first = individuals[trial % 30]
        second = dataclasses.replace(individuals[(trial * 7 + 3) % 30], vertical=adf_heavy)
        child = crossover(first, second, generator, OPS)
        check_genome(child)
        assert not uses(child.horizontal, 'adf')
        differs = [name for name in ('lrf', 'horizontal', 'vertical')
                   if getattr(child, name) != getattr(first, name)]
        assert len(differs) <= 1
        for name in differs:
            changed[name] += 1
        if differs == ['lrf']:
            # A single cut: a prefix of first's alleles, then the rest of second's.
            source = ['first' if getattr(child.lrf, a) == getattr(first.lrf, a) else 'second'
                      for a in ALLELES]
            assert source in (['first', 'second', 'second'], ['first', 'first', 'second'])
            for allele, origin in zip(ALLELES, source, strict=True):
                assert getattr(child.lrf, allele) == getattr(
                    first.lrf if origin == 'first' else second.lrf, allele)
    # The point is drawn among all three components.
    assert all(count > 100 for count in changed.values()), changed


def test_crossover_respects_size_and_depth_limits() -> None:
    ops = OperatorConfig(max_nodes=40, max_depth=7)
    generator = rng(5)
    big = [random_tree(generator, 6, full=True, allow_adf=False, ops=OPS) for _ in range(10)]
    small = [tree for tree in big if len(tree) <= 40 and depth(tree) <= 7] or [('time',)]
    for trial in range(300):
        receiver = small[trial % len(small)]
        child = crossover_trees(receiver, big[trial % 10], generator, ops)
        assert len(child) <= 40 and depth(child) <= 7


def test_mutation_alters_one_allele_or_one_subtree_within_bounds() -> None:
    generator = rng(6)
    kinds = {'lrf': 0, 'tree': 0}
    for genome in population(8, size=40) * 10:
        child = mutate(genome, generator, OPS, MAX_RANGE)
        check_genome(child)
        assert not uses(child.horizontal, 'adf')
        changed_alleles = [a for a in ALLELES if getattr(child.lrf, a) != getattr(genome.lrf, a)]
        assert len(changed_alleles) <= 1
        if changed_alleles:
            kinds['lrf'] += 1
            assert (child.horizontal, child.vertical) == (genome.horizontal, genome.vertical)
        elif (child.horizontal, child.vertical) != (genome.horizontal, genome.vertical):
            kinds['tree'] += 1
            assert child.horizontal == genome.horizontal or child.vertical == genome.vertical
    assert kinds['lrf'] > 50 and kinds['tree'] > 100


def with_fitness(individuals: list[Genome], seed: int) -> list[Genome]:
    values = rng(seed).uniform(0, 150, size=len(individuals))
    return [dataclasses.replace(g, fitness=float(v)) for g, v in zip(individuals, values,
                                                                      strict=True)]


def test_breed_keeps_the_elite_unchanged_and_the_population_size() -> None:
    parents = with_fitness(population(9, size=40), 9)
    fitness = [float(g.fitness or 0.0) for g in parents]
    children = breed(parents, fitness, rng(10), CONFIG)
    assert len(children) == 40
    best = sorted(parents, key=lambda g: -float(g.fitness or 0.0))[:4]
    assert children[:4] == best
    assert all(child.fitness is None for child in children[4:])
    for child in children:
        check_genome(child)


def test_breed_is_a_function_of_the_generator_state() -> None:
    parents = with_fitness(population(11, size=40), 11)
    fitness = [float(g.fitness or 0.0) for g in parents]
    assert breed(parents, fitness, rng(12), CONFIG) == breed(parents, fitness, rng(12), CONFIG)
    assert breed(parents, fitness, rng(12), CONFIG) != breed(parents, fitness, rng(13), CONFIG)


def test_reproduction_only_copies_tournament_winners() -> None:
    config = dataclasses.replace(CONFIG, operators=OperatorConfig(crossover_fraction=0.0,
                                                                  mutation_rate=0.0))
    parents = with_fitness(population(14, size=40), 14)
    fitness = [float(g.fitness or 0.0) for g in parents]
    keys = {genome_key(g) for g in parents}
    worst = genome_key(parents[int(np.argmin(fitness))])
    children = breed(parents, fitness, rng(15), config)
    assert all(genome_key(child) in keys for child in children)
    # A binary tournament's loser never wins against another: the worst is copied only when
    # drawn twice.
    assert sum(genome_key(child) == worst for child in children[4:]) <= 2


def test_trees_stay_bounded_over_generations_of_breeding() -> None:
    individuals = population(16, size=40)
    for generation in range(15):
        individuals = with_fitness(individuals, 100 + generation)
        fitness = [float(g.fitness or 0.0) for g in individuals]
        individuals = breed(individuals, fitness, rng(200 + generation), CONFIG)
    for genome in individuals:
        check_genome(genome)
        assert genome.size <= 2 * OPS.max_nodes


def test_genome_key_is_exact_identity_of_what_a_trial_depends_on() -> None:
    genome = population(17, size=1)[0]
    assert genome_key(genome) == genome_key(dataclasses.replace(genome, fitness=3.0,
                                                                provenance={'run': 1}))
    nudged = LrfGenes(genome.lrf.orientation_deg, np.nextafter(genome.lrf.range_cm, 100.0),
                      genome.lrf.threshold_deg)
    assert genome_key(genome) != genome_key(dataclasses.replace(genome, lrf=nudged))


def test_presets_and_bad_configurations() -> None:
    assert PRESETS['paper'] == PAPER
    assert (PAPER.population, PAPER.generations, PAPER.runs, PAPER.elite,
            PAPER.stagnation) == (200, 40, 20, 4, 16)
    assert PAPER.operators.crossover_fraction == 0.9
    assert PAPER.operators.mutation_rate == 0.01
    assert PAPER.trial.periods == 500
    assert set(FUNCTIONS) == {'+', '-', '*', '/', 'sin', 'cos'}
    # The screen's most robust reading at full scale: the paper preset but for its time unit.
    steps = resolve('paper_steps')
    assert steps.time_unit == 'step' and PAPER.time_unit == 'second'
    assert dataclasses.replace(steps, time_unit='second') == PAPER
    with pytest.raises(ConfigError, match='elite'):
        resolve('quick', population=4)
    with pytest.raises(ConfigError, match='--generations'):
        resolve('quick', generations=0)
    with pytest.raises(ConfigError, match='unknown preset'):
        resolve('fast')


def test_constant_jitter_nudges_constants_and_keeps_the_structure() -> None:
    from snakebot_ros.evolution.operators import jitter_constants
    genome = load_genome(GENOMES / 'sidewinder.json')
    rng = np.random.default_rng(3)
    nudged = [jitter_constants(genome, rng) for _ in range(20)]
    changed = 0
    for child in nudged:
        for name in ('horizontal', 'vertical'):
            before, after = getattr(genome, name), getattr(child, name)
            assert len(before) == len(after)
            assert all(type(a) is type(b) for a, b in zip(before, after, strict=True))
            assert all(a == b for a, b in zip(before, after, strict=True)
                       if not isinstance(a, float))
            changed += before != after
    assert changed == 20  # exactly one tree changes each time


def test_the_improved_preset_breeds_no_duplicates() -> None:
    from snakebot_ros.evolution.config import PRESETS
    config = dataclasses.replace(PRESETS['improved'], population=30)
    rng = np.random.default_rng(0)
    base = initial_population(rng, config)[:3]
    population = [base[i % 3] for i in range(30)]  # a converged population of 3 genomes
    children = breed(population, [float(i % 3) for i in range(30)], rng, config)
    offspring = [genome_key(g) for g in children[config.elite:]]
    assert len(set(offspring)) == len(offspring)
    assert not set(offspring) & {genome_key(g) for g in base}
    paper = dataclasses.replace(PRESETS['paper'], population=30)
    copies = breed(population, [float(i % 3) for i in range(30)], np.random.default_rng(0),
                   paper)
    assert len({genome_key(g) for g in copies}) < 30  # Table 1 breeds copies


def test_every_offspring_records_the_operators_that_made_it() -> None:
    parents = initial_population(rng(4), CONFIG)
    children = breed(parents, [float(i) for i in range(len(parents))], rng(5), CONFIG)
    bred = children[CONFIG.elite:]
    made = [child.provenance['operators'] for child in bred if child.provenance]
    assert len(made) == len(bred)
    assert all(m.startswith(('crossover(', 'copy')) for m in made)
    assert any(m.startswith('crossover(') for m in made) and any(m == 'copy' for m in made)
    # The record is not part of a genome's identity.
    assert genome_key(dataclasses.replace(bred[0], provenance=None)) == genome_key(bred[0])


def test_wave_seeds_replace_the_tail_of_generation_0_and_nothing_else() -> None:
    plain = initial_population(rng(8), CONFIG)
    seeded_config = dataclasses.replace(CONFIG, operators=dataclasses.replace(
        CONFIG.operators, wave_seeds=0.25))
    seeded = initial_population(rng(8), seeded_config)
    assert seeded[:30] == plain[:30]  # the random trees are drawn exactly as without seeds
    for genome in seeded[30:]:
        assert uses(genome.horizontal, 'segment_id') and uses(genome.vertical, 'time')
        assert genome.horizontal[2] == 'cos' and genome.vertical[2] == 'sin'
        assert genome.horizontal[3:] == genome.vertical[3:]  # one wave, two actuators
