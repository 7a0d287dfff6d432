"""Grammar and representation of the evolved controller expressions (SPEC section 3).

A tree is an immutable flat prefix sequence of nodes, ``Tree = tuple[Node, ...]``: a ``str`` node
is a function or a named terminal, a ``float`` node is a numeric constant. The flat form is what
crossover and mutation cut and splice: the subtree rooted at index ``i`` is the slice
``tree[i:subtree_end(tree, i)]``. Text is a prefix S-expression such as ``(* 0.5 (sin time))``;
it is tokenised and parsed against the grammar below, never executed. Every walk here is
iterative, so neither a deep tree nor a hostile text can exhaust the Python stack.

Depth counts nodes on the longest root-to-leaf path: a single leaf has depth 1, ``(sin time)``
has depth 2.

The wall terminals (:data:`WALL_TERMINALS`) are a recorded option of a genome (its
``controller.walls``, :mod:`snakebot_ros.genome`): a tree may hold them only when the caller
allows them (``allow_walls``), and without the option they are refused by name.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass

Node = str | float
Tree = tuple[Node, ...]

FUNCTIONS: dict[str, int] = {'+': 2, '-': 2, '*': 2, '/': 2, 'sin': 1, 'cos': 1}
"""Function names and their arities."""
TERMINALS: tuple[str, ...] = ('time', 'segment_id', 'lrf', 'pi', 'adf')
"""Named terminals; ``adf`` is allowed only in the vertical tree."""
WALL_TERMINALS: tuple[str, ...] = ('wall_offset', 'wall_heading')
"""Terminals of a genome with the wall terminals option: the wall estimator's lateral offset
of the centre of mass from the corridor's centre line, in units of 10 cm, and its heading
relative to the corridor, in units of 0.3 rad (the same for every joint of a period)."""
MAX_NODES = 2000
"""Largest accepted tree, in nodes."""
MAX_DEPTH = 64
"""Deepest accepted tree, in nodes on the longest root-to-leaf path (a leaf alone is 1)."""

_TERMINAL_SET = frozenset(TERMINALS)
_WALL_SET = frozenset(WALL_TERMINALS)
_KNOWN_NAMES = ' '.join([*FUNCTIONS, *TERMINALS])
# Only ASCII digits: str.isdigit and \d would let other scripts' digits through to float().
_NUMBER = re.compile(r'-?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?')
_IDENTIFIER = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
_NUMBERISH = re.compile(r'[-+]?[0-9.]')
_TOKEN = re.compile(r'[()]|[^\s()]+')
_NON_FINITE = frozenset({'nan', 'inf', 'infinity'})


class GenomeError(ValueError):
    """A genome, or a part of one, that does not follow the grammar or the parameter ranges.
    ``field`` names where the problem is (``horizontal``, ``lrf.range_cm``, or a file path),
    ``message`` what it is, and ``source``, when known, the file or object it came from.
    """

    def __init__(self, field: str, message: str, source: str | None = None) -> None:
        # All three go to args so that the error survives pickling across worker processes.
        super().__init__(field, message, source)
        self.field = field
        self.message = message
        self.source = source

    def __str__(self) -> str:
        text = f'{self.field}: {self.message}'
        return text if self.source is None else f'{self.source}: {text}'


@dataclass
class _Call:
    """A call being parsed: its function, arity, arguments seen so far and opening token."""

    name: str
    arity: int
    opened_at: int
    seen: int = 0


def _show(token: str) -> str:
    """Quote a token for a message, shortened so that a hostile input cannot flood the log."""
    return repr(token if len(token) <= 40 else token[:37] + '...')


def _tokens(text: str) -> Iterator[tuple[int, str]]:
    """Yield (1-based index, token) lazily, so that the parser can stop at the first error."""
    for index, match in enumerate(_TOKEN.finditer(text), start=1):
        yield index, match.group()


def _walls_refused(name: str, where: str, field: str) -> GenomeError:
    return GenomeError(field, f'{name!r} at {where} needs the wall terminals option '
                       '(controller.walls)')


def _leaf(token: str, index: int, *, field: str, allow_adf: bool, allow_walls: bool) -> Node:
    """Turn an atom outside a function position into a terminal or a constant, or refuse it."""
    if token in _WALL_SET:
        if not allow_walls:
            raise _walls_refused(token, f'token {index}', field)
        return token
    if token in _TERMINAL_SET:
        if token == 'adf' and not allow_adf:
            raise GenomeError(
                field, f"'adf' at token {index} is not allowed here: only the vertical tree may "
                'use the value of the horizontal tree')
        return token
    if token in FUNCTIONS:
        raise GenomeError(
            field, f'function {token!r} at token {index} must be called as ({token} ...) with '
            f'{_arguments(FUNCTIONS[token])}')
    if _NUMBER.fullmatch(token):
        value = float(token)
        if not math.isfinite(value):
            raise GenomeError(field, f'number {_show(token)} at token {index} is out of range')
        return value
    raise _bad_atom(token, index, field=field)


def _bad_atom(token: str, index: int, *, field: str) -> GenomeError:
    """Explain why an atom is neither a known name nor a decimal number."""
    if token.lower().lstrip('+-') in _NON_FINITE:
        return GenomeError(
            field, f'{_show(token)} at token {index} is not allowed: constants must be finite '
            'decimal numbers')
    if _IDENTIFIER.fullmatch(token):
        return GenomeError(
            field, f'unknown name {_show(token)} at token {index}; known names: {_KNOWN_NAMES}')
    if _NUMBERISH.match(token):
        return GenomeError(
            field, f'malformed number {_show(token)} at token {index}: write decimal numbers '
            'like 2, -1.5 or 3e-2')
    return GenomeError(
        field, f'unexpected token {_show(token)} at token {index}: an expression holds only '
        'names, decimal numbers, parentheses and whitespace')


def _arguments(count: int) -> str:
    return '1 argument' if count == 1 else f'{count} arguments'


def parse(text: str, *, field: str, allow_adf: bool, allow_walls: bool = False) -> Tree:
    """Parse a prefix S-expression into a tree, refusing anything outside the grammar.
    The whole text is one expression: a bare terminal or number (``time``, ``-1.5``) or a call
    ``(f a ...)`` with exactly the function's arity of arguments. A leading minus directly on
    digits makes a number literal; a lone ``-`` is subtraction. Parentheses around a terminal
    alone, unknown names, wrong arities, unbalanced parentheses, trailing tokens, ``adf`` when
    ``allow_adf`` is false, a wall terminal when ``allow_walls`` is false, and trees over
    ``MAX_NODES`` nodes or ``MAX_DEPTH`` deep raise a
    ``GenomeError`` whose field is ``field`` and whose message says where and what went wrong.
    The parser is iterative and stops at the first error, so hostile input costs little.
    """
    if not isinstance(text, str):
        raise GenomeError(field, f'expected a string, got {type(text).__name__}')
    nodes: list[Node] = []
    open_calls: list[_Call] = []
    pending_open: int | None = None
    done_at: int | None = None

    def start_argument(index: int) -> None:
        if done_at is not None:
            raise GenomeError(
                field, f'unexpected token at token {index}: the expression already ended at '
                f'token {done_at}')
        if open_calls and open_calls[-1].seen == open_calls[-1].arity:
            call = open_calls[-1]
            raise GenomeError(
                field, f'too many arguments for {call.name!r} at token {index}: it takes '
                f'{_arguments(call.arity)}')

    def finish_argument(index: int) -> int | None:
        if not open_calls:
            return index
        open_calls[-1].seen += 1
        return None

    for index, token in _tokens(text):
        if pending_open is not None:
            if token == '(' or token == ')':
                what = 'empty parentheses' if token == ')' else 'nested parentheses'
                raise GenomeError(
                    field, f"{what} at token {index}: '(' must be followed by a function name")
            if token in FUNCTIONS:
                # A call at this nesting level has children one level deeper.
                if len(open_calls) + 2 > MAX_DEPTH:
                    raise GenomeError(
                        field, f'deeper than {MAX_DEPTH} levels at token {index}')
                open_calls.append(_Call(token, FUNCTIONS[token], pending_open))
                nodes.append(token)
                pending_open = None
            elif token in _TERMINAL_SET or token in _WALL_SET or _NUMBER.fullmatch(token):
                raise GenomeError(
                    field, f'{_show(token)} in parentheses at token {index}: a terminal or '
                    f'number stands alone, write {token} instead of ({token})')
            else:
                raise _bad_atom(token, index, field=field)
        elif token == '(':
            start_argument(index)
            pending_open = index
        elif token == ')':
            if not open_calls:
                raise GenomeError(field, f"unbalanced ')' at token {index}")
            call = open_calls.pop()
            if call.seen != call.arity:
                raise GenomeError(
                    field, f'too few arguments for {call.name!r} at token {index}: it takes '
                    f'{_arguments(call.arity)}, got {call.seen}')
            done_at = finish_argument(index)
        else:
            start_argument(index)
            if len(open_calls) + 1 > MAX_DEPTH:
                raise GenomeError(field, f'deeper than {MAX_DEPTH} levels at token {index}')
            nodes.append(_leaf(token, index, field=field, allow_adf=allow_adf,
                               allow_walls=allow_walls))
            done_at = finish_argument(index)
        if len(nodes) > MAX_NODES:
            raise GenomeError(field, f'more than {MAX_NODES} nodes')
    if pending_open is not None:
        raise GenomeError(field, f"unbalanced '(' at token {pending_open}: the text ends there")
    if open_calls:
        unclosed = open_calls[-1].opened_at
        raise GenomeError(
            field, f"unbalanced parentheses: {len(open_calls)} '(' not closed, the innermost "
            f'at token {unclosed}')
    if not nodes:
        raise GenomeError(field, 'empty expression')
    return tuple(nodes)


def arity(node: Node) -> int:
    """Number of children of a node: the function's arity, or 0 for a terminal or constant."""
    return FUNCTIONS.get(node, 0) if isinstance(node, str) else 0


def subtree_end(tree: Tree, start: int) -> int:
    """Exclusive end index of the subtree rooted at ``start``: it is ``tree[start:end]``.
    Raises ``IndexError`` if ``start`` is out of range or the tree is truncated.
    """
    if not 0 <= start < len(tree):
        raise IndexError(f'node index {start} out of range for a tree of {len(tree)} nodes')
    needed = 1
    index = start
    while needed:
        if index >= len(tree):
            raise IndexError(f'subtree at {start} runs past the end of the tree')
        needed += arity(tree[index]) - 1
        index += 1
    return index


def depth(tree: Tree) -> int:
    """Depth of a well-formed tree: nodes on its longest root-to-leaf path (a leaf alone is 1)."""
    stack: list[int] = []
    for node in reversed(tree):
        count = arity(node)
        if count:
            children = stack[-count:]
            del stack[-count:]
            stack.append(1 + max(children))
        else:
            stack.append(1)
    if len(stack) != 1:
        raise ValueError('not a well-formed tree')
    return stack[0]


def size(tree: Tree) -> int:
    """Number of nodes of a tree (its length)."""
    return len(tree)


def uses(tree: Tree, name: str) -> bool:
    """Whether the tree contains the named function or terminal."""
    return any(isinstance(node, str) and node == name for node in tree)


def validate(tree: Tree, *, field: str, allow_adf: bool, allow_walls: bool = False) -> None:
    """Check a tree built by code (crossover, mutation) against the rules ``parse`` enforces.
    The tree must be a non-empty tuple of known names and finite float constants, form exactly
    one expression with correct arities, use ``adf`` only when ``allow_adf`` is true and the
    wall terminals only when ``allow_walls`` is true, and stay
    within ``MAX_NODES`` and ``MAX_DEPTH``. Positions in messages are 0-based node indices.
    Raises ``GenomeError`` with ``field`` otherwise.
    """
    if not isinstance(tree, tuple):
        raise GenomeError(field, f'a tree must be a tuple of nodes, got {type(tree).__name__}')
    if not tree:
        raise GenomeError(field, 'empty tree')
    if len(tree) > MAX_NODES:
        raise GenomeError(field, f'{len(tree)} nodes, more than {MAX_NODES}')
    # Children still owed by each open function, innermost last; its length is the nesting.
    owed: list[int] = []
    for index, node in enumerate(tree):
        if not owed and index:
            raise GenomeError(field, f'trailing nodes from index {index}: the tree ended before')
        if isinstance(node, str):
            if node in FUNCTIONS:
                count = FUNCTIONS[node]
            elif node in _TERMINAL_SET:
                if node == 'adf' and not allow_adf:
                    raise GenomeError(
                        field, f"'adf' at index {index} is not allowed here: only the vertical "
                        'tree may use the value of the horizontal tree')
                count = 0
            elif node in _WALL_SET:
                if not allow_walls:
                    raise _walls_refused(node, f'index {index}', field)
                count = 0
            else:
                raise GenomeError(field, f'unknown name {_show(node)} at index {index}')
        elif isinstance(node, float):
            if not math.isfinite(node):
                raise GenomeError(field, f'constant {node!r} at index {index} is not finite')
            count = 0
        else:
            raise GenomeError(
                field, f'node at index {index} is a {type(node).__name__}, expected a name or a '
                'float constant')
        if len(owed) + 1 > MAX_DEPTH:
            raise GenomeError(field, f'deeper than {MAX_DEPTH} levels at index {index}')
        if owed:
            owed[-1] -= 1
        if count:
            owed.append(count)
        while owed and owed[-1] == 0:
            owed.pop()
    if owed:
        raise GenomeError(field, f'incomplete tree: {sum(owed)} argument(s) missing at the end')


def to_sexpr(tree: Tree) -> str:
    """Canonical S-expression text of a well-formed tree; ``parse`` reads it back exactly.
    Terminals are bare, calls are ``(f a b)``, constants are written with ``repr`` of the float
    so that every bit survives the round trip.
    """
    stack: list[str] = []
    for node in reversed(tree):
        count = arity(node)
        if count:
            if len(stack) < count:
                raise ValueError('not a well-formed tree')
            arguments = stack[-count:]
            del stack[-count:]
            stack.append(f'({node} {" ".join(reversed(arguments))})')
        elif isinstance(node, str):
            stack.append(node)
        else:
            # float() first: repr of a numpy float64 would read 'np.float64(...)'.
            stack.append(repr(float(node)))
    if len(stack) != 1:
        raise ValueError('not a well-formed tree')
    return stack[0]
