"""The genome: LRF chromosome plus horizontal and vertical trees, and its JSON file (SPEC 2, 3).

A genome file is data, read against the format ``snakebot-genome/1``:

    {"format": "snakebot-genome/1",
     "lrf": {"orientation_deg": 51.0, "range_cm": 45.0, "threshold_deg": 31.0},
     "horizontal": "(* 0.5 (cos (+ (* 3.5 time) (* 0.5 segment_id))))",
     "vertical": "(* 0.9 (sin (+ (* 3.5 time) (* 0.5 segment_id))))",
     "fitness": 123.4, "provenance": {"run": 3, "generation": 17, "seed": 3}}

``fitness`` and ``provenance`` are optional. So is ``controller``, this package's extension,
which holds what changes what the genome does and so is kept with it:
``{"max_rate_deg_s": 60.0}`` rate-limits the commands the controller sends (``sim.rate_limit``),
and ``{"time_unit": "step"}`` makes the ``time`` terminal count 40 ms control periods instead of
seconds (one of the paper's open readings). ``"fitness_reading": "path"`` says that
``fitness`` (and every reader's score) is the path reading of SPEC 10 instead of the
displacement; written only then, so a displacement-scored genome's file is as it always was.

``controller.walls`` is the wall terminals option (off when absent, the paper's grammar):
the trees may then also hold ``wall_offset``, the lateral offset of the centre of mass to
the left of the corridor's centre line in units of 10 cm, and ``wall_heading``, the direction
of motion relative to the corridor, counterclockwise, in units of 0.3 rad, both the same for
every joint of a period, as the wall estimator (:mod:`snakebot_ros.sensing.walls`) gives them
each control period from what a robot measures: the joint angles, the raw readings of the
genome's own range finders (its ``lrf`` mounting: orientation and range) and the attitude of
one segment's IMU. Its object records the estimator's settings in full::

    "controller": {"walls": {"sampling": "every_period", "imu_segment": 7,
                             "estimator": {"memory_periods": 5, "width_l": 0.9, ...}}}

``sampling`` is how the estimator's rays are read: ``every_period`` (all 15 every period,
the default: the estimator needs raw readings every period to work well) or ``held`` (only
the readings the genome's threshold takes, SPEC 2); the ``lrf`` terminal is held as SPEC 2
says either way. ``imu_segment`` (0-14, default 7) is the segment whose IMU the estimator
reads; ``estimator`` holds :class:`~snakebot_ros.sensing.walls.WallSettings`' fields (each
optional on reading, its default then; all written). With the range finders ablated the
estimator sees no reading, so both terminals are 0 all trial (what it gives without a wall).
Everything else is checked, and a refusal
is a ``GenomeError`` naming the field (``lrf.range_cm``, ``horizontal``, ...) and the source.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from snakebot_ros.config import FITNESS_READINGS, RobotConfig
from snakebot_ros.files import write_text
from snakebot_ros.gp.tree import (WALL_TERMINALS, GenomeError, Tree, parse, to_sexpr, uses,
                                  validate)
from snakebot_ros.sensing.imu import DEFAULT_IMU_SEGMENT
from snakebot_ros.sensing.walls import WallSettings

__all__ = [
    'DEFAULT_MAX_RANGE_CM', 'FORMAT', 'Genome', 'GenomeError', 'LrfGenes', 'genome_from_dict',
    'TIME_UNITS', 'WALL_SAMPLINGS', 'WallTerminals', 'load_genome', 'lrf_bounds',
    'read_json_file', 'save_genome',
]

FORMAT = 'snakebot-genome/1'
"""Value of the ``format`` field this module reads and writes."""
DEFAULT_MAX_RANGE_CM = RobotConfig().length_m * 100.0
"""Tip-to-tip length L of the straight Snakebot of the default :class:`RobotConfig`, the largest
LRF range. Centimetres (69)."""
MIN_RANGE_CM = 5.0
"""Shortest LRF range. Centimetres."""
ORIENTATION_LIMITS_DEG = (-180.0, 180.0)
"""Range of the sensor's angle about the segment axis, from the horizontal joint axis."""
THRESHOLD_LIMITS_DEG = (-55.0, 55.0)
"""Range of the horizontal-actuator angle whose ascending crossing fires a sensor."""

_LRF_FIELDS = ('orientation_deg', 'range_cm', 'threshold_deg')
_REQUIRED = ('format', 'lrf', 'horizontal', 'vertical')
_OPTIONAL = ('fitness', 'provenance', 'controller', 'fitness_reading')
MAX_RATE_LIMITS_DEG_S = (1.0, 1000.0)
"""Inclusive range of a genome's command rate limit. Degrees per second."""
TIME_UNITS = ('second', 'step')
"""What a genome's ``time`` terminal counts: seconds since the trial's start (SPEC 3), or
control periods (40 ms steps)."""
WALL_SAMPLINGS = ('every_period', 'held')
"""How the wall estimator of a genome with the wall terminals reads its rays: all every
period, or only the readings the genome's threshold holds (SPEC 2)."""
# Provenance is free-form but must stay plain JSON; this bounds its nesting (and breaks cycles).
_MAX_PROVENANCE_DEPTH = 32


def lrf_bounds(max_range_cm: float = DEFAULT_MAX_RANGE_CM) -> dict[str, tuple[float, float]]:
    """Inclusive (low, high) range of each LRF allele, keyed by field name, for a body of
    tip-to-tip length ``max_range_cm``; what initialisation and mutation must stay within."""
    return {
        'orientation_deg': ORIENTATION_LIMITS_DEG,
        'range_cm': (MIN_RANGE_CM, max_range_cm),
        'threshold_deg': THRESHOLD_LIMITS_DEG,
    }


@dataclass(frozen=True)
class LrfGenes:
    """The LRF chromosome, shared by all 15 segments (the genome is homogeneous)."""

    orientation_deg: float
    """Sensor direction about the segment's long axis, from the joint's horizontal axis."""
    range_cm: float
    """Farthest distance the sensor sees. Centimetres."""
    threshold_deg: float
    """Horizontal-actuator angle whose ascending crossing samples the reading. Degrees."""

    def to_dict(self) -> dict[str, float]:
        """The chromosome as the JSON object of the genome file."""
        return {name: float(getattr(self, name)) for name in _LRF_FIELDS}


@dataclass(frozen=True)
class WallTerminals:
    """The wall terminals option of a genome (``controller.walls``): how the wall estimator
    that gives ``wall_offset`` and ``wall_heading`` senses, and its settings."""

    sampling: str = 'every_period'
    """How the estimator's rays are read, one of :data:`WALL_SAMPLINGS`."""
    imu_segment: int = DEFAULT_IMU_SEGMENT
    """The segment whose IMU the estimator reads (0 is the head)."""
    estimator: WallSettings = WallSettings()
    """The estimator's settings."""

    def to_dict(self) -> dict[str, Any]:
        """The option as the JSON object of the genome file, every setting written."""
        return {'sampling': self.sampling, 'imu_segment': int(self.imu_segment),
                'estimator': dataclasses.asdict(self.estimator)}


@dataclass(frozen=True)
class Genome:
    """One individual: LRF chromosome, horizontal and vertical trees, and optional metadata.
    ``fitness`` is the score of its last trial when known; ``provenance`` is free-form plain
    JSON (run, generation, seed, ...) kept with the genome and left out of its hash.
    """

    lrf: LrfGenes
    horizontal: Tree
    vertical: Tree
    fitness: float | None = None
    provenance: Mapping[str, Any] | None = field(default=None, hash=False)
    max_rate_deg_s: float | None = None
    """Fastest the controller's commands may move, per actuator: each period's command is
    moved towards the expressions' value by at most this rate times the time since the last
    one (``sim.rate_limit``). None: no limit, the paper's controller. Degrees per second."""
    time_unit: str = 'second'
    """What the ``time`` terminal counts: ``second`` (SPEC 3) or ``step``, control periods
    since the trial's start (one of :data:`TIME_UNITS`)."""
    fitness_reading: str = 'displacement'
    """What ``fitness`` scores, and what a reader scores the genome by unless told otherwise:
    ``displacement`` (SPEC 5) or ``path`` (SPEC 10), one of ``config.FITNESS_READINGS``. A
    scoring choice, not a controller property: it leaves what the genome does unchanged."""
    walls: WallTerminals | None = None
    """The wall terminals option: None (the paper's grammar) or how the estimator behind
    ``wall_offset`` and ``wall_heading`` senses."""

    @property
    def uses_walls(self) -> bool:
        """Whether either tree holds a wall terminal (then the genome reads the IMU too)."""
        return any(uses(tree, name) for tree in (self.horizontal, self.vertical)
                   for name in WALL_TERMINALS)

    @property
    def size(self) -> int:
        """Total number of nodes of both trees."""
        return len(self.horizontal) + len(self.vertical)

    def to_dict(self) -> dict[str, Any]:
        """The genome as the JSON object of the file format, trees as canonical S-expressions."""
        data: dict[str, Any] = {
            'format': FORMAT,
            'lrf': self.lrf.to_dict(),
            'horizontal': to_sexpr(self.horizontal),
            'vertical': to_sexpr(self.vertical),
        }
        if self.fitness is not None:
            data['fitness'] = float(self.fitness)
        if self.fitness_reading != 'displacement':
            data['fitness_reading'] = self.fitness_reading
        if self.provenance is not None:
            data['provenance'] = copy.deepcopy(dict(self.provenance))
        controller: dict[str, Any] = {}
        if self.max_rate_deg_s is not None:
            controller['max_rate_deg_s'] = float(self.max_rate_deg_s)
        if self.time_unit != 'second':
            controller['time_unit'] = self.time_unit
        if self.walls is not None:
            controller['walls'] = self.walls.to_dict()
        if controller:
            data['controller'] = controller
        return data


def _type_name(value: object) -> str:
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return 'a boolean'
    if isinstance(value, str):
        return 'a string'
    if isinstance(value, (list, tuple)):
        return 'an array'
    if isinstance(value, Mapping):
        return 'an object'
    return type(value).__name__


def _number(value: object, name: str, source: str) -> float:
    """A finite float from a JSON number; booleans and numeric strings are refused."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GenomeError(name, f'must be a number, got {_type_name(value)} {value!r}', source)
    try:
        number = float(value)
    except OverflowError:
        raise GenomeError(name, f'number out of range: {value}', source) from None
    if not math.isfinite(number):
        raise GenomeError(name, f'must be finite, got {number!r}', source)
    return number


def _lrf(data: object, source: str, max_range_cm: float) -> LrfGenes:
    if not isinstance(data, Mapping):
        raise GenomeError('lrf', f'must be an object with {", ".join(_LRF_FIELDS)}, got '
                          f'{_type_name(data)}', source)
    unknown = sorted(str(key) for key in data if key not in _LRF_FIELDS)
    if unknown:
        listed = ', '.join(repr(key) for key in unknown)
        raise GenomeError(f'lrf.{unknown[0]}', f'unknown LRF field {listed}; the LRF fields '
                          f'are {", ".join(_LRF_FIELDS)}', source)
    values: dict[str, float] = {}
    for name, (low, high) in lrf_bounds(max_range_cm).items():
        path = f'lrf.{name}'
        if name not in data:
            raise GenomeError(path, 'missing', source)
        value = _number(data[name], path, source)
        if not low <= value <= high:
            unit = 'cm' if name.endswith('_cm') else 'degrees'
            raise GenomeError(path, f'must be in [{low:g}, {high:g}] {unit}, got {value!r}',
                              source)
        values[name] = value
    return LrfGenes(**values)


def _tree(data: Mapping[Any, Any], name: str, source: str, *, allow_adf: bool,
          allow_walls: bool) -> Tree:
    text = data[name]
    if not isinstance(text, str):
        raise GenomeError(name, f'must be a string holding an S-expression, got '
                          f'{_type_name(text)}', source)
    try:
        return parse(text, field=name, allow_adf=allow_adf, allow_walls=allow_walls)
    except GenomeError as error:
        raise GenomeError(error.field, error.message, source) from None


def _plain_json(value: object, name: str, source: str) -> Any:
    """A deep copy of ``value`` as plain JSON (dict, list, str, finite number, bool, null)."""
    # Iterative, so that a deep or cyclic structure is refused instead of exhausting the stack.
    root: list[Any] = [None]
    pending: list[tuple[object, list[Any] | dict[str, Any], int | str, str, int]] = [
        (value, root, 0, name, 0)]
    while pending:
        item, parent, slot, path, level = pending.pop()
        if level > _MAX_PROVENANCE_DEPTH:
            raise GenomeError(path, f'nested deeper than {_MAX_PROVENANCE_DEPTH} levels', source)
        if item is None or isinstance(item, (bool, str)):
            copied: Any = item
        elif isinstance(item, (int, float)):
            _number(item, path, source)
            copied = item
        elif isinstance(item, Mapping):
            copied = {}
            for key, member in item.items():
                if not isinstance(key, str):
                    raise GenomeError(path, f'keys must be strings, got {key!r}', source)
                pending.append((member, copied, key, f'{path}.{key}', level + 1))
        elif isinstance(item, (list, tuple)):
            copied = [None] * len(item)
            for index, member in enumerate(item):
                pending.append((member, copied, index, f'{path}[{index}]', level + 1))
        else:
            raise GenomeError(path, f'must be plain JSON, got {type(item).__name__}', source)
        parent[slot] = copied  # type: ignore[index]
    return root[0]


def genome_from_dict(data: object, *, source: str = '<genome>',
                     max_range_cm: float = DEFAULT_MAX_RANGE_CM) -> Genome:
    """Check a decoded genome file against the format and build the genome.
    Refuses, with a ``GenomeError`` whose field is the path within the object and whose text
    names ``source``: a non-object, a missing or different ``format``, unknown or missing
    fields, values of the wrong JSON type (a boolean or a numeric string is not a number),
    non-finite numbers, LRF parameters outside their ranges (``range_cm`` up to
    ``max_range_cm``), trees outside the grammar (including ``adf`` in the horizontal tree and
    the size and depth limits), and provenance that is not a plain JSON object.
    """
    if not isinstance(data, Mapping):
        raise GenomeError('genome', f'must be a JSON object, got {_type_name(data)}', source)
    if 'format' not in data:
        raise GenomeError('format', f'missing; expected {FORMAT!r}', source)
    if data['format'] != FORMAT:
        raise GenomeError('format', f'unsupported format {data["format"]!r}; expected '
                          f'{FORMAT!r}', source)
    unknown = sorted(str(key) for key in data if key not in _REQUIRED + _OPTIONAL)
    if unknown:
        listed = ', '.join(repr(key) for key in unknown)
        raise GenomeError(unknown[0], f'unknown field{"s" if len(unknown) > 1 else ""} '
                          f'{listed}; allowed: {", ".join(_REQUIRED + _OPTIONAL)}', source)
    for name in _REQUIRED:
        if name not in data:
            raise GenomeError(name, 'missing', source)
    lrf = _lrf(data['lrf'], source, max_range_cm)
    rate, unit, walls = _controller(data.get('controller'), source)
    horizontal = _tree(data, 'horizontal', source, allow_adf=False,
                       allow_walls=walls is not None)
    vertical = _tree(data, 'vertical', source, allow_adf=True, allow_walls=walls is not None)
    fitness = data.get('fitness')
    if fitness is not None:
        fitness = _number(fitness, 'fitness', source)
    provenance = data.get('provenance')
    if provenance is not None:
        if not isinstance(provenance, Mapping):
            raise GenomeError('provenance', f'must be an object, got {_type_name(provenance)}',
                              source)
        provenance = _plain_json(provenance, 'provenance', source)
    reading = data.get('fitness_reading', 'displacement')
    if reading not in FITNESS_READINGS:
        raise GenomeError('fitness_reading', f'expected one of {", ".join(FITNESS_READINGS)}, '
                          f'got {reading!r}', source)
    return Genome(lrf=lrf, horizontal=horizontal, vertical=vertical, fitness=fitness,
                  provenance=provenance, max_rate_deg_s=rate, time_unit=unit,
                  fitness_reading=str(reading), walls=walls)


def _controller(data: object, source: str) -> tuple[float | None, str, WallTerminals | None]:
    """The command rate limit (None when absent), the time unit and the wall terminals option
    (None when absent) of the optional ``controller`` object."""
    if data is None:
        return None, 'second', None
    allowed = ('max_rate_deg_s', 'time_unit', 'walls')
    if not isinstance(data, Mapping) or not data:
        raise GenomeError('controller', f'must be an object with {", ".join(allowed[:-1])} '
                          f'or {allowed[-1]}, got '
                          f'{_type_name(data) if data != {} else "an empty object"}', source)
    unknown = sorted(str(key) for key in data if key not in allowed)
    if unknown:
        raise GenomeError(f'controller.{unknown[0]}', 'unknown field; allowed: '
                          + ', '.join(allowed), source)
    rate = None
    if 'max_rate_deg_s' in data:
        rate = _number(data['max_rate_deg_s'], 'controller.max_rate_deg_s', source)
        low, high = MAX_RATE_LIMITS_DEG_S
        if not low <= rate <= high:
            raise GenomeError('controller.max_rate_deg_s', f'{rate:g} deg/s is outside '
                              f'[{low:g}, {high:g}]', source)
    unit = data.get('time_unit', 'second')
    if unit not in TIME_UNITS:
        raise GenomeError('controller.time_unit', f'expected one of {", ".join(TIME_UNITS)}, '
                          f'got {unit!r}', source)
    walls = _walls(data['walls'], source) if 'walls' in data else None
    return rate, str(unit), walls


def _walls(data: object, source: str) -> WallTerminals:
    """The wall terminals option of ``controller.walls``, checked."""
    allowed = ('sampling', 'imu_segment', 'estimator')
    if not isinstance(data, Mapping):
        raise GenomeError('controller.walls', f'must be an object with {", ".join(allowed)} '
                          f'(each optional), got {_type_name(data)}', source)
    unknown = sorted(str(key) for key in data if key not in allowed)
    if unknown:
        raise GenomeError(f'controller.walls.{unknown[0]}', 'unknown field; allowed: '
                          + ', '.join(allowed), source)
    sampling = data.get('sampling', 'every_period')
    if sampling not in WALL_SAMPLINGS:
        raise GenomeError('controller.walls.sampling', f'expected one of '
                          f'{", ".join(WALL_SAMPLINGS)}, got {sampling!r}', source)
    segment = data.get('imu_segment', DEFAULT_IMU_SEGMENT)
    count = RobotConfig().n_segments
    if isinstance(segment, bool) or not isinstance(segment, int) or not 0 <= segment < count:
        raise GenomeError('controller.walls.imu_segment', f'expected a segment 0 to '
                          f'{count - 1}, got {segment!r}', source)
    estimator = WallSettings()
    if 'estimator' in data:
        # Checked as a steered gait's estimator is, by the same bounds.
        from snakebot_ros.sim.controllers.steered import wall_settings_from_dict
        estimator = wall_settings_from_dict(data['estimator'], 'controller.walls.estimator',
                                            source)
    return WallTerminals(sampling=str(sampling), imu_segment=segment, estimator=estimator)


def _refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    # json keeps the last of repeated keys silently; a genome with two "lrf" is a mistake.
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise ValueError(f'duplicate key {key!r}')
        result[key] = value
    return result


def read_json_file(path: str | os.PathLike[str], *, what: str = 'genome') -> dict[str, Any]:
    """The one JSON object of a controller file (``what``: the kind the messages name); a
    ``GenomeError`` names the file and the problem: a missing or unreadable file, text that is
    not UTF-8, JSON syntax (line and column), a repeated key, or anything but one object."""
    where = os.fspath(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except FileNotFoundError:
        raise GenomeError(where, f'no such {what} file') from None
    except UnicodeDecodeError as error:
        raise GenomeError(where, f'not UTF-8 text ({error.reason} at byte {error.start})') \
            from None
    except OSError as error:
        raise GenomeError(where, f'cannot read: {error.strerror or error}') from None
    try:
        data = json.loads(text, object_pairs_hook=_refuse_duplicates)
    except json.JSONDecodeError as error:
        raise GenomeError(where, f'not JSON: {error.msg} at line {error.lineno} column '
                          f'{error.colno}') from None
    except ValueError as error:
        raise GenomeError(where, f'not a valid {what} file: {error}') from None
    except RecursionError:
        raise GenomeError(where, f'not a valid {what} file: JSON nested too deeply') from None
    if not isinstance(data, dict):
        raise GenomeError(where, f'a {what} file holds one JSON object, got '
                          f'{_type_name(data)}')
    return data


def load_genome(path: str | os.PathLike[str], *,
                max_range_cm: float = DEFAULT_MAX_RANGE_CM) -> Genome:
    """Read and check a genome file; a ``GenomeError`` names the file and the problem.
    The file must exist, be readable UTF-8 JSON (a syntax error reports line and column)
    holding one object (:func:`read_json_file`), and pass ``genome_from_dict``.
    """
    data = read_json_file(path)
    return genome_from_dict(data, source=os.fspath(path), max_range_cm=max_range_cm)


def save_genome(genome: Genome, path: str | os.PathLike[str], *,
                max_range_cm: float = DEFAULT_MAX_RANGE_CM) -> None:
    """Write a genome file atomically: a reader sees the old file or the whole new one.
    The genome is first checked as ``load_genome`` would check it, so a file that is written
    can be read back, to an equal genome. The text goes to a temporary file in the same
    directory, is flushed to disk, and then replaces ``path``.
    """
    target = Path(path)
    where = os.fspath(path)
    # Trees built by operators are checked before to_sexpr, which assumes a well-formed tree.
    for name, tree, allow_adf in (('horizontal', genome.horizontal, False),
                                  ('vertical', genome.vertical, True)):
        try:
            validate(tree, field=name, allow_adf=allow_adf, allow_walls=genome.walls is not None)
        except GenomeError as error:
            raise GenomeError(error.field, error.message, where) from None
    data = genome.to_dict()
    genome_from_dict(data, source=where, max_range_cm=max_range_cm)
    write_text(target, json.dumps(data, indent=2, allow_nan=False) + '\n')
