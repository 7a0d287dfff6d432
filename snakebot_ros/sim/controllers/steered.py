"""The second controller kind: a sidewinding gait steered by the walls its range finders see.

A *steered gait* (SPEC 10) is the open-loop sidewinding family of
:mod:`snakebot_ros.evolution.families` (two amplitude-graded travelling waves, 9 numbers) whose
levers a feedback moves. Each period the wall estimator (:mod:`snakebot_ros.sensing.walls`)
turns the joint angles, the new range readings and the IMU's attitude into the lateral offset
``e`` of the centre of mass from the corridor's centre line and the heading ``psi``; the
feedback is ``u = tanh(k_e e / 10 cm + k_psi psi / 0.3 rad)``, and for joint i (1..14), with
``taper_i = (i - 7.5) / 6.5`` (-1 at the head, +1 at the tail)::

    lift_i = (A_h(i) + lift_taper u taper_i) cos(w t + k i + phi + phase u) + c_h
    bend_i = (A_v(i) + taper u taper_i) sin(w t + k i) + c_v + arc u

clipped to the stops (NaN becomes 0) and rate-limited if the file says so. With ``u = 0`` these
are the family's genome's commands, operation for operation. The levers are those of the
steering study (tag ``steering-study``, ``docs/transfer-and-steering.md``).

The file is data of its own format, checked as a genome file is (a ``GenomeError`` naming the
field and the source)::

    {"format": "snakebot-steered/1",
     "gait": {"family": "open", "amp_h_head": 0.3, ..., "offset_v": 0.0},
     "lrf": {"orientation_deg": 0.0, "range_cm": 69.0, "threshold_deg": 0.0,
             "sampling": "every_period"},
     "imu": {"segment": 7},
     "estimator": {"memory_periods": 5, "width_l": 0.9, "speed_m_s": 0.2},
     "feedback": {"k_e": -2.25, "k_psi": -0.71},
     "levers": {"taper": 0.0, "arc": 0.09, "lift_taper": 0.2, "phase": 0.0},
     "controller": {"max_rate_deg_s": 80.0},
     "fitness": 108.9, "fitness_reading": "displacement", "provenance": {...}}

``imu``, ``estimator``'s fields (the defaults of :class:`~snakebot_ros.sensing.walls.
WallSettings`), every lever (0), ``controller``, ``fitness``, ``fitness_reading`` and
``provenance`` are optional. ``sampling`` is ``held`` (SPEC 2: a sensor's reading is taken when
its joint's lifting angle rises through the threshold, and only the new readings place walls)
or ``every_period`` (every ray read every period; the threshold is then unused).
"""
from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.config import FITNESS_READINGS, RobotConfig, TrialConfig
from snakebot_ros.files import write_text
from snakebot_ros.gp.evaluate import clip_command
from snakebot_ros.gp.tree import GenomeError
from snakebot_ros.sensing.imu import DEFAULT_IMU_SEGMENT
from snakebot_ros.sensing.lrf import LrfMounting, SampleAndHold, gate_range
from snakebot_ros.sensing.walls import WallEstimate, WallEstimator, WallSettings
from snakebot_ros.sim.controllers.base import Observation
from snakebot_ros.sim.rate_limit import RateLimiter

if TYPE_CHECKING:
    from snakebot_ros.evolution.families import GaitFamily

STEERED_FORMAT = 'snakebot-steered/1'
"""Value of the ``format`` field of a steered gait's file."""
STEERED_FAMILIES = ('open',)
"""Gait families a steered gait may be made of: the levers act on the sidewinding waves."""
SAMPLINGS = ('held', 'every_period')
"""How the range finders are read: held as SPEC 2 holds them, or every period."""
OFFSET_SCALE_M = 0.1
"""The offset that, times ``k_e``, makes one unit of the feedback's argument. Metres."""
HEADING_SCALE_RAD = 0.3
"""The heading that, times ``k_psi``, makes one unit of the feedback's argument. Radians."""


@dataclass(frozen=True)
class Bound:
    """One number of the file: its inclusive range, its unit and what it is."""

    low: float
    high: float
    unit: str
    meaning: str


GAINS = {
    'k_e': Bound(-10.0, 10.0, '1/(10 cm)', 'feedback gain on the lateral offset'),
    'k_psi': Bound(-10.0, 10.0, '1/(0.3 rad)', 'feedback gain on the heading'),
}
"""The feedback's gains (both required)."""
LEVERS = {
    'taper': Bound(-0.4, 0.4, 'rad', 'bending amplitude taper along the body at u = 1'),
    'arc': Bound(-0.4, 0.4, 'rad', 'bending offset of every joint at u = 1'),
    'lift_taper': Bound(-0.4, 0.4, 'rad', 'lifting amplitude taper along the body at u = 1'),
    'phase': Bound(-1.0, 1.0, 'rad', 'shift of the lifting wave against the bending one at u = 1'),
}
"""The levers the feedback moves (each optional, 0 by default)."""
ESTIMATOR_BOUNDS = {
    'memory_periods': Bound(1, 500, 'periods', "how long a wall's last place is used"),
    'width_l': Bound(0.2, 3.0, 'L', "the corridor's nominal width"),
    'speed_m_s': Bound(0.01, 2.0, 'm/s', "the gait's forward speed, taken as known"),
    'window_periods': Bound(1, 250, 'periods', 'the window of the heading'),
    'width_gain': Bound(0.0, 1.0, '', 'how fast the width is learnt from two walls (0: never)'),
    'floor_m': Bound(0.0, 0.1, 'm', 'height below which a hit is on the floor'),
    'self_m': Bound(0.0, 0.1, 'm', 'distance within which a hit is on the robot'),
    'facing': Bound(0.0, 1.0, '', 'least component of a counted ray across the corridor'),
}
"""The wall estimator's settings (:class:`~snakebot_ros.sensing.walls.WallSettings`)."""
_LRF = {
    'orientation_deg': Bound(-180.0, 180.0, 'degrees', 'sensor direction about the segment'),
    'range_cm': Bound(5.0, RobotConfig().length_m * 100.0, 'cm', 'farthest distance seen'),
    'threshold_deg': Bound(-55.0, 55.0, 'degrees', 'lifting angle whose rise fires a sensor'),
}
_REQUIRED = ('format', 'gait', 'lrf', 'estimator', 'feedback')
_OPTIONAL = ('imu', 'levers', 'controller', 'fitness', 'fitness_reading', 'provenance')
MAX_RATE_LIMITS_DEG_S = (1.0, 1000.0)
"""Inclusive range of the command rate limit. Degrees per second."""


@dataclass(frozen=True)
class SteeredLrf:
    """The steered gait's range finders, shared by all segments."""

    orientation_deg: float
    """Sensor direction about the segment's long axis, from the joint's horizontal axis."""
    range_cm: float
    """Farthest distance the sensor sees. Centimetres."""
    threshold_deg: float = 0.0
    """Lifting angle whose ascending crossing takes a reading (``held`` only). Degrees."""
    sampling: str = 'every_period'
    """One of :data:`SAMPLINGS`."""


@dataclass(frozen=True)
class SteeredGait:
    """A steered gait's file, checked: the gait, the mounting, the estimator, the feedback."""

    gait: Mapping[str, float]
    """The family's numbers by name (physical values, the family's units)."""
    lrf: SteeredLrf
    estimator: WallSettings = WallSettings()
    gains: Mapping[str, float] = field(default_factory=lambda: {'k_e': 0.0, 'k_psi': 0.0})
    """``k_e`` and ``k_psi``."""
    levers: Mapping[str, float] = field(default_factory=dict)
    """Each lever's push at u = 1 (a lever not named is 0)."""
    family: str = 'open'
    imu_segment: int = DEFAULT_IMU_SEGMENT
    """The segment whose IMU the estimator reads."""
    max_rate_deg_s: float | None = None
    """Fastest the commands may move, per actuator (None: no limit). Degrees per second."""
    fitness: float | None = None
    fitness_reading: str = 'displacement'
    """What ``fitness`` scores (``config.FITNESS_READINGS``)."""
    provenance: Mapping[str, Any] | None = None

    @property
    def size(self) -> int:
        """Nodes of its expression trees, as the run tables list a genome's: none (0)."""
        return 0

    def lever(self, name: str) -> float:
        """The push of lever ``name`` at u = 1 (0 when the file names none)."""
        return float(self.levers.get(name, 0.0))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the file format."""
        estimator = {f.name: getattr(self.estimator, f.name) for f in fields(WallSettings)}
        data: dict[str, Any] = {
            'format': STEERED_FORMAT,
            'gait': {'family': self.family, **{k: float(v) for k, v in self.gait.items()}},
            'lrf': {'orientation_deg': float(self.lrf.orientation_deg),
                    'range_cm': float(self.lrf.range_cm),
                    'threshold_deg': float(self.lrf.threshold_deg),
                    'sampling': self.lrf.sampling},
            'imu': {'segment': self.imu_segment},
            'estimator': estimator,
            'feedback': {k: float(v) for k, v in self.gains.items()},
            'levers': {k: float(v) for k, v in self.levers.items()},
        }
        if self.max_rate_deg_s is not None:
            data['controller'] = {'max_rate_deg_s': float(self.max_rate_deg_s)}
        if self.fitness is not None:
            data['fitness'] = float(self.fitness)
        if self.fitness_reading != 'displacement':
            data['fitness_reading'] = self.fitness_reading
        if self.provenance is not None:
            data['provenance'] = copy.deepcopy(dict(self.provenance))
        return data


def _family(name: str) -> GaitFamily:
    # Imported here: the evolution package imports the trial, which imports this module.
    from snakebot_ros.evolution.families import gait_family
    return gait_family(name)


def _kind(value: object) -> str:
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


def _number(value: object, name: str, source: str, bound: Bound | None = None, *,
            whole: bool = False) -> float:
    """A finite JSON number in ``bound`` (a whole one if ``whole``), or a ``GenomeError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            whole and not isinstance(value, int)):
        what = 'a whole number' if whole else 'a number'
        raise GenomeError(name, f'must be {what}, got {_kind(value)} {value!r}', source)
    number = float(value)
    if not math.isfinite(number):
        raise GenomeError(name, f'must be finite, got {number!r}', source)
    if bound is not None and not bound.low <= number <= bound.high:
        unit = f' {bound.unit}' if bound.unit else ''
        raise GenomeError(name, f'must be in [{bound.low:g}, {bound.high:g}]{unit}, got '
                          f'{value!r}', source)
    return number


def _object(data: Mapping[str, Any], name: str, source: str,
            allowed: tuple[str, ...]) -> Mapping[str, Any]:
    """Member ``name`` as an object whose keys are all ``allowed``."""
    value = data[name]
    if not isinstance(value, Mapping):
        raise GenomeError(name, f'must be an object, got {_kind(value)}', source)
    unknown = sorted(str(key) for key in value if key not in allowed)
    if unknown:
        raise GenomeError(f'{name}.{unknown[0]}', f'unknown field; allowed: '
                          f'{", ".join(allowed)}', source)
    return value


def _gait(data: Mapping[str, Any], source: str) -> tuple[str, dict[str, float]]:
    raw = data['gait']
    if not isinstance(raw, Mapping):
        raise GenomeError('gait', f'must be an object, got {_kind(raw)}', source)
    name = raw.get('family', 'open')
    if name not in STEERED_FAMILIES:
        raise GenomeError('gait.family', f'expected one of {", ".join(STEERED_FAMILIES)}, got '
                          f'{name!r}', source)
    parameters = _family(name).parameters
    known = ('family',) + tuple(p.name for p in parameters)
    _object(data, 'gait', source, known)
    values = {}
    for parameter in parameters:
        where = f'gait.{parameter.name}'
        if parameter.name not in raw:
            raise GenomeError(where, 'missing', source)
        # The range as the family writes its ends (6 decimals: -pi is -3.141593), so that every
        # point CMA-ES searches reads back.
        low, high = (min(parameter.low, parameter.value(0.0)),
                     max(parameter.high, parameter.value(1.0)))
        values[parameter.name] = _number(raw[parameter.name], where, source, Bound(
            low, high, parameter.unit, parameter.meaning))
    return name, values


def _lrf(data: Mapping[str, Any], source: str) -> SteeredLrf:
    raw = _object(data, 'lrf', source, (*_LRF, 'sampling'))
    values: dict[str, Any] = {}
    for name, bound in _LRF.items():
        if name in raw:
            values[name] = _number(raw[name], f'lrf.{name}', source, bound)
        elif name != 'threshold_deg':
            raise GenomeError(f'lrf.{name}', 'missing', source)
    sampling = raw.get('sampling', 'every_period')
    if sampling not in SAMPLINGS:
        raise GenomeError('lrf.sampling', f'expected one of {", ".join(SAMPLINGS)}, got '
                          f'{sampling!r}', source)
    return SteeredLrf(sampling=str(sampling), **values)


def wall_settings_from_dict(value: object, name: str, source: str) -> WallSettings:
    """The wall estimator's settings of the decoded object ``value``, found at field ``name``
    of its file (``estimator`` here; ``controller.walls.estimator`` in a genome with the wall
    terminals): each field in its :data:`ESTIMATOR_BOUNDS`, the rest their defaults; a
    ``GenomeError`` naming ``name.field`` otherwise."""
    raw = _object({name: value}, name, source, tuple(ESTIMATOR_BOUNDS))
    values: dict[str, Any] = {}
    for key, bound in ESTIMATOR_BOUNDS.items():
        if key in raw:
            whole = key.endswith('_periods')
            number = _number(raw[key], f'{name}.{key}', source, bound, whole=whole)
            values[key] = int(number) if whole else number
    return WallSettings(**values)


def _estimator(data: Mapping[str, Any], source: str) -> WallSettings:
    return wall_settings_from_dict(data['estimator'], 'estimator', source)


def _numbers(data: Mapping[str, Any], name: str, source: str, bounds: Mapping[str, Bound], *,
             required: bool) -> dict[str, float]:
    raw = _object(data, name, source, tuple(bounds))
    found = {}
    for key, bound in bounds.items():
        if key in raw:
            found[key] = _number(raw[key], f'{name}.{key}', source, bound)
        elif required:
            raise GenomeError(f'{name}.{key}', 'missing', source)
    return found


def _plain(value: object, name: str, source: str) -> Any:
    """A deep copy of plain JSON (``provenance``), refusing anything else."""
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as error:
        raise GenomeError(name, f'must be plain JSON ({error})', source) from None


def steered_from_dict(data: object, *, source: str = '<steered>') -> SteeredGait:
    """Check a decoded steered gait's file against the format and build its value; a
    ``GenomeError`` names the field (``gait.omega``, ``lrf.sampling``, ...) and ``source``:
    a missing or different ``format``, unknown or missing fields, values of the wrong type,
    non-finite numbers, or values out of their ranges."""
    if not isinstance(data, Mapping):
        raise GenomeError('steered', f'must be a JSON object, got {_kind(data)}', source)
    if data.get('format') != STEERED_FORMAT:
        raise GenomeError('format', f'expected {STEERED_FORMAT!r}, got '
                          f'{data.get("format")!r}', source)
    unknown = sorted(str(key) for key in data if key not in _REQUIRED + _OPTIONAL)
    if unknown:
        raise GenomeError(unknown[0], f'unknown field; allowed: '
                          f'{", ".join(_REQUIRED + _OPTIONAL)}', source)
    for name in _REQUIRED:
        if name not in data:
            raise GenomeError(name, 'missing', source)
    family, gait = _gait(data, source)
    lrf = _lrf(data, source)
    estimator = _estimator(data, source)
    gains = _numbers(data, 'feedback', source, GAINS, required=True)
    levers = (_numbers(data, 'levers', source, LEVERS, required=False)
              if 'levers' in data else {})
    segment = DEFAULT_IMU_SEGMENT
    if 'imu' in data:
        imu = _object(data, 'imu', source, ('segment',))
        if 'segment' in imu:
            segment = int(_number(imu['segment'], 'imu.segment', source, Bound(
                0, RobotConfig().n_segments - 1, '', 'the IMU segment'), whole=True))
    rate = None
    if 'controller' in data:
        controller = _object(data, 'controller', source, ('max_rate_deg_s',))
        if 'max_rate_deg_s' in controller:
            low, high = MAX_RATE_LIMITS_DEG_S
            rate = _number(controller['max_rate_deg_s'], 'controller.max_rate_deg_s', source,
                           Bound(low, high, 'deg/s', 'command rate limit'))
    fitness = data.get('fitness')
    if fitness is not None:
        fitness = _number(fitness, 'fitness', source)
    reading = data.get('fitness_reading', 'displacement')
    if reading not in FITNESS_READINGS:
        raise GenomeError('fitness_reading', f'expected one of {", ".join(FITNESS_READINGS)}, '
                          f'got {reading!r}', source)
    provenance = data.get('provenance')
    if provenance is not None:
        if not isinstance(provenance, Mapping):
            raise GenomeError('provenance', f'must be an object, got {_kind(provenance)}',
                              source)
        provenance = _plain(provenance, 'provenance', source)
    return SteeredGait(gait=gait, lrf=lrf, estimator=estimator, gains=gains, levers=levers,
                       family=family, imu_segment=segment, max_rate_deg_s=rate,
                       fitness=fitness, fitness_reading=str(reading), provenance=provenance)


def load_steered(path: str | os.PathLike[str]) -> SteeredGait:
    """Read and check a steered gait's file (a ``GenomeError`` naming the file and field)."""
    from snakebot_ros.genome import read_json_file
    where = os.fspath(path)
    return steered_from_dict(read_json_file(where, what='steered gait'), source=where)


def save_steered(gait: SteeredGait, path: str | os.PathLike[str]) -> None:
    """Write a steered gait's file atomically, checked first as :func:`load_steered` reads it,
    so a file that is written reads back to an equal value."""
    data = gait.to_dict()
    steered_from_dict(data, source=os.fspath(path))
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + '\n')


class SteeredController:
    """A steered gait's controller for trials of one configuration (the controller seam,
    :class:`snakebot_ros.sim.controllers.base.Controller`). ``ablate_lrf`` blinds its range
    finders: the estimator sees nothing, and the gait runs as its feedback then has it.
    ``held_feedback`` holds the feedback ``u`` at that value whatever the estimate (the estimator
    still runs): a measurement of what the levers do (``analyze --levers``), never a controller
    file's setting."""

    kind = 'steered'

    def __init__(self, gait: SteeredGait, config: TrialConfig = TrialConfig(), *,
                 ablate_lrf: bool = False, held_feedback: float | None = None) -> None:
        if held_feedback is not None and not -1.0 <= held_feedback <= 1.0:
            raise ValueError(f'held feedback {held_feedback}: the feedback lies in [-1, 1]')
        self.held_feedback = held_feedback
        robot = config.robot
        if gait.imu_segment >= robot.n_segments:
            raise ValueError(f'imu.segment: the robot has {robot.n_segments} segments')
        self.gait = gait
        self.n_joints = nj = robot.n_joints
        self.n_segments = robot.n_segments
        self.limit_rad = robot.joint_limit_rad
        self.period_s = config.period_s
        self.ablate_lrf = ablate_lrf
        self.mounting = LrfMounting.from_genes(gait.lrf.orientation_deg, gait.lrf.range_cm,
                                               robot.radius_m)
        self.imu_segment: int | None = gait.imu_segment
        self.held_sampling = gait.lrf.sampling == 'held'
        self.sampler = SampleAndHold(robot.n_segments, math.radians(gait.lrf.threshold_deg))
        self.estimator = WallEstimator(gait.estimator, self.mounting, robot, gait.imu_segment,
                                       config.period_s)
        family = _family(gait.family)
        c = family.coefficients(gait.gait)
        joints = np.arange(1, nj + 1, dtype=np.float64)
        self._omega, self._phi = float(c['omega']), float(c['phi'])
        self._wave_i = c['k'] * joints
        self._lift_amp = c['a_h0'] + c['a_h1'] * joints
        self._bend_amp = c['a_v0'] + c['a_v1'] * joints
        self._offset_h, self._offset_v = float(c['offset_h']), float(c['offset_v'])
        self._taper = (joints - c['middle_joint']) / c['half_body']
        self._k_e, self._k_psi = float(gait.gains['k_e']), float(gait.gains['k_psi'])
        self._levers = {name: gait.lever(name) for name in LEVERS}
        self.limiter = (None if gait.max_rate_deg_s is None else
                        RateLimiter(2 * nj, gait.max_rate_deg_s))
        self.reset()

    @property
    def reads(self) -> frozenset[str]:
        """The IMU always; the range finders unless ablated."""
        return frozenset({'imu'}) if self.ablate_lrf else frozenset({'lrf', 'imu'})

    @property
    def held_lrf(self) -> np.ndarray:
        """The 15 readings the estimator holds: the last ones taken (held sampling) or this
        period's (every period). Metres, ``+inf`` for nothing."""
        return self._held

    def reset(self) -> None:
        """Start a new trial: no readings, no walls, the rate limit from the rest pose."""
        self.sampler.reset()
        self.estimator.reset()
        if self.limiter is not None:
            self.limiter.reset()
        self._wanted: np.ndarray | None = None
        self._held = np.full(self.n_segments, np.inf)
        self.fired = np.zeros(self.n_segments, dtype=bool)
        self.estimate: WallEstimate | None = None
        """The estimator's output of the last step."""
        self.u = 0.0
        """The feedback of the last step, in [-1, 1]."""

    def lrf_wanted(self, joint_angles_rad: np.ndarray) -> np.ndarray | None:
        """Held sampling: the sensors that fire this period; every period: all (None)."""
        if not self.held_sampling:
            return None
        self._wanted = self.sampler.fire(joint_angles_rad[:self.n_joints])
        return self._wanted

    def step(self, obs: Observation, out: np.ndarray | None = None) -> np.ndarray:
        """The 28 commands of the period: the gait at ``obs.time_s`` with its levers moved by
        the feedback on this period's wall estimate. Radians."""
        if obs.imu is None:
            raise ValueError('a steered gait needs the IMU reading of its segment')
        n = self.n_segments
        raw = (np.full(n, np.inf) if self.ablate_lrf or 'lrf' not in self.reads
               else gate_range(obs.raw_lrf, self.mounting.range_m))
        if self.held_sampling:
            fired, self._wanted = self._wanted, None
            if fired is None:
                fired = self.sampler.fire(obs.joint_angles[:self.n_joints])
            new = np.where(fired, raw, np.nan)
            if fired.any():
                self.sampler.hold(fired, raw[fired])
            self._held = self.sampler.held_m
        else:
            fired = np.ones(n, dtype=bool)
            new = raw
            self._held = raw
        self.fired = fired
        estimate = self.estimator.update(obs.k, obs.joint_angles, new, obs.imu.orientation)
        self.estimate = estimate
        u = (math.tanh(self._k_e * estimate.offset_m / OFFSET_SCALE_M
                       + self._k_psi * estimate.heading_rad / HEADING_SCALE_RAD)
             if self.held_feedback is None else self.held_feedback)
        self.u = u
        return self.commands(obs.time_s, u, out)

    def commands(self, time_s: float, u: float, out: np.ndarray | None = None) -> np.ndarray:
        """The 28 commands at ``time_s`` seconds for a feedback ``u`` (clipped, then
        rate-limited over one period); written into ``out`` if given. Radians."""
        levers = self._levers
        wave = self._omega * time_s + self._wave_i
        lift = ((self._lift_amp + levers['lift_taper'] * u * self._taper)
                * np.cos(wave + self._phi + levers['phase'] * u) + self._offset_h)
        bend = ((self._bend_amp + levers['taper'] * u * self._taper) * np.sin(wave)
                + self._offset_v + levers['arc'] * u)
        command = np.empty(2 * self.n_joints) if out is None else out
        nj = self.n_joints
        command[:nj] = clip_command(lift, self.limit_rad)
        command[nj:] = clip_command(bend, self.limit_rad)
        if self.limiter is not None:
            command[:] = self.limiter.limit(command, self.period_s)
        return command
