"""Evaluation of controller expressions: a numpy stack interpreter and a compiled gait program.

Semantics (SPEC section 3): ``+ - * sin cos`` as usual; ``/`` is protected, a denominator whose
magnitude is below ``PROTECTED_BELOW`` gives 1.0; ``pi`` is math.pi, ``time`` is seconds since
the trial start, ``segment_id`` is the joint index i (1...14) as a float, ``lrf`` the proximity of
joint i's held reading, and ``adf`` the raw, unclipped value of the horizontal tree for the same
joint and period; ``wall_offset`` and ``wall_heading`` (a genome's wall terminals option,
``gp.tree.WALL_TERMINALS``) the wall estimator's offset and heading of the period, the same for
every joint. Overflow and NaN never raise or warn; ``clip_command`` turns a non-finite
command into 0 and limits the rest to the actuator stops.

``GaitProgram`` is what a trial calls once per control period. Everything that does not depend
on the sensor is evaluated once over the whole (period, joint) grid when the program is built, so
a period only interprets the few nodes on the paths from ``lrf`` and wall-terminal leaves (what
the period's state gives) to the root, with
preallocated buffers. ``commands_at`` is the plain interpreter on the same trees and gives the
same values (the tests hold the two paths together).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from snakebot_ros.gp.tree import FUNCTIONS, WALL_TERMINALS, Tree, uses, validate

FloatArray = NDArray[np.float64]

PROTECTED_BELOW = 1e-9
"""A ``/`` whose denominator has a smaller magnitude than this gives 1.0."""
DEFAULT_LIMIT_RAD = math.radians(55.0)
"""Actuator stop: commands are clipped to plus or minus this. Radians."""

_BINARY: dict[str, Any] = {'+': np.add, '-': np.subtract, '*': np.multiply}
_UNARY: dict[str, Any] = {'sin': np.sin, 'cos': np.cos}


def _apply(name: str, arguments: list[Any]) -> Any:
    """One function of the grammar on numpy values; the single definition both paths share."""
    if name == '/':
        numerator, denominator = arguments
        return np.where(np.abs(denominator) < PROTECTED_BELOW, 1.0,
                        np.divide(numerator, denominator))
    if name in _UNARY:
        return _UNARY[name](arguments[0])
    return _BINARY[name](arguments[0], arguments[1])


def _interpret(tree: Tree, leaves: Mapping[str, Any]) -> Any:
    """Value of a well-formed tree given the value of each terminal it uses, by explicit stack.

    Walking the prefix sequence backwards leaves a function's arguments on top of the stack,
    first argument topmost, when the function itself is reached. Call under
    ``np.errstate(all='ignore')``.
    """
    stack: list[Any] = []
    for node in reversed(tree):
        if isinstance(node, str):
            count = FUNCTIONS.get(node, 0)
            if count:
                arguments = stack[:-count - 1:-1]
                del stack[-count:]
                stack.append(_apply(node, arguments))
            else:
                stack.append(leaves[node])
        else:
            stack.append(float(node))
    return stack[0]


def evaluate_tree(tree: Tree, *, time_s: ArrayLike, segment_id: ArrayLike,
                  lrf: ArrayLike | None, adf: ArrayLike | None = None,
                  walls: tuple[float, float] | None = None) -> FloatArray:
    """Raw (unclipped) value of a tree, broadcast over its inputs, as a new float64 array.
    The inputs may be scalars or arrays of any mutually broadcastable shapes; the result has
    their common shape, including the shape of an input the tree does not use. ``walls`` is the
    (``wall_offset``, ``wall_heading``) pair. ``lrf``, ``adf`` and ``walls`` may be None when
    the tree does not use them (otherwise a ``ValueError``). Overflow,
    division by zero and NaN propagate as values, never as warnings.
    """
    inputs: dict[str, Any] = {
        'time': np.asarray(time_s, dtype=np.float64),
        'segment_id': np.asarray(segment_id, dtype=np.float64),
    }
    for name, value in (('lrf', lrf), ('adf', adf)):
        if value is not None:
            inputs[name] = np.asarray(value, dtype=np.float64)
        elif uses(tree, name):
            raise ValueError(f'the tree uses {name!r} but no {name} value was given')
    for name, value in zip(WALL_TERMINALS, walls if walls is not None else (None, None),
                           strict=True):
        if value is not None:
            inputs[name] = np.asarray(value, dtype=np.float64)
        elif uses(tree, name):
            raise ValueError(f'the tree uses {name!r} but no walls value was given')
    shape = np.broadcast_shapes(*(value.shape for value in inputs.values()))
    with np.errstate(all='ignore'):
        value = _interpret(tree, {**inputs, 'pi': math.pi})
    return np.array(np.broadcast_to(value, shape), dtype=np.float64)


def clip_command(values: ArrayLike, limit_rad: float = DEFAULT_LIMIT_RAD) -> FloatArray:
    """Actuator command from a raw value: NaN and plus or minus infinity become 0, the rest is
    clipped to [-limit_rad, limit_rad]; a new float64 array."""
    finite = np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0, posinf=0.0,
                           neginf=0.0)
    return np.clip(finite, -limit_rad, limit_rad)


# A compiled per-period step: a numpy function and its positional arguments, outputs included,
# all fixed arrays, so that a period is a flat loop of calls with no lookups and no allocation.
_Step = tuple[Callable[..., Any], tuple[Any, ...]]
# An operand of a per-period node: a fixed array, or the index of a row of the period's block.
_Operand = FloatArray | int


@dataclass(frozen=True)
class _Static:
    """A subtree value known for the whole grid: a float, or an array broadcastable to it."""

    value: Any


@dataclass(frozen=True)
class _Dynamic:
    """A subtree value recomputed each period into the fixed array ``out``."""

    out: FloatArray


class _Compiler:
    """Splits trees into grid tables and the per-period residual that depends on ``lrf`` and
    the wall terminals (the period's state).

    Equal subtrees (in either tree) are compiled once: GP trees repeat themselves, and a repeat
    costs nothing when its value is shared. A static operand of a per-period node is either a
    fixed array (it does not change with time) or a row of the period block, which holds every
    time-dependent operand and is refreshed by one copy per period.
    """

    def __init__(self, n_joints: int, periods: int) -> None:
        self.n_joints = n_joints
        self.periods = periods
        self.lrf = np.zeros(n_joints)
        self.walls = {name: np.zeros(n_joints) for name in WALL_TERMINALS}
        self.tables: list[FloatArray] = []
        self.specs: list[tuple[str, list[_Operand], FloatArray]] = []
        self.operands: dict[int, _Operand] = {}
        self.fixed: set[int] = set()
        self.keys: dict[tuple[object, ...], int] = {}
        self.values: dict[int, _Static | _Dynamic] = {}
        # Full (period, joint) tables are not kept for reuse: 2000 of them would be 100 MB.
        self.full_size = periods * n_joints

    def compile(self, tree: Tree, static: Mapping[str, Any],
                dynamic: Mapping[str, FloatArray]) -> _Static | _Dynamic:
        """Evaluate the static parts of a tree over the grid and emit specs for the rest."""
        stack: list[tuple[int, _Static | _Dynamic]] = []
        for node in reversed(tree):
            if isinstance(node, str) and node in FUNCTIONS:
                count = FUNCTIONS[node]
                arguments = stack[:-count - 1:-1]
                del stack[-count:]
                key = self._key((node, *(child for child, _ in arguments)))
                known = self.values.get(key)
                value = known if known is not None else self._function(node, arguments)
            elif isinstance(node, str):
                key = self._key(('terminal', node))
                value = _Dynamic(dynamic[node]) if node in dynamic else _Static(static[node])
            else:
                # Keyed by hex text: as dict keys -0.0 and 0.0 are equal and would merge.
                key = self._key(('constant', float(node).hex()))
                value = _Static(float(node))
            if isinstance(value, _Dynamic) or np.size(value.value) < self.full_size:
                self.values[key] = value
            stack.append((key, value))
        return stack[0][1]

    def _key(self, parts: tuple[object, ...]) -> int:
        # Interned to small ints so that a key never nests and hashing stays O(1) per node.
        return self.keys.setdefault(parts, len(self.keys))

    def _function(self, name: str,
                  arguments: list[tuple[int, _Static | _Dynamic]]) -> _Static | _Dynamic:
        statics = [value for _, value in arguments if isinstance(value, _Static)]
        if len(statics) == len(arguments):
            return _Static(_apply(name, [value.value for value in statics]))
        operands = [value.out if isinstance(value, _Dynamic) else self._operand(key, value.value)
                    for key, value in arguments]
        out = np.empty(self.n_joints)
        self.specs.append((name, operands, out))
        return _Dynamic(out)

    def _operand(self, key: int, value: Any) -> _Operand:
        known = self.operands.get(key)
        if known is not None:
            return known
        array = np.asarray(value, dtype=np.float64)
        operand: _Operand
        if array.ndim == 2 and array.shape[0] == self.periods > 1:
            self.tables.append(np.broadcast_to(array, (self.periods, self.n_joints)))
            operand = len(self.tables) - 1
        else:
            row = array[0] if array.ndim == 2 else array
            operand = np.array(np.broadcast_to(row, (self.n_joints,)), dtype=np.float64)
            self.fixed.add(id(operand))
        self.operands[key] = operand
        return operand

    def block(self) -> tuple[FloatArray, FloatArray]:
        """The (periods, rows, joints) table of time-dependent operands and the period block."""
        table = np.empty((self.periods, len(self.tables), self.n_joints))
        for index, rows in enumerate(self.tables):
            table[:, index, :] = rows
        return table, np.empty((len(self.tables), self.n_joints))

    def steps(self, block: FloatArray) -> list[_Step]:
        """The residual as a flat list of numpy calls, in evaluation order."""
        steps: list[_Step] = []
        ones = np.ones(self.n_joints)
        threshold = np.full(self.n_joints, PROTECTED_BELOW)
        for name, operands, out in self.specs:
            arrays = [block[operand] if isinstance(operand, int) else operand
                      for operand in operands]
            if name in _UNARY:
                steps.append((_UNARY[name], (arrays[0], out)))
            elif name != '/':
                steps.append((_BINARY[name], (arrays[0], arrays[1], out)))
            else:
                # The values of _apply('/'), written in place: divide, then protect.
                numerator, denominator = arrays
                steps.append((np.divide, (numerator, denominator, out)))
                if id(denominator) in self.fixed:
                    protected = np.abs(denominator) < PROTECTED_BELOW
                    if protected.any():
                        steps.append((np.copyto, (out, ones, 'same_kind', protected)))
                    continue
                magnitude = np.empty(self.n_joints)
                protected = np.empty(self.n_joints, dtype=bool)
                steps.append((np.absolute, (denominator, magnitude)))
                steps.append((np.less, (magnitude, threshold, protected)))
                steps.append((np.copyto, (out, ones, 'same_kind', protected)))
        return steps

    def clip_steps(self, raw: FloatArray, limit_rad: float) -> tuple[list[_Step], FloatArray]:
        """Steps writing clip_command(raw) into a fixed array, and that array."""
        out = np.empty(self.n_joints)
        bad = np.empty(self.n_joints, dtype=bool)
        # fmax and fmin differ from maximum and minimum only on NaN, which the mask zeroes
        # anyway, and they are several times faster on short arrays.
        steps: list[_Step] = [
            (np.fmax, (raw, np.full(self.n_joints, -limit_rad), out)),
            (np.fmin, (out, np.full(self.n_joints, limit_rad), out)),
            (np.isfinite, (raw, bad)),
            (np.logical_not, (bad, bad)),
            (np.copyto, (out, np.zeros(self.n_joints), 'same_kind', bad)),
        ]
        return steps, out


class GaitProgram:
    """The two evolved expressions of a genome, compiled for a trial of ``periods`` periods.
    ``commands(k, lrf, walls)`` gives the clipped horizontal and vertical commands (radians, one
    per joint) of control period ``k``, at ``time_s = k * period_ns / 1e9``; ``commands_at``
    gives them at any time with the plain interpreter, and the two agree. ``walls`` is the
    period's (``wall_offset``, ``wall_heading``), needed only by trees that hold them. Commands
    of an expression that depends on neither ``lrf`` nor the wall terminals are precomputed
    tables, returned as read-only rows; the
    others are new arrays. A program holds buffers, so one program serves one trial at a time.
    """

    def __init__(self, horizontal: Tree, vertical: Tree, *, n_joints: int = 14,
                 period_ns: int = 40_000_000, periods: int = 500,
                 limit_rad: float = DEFAULT_LIMIT_RAD, time_unit: str = 'second') -> None:
        validate(horizontal, field='horizontal', allow_adf=False, allow_walls=True)
        validate(vertical, field='vertical', allow_adf=True, allow_walls=True)
        if time_unit not in ('second', 'step'):
            raise ValueError(f"time_unit: expected 'second' or 'step', got {time_unit!r}")
        self.horizontal = horizontal
        self.vertical = vertical
        self.n_joints = n_joints
        self.period_ns = period_ns
        self.periods = periods
        self.limit_rad = limit_rad
        self.time_unit = time_unit
        self._segments = np.arange(1, n_joints + 1, dtype=np.float64)
        # Python's int product then true division, exactly what commands_at receives.
        times = np.array([self._time_value(k * period_ns / 1e9) for k in range(periods)],
                         dtype=np.float64)
        grid = {'time': times.reshape(periods, 1),
                'segment_id': self._segments.reshape(1, n_joints), 'pi': math.pi}
        compiler = _Compiler(n_joints, periods)
        state = {'lrf': compiler.lrf, **compiler.walls}
        with np.errstate(all='ignore'):
            h_root = compiler.compile(horizontal, grid, state)
            if isinstance(h_root, _Dynamic):
                v_root = compiler.compile(vertical, grid, {**state, 'adf': h_root.out})
            else:
                static_v = {**grid, 'adf': self._table(h_root.value)}
                v_root = compiler.compile(vertical, static_v, state)
            self._h_table = self._command_table(h_root)
            self._v_table = self._command_table(v_root)
        self._lrf_in = compiler.lrf
        self._walls_in = tuple(compiler.walls[name] for name in WALL_TERMINALS)
        self.uses_walls = any(uses(tree, name) for tree in (horizontal, vertical)
                              for name in WALL_TERMINALS)
        """Whether either expression holds a wall terminal (then :meth:`commands` needs
        ``walls``)."""
        self._uses_lrf = uses(horizontal, 'lrf') or uses(vertical, 'lrf')
        self._table_rows, self._block = compiler.block()
        self._steps = compiler.steps(self._block)
        self._h_out = self._v_out = compiler.lrf
        if isinstance(h_root, _Dynamic):
            steps, self._h_out = compiler.clip_steps(h_root.out, limit_rad)
            self._steps += steps
        if isinstance(v_root, _Dynamic):
            steps, self._v_out = compiler.clip_steps(v_root.out, limit_rad)
            self._steps += steps

    @property
    def uses_lrf(self) -> bool:
        """Whether either command depends on the ``lrf`` terminal (directly, or through
        ``adf``)."""
        return self._uses_lrf

    def command_tables(self) -> tuple[FloatArray, FloatArray] | None:
        """The clipped (horizontal, vertical) commands of every period, (periods, joints) each
        and read-only, exactly as :meth:`commands` returns them row by row; None for a program
        that depends on ``lrf`` or the wall terminals, whose commands are not known before the
        trial."""
        if self._h_table is None or self._v_table is None:
            return None
        return self._h_table, self._v_table

    def _table(self, value: Any) -> FloatArray:
        return np.array(np.broadcast_to(value, (self.periods, self.n_joints)), dtype=np.float64)

    def _command_table(self, root: _Static | _Dynamic) -> FloatArray | None:
        if isinstance(root, _Dynamic):
            return None
        table = clip_command(self._table(root.value), self.limit_rad)
        table.flags.writeable = False
        return table

    def commands(self, k: int, lrf: ArrayLike,
                 walls: tuple[float, float] | None = None) -> tuple[FloatArray, FloatArray]:
        """Clipped (horizontal, vertical) commands of period ``k`` given the sensor proximities.
        ``lrf`` holds one proximity in [0, 1] per joint; ``walls`` the period's wall terminals
        (``wall_offset``, ``wall_heading``), required when a tree holds one. A ``k`` outside
        0...periods-1 falls back to ``commands_at(k * period_ns / 1e9, lrf, walls)``.
        """
        if not 0 <= k < self.periods:
            return self.commands_at(k * self.period_ns / 1e9, lrf, walls)
        # A wrong reading is refused even when the tables make it irrelevant, so that an
        # interface bug shows with every genome, not only with sensing ones.
        if getattr(lrf, 'shape', None) != self._lrf_in.shape:
            lrf = self._lrf(lrf)
        h_table, v_table = self._h_table, self._v_table
        if h_table is not None and v_table is not None:
            return h_table[k], v_table[k]
        np.copyto(self._lrf_in, lrf)
        if self.uses_walls:
            if walls is None:
                raise ValueError('the trees use the wall terminals but no walls value was given')
            for buffer, value in zip(self._walls_in, walls, strict=True):
                buffer.fill(value)
        if self._block.size:
            self._block[...] = self._table_rows[k]
        with np.errstate(all='ignore'):
            for function, arguments in self._steps:
                function(*arguments)
        horizontal = self._h_out.copy() if h_table is None else h_table[k]
        vertical = self._v_out.copy() if v_table is None else v_table[k]
        return horizontal, vertical

    def _time_value(self, time_s: float) -> float:
        """What the ``time`` terminal reads at ``time_s``: the seconds themselves, or with
        ``time_unit='step'`` the number of the control period they fall in."""
        if self.time_unit == 'step':
            return float(round(time_s * 1e9 / self.period_ns))
        return time_s

    def commands_at(self, time_s: float, lrf: ArrayLike,
                    walls: tuple[float, float] | None = None) -> tuple[FloatArray, FloatArray]:
        """Clipped (horizontal, vertical) commands at any time, by the plain interpreter."""
        proximity = self._lrf(lrf)
        time = self._time_value(time_s)
        raw_h = evaluate_tree(self.horizontal, time_s=time, segment_id=self._segments,
                              lrf=proximity, walls=walls)
        raw_v = evaluate_tree(self.vertical, time_s=time, segment_id=self._segments,
                              lrf=proximity, adf=raw_h, walls=walls)
        return clip_command(raw_h, self.limit_rad), clip_command(raw_v, self.limit_rad)

    def _lrf(self, lrf: ArrayLike) -> FloatArray:
        proximity = np.asarray(lrf, dtype=np.float64)
        if proximity.shape != (self.n_joints,):
            raise ValueError(
                f'lrf must hold {self.n_joints} proximities, got shape {proximity.shape}')
        return proximity
