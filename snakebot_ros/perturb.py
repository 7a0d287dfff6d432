"""Perturbed worlds as data (SPEC section 8): a perturbation set is a JSON file of distributions
with units, and a seed draws one world from it, deterministically.

A real robot differs from its model by percents: in mass, friction, servo strength and speed,
sensor noise and latency, and where it starts. A gait worth keeping survives such differences, so
evaluation and evolution can score a genome over worlds drawn from a set (``evaluate
--perturb N``, ``evolver --robust K``). The shipped default set is
``snakebot_ros/data/perturbations/default.json``; a user's own file has the same form::

    {"format": "snakebot-perturbations/1", "name": "mine",
     "parameters": {"segment_mass": {"unit": "relative", "uniform": [-0.05, 0.05]}, ...}}

Each parameter names one quantity with its unit and one distribution: ``uniform: [low, high]``,
``normal: [mean, std]``, ``choice: [values...]`` or ``fixed: value``. A ``relative`` value x
scales the nominal quantity by 1 + x.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import N_JOINTS, N_SEGMENTS, RobotConfig, WorldVariation
from snakebot_ros.files import read_data_file, shipped_names

PERTURBATION_FORMAT = 'snakebot-perturbations/1'
DEFAULT_SET = 'default'
BUILTIN_SETS = shipped_names('perturbations')
"""Shipped sets, by name: the files in ``snakebot_ros/data/perturbations/`` (``default``;
``model``: the default's and the MuJoCo model's own uncertainty; ``imu``: the default's and an
imperfect IMU; ``corridors``: the imu set in corridors of other widths and bends)."""
PARAMETERS: dict[str, str] = {
    'segment_mass': 'relative',
    'ground_friction': 'relative',
    'wall_friction': 'relative',
    'servo_torque': 'relative',
    'servo_speed': 'relative',
    'lrf_noise': 'cm',
    'lrf_dropout': 'probability',
    'actuation_delay': 'periods',
    'start_x': 'cm',
    'start_y': 'cm',
    'start_heading': 'deg',
    'corridor_width': 'relative',
    'servo_stiffness': 'relative',
    'rotor_inertia': 'relative',
    'contact_softness': 'relative',
    'imu_attitude_noise': 'deg',
    'imu_yaw_drift': 'deg/s',
    'imu_gyro_noise': 'deg/s',
    'imu_gyro_bias': 'deg/s',
    'imu_accel_noise': 'm/s2',
    'imu_accel_bias': 'm/s2',
    'passage_width': 'relative',
    'corridor_bend': 'factor',
}
"""Every quantity a set may perturb, with the unit its values are in, in drawing order (new
ones go last, so that a set without them draws what it always drew). ``servo_stiffness``,
``rotor_inertia`` and ``contact_softness`` are the MuJoCo model's own uncertainty (the servo's
torque-speed slope, its rotor inertia, the contacts' softness), which PyBullet's model has no
parameter for: it ignores them. The ``imu_*`` ones are the inertial unit's errors
(``sensing.imu``): noise on the orientation (each axis) and on the rates and accelerations,
a yaw drift of the orientation, and biases drawn per axis; a set without them has a perfect
IMU, and a ``fixed`` 0 draws nothing either. ``passage_width`` scales the width of every
wall pair after the first (``corridor_width`` scales all of them, the start pair too, which
the body lying across it fills: narrowed by more than a few percent it wedges the body at
the start). ``corridor_bend`` is the factor on the
corridor's bend (the Y of each wall pair's centre line: 0 straight, -1 the other way), so
that a controller is judged over corridors of other bends than the scene file's."""
PER_AXIS = ('imu_gyro_bias', 'imu_accel_bias')
"""Parameters drawn once for each of the IMU's three axes."""
DISTRIBUTIONS = ('uniform', 'normal', 'choice', 'fixed')


class PerturbationError(ValueError):
    """A perturbation set that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution, in the parameter's unit."""

    kind: str
    values: tuple[float, ...]

    def draw(self, rng: np.random.Generator, size: int | None = None) -> Any:
        """One value (or ``size`` values) drawn with ``rng``."""
        if self.kind == 'uniform':
            return rng.uniform(self.values[0], self.values[1], size)
        if self.kind == 'normal':
            return rng.normal(self.values[0], self.values[1], size)
        if self.kind == 'choice':
            return rng.choice(np.array(self.values), size)
        return np.full(size, self.values[0]) if size is not None else self.values[0]


@dataclass(frozen=True)
class PerturbationSet:
    """A named set of distributions; :meth:`draw` makes one world from a seed."""

    name: str
    parameters: dict[str, Distribution]
    source: str = ''

    def draw(self, seed: int, robot: RobotConfig = RobotConfig()) -> WorldVariation:
        """The world of ``seed``: the same seed always gives the same world."""
        rng = np.random.default_rng([seed, 0x9E3779B9])
        values: dict[str, Any] = {}
        for name in PARAMETERS:  # a fixed order, whatever the file's
            distribution = self.parameters.get(name)
            if distribution is None:
                continue
            size = (robot.n_segments if name == 'segment_mass' else
                    3 if name in PER_AXIS else None)
            values[name] = distribution.draw(rng, size)
        return to_world(values, robot, noise_seed=seed)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON form (what the file holds)."""
        return {'format': PERTURBATION_FORMAT, 'name': self.name, 'parameters': {
            name: {'unit': PARAMETERS[name], d.kind: (list(d.values) if d.kind != 'fixed'
                                                     else d.values[0])}
            for name, d in self.parameters.items()}}


SCALED_FIELDS = {'servo_torque': 'torque_scale', 'servo_speed': 'speed_scale',
                 'corridor_width': 'corridor_width_scale',
                 'servo_stiffness': 'servo_stiffness_scale',
                 'rotor_inertia': 'rotor_inertia_scale',
                 'contact_softness': 'contact_timeconst_scale',
                 'passage_width': 'passage_width_scale'}
"""Relative parameters that scale one factor of the world (at least 0.05 of nominal)."""


def to_world(values: dict[str, Any], robot: RobotConfig, *, noise_seed: int) -> WorldVariation:
    """A world from drawn parameter values (in the parameters' units)."""
    world = WorldVariation(noise_seed=noise_seed)
    if 'segment_mass' in values:
        scales = np.maximum(1.0 + np.asarray(values['segment_mass'], dtype=float), 0.05)
        world = replace(world, segment_mass_scale=tuple(float(v) for v in scales))
    nominal_mu = robot.friction

    def friction(name: str) -> float:
        return max(0.0, nominal_mu * (1.0 + float(values[name])))

    def scale(name: str) -> float:
        return max(0.05, 1.0 + float(values[name]))

    if 'ground_friction' in values:
        world = replace(world, ground_friction=friction('ground_friction'))
    if 'wall_friction' in values:
        world = replace(world, wall_friction=friction('wall_friction'))
    scaled: dict[str, Any] = {field: scale(name) for name, field in SCALED_FIELDS.items()
                              if name in values}
    world = replace(world, **scaled)
    if 'lrf_noise' in values:
        world = replace(world, lrf_noise_m=abs(float(values['lrf_noise'])) / 100.0)
    if 'lrf_dropout' in values:
        world = replace(world, lrf_dropout=min(1.0, max(0.0, float(values['lrf_dropout']))))
    if 'actuation_delay' in values:
        world = replace(world, delay_periods=max(0, int(round(float(values['actuation_delay'])))))
    if 'start_x' in values:
        world = replace(world, start_x_m=float(values['start_x']) / 100.0)
    if 'start_y' in values:
        world = replace(world, start_y_m=float(values['start_y']) / 100.0)
    if 'start_heading' in values:
        world = replace(world, start_heading_rad=math.radians(float(values['start_heading'])))
    if 'corridor_bend' in values:
        world = replace(world, corridor_bend_scale=float(values['corridor_bend']))
    return _with_imu(world, values)


def _with_imu(world: WorldVariation, values: dict[str, Any]) -> WorldVariation:
    """``world`` with the drawn IMU errors (degrees turned into radians); a bias of 0 on every
    axis stays empty, as a perfect IMU's."""
    changes: dict[str, Any] = {}
    for name, field in (('imu_attitude_noise', 'imu_attitude_noise_rad'),
                        ('imu_gyro_noise', 'imu_gyro_noise_rad_s')):
        if name in values:
            changes[field] = math.radians(abs(float(values[name])))
    if 'imu_yaw_drift' in values:
        changes['imu_yaw_drift_rad_s'] = math.radians(float(values['imu_yaw_drift']))
    if 'imu_accel_noise' in values:
        changes['imu_accel_noise_m_s2'] = abs(float(values['imu_accel_noise']))
    for name, field, scale in (('imu_gyro_bias', 'imu_gyro_bias_rad_s', math.pi / 180.0),
                               ('imu_accel_bias', 'imu_accel_bias_m_s2', 1.0)):
        if name in values:
            bias = tuple(float(v) * scale for v in np.asarray(values[name], dtype=float))
            if any(bias):
                changes[field] = bias
    return replace(world, **changes) if changes else world


IMU_FIELDS = ('imu_attitude_noise_rad', 'imu_yaw_drift_rad_s', 'imu_gyro_noise_rad_s',
              'imu_gyro_bias_rad_s', 'imu_accel_noise_m_s2', 'imu_accel_bias_m_s2')
"""A world's IMU errors: written in its stored form only when not perfect, so that the record
of every world without them is what it always was."""
WRITTEN_WHEN_CHANGED = (*IMU_FIELDS, 'passage_width_scale', 'corridor_bend_scale')
"""Fields written only when they differ from the nominal world's (the IMU's errors, the
passage's width and the corridor's bend, added after many worlds were recorded)."""


def world_to_dict(world: WorldVariation) -> dict[str, Any]:
    """Plain JSON form of a world, for results, bags and provenance (units in the names); the
    IMU's errors and the bend only where they differ from nominal
    (:data:`WRITTEN_WHEN_CHANGED`)."""
    perfect = WorldVariation()
    return {name: (list(value) if isinstance(value, tuple) else value)
            for name, value in world.__dict__.items()
            if name not in WRITTEN_WHEN_CHANGED or value != getattr(perfect, name)}


def world_from_dict(data: Any, *, source: str) -> WorldVariation:
    """A world from its :func:`world_to_dict` form, checked field by field (``source`` names
    the file in errors, as a genome's do)."""
    if not isinstance(data, dict):
        raise PerturbationError(f'{source}: world: expected an object, got {data!r}')
    defaults = WorldVariation()
    values: dict[str, Any] = {}
    for name, value in data.items():
        where = f'{source}: world.{name}'
        if name not in WorldVariation.__dataclass_fields__:
            raise PerturbationError(f'{where}: not a field of a world')
        default = getattr(defaults, name)
        if isinstance(default, tuple):
            if not isinstance(value, list):
                raise PerturbationError(f'{where}: expected a list, got {value!r}')
            if name.endswith('_actuators'):
                values[name] = tuple(_integer(v, f'{where}[{i}]', high=2 * N_JOINTS - 1)
                                     for i, v in enumerate(value))
            elif name.endswith('_bias_rad_s') or name.endswith('_bias_m_s2'):
                if value and len(value) != 3:
                    raise PerturbationError(f'{where}: expected 3 values, one an axis, got '
                                            f'{len(value)}')
                values[name] = tuple(_number(v, f'{where}[{i}]') for i, v in enumerate(value))
            else:  # segment_mass_scale: none, or one factor a segment
                if value and len(value) != N_SEGMENTS:
                    raise PerturbationError(f'{where}: expected {N_SEGMENTS} factors, one a '
                                            f'segment, got {len(value)}')
                values[name] = tuple(_at_least(v, 0.05, f'{where}[{i}]')
                                     for i, v in enumerate(value))
        elif isinstance(default, int):
            values[name] = _integer(value, where)
        elif default is None and value is None:
            values[name] = None
        else:
            values[name] = _at_least(value, _LOWEST.get(name, 0.05), where)
        if name == 'lrf_dropout' and values[name] > 1.0:
            raise PerturbationError(f'{where}: a probability must not exceed 1, got {value!r}')
    return WorldVariation(**values)


_LOWEST = {'ground_friction': 0.0, 'wall_friction': 0.0, 'lrf_noise_m': 0.0, 'lrf_dropout': 0.0,
           'start_x_m': -math.inf, 'start_y_m': -math.inf, 'start_heading_rad': -math.inf,
           'imu_attitude_noise_rad': 0.0, 'imu_yaw_drift_rad_s': -math.inf,
           'imu_gyro_noise_rad_s': 0.0, 'imu_accel_noise_m_s2': 0.0,
           'corridor_bend_scale': -math.inf}
"""The least value of a world's quantity that :func:`to_world` can make (the scales' least
is 0.05 of nominal)."""


def _at_least(value: Any, lowest: float, where: str) -> float:
    number = _number(value, where)
    if number < lowest:
        raise PerturbationError(f'{where}: must be at least {lowest:g}, got {value!r}')
    return number


def _integer(value: Any, where: str, *, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0 \
            or (high is not None and value > high):
        span = f'0..{high}' if high is not None else 'at least 0'
        raise PerturbationError(f'{where}: expected a whole number {span}, got {value!r}')
    return value


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PerturbationError(f'{where}: expected a finite number, got {value!r}')
    return float(value)


def _distribution(entry: Any, unit: str, where: str) -> Distribution:
    if not isinstance(entry, dict):
        raise PerturbationError(f'{where}: expected an object with a unit and a distribution')
    if entry.get('unit') != unit:
        raise PerturbationError(f'{where}.unit: expected {unit!r}, got {entry.get("unit")!r}')
    kinds = [kind for kind in DISTRIBUTIONS if kind in entry]
    unknown = set(entry) - {'unit', 'description', *DISTRIBUTIONS}
    if len(kinds) != 1 or unknown:
        raise PerturbationError(f'{where}: give exactly one of {", ".join(DISTRIBUTIONS)}'
                                + (f' (unknown: {", ".join(sorted(unknown))})' if unknown else ''))
    kind = kinds[0]
    raw = entry[kind]
    if kind == 'fixed':
        values: tuple[float, ...] = (_number(raw, f'{where}.fixed'),)
    elif not isinstance(raw, list) or not raw:
        raise PerturbationError(f'{where}.{kind}: expected a list of numbers')
    else:
        values = tuple(_number(v, f'{where}.{kind}[{i}]') for i, v in enumerate(raw))
    if kind in ('uniform', 'normal') and len(values) != 2:
        raise PerturbationError(f'{where}.{kind}: expected [low, high] or [mean, std]')
    if kind == 'uniform' and values[0] > values[1]:
        raise PerturbationError(f'{where}.uniform: low {values[0]} is above high {values[1]}')
    if kind == 'normal' and values[1] < 0:
        raise PerturbationError(f'{where}.normal: the standard deviation must be >= 0')
    low = min(values) if kind != 'normal' else values[0] - 4 * values[1]
    if unit == 'relative' and low <= -1.0:
        raise PerturbationError(f'{where}: a relative change must stay above -1 (-100 %)')
    if name_needs_positive(where) and low < 0:
        raise PerturbationError(f'{where}: values must not be negative')
    if unit == 'probability' and max(values) > 1.0:
        raise PerturbationError(f'{where}: a probability must not exceed 1')
    return Distribution(kind, values)


def name_needs_positive(where: str) -> bool:
    """Whether the parameter named at the end of ``where`` cannot be negative."""
    return where.rsplit('.', 1)[-1] in ('lrf_noise', 'lrf_dropout', 'actuation_delay',
                                        'imu_attitude_noise', 'imu_gyro_noise',
                                        'imu_accel_noise')


def set_from_dict(data: Any, *, source: str) -> PerturbationSet:
    """Validate parsed JSON as a perturbation set (``PerturbationError`` naming the field)."""
    if not isinstance(data, dict):
        raise PerturbationError(f'{source}: a perturbation set must hold a JSON object')
    if data.get('format') != PERTURBATION_FORMAT:
        raise PerturbationError(f'{source}: format: expected {PERTURBATION_FORMAT!r}, got '
                                f'{data.get("format")!r}')
    parameters = data.get('parameters')
    if not isinstance(parameters, dict) or not parameters:
        raise PerturbationError(f'{source}.parameters: expected an object of at least one '
                                'parameter')
    unknown = sorted(set(parameters) - set(PARAMETERS))
    if unknown:
        raise PerturbationError(f'{source}.parameters: unknown parameter {unknown[0]!r}; known: '
                                f'{", ".join(PARAMETERS)}')
    return PerturbationSet(
        name=str(data.get('name', Path(source).stem)),
        parameters={name: _distribution(entry, PARAMETERS[name], f'{source}.parameters.{name}')
                    for name, entry in parameters.items()},
        source=source)


def load_perturbation_set(name_or_path: str | Path = DEFAULT_SET) -> PerturbationSet:
    """A shipped set (one of :data:`BUILTIN_SETS`: ``default``, ``model``) or a
    perturbation-set JSON file by path; an unknown name lists the shipped ones."""
    data, source = read_data_file(name_or_path, folder='perturbations', builtin=BUILTIN_SETS,
                                  what='perturbation set', error=PerturbationError)
    return set_from_dict(data, source=source)


def world_seeds(seed: int, count: int) -> list[int]:
    """The seeds of ``count`` worlds for a base ``seed``: ``seed * 1000 + i``."""
    return [seed * 1000 + i for i in range(count)]
