"""Parametric gait families: a few named numbers that make a genome of ordinary expressions.

A family writes the two gait trees as templates over named coefficients; a point of the
family becomes a genome by putting the numbers into the templates and parsing the text with
:func:`snakebot_ros.gp.tree.parse`, like any genome file (nothing is evaluated as code). So a
family's gait runs through the same trial, controller and ROS nodes as an evolved genome, and
its ``best.json`` is an ordinary genome file.

The sidewinding families are, for joint i (``segment_id``, 1 .. n_joints) at time t::

    horizontal = A_h(i) * cos(w t + k i + phi) + c_h      (lifts the body: vertical plane)
    vertical   = A_v(i) * sin(w t + k i) + c_v             (bends the body: horizontal plane)

with amplitudes graded linearly along the body, A(i) = a0 + a1 i, set by their values at the
head joint and at the tail joint. CMA-ES (``evolver --method cmaes``) searches a family's unit
box [0, 1]^n, each coordinate mapped linearly to its parameter's physical range. The ``sensing``
families add the LRF reading to the bending wave; ``wave`` is the plain travelling wave that
``operators.wave_genome`` seeds a GP population with.

Bounds that depend on the body come from :class:`snakebot_ros.config.RobotConfig`: the LRF range
up to the body length L, the joint numbers, the middle of the body.

The ``steered`` family (:class:`SteeredFamily`) is the one whose points are not genomes but
steered gaits (``snakebot-steered/1``, SPEC 10, :mod:`snakebot_ros.sim.controllers.steered`):
16 numbers, the ``open`` family's 9 (same ranges), the feedback gains ``k_e`` in [-6, 6] and
``k_psi`` in [-3, 3], the levers ``taper`` and ``lift_taper`` in [-0.4, 0.4] rad (the file's
own limits), ``arc`` in [-0.2, 0.2] rad and ``phase`` in [-0.5, 0.5] rad, and the command rate
limit ``max_rate_deg_s`` in [40, 100] deg/s (the servos' cap is 100 deg/s: a margin leaves the
gait authority to turn). Gains and levers at the middle of their ranges are exactly 0, the open
gait. The range finders, the IMU segment and the wall estimator (:data:`STEERED_FIXED`) are not
searched: they come from a start file or :func:`default_steered_fixed`. Every point is written
as a steered gait's file and checked by its reader, so every candidate is a valid file.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

from snakebot_ros.config import RobotConfig
from snakebot_ros.genome import (MIN_RANGE_CM, ORIENTATION_LIMITS_DEG, THRESHOLD_LIMITS_DEG,
                                 Genome, LrfGenes)
from snakebot_ros.gp.tree import parse

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.steered import SteeredGait

STOP_JOINT_RAD = 0.96
"""Largest searched amplitude: the servos' +-55 deg stops (0.9599 rad) rounded up to two
decimals, as every committed CMA-ES result was searched (the commands are clipped at the stops
anyway). Radians."""
FIXED_LRF = LrfGenes(orientation_deg=0.0, range_cm=30.0, threshold_deg=0.0)
"""The LRF chromosome of a family that does not search one; its gait never reads the sensors,
so it plays no part."""
DEFAULT_FAMILY = 'open'


@dataclass(frozen=True)
class Parameter:
    """One searched number: its name, physical range and unit, and what it is."""

    name: str
    low: float
    high: float
    unit: str
    meaning: str

    def value(self, unit_value: float) -> float:
        """The physical value of a coordinate of the unit box (clipped to [0, 1]), rounded to
        6 decimals so that a genome file shows it as searched."""
        clipped = min(max(float(unit_value), 0.0), 1.0)
        return round(self.low + (self.high - self.low) * clipped, 6)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form."""
        return {'name': self.name, 'low': self.low, 'high': self.high, 'unit': self.unit,
                'meaning': self.meaning}


class FamilyError(ValueError):
    """A family name or point that does not exist."""


@dataclass(frozen=True)
class SearchedNumbers:
    """What CMA-ES searches: named numbers, each mapped linearly from [0, 1] to its range."""

    name: str
    description: str
    parameters: tuple[Parameter, ...]

    @property
    def dimension(self) -> int:
        """How many numbers the family has."""
        return len(self.parameters)

    @property
    def names(self) -> tuple[str, ...]:
        """The parameters' names, in the order of the unit box."""
        return tuple(p.name for p in self.parameters)

    @property
    def default_popsize(self) -> int:
        """CMA-ES's default population size for this many numbers (10 for 9, 11 for 12)."""
        return 4 + int(3 * math.log(self.dimension))

    def physical(self, x: Sequence[float]) -> dict[str, float]:
        """The named physical values of a point of the unit box."""
        if len(x) != self.dimension:
            raise FamilyError(f'family {self.name} has {self.dimension} numbers, got {len(x)}')
        return {p.name: p.value(v) for p, v in zip(self.parameters, x, strict=True)}


@dataclass(frozen=True)
class GaitFamily(SearchedNumbers):
    """A gait family: its searched numbers and the two expression templates they fill in."""

    horizontal: str
    """Template of the horizontal-actuator tree (``str.format`` fields: coefficients)."""
    vertical: str
    """Template of the vertical-actuator tree."""
    robot: RobotConfig
    graded: bool = True
    """Amplitudes given at the head and tail joints (``amp_h_head`` ...), turned into the
    coefficients ``a_h0 + a_h1 i`` of the templates."""

    def coefficients(self, params: Mapping[str, float]) -> dict[str, float]:
        """The constants the templates take: the parameters, the graded amplitudes'
        A(i) = a0 + a1 i through the head and tail values, and the body's middle joint."""
        first, last = 1, self.robot.n_joints
        values = dict(params)
        if self.graded:
            for wave in ('h', 'v'):
                head, tail = params[f'amp_{wave}_head'], params[f'amp_{wave}_tail']
                slope = (tail - head) / (last - first)
                values[f'a_{wave}1'] = round(slope, 9)
                values[f'a_{wave}0'] = round(head - slope * first, 9)
        values['middle_joint'] = (first + last) / 2
        values['half_body'] = (last - first) / 2
        return values

    def lrf(self, params: Mapping[str, float]) -> LrfGenes:
        """The LRF chromosome of a point: the fixed one when the family searches none; without
        a searched firing angle, the sensors fire as the lifting wave rises through its own
        centre c_h, which it crosses every cycle, so the search cannot switch them off."""
        if 'lrf_range_cm' not in params:
            return FIXED_LRF
        low, high = THRESHOLD_LIMITS_DEG
        threshold = params.get('lrf_threshold_deg',
                               round(max(low, min(high, math.degrees(params['offset_h']))), 6))
        return LrfGenes(orientation_deg=params['lrf_orientation_deg'],
                        range_cm=params['lrf_range_cm'], threshold_deg=threshold)

    def genome_of(self, params: Mapping[str, float], *, lrf: LrfGenes | None = None,
                  max_rate_deg_s: float = 0.0, **metadata: Any) -> Genome:
        """The genome of physical values ``params`` (every parameter named), its commands
        rate-limited to ``max_rate_deg_s`` (0: no limit); ``lrf`` replaces the family's LRF
        chromosome; ``metadata``: fitness, provenance."""
        missing = [name for name in self.names if name not in params]
        if missing:
            raise FamilyError(f'family {self.name}: no value for {missing[0]}')
        values = {name: repr(float(value)) for name, value in self.coefficients(params).items()}
        return Genome(lrf=lrf if lrf is not None else self.lrf(params),
                      horizontal=parse(self.horizontal.format(**values), field='horizontal',
                                       allow_adf=False),
                      vertical=parse(self.vertical.format(**values), field='vertical',
                                     allow_adf=True),
                      max_rate_deg_s=max_rate_deg_s or None, **metadata)

    def genome(self, x: Sequence[float], *, max_rate_deg_s: float = 0.0,
               **metadata: Any) -> Genome:
        """The genome of a point of the unit box (see :meth:`genome_of`)."""
        return self.genome_of(self.physical(x), max_rate_deg_s=max_rate_deg_s, **metadata)

    def describe(self) -> dict[str, Any]:
        """What the family is, for an experiment's record."""
        return {'name': self.name, 'description': self.description,
                'parameters': [p.to_dict() for p in self.parameters],
                'horizontal': self.horizontal, 'vertical': self.vertical}


_WAVE = '(+ (* {omega} time) (* {k} segment_id))'
_GRADED_H = '(+ {a_h0} (* {a_h1} segment_id))'
_GRADED_V = '(+ {a_v0} (* {a_v1} segment_id))'
_LIFT = f'(+ (* {_GRADED_H} (cos (+ {_WAVE} {{phi}}))) {{offset_h}})'
_BEND = f'(* {_GRADED_V} (sin {_WAVE}))'
STEERED = 'steered'
"""The family whose points are steered gaits (``snakebot-steered/1``), not genomes."""
FAMILY_NAMES = ('open', 'sensing', 'sensing_on', 'sensing_amp', 'sensing_arc', 'wave', STEERED)
"""The families ``evolver --method cmaes --family`` chooses from."""


def _sidewinding(robot: RobotConfig) -> tuple[Parameter, ...]:
    return (
        Parameter('amp_h_head', 0.0, STOP_JOINT_RAD, 'rad', 'lifting amplitude A_h at joint 1'),
        Parameter('amp_h_tail', 0.0, STOP_JOINT_RAD, 'rad',
                  f'lifting amplitude A_h at joint {robot.n_joints}'),
        Parameter('amp_v_head', 0.0, STOP_JOINT_RAD, 'rad', 'bending amplitude A_v at joint 1'),
        Parameter('amp_v_tail', 0.0, STOP_JOINT_RAD, 'rad',
                  f'bending amplitude A_v at joint {robot.n_joints}'),
        Parameter('omega', 1.0, 8.0, 'rad/s', 'temporal frequency w of both waves'),
        Parameter('k', 0.0, 1.5, 'rad', 'phase step k per segment of both waves'),
        Parameter('phi', -math.pi, math.pi, 'rad',
                  'phase of the lifting wave after the bending one'),
        Parameter('offset_h', -0.4, 0.4, 'rad', 'constant c_h added to the lifting angle'),
        Parameter('offset_v', -0.4, 0.4, 'rad',
                  'constant c_v added to the bending angle (an arc)'),
    )


def _sensing(robot: RobotConfig) -> tuple[Parameter, ...]:
    return (
        Parameter('lrf_gain', -1.0, 1.0, 'rad', 'bending added per unit of proximity (lrf)'),
        Parameter('lrf_orientation_deg', *ORIENTATION_LIMITS_DEG, 'deg',
                  'LRF direction about the segment'),
        Parameter('lrf_range_cm', MIN_RANGE_CM, robot.length_m * 100.0, 'cm',
                  'LRF range, at most the body length L'),
        Parameter('lrf_threshold_deg', *THRESHOLD_LIMITS_DEG, 'deg',
                  'lifting angle whose rise fires the LRF'),
    )


def families(robot: RobotConfig | None = None) -> dict[str, GaitFamily]:
    """Every family for ``robot`` (default: the paper's Snakebot), by name."""
    robot = robot or RobotConfig()
    waves, sensing = _sidewinding(robot), _sensing(robot)
    bend = f'(+ {_BEND} {{offset_v}})'
    every_cycle = ', every sensor firing once a cycle (12 numbers)'
    return {
        'open': GaitFamily(
            'open', 'open-loop sidewinding: two amplitude-graded travelling waves (9 numbers)',
            waves, _LIFT, bend, robot),
        'sensing': GaitFamily(
            'sensing', "the same waves, each joint bending by a gain times its segment's LRF "
            'proximity, with the LRF chromosome searched too (13 numbers)',
            waves + sensing, _LIFT, f'(+ {bend} (* {{lrf_gain}} lrf))', robot),
        'sensing_on': GaitFamily(
            'sensing_on', "the sensing family with the firing angle fixed at the lifting wave's "
            'centre, so that every sensor fires once a cycle (12 numbers)',
            waves + sensing[:3], _LIFT, f'(+ {bend} (* {{lrf_gain}} lrf))', robot),
        'sensing_amp': GaitFamily(
            'sensing_amp', "the open-loop waves with each joint's bending amplitude changed by "
            "a gain times its segment's LRF proximity" + every_cycle,
            waves + sensing[:3], _LIFT,
            f'(+ (* (+ {_GRADED_V} (* {{lrf_gain}} lrf)) (sin {_WAVE})) {{offset_v}})', robot),
        'sensing_arc': GaitFamily(
            'sensing_arc', 'the open-loop waves with each joint bending by a gain times its '
            "segment's LRF proximity times its place along the body, -1 at the head to +1 at "
            'the tail' + every_cycle,
            waves + sensing[:3], _LIFT,
            f'(+ {bend} (* {{lrf_gain}} (* lrf (/ (- segment_id {{middle_joint}}) '
            '{half_body}))))', robot),
        'wave': GaitFamily(
            'wave', 'a plain travelling wave in both trees, A cos(w t + k i) lifting and '
            'B sin(w t + k i) bending (4 numbers; the wave seeds of a GP population)',
            (Parameter('amp_h', -0.9, 0.9, 'rad', 'lifting amplitude A (its sign sets the '
                       'direction)'),
             Parameter('amp_v', 0.1, 0.9, 'rad', 'bending amplitude B'),
             Parameter('omega', 1.0, 6.0, 'rad/s', 'temporal frequency w of both waves'),
             Parameter('k', 0.2, 1.2, 'rad', 'phase step k per segment of both waves')),
            f'(* {{amp_h}} (cos {_WAVE}))', f'(* {{amp_v}} (sin {_WAVE}))', robot,
            graded=False),
    }


def gait_family(name: str, robot: RobotConfig | None = None) -> GaitFamily:
    """The genome family called ``name`` for ``robot``; :class:`FamilyError` naming the
    choices (the steered family is :func:`searched_family`'s)."""
    found = families(robot).get(name)
    if found is None:
        if name == STEERED:
            raise FamilyError(f'the {STEERED} family makes steered gaits, not genomes')
        raise FamilyError(f'unknown gait family {name!r}; choose from {", ".join(FAMILY_NAMES)}')
    return found


def searched_family(name: str, robot: RobotConfig | None = None) -> GaitFamily | SteeredFamily:
    """Any family ``evolver --method cmaes --family`` searches, by name: a genome family or
    the steered one; :class:`FamilyError` naming the choices."""
    if name == STEERED:
        return steered_family(robot)
    return gait_family(name, robot)


def searched_families(robot: RobotConfig | None = None) -> dict[str, GaitFamily | SteeredFamily]:
    """Every family of :data:`FAMILY_NAMES` for ``robot``, by name."""
    found: dict[str, GaitFamily | SteeredFamily] = dict(families(robot))
    found[STEERED] = steered_family(robot)
    return found


def extends(source: GaitFamily, target: GaitFamily) -> bool:
    """Whether a point of ``source`` starts ``target`` as the same gait: the same family, or the
    open-loop family into one whose numbers begin with its own (the added numbers at the middle
    of their ranges: a gain of 0). Families with the same numbers but other templates
    (``sensing_on`` and ``sensing_amp``) are different gaits."""
    if source.name == target.name:
        return True
    return source.name == 'open' and target.parameters[:source.dimension] == source.parameters


def family_of(provenance: Mapping[str, Any]) -> str | None:
    """The family a genome's provenance names: its ``family``, or, for the first CMA-ES genomes,
    which recorded none, the one their ``origin`` names ("CMA-ES over the sensing sidewinding
    gait family"; before there were others, "an open-loop" family)."""
    recorded = provenance.get('family')
    if isinstance(recorded, str):
        return recorded
    origin = provenance.get('origin')
    if not isinstance(origin, str) or 'CMA-ES over' not in origin:
        return None
    return next((name for name in FAMILY_NAMES if f' over the {name} ' in origin), 'open')


# -- the steered family -------------------------------------------------------------------------
STEERED_RANGES = {
    'k_e': (-6.0, 6.0), 'k_psi': (-3.0, 3.0),
    'taper': (-0.4, 0.4), 'arc': (-0.2, 0.2), 'lift_taper': (-0.4, 0.4), 'phase': (-0.5, 0.5),
    'max_rate_deg_s': (40.0, 100.0),
}
"""The searched range of every number of a steered gait besides the open family's: the
feedback gains, the levers (inside the file's own ranges; the arc, which bends every joint the
same way, half as far) and the command rate limit (below the servos' 100 deg/s, SPEC 2, a
margin that leaves the gait authority to turn)."""
STEERED_FIXED = ('lrf', 'imu', 'estimator')
"""The members of a steered gait's file that its family does not search: they come from the
start file (``evolver --start-from``) or :func:`default_steered_fixed`."""


def default_steered_fixed(robot: RobotConfig | None = None) -> dict[str, Any]:
    """The steered family's fixed members without a start file, those of the committed steered
    gait (``results/wall_estimator/steered.json``): rays along each segment's joint axis
    (0 degrees) as far as the body is long, read every period; the IMU of the middle segment;
    the estimator's defaults with a heading window of 25 periods (1 s)."""
    from snakebot_ros.sensing.imu import DEFAULT_IMU_SEGMENT
    from snakebot_ros.sensing.walls import WallSettings
    robot = robot or RobotConfig()
    estimator = WallSettings(window_periods=25)
    return {'lrf': {'orientation_deg': 0.0, 'range_cm': round(robot.length_m * 100.0, 6),
                    'threshold_deg': 0.0, 'sampling': 'every_period'},
            'imu': {'segment': DEFAULT_IMU_SEGMENT},
            'estimator': {item.name: getattr(estimator, item.name) for item in fields(estimator)}}


@dataclass(frozen=True)
class SteeredFamily(SearchedNumbers):
    """The steered family: a steered gait's 16 numbers (the open family's 9, the feedback's two
    gains, the four levers and the command rate limit), with its range finders, IMU segment
    and wall estimator held fixed. A point becomes a steered gait's file
    (:mod:`snakebot_ros.sim.controllers.steered`), checked as every reader checks one."""

    robot: RobotConfig

    @staticmethod
    def field(name: str) -> str:
        """Where number ``name`` stands in a steered gait's file (``feedback.k_e`` ...)."""
        from snakebot_ros.sim.controllers.steered import GAINS, LEVERS
        if name in GAINS:
            return f'feedback.{name}'
        if name in LEVERS:
            return f'levers.{name}'
        if name == 'max_rate_deg_s':
            return 'controller.max_rate_deg_s'
        return f'gait.{name}'

    def gait_of(self, params: Mapping[str, float], fixed: Mapping[str, Any],
                **metadata: Any) -> SteeredGait:
        """The steered gait of physical values ``params`` (every number named) and the fixed
        members ``fixed`` (:data:`STEERED_FIXED`); ``metadata``: ``fitness``,
        ``fitness_reading``, ``provenance``, as the file holds them (None: left out)."""
        from snakebot_ros.sim.controllers.steered import (GAINS, LEVERS, STEERED_FORMAT,
                                                          steered_from_dict)
        missing = [name for name in self.names if name not in params]
        if missing:
            raise FamilyError(f'family {self.name}: no value for {missing[0]}')
        data: dict[str, Any] = {
            'format': STEERED_FORMAT,
            'gait': {'family': 'open', **{name: float(params[name]) for name in self.names
                                          if self.field(name).startswith('gait.')}},
            **{key: fixed[key] for key in STEERED_FIXED if key in fixed},
            'feedback': {name: float(params[name]) for name in GAINS},
            'levers': {name: float(params[name]) for name in LEVERS},
            'controller': {'max_rate_deg_s': float(params['max_rate_deg_s'])},
            **{key: value for key, value in metadata.items() if value is not None}}
        if data.get('fitness_reading') == 'displacement':
            del data['fitness_reading']  # the file's default, written as genomes write it
        return steered_from_dict(data, source=f'the {self.name} family')

    def controller(self, x: Sequence[float], fixed: Mapping[str, Any],
                   **metadata: Any) -> SteeredGait:
        """The steered gait of a point of the unit box (see :meth:`gait_of`)."""
        return self.gait_of(self.physical(x), fixed, **metadata)

    def point_of(self, gait: SteeredGait) -> tuple[float, ...]:
        """The point of the unit box whose numbers are ``gait``'s: a lever it does not name
        is 0, and a gait without a rate limit starts at the highest searched one (the servos'
        own 100 deg/s: the limit nearest to none); :class:`FamilyError` naming the file's field
        of a number out of the searched range."""
        from snakebot_ros.sim.controllers.steered import LEVERS
        rate = self.parameters[self.names.index('max_rate_deg_s')].high
        values = {**gait.gait, **gait.gains, **{name: gait.lever(name) for name in LEVERS},
                  'max_rate_deg_s': rate if gait.max_rate_deg_s is None else gait.max_rate_deg_s}
        point = []
        for parameter in self.parameters:
            where = self.field(parameter.name)
            value = float(values[parameter.name])
            # Its ends as written (6 decimals) are in range: -3.141593 is phi's lowest.
            if not min(parameter.low, parameter.value(0.0)) <= value <= \
                    max(parameter.high, parameter.value(1.0)):
                raise FamilyError(f"{where}: {value:g} is outside the {self.name} family's "
                                  f'range [{parameter.low:g}, {parameter.high:g}] '
                                  f'{parameter.unit}')
            unit = (value - parameter.low) / (parameter.high - parameter.low)
            point.append(min(max(unit, 0.0), 1.0))
        return tuple(point)

    @staticmethod
    def fixed_of(gait: SteeredGait) -> dict[str, Any]:
        """The members of ``gait``'s file that the family holds fixed (:data:`STEERED_FIXED`)."""
        data = gait.to_dict()
        return {key: data[key] for key in STEERED_FIXED}

    def describe(self) -> dict[str, Any]:
        """What the family is, for an experiment's record."""
        return {'name': self.name, 'description': self.description,
                'parameters': [p.to_dict() for p in self.parameters],
                'fields': {p.name: self.field(p.name) for p in self.parameters},
                'fixed': list(STEERED_FIXED)}


def steered_family(robot: RobotConfig | None = None) -> SteeredFamily:
    """The steered family for ``robot`` (default: the paper's Snakebot)."""
    from snakebot_ros.sim.controllers.steered import GAINS, LEVERS
    robot = robot or RobotConfig()
    meanings = {name: bound.meaning for name, bound in {**GAINS, **LEVERS}.items()}
    units = {name: bound.unit for name, bound in {**GAINS, **LEVERS}.items()}
    meanings['max_rate_deg_s'] = 'fastest the commands may move, per actuator'
    units['max_rate_deg_s'] = 'deg/s'
    searched = tuple(Parameter(name, low, high, units[name], meanings[name])
                     for name, (low, high) in STEERED_RANGES.items())
    return SteeredFamily(
        STEERED, 'the open-loop waves steered by the wall estimator: u = tanh(k_e e / 10 cm + '
        'k_psi psi / 0.3 rad) of its lateral offset e and heading psi moves four levers '
        '(bending taper, arc, lifting taper, phase), commands rate-limited; range finders, IMU '
        'and estimator fixed by the start file (16 numbers)',
        _sidewinding(robot) + searched, robot)


__all__ = ['DEFAULT_FAMILY', 'FAMILY_NAMES', 'FIXED_LRF', 'STEERED', 'STEERED_FIXED',
           'STEERED_RANGES', 'FamilyError', 'GaitFamily', 'Parameter', 'SearchedNumbers',
           'SteeredFamily', 'default_steered_fixed', 'extends', 'families', 'family_of',
           'gait_family', 'searched_families', 'searched_family', 'steered_family']
