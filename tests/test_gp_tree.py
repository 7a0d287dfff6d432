"""Grammar of the controller expressions: parsing, canonical text, refusals and tree helpers."""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from snakebot_ros.gp.tree import (
    MAX_DEPTH,
    MAX_NODES,
    TERMINALS,
    GenomeError,
    Tree,
    depth,
    parse,
    size,
    subtree_end,
    to_sexpr,
    uses,
    validate,
)
from tests.gp_support import random_tree

SPEC_HORIZONTAL = '(* 0.5 (cos (+ (* 3.5 time) (* 0.5 segment_id))))'
SPEC_VERTICAL = '(* 0.9 (sin (+ (* 3.5 time) (* 0.5 segment_id))))'


def sized_tree(count: int) -> str:
    """Text of a balanced tree of exactly ``count`` nodes, shallow enough for any count here."""
    def build(n: int) -> str:
        if n == 1:
            return 'time'
        if n == 2:
            return '(sin time)'
        left = (n - 1) // 2
        return f'(+ {build(left)} {build(n - 1 - left)})'
    return build(count)


def chain(levels: int) -> str:
    """Text of ``levels`` nested sines around ``time``: depth ``levels + 1``."""
    return '(sin ' * levels + 'time' + ')' * levels


def test_spec_examples_parse_to_the_expected_prefix_sequence() -> None:
    tree = parse(SPEC_HORIZONTAL, field='horizontal', allow_adf=False)
    assert tree == ('*', 0.5, 'cos', '+', '*', 3.5, 'time', '*', 0.5, 'segment_id')
    assert all(isinstance(node, float) for node in tree if not isinstance(node, str))
    assert to_sexpr(tree) == SPEC_HORIZONTAL
    assert to_sexpr(parse(SPEC_VERTICAL, field='vertical', allow_adf=True)) == SPEC_VERTICAL


@pytest.mark.parametrize('text, expected', [
    ('time', ('time',)),
    ('0.5', (0.5,)),
    ('-1.5', (-1.5,)),
    ('(- 1.5 2)', ('-', 1.5, 2.0)),
    ('(- -1.5 -.25)', ('-', -1.5, -0.25)),
    ('(+ 2. 3e-2)', ('+', 2.0, 0.03)),
    ('(* 1E3 -0)', ('*', 1000.0, -0.0)),
    ('\n(sin\t(cos   pi)\r\n)  ', ('sin', 'cos', 'pi')),
    ('(+(* lrf adf)segment_id)', ('+', '*', 'lrf', 'adf', 'segment_id')),
])
def test_accepted_forms(text: str, expected: Tree) -> None:
    assert parse(text, field='vertical', allow_adf=True) == expected


@pytest.mark.parametrize('seed', range(20))
def test_random_trees_round_trip_exactly_through_text(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tree = random_tree(rng, 1 + seed % 9, TERMINALS)
    text = to_sexpr(tree)
    assert parse(text, field='vertical', allow_adf=True) == tree
    assert to_sexpr(parse(text, field='vertical', allow_adf=True)) == text


@pytest.mark.parametrize('value', [
    0.1, 1 / 3, -2.0 / 7.0, 1e-300, 5e-324, 1.7976931348623157e308, 123456789.123456789, -0.0])
def test_constants_survive_the_text_bit_for_bit(value: float) -> None:
    tree = ('+', value, 'time')
    back = parse(to_sexpr(tree), field='horizontal', allow_adf=False)
    assert back == tree
    assert np.float64(back[1]).tobytes() == np.float64(value).tobytes()


def test_numpy_float_constants_are_written_as_plain_numbers() -> None:
    tree = ('*', np.float64(0.25), 'time')
    assert to_sexpr(tree) == '(* 0.25 time)'


@pytest.mark.parametrize('text, fragment', [
    ('', 'empty expression'),
    ('  \n\t ', 'empty expression'),
    ('(+ time foo)', "unknown name 'foo' at token 4"),
    ('(foo time)', "unknown name 'foo' at token 2"),
    ('(sin time time)', "too many arguments for 'sin' at token 4"),
    ('(+ 1 2 (cos time))', "too many arguments for '+' at token 5"),
    ('(+ time)', "too few arguments for '+' at token 4: it takes 2 arguments, got 1"),
    ('(cos)', "too few arguments for 'cos'"),
    ('(+ time 1', "unbalanced parentheses: 1 '(' not closed"),
    ('(+ (sin time) (cos 1', "2 '(' not closed, the innermost at token 7"),
    ('(', "unbalanced '(' at token 1"),
    (')', "unbalanced ')' at token 1"),
    ('(+ time 1))', "unbalanced ')' at token 6"),
    ('time 1', 'the expression already ended at token 1'),
    ('(sin time) (cos time)', 'unexpected token at token 5'),
    ('(time)', 'write time instead of (time)'),
    ('(0.5)', 'write 0.5 instead of (0.5)'),
    ('()', 'empty parentheses at token 2'),
    ('((sin time))', 'nested parentheses at token 2'),
    ('sin', "function 'sin' at token 1 must be called as (sin ...) with 1 argument"),
    ('(+ sin 1)', "function 'sin' at token 3"),
    ('(+ adf 1)', "'adf' at token 3 is not allowed here"),
    ('nan', "'nan' at token 1 is not allowed: constants must be finite"),
    ('(+ 1 -inf)', "'-inf' at token 4 is not allowed: constants must be finite"),
    ('Infinity', 'must be finite'),
    ('1e999', "number '1e999' at token 1 is out of range"),
    ('0x10', "malformed number '0x10'"),
    ('1_000', "malformed number '1_000'"),
    ('+1', "malformed number '+1'"),
    ('(+ 1, 2)', "malformed number '1,'"),
    ('1.2.3', 'malformed number'),
    ("__import__('os').system('x')", "unknown name '__import__' at token 1"),
    ('lambda: 0', "unexpected token 'lambda:'"),
    ('(+ "time" 1)', 'unexpected token \'"time"\' at token 3'),
    ("'time'", 'unexpected token'),
    ('[1, 2]', "unexpected token '[1,'"),
    ('(+ time 1) ; comment', 'already ended'),
    ('\u0663', 'unexpected token'),
])
def test_refusals_name_the_field_and_the_problem(text: str, fragment: str) -> None:
    with pytest.raises(GenomeError) as caught:
        parse(text, field='horizontal', allow_adf=False)
    assert caught.value.field == 'horizontal'
    assert fragment in caught.value.message
    assert str(caught.value).startswith('horizontal: ')


def test_error_text_reads_field_colon_problem() -> None:
    with pytest.raises(GenomeError) as caught:
        parse('(+ foo 1)', field='horizontal', allow_adf=False)
    assert str(caught.value).startswith("horizontal: unknown name 'foo' at token 3")
    assert isinstance(caught.value, ValueError)


def test_error_survives_pickling_for_worker_processes() -> None:
    error = GenomeError('lrf.range_cm', 'must be in [5, 69] cm', 'genomes/a.json')
    back = pickle.loads(pickle.dumps(error))
    assert (back.field, back.message, back.source) == (error.field, error.message, error.source)
    assert str(back) == 'genomes/a.json: lrf.range_cm: must be in [5, 69] cm'


def test_adf_is_accepted_when_allowed() -> None:
    assert parse('(+ adf 1)', field='vertical', allow_adf=True) == ('+', 'adf', 1.0)


def test_node_limit_is_inclusive() -> None:
    largest = parse(sized_tree(MAX_NODES), field='vertical', allow_adf=True)
    assert size(largest) == MAX_NODES
    with pytest.raises(GenomeError, match=f'more than {MAX_NODES} nodes') as caught:
        parse(sized_tree(MAX_NODES + 1), field='vertical', allow_adf=True)
    assert caught.value.field == 'vertical'


def test_depth_limit_is_inclusive() -> None:
    deepest = parse(chain(MAX_DEPTH - 1), field='horizontal', allow_adf=False)
    assert depth(deepest) == MAX_DEPTH
    with pytest.raises(GenomeError, match=f'deeper than {MAX_DEPTH}'):
        parse(chain(MAX_DEPTH), field='horizontal', allow_adf=False)
    with pytest.raises(GenomeError, match=f'deeper than {MAX_DEPTH}'):
        parse('(+ 1 ' * MAX_DEPTH + 'time' + ')' * MAX_DEPTH, field='h', allow_adf=False)


@pytest.mark.parametrize('text', [
    '(' * 100_000,
    chain(100_000),
    '(+ 1 ' * 100_000 + '2' + ')' * 100_000,
    '1 ' * 100_000,
])
def test_hostile_input_is_refused_without_exhausting_the_stack(text: str) -> None:
    with pytest.raises(GenomeError):
        parse(text, field='horizontal', allow_adf=False)


def test_parse_refuses_text_that_is_not_a_string() -> None:
    with pytest.raises(GenomeError, match='expected a string'):
        parse(['time'], field='horizontal', allow_adf=False)  # type: ignore[arg-type]


def test_subtree_end_delimits_every_subtree() -> None:
    tree = parse(SPEC_HORIZONTAL, field='horizontal', allow_adf=False)
    assert subtree_end(tree, 0) == len(tree)
    assert subtree_end(tree, 1) == 2
    assert tree[2:subtree_end(tree, 2)] == parse(
        '(cos (+ (* 3.5 time) (* 0.5 segment_id)))', field='h', allow_adf=False)
    assert subtree_end(tree, 4) == 7
    with pytest.raises(IndexError):
        subtree_end(tree, len(tree))
    with pytest.raises(IndexError):
        subtree_end(('+', 'time'), 0)


@pytest.mark.parametrize('seed', range(10))
def test_splicing_subtrees_gives_valid_trees(seed: int) -> None:
    # What crossover does: replace the subtree at i of one tree by the subtree at j of another.
    rng = np.random.default_rng(100 + seed)
    first = random_tree(rng, 6, TERMINALS)
    second = random_tree(rng, 6, TERMINALS)
    for start in range(len(first)):
        subtree = first[start:subtree_end(first, start)]
        validate(subtree, field='vertical', allow_adf=True)
        assert depth(subtree) <= depth(first)
    i = int(rng.integers(len(first)))
    j = int(rng.integers(len(second)))
    child = first[:i] + second[j:subtree_end(second, j)] + first[subtree_end(first, i):]
    validate(child, field='vertical', allow_adf=True)
    assert parse(to_sexpr(child), field='vertical', allow_adf=True) == child


def test_depth_size_and_uses() -> None:
    assert depth(('time',)) == 1
    assert depth(('sin', 'time')) == 2
    tree = parse(SPEC_VERTICAL, field='vertical', allow_adf=True)
    assert depth(tree) == 5
    assert size(tree) == len(tree) == 10
    assert uses(tree, 'time') and uses(tree, 'sin') and not uses(tree, 'lrf')
    assert not uses((0.5,), 'time')


@pytest.mark.parametrize('tree, allow_adf, fragment', [
    ((), True, 'empty tree'),
    (['time'], True, 'must be a tuple'),
    (('foo',), True, "unknown name 'foo' at index 0"),
    (('+', 'time', True), True, 'node at index 2 is a bool'),
    (('+', 'time', 1), True, 'node at index 2 is a int'),
    (('sin', float('nan')), True, 'constant nan at index 1 is not finite'),
    (('sin', float('inf')), True, 'not finite'),
    (('time', 'time'), True, 'trailing nodes from index 1'),
    (('+', 'time'), True, 'incomplete tree: 1 argument(s) missing'),
    (('+', 'adf', 'time'), False, "'adf' at index 1 is not allowed here"),
    (('sin',) * MAX_DEPTH + ('time',), True, f'deeper than {MAX_DEPTH} levels at index 64'),
    (('sin',) * MAX_NODES + ('time',), True, f'more than {MAX_NODES}'),
])
def test_validate_refuses_malformed_trees(tree: Tree, allow_adf: bool, fragment: str) -> None:
    with pytest.raises(GenomeError) as caught:
        validate(tree, field='vertical', allow_adf=allow_adf)
    assert caught.value.field == 'vertical'
    assert fragment in caught.value.message


def test_validate_accepts_what_parse_accepts() -> None:
    validate(('sin',) * (MAX_DEPTH - 1) + ('time',), field='h', allow_adf=False)
    validate(parse(sized_tree(MAX_NODES), field='v', allow_adf=True), field='v', allow_adf=True)
    validate(('*', np.float64(2.0), 'adf'), field='v', allow_adf=True)
