"""Values of the controller expressions, and the compiled gait program against the interpreter."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from snakebot_ros.gp.evaluate import GaitProgram, clip_command, evaluate_tree
from snakebot_ros.gp.tree import Tree, parse
from tests.gp_support import random_tree as _random_tree

LIMIT = math.radians(55.0)
SEGMENTS = np.arange(1.0, 15.0)
SPEC_HORIZONTAL = '(* 0.5 (cos (+ (* 3.5 time) (* 0.5 segment_id))))'
SPEC_VERTICAL = '(* 0.9 (sin (+ (* 3.5 time) (* 0.5 segment_id))))'


def tree(text: str) -> Tree:
    return parse(text, field='vertical', allow_adf=True)


def value(text: str, *, time_s: float = 0.0, segment_id: float = 1.0, lrf: float = 0.0,
          adf: float | None = None) -> float:
    return float(evaluate_tree(tree(text), time_s=time_s, segment_id=segment_id, lrf=lrf,
                               adf=adf))


def random_tree(rng: np.random.Generator, max_depth: int, terminals: tuple[str, ...]) -> Tree:
    """Constants from [-2, 2], occasionally exactly 0."""
    return _random_tree(rng, max_depth, terminals, zero_fraction=0.2)


def test_spec_example_by_hand_at_half_a_second_on_joint_3() -> None:
    phase = 3.5 * 0.5 + 0.5 * 3
    assert value(SPEC_HORIZONTAL, time_s=0.5, segment_id=3) == pytest.approx(
        0.5 * math.cos(phase), abs=1e-15)
    assert value(SPEC_VERTICAL, time_s=0.5, segment_id=3) == pytest.approx(
        0.9 * math.sin(phase), abs=1e-15)
    program = GaitProgram(tree(SPEC_HORIZONTAL), tree(SPEC_VERTICAL))
    horizontal, vertical = program.commands(12, np.zeros(14))  # 12 * 40 ms = 0.48 s
    phases = 3.5 * 0.48 + 0.5 * SEGMENTS
    np.testing.assert_allclose(horizontal, 0.5 * np.cos(phases), rtol=0, atol=1e-15)
    np.testing.assert_allclose(vertical, 0.9 * np.sin(phases), rtol=0, atol=1e-15)


@pytest.mark.parametrize('text, expected', [
    ('pi', math.pi),
    ('(- segment_id time)', 3.0 - 0.5),
    ('(* lrf (+ segment_id 1))', 0.25 * 4),
    ('(sin (* pi time))', math.sin(math.pi * 0.5)),
    ('(cos (/ pi segment_id))', math.cos(math.pi / 3)),
    ('(- -1.5 2)', -3.5),
    ('(/ time segment_id)', 0.5 / 3),
    ('(/ 2 0)', 1.0),
    ('(/ 0 0)', 1.0),
    ('(/ 2 1e-10)', 1.0),
    ('(/ 2 -9.99e-10)', 1.0),
    ('(/ 2 1e-9)', 2e9),
    ('(/ 2 -1e-9)', -2e9),
    ('(/ time (- segment_id 3))', 1.0),
])
def test_values_by_hand(text: str, expected: float) -> None:
    assert value(text, time_s=0.5, segment_id=3, lrf=0.25) == pytest.approx(expected, rel=1e-15)


def test_protected_division_by_a_non_finite_denominator_is_not_protected() -> None:
    assert math.isnan(value('(/ 1 (- (* 1e300 1e300) (* 1e300 1e300)))'))
    assert value('(/ 1 (* 1e300 1e300))') == 0.0


def test_adf_is_the_raw_horizontal_value() -> None:
    assert value('(* 2 adf)', adf=0.75) == 1.5
    # Raw horizontal 0.1 * i reaches 1.4 rad, past the stop; adf must see it unclipped.
    program = GaitProgram(tree('(* 0.1 segment_id)'), tree('(* 0.5 adf)'))
    horizontal, vertical = program.commands(0, np.zeros(14))
    np.testing.assert_array_equal(horizontal, np.minimum(0.1 * SEGMENTS, LIMIT))
    np.testing.assert_array_equal(vertical, 0.5 * (0.1 * SEGMENTS))
    assert vertical[-1] == pytest.approx(0.7)


def test_adf_follows_a_sensor_driven_horizontal_tree() -> None:
    program = GaitProgram(tree('(* 3 lrf)'), tree('(- adf 1)'))
    lrf = np.linspace(0.0, 1.0, 14)
    horizontal, vertical = program.commands(5, lrf)
    np.testing.assert_array_equal(horizontal, np.minimum(3 * lrf, LIMIT))
    np.testing.assert_array_equal(vertical, np.clip(3 * lrf - 1, -LIMIT, LIMIT))
    assert program.uses_lrf


def test_broadcasting_to_the_common_shape() -> None:
    grid = evaluate_tree(tree('(+ time segment_id)'), time_s=np.arange(5.0).reshape(5, 1),
                         segment_id=SEGMENTS.reshape(1, 14), lrf=0.0)
    assert grid.shape == (5, 14) and grid.dtype == np.float64
    np.testing.assert_array_equal(grid, np.arange(5.0)[:, None] + SEGMENTS[None, :])
    constant = evaluate_tree(tree('0.5'), time_s=0.0, segment_id=SEGMENTS, lrf=np.zeros(14))
    np.testing.assert_array_equal(constant, np.full(14, 0.5))
    scalar = evaluate_tree(tree('(* 2 time)'), time_s=1.5, segment_id=3, lrf=None)
    assert scalar.shape == () and float(scalar) == 3.0


def test_missing_inputs_are_reported() -> None:
    with pytest.raises(ValueError, match='lrf'):
        evaluate_tree(tree('(+ lrf 1)'), time_s=0.0, segment_id=1.0, lrf=None)
    with pytest.raises(ValueError, match='adf'):
        evaluate_tree(tree('(+ adf 1)'), time_s=0.0, segment_id=1.0, lrf=0.0)


@pytest.mark.parametrize('raw, expected', [
    (float('nan'), 0.0),
    (float('inf'), 0.0),
    (float('-inf'), 0.0),
    (10.0, LIMIT),
    (-10.0, -LIMIT),
    (LIMIT, LIMIT),
    (0.3, 0.3),
    (-0.3, -0.3),
])
def test_clip_command(raw: float, expected: float) -> None:
    assert float(clip_command(raw, LIMIT)) == expected
    assert clip_command(np.array([raw, 0.1]), LIMIT).tolist() == [expected, 0.1]


HOSTILE = [
    '(* 1e300 1e300)',
    '(sin (* 1e300 1e300))',
    '(- (* 1e300 1e300) (* 1e300 1e300))',
    '(/ (* 1e300 1e300) (* 1e300 1e300))',
    '(/ 1 (* 1e-300 1e-300))',
    '(cos (/ (* 1e300 lrf) (- lrf lrf)))',
    '(* (* 1e300 (+ lrf 1e300)) (- (* 1e300 1e300) lrf))',
    '(/ (- (* 1e300 1e300) (* 1e300 1e300)) lrf)',
]


@pytest.mark.parametrize('text', HOSTILE)
def test_evaluation_never_warns_and_non_finite_commands_are_zero(text: str) -> None:
    program = GaitProgram(tree(text), tree(f'(+ adf {text})'))
    lrf = np.linspace(0.0, 1.0, 14)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        evaluate_tree(tree(text), time_s=0.0, segment_id=SEGMENTS, lrf=lrf)
        fast = program.commands(3, lrf)
        slow = program.commands_at(0.12, lrf)
    for commands in (*fast, *slow):
        assert np.all(np.isfinite(commands))
        assert np.all(np.abs(commands) <= LIMIT)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
    if text.startswith('(- (* 1e300'):
        np.testing.assert_array_equal(fast[0], np.zeros(14))


def _agree(program: GaitProgram, rng: np.random.Generator, steps: range) -> None:
    for k in steps:
        lrf = rng.uniform(0.0, 1.0, 14)
        lrf[rng.random(14) < 0.3] = 0.0  # nothing seen: a common and protected case
        fast = program.commands(k, lrf)
        slow = program.commands_at(k * program.period_ns / 1e9, lrf)
        np.testing.assert_allclose(fast[0], slow[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast[1], slow[1], rtol=0, atol=1e-12)


BASE = ('time', 'segment_id', 'pi')


@pytest.mark.parametrize('seed', range(12))
@pytest.mark.parametrize('h_terminals, v_terminals', [
    (BASE, BASE),
    (BASE, (*BASE, 'adf')),
    (BASE, (*BASE, 'lrf', 'adf')),
    ((*BASE, 'lrf'), BASE),
    ((*BASE, 'lrf'), (*BASE, 'adf')),
    ((*BASE, 'lrf'), (*BASE, 'lrf', 'adf')),
], ids=['free', 'free-adf', 'v-lrf-adf', 'h-lrf', 'h-lrf-adf', 'both-lrf-adf'])
def test_compiled_program_agrees_with_the_interpreter(
        seed: int, h_terminals: tuple[str, ...], v_terminals: tuple[str, ...]) -> None:
    rng = np.random.default_rng(seed)
    horizontal = random_tree(rng, 7, h_terminals)
    vertical = random_tree(rng, 7, v_terminals)
    program = GaitProgram(horizontal, vertical, periods=60)
    _agree(program, rng, range(0, 60))
    _agree(program, rng, range(60, 64))  # outside the grid: the generic path at k * 40 ms


def test_compiled_program_agrees_on_a_large_sensor_driven_tree() -> None:
    rng = np.random.default_rng(2024)
    horizontal: Tree = ()
    vertical: Tree = ()
    while not 150 <= len(horizontal) <= 400:
        horizontal = random_tree(rng, 12, (*BASE, 'lrf'))
    while not 150 <= len(vertical) <= 400:
        vertical = random_tree(rng, 12, (*BASE, 'lrf', 'adf'))
    _agree(GaitProgram(horizontal, vertical), rng, range(0, 500, 3))


def test_repeated_subtrees_and_other_grid_sizes() -> None:
    # Shared subexpressions (within and across the trees) are compiled once; values unchanged.
    shared = '(sin (+ (* lrf segment_id) time))'
    horizontal = tree(f'(+ {shared} (/ {shared} (- lrf 0.5)))')
    vertical = tree(f'(* {shared} (- adf {shared}))')
    program = GaitProgram(horizontal, vertical, n_joints=5, period_ns=10_000_000, periods=7)
    rng = np.random.default_rng(7)
    for k in range(9):
        lrf = rng.uniform(0.0, 1.0, 5)
        lrf[k % 5] = 0.5
        fast = program.commands(k, lrf)
        slow = program.commands_at(k * 0.01, lrf)
        np.testing.assert_array_equal(fast[0], slow[0])
        np.testing.assert_array_equal(fast[1], slow[1])


@pytest.mark.parametrize('horizontal, vertical, expected', [
    ('(sin time)', '(cos segment_id)', False),
    ('(sin time)', '(* adf 2)', False),
    ('(sin lrf)', '(cos segment_id)', True),
    ('(sin lrf)', '(* adf 2)', True),
    ('(sin time)', '(* lrf 2)', True),
])
def test_uses_lrf(horizontal: str, vertical: str, expected: bool) -> None:
    assert GaitProgram(tree(horizontal), tree(vertical)).uses_lrf is expected


def test_commands_of_one_period_are_not_overwritten_by_the_next() -> None:
    program = GaitProgram(tree('(* lrf time)'), tree('(sin time)'))
    first = program.commands(10, np.full(14, 0.5))
    kept = [first[0].copy(), first[1].copy()]
    program.commands(11, np.full(14, 0.9))
    np.testing.assert_array_equal(first[0], kept[0])
    np.testing.assert_array_equal(first[1], kept[1])


def test_precomputed_rows_are_read_only() -> None:
    program = GaitProgram(tree('(sin time)'), tree('(cos time)'))
    horizontal, _ = program.commands(3, np.zeros(14))
    with pytest.raises(ValueError):
        horizontal[0] = 1.0
    assert program.commands(3, np.zeros(14))[0][0] == pytest.approx(math.sin(0.12))


def test_lrf_of_the_wrong_shape_is_refused() -> None:
    program = GaitProgram(tree('lrf'), tree('time'))
    with pytest.raises(ValueError, match='14 proximities'):
        program.commands(0, np.zeros(15))
    with pytest.raises(ValueError, match='14 proximities'):
        program.commands_at(0.0, np.zeros((2, 14)))
    assert program.commands(0, [0.5] * 14)[0].tolist() == [0.5] * 14


def test_time_is_the_integer_clock_divided_once() -> None:
    program = GaitProgram(tree('time'), tree('(* 1e3 time)'), periods=500)
    for k in (0, 1, 3, 7, 123, 499):
        horizontal, _ = program.commands(k, np.zeros(14))
        assert horizontal[0] == min(k * 40_000_000 / 1e9, LIMIT)


def test_a_program_refuses_adf_in_the_horizontal_tree() -> None:
    with pytest.raises(ValueError, match='adf'):
        GaitProgram(('+', 'adf', 1.0), ('time',))


def test_lrf_of_the_wrong_shape_is_refused_even_by_precomputed_tables() -> None:
    program = GaitProgram(tree('(sin time)'), tree('(cos time)'))
    with pytest.raises(ValueError, match='14 proximities'):
        program.commands(0, np.zeros(13))
