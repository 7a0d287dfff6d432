"""The controller seam: what a controller sees each control period, and what it returns.

Every controller kind (a GP genome, SPEC 3; a steered gait, SPEC 10) meets the world here, so
the period loop (:func:`snakebot_ros.sim.trial.run_trial`) never asks which kind it runs. Once a
period the loop builds an :class:`Observation` from what a robot measures (joint angles, the
range finders' raw readings, one segment's IMU; never the simulator's poses) and the
controller returns 28 servo targets. A controller declares what it reads (:attr:`Controller.
reads`), so the loop casts no ray and reads no IMU that nobody uses, and which range finders
it will use this period (:meth:`Controller.lrf_wanted`), so a sample-and-hold controller's
loop reads only the sensors that fire.

A controller file has a kind, named by its ``format`` (SPEC 10; ``docs/spec-choices.md``):
``snakebot-genome/1`` is a GP genome, ``snakebot-steered/1`` a steered gait.
:func:`read_controller` reads either into its value, :func:`make_controller` builds the
controller of a value for a trial, and :func:`load_controller` does both.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.gp.tree import GenomeError
from snakebot_ros.sensing.imu import ImuReading
from snakebot_ros.sensing.lrf import LrfMounting

if TYPE_CHECKING:
    from snakebot_ros.genome import Genome
    from snakebot_ros.sim.controllers.steered import SteeredGait

    ControllerSpec: TypeAlias = Genome | SteeredGait
    """What a controller file holds: a GP genome or a steered gait."""

READS = ('lrf', 'imu')
"""What a controller may read besides the joint angles: the range finders, the IMU."""
KINDS = {'snakebot-genome/1': 'genome', 'snakebot-steered/1': 'steered'}
"""Each controller file format and the kind it holds."""


@dataclass(frozen=True)
class Observation:
    """What the robot measured at the start of control period ``k`` (a plain value: no
    simulator object)."""

    k: int
    """Control period since the trial's start."""
    time_s: float
    """Trial time: ``k`` x the control period. Seconds."""
    joint_angles: np.ndarray
    """(28,) actual actuator angles, horizontal 1..14 then vertical 1..14. Radians."""
    raw_lrf: np.ndarray
    """(15,) raw readings, head to tail, metres from the sensor, ``+inf`` for nothing; NaN
    for a sensor not read this period (one the controller said it would not use)."""
    imu: ImuReading | None = None
    """The IMU of the controller's segment; None when the controller reads no IMU."""


class Controller(Protocol):
    """A controller of one trial: configured once, then one :meth:`step` a control period."""

    kind: str
    """The kind of controller file it runs (a value of :data:`KINDS`)."""
    mounting: LrfMounting
    """Where its range finders point and how far they see (the world casts these rays)."""
    imu_segment: int | None
    """The segment whose IMU it reads (None: none)."""

    @property
    def reads(self) -> frozenset[str]:
        """What it reads, a subset of :data:`READS`: the loop senses nothing else."""

    @property
    def held_lrf(self) -> np.ndarray:
        """(15,) the readings it holds after its last step. Metres, ``+inf`` for nothing."""

    @property
    def fired(self) -> np.ndarray:
        """(15,) bool: which sensors' readings its last step took in."""

    def reset(self) -> None:
        """Start a new trial."""

    def lrf_wanted(self, joint_angles_rad: np.ndarray) -> np.ndarray | None:
        """Which range finders this period's :meth:`step` uses (a mask; None: all), from the
        joint angles alone; asked once a period before the step, when it reads the LRF."""

    def step(self, obs: Observation, out: np.ndarray | None = None) -> np.ndarray:
        """The 28 servo targets of period ``obs.k`` (horizontal 1..14, then vertical),
        written into ``out`` if given. Radians."""


def controller_kind(data: object, source: str = '<controller>') -> str:
    """The kind of a decoded controller file, from its ``format``; a ``GenomeError`` naming
    ``format`` for anything else."""
    if not isinstance(data, Mapping):
        raise GenomeError('controller', 'must be a JSON object', source)
    if 'format' not in data:
        raise GenomeError('format', f'missing; expected one of {", ".join(KINDS)}', source)
    kind = KINDS.get(data['format']) if isinstance(data['format'], str) else None
    if kind is None:
        raise GenomeError('format', f'unknown controller kind {data["format"]!r}; expected '
                          f'one of {", ".join(KINDS)}', source)
    return kind


def controller_from_dict(data: object, *, source: str = '<controller>',
                         max_range_cm: float | None = None) -> ControllerSpec:
    """A decoded controller file of either kind, checked as its kind's reader checks it (a
    genome's LRF ranges up to ``max_range_cm``; None: the paper's body length)."""
    kind = controller_kind(data, source)
    if kind == 'genome':
        from snakebot_ros.genome import genome_from_dict
        if max_range_cm is None:
            return genome_from_dict(data, source=source)
        return genome_from_dict(data, source=source, max_range_cm=max_range_cm)
    from snakebot_ros.sim.controllers.steered import steered_from_dict
    return steered_from_dict(data, source=source)


def read_controller(path_or_dict: str | os.PathLike[str] | Mapping[str, Any], *,
                    max_range_cm: float | None = None) -> ControllerSpec:
    """The controller a file (by path) or a decoded file (a mapping) holds, of either kind; a
    ``GenomeError`` naming the file and the field for anything it refuses (a genome's LRF
    ranges up to ``max_range_cm``; None: the paper's body length)."""
    if isinstance(path_or_dict, Mapping):
        return controller_from_dict(path_or_dict, max_range_cm=max_range_cm)
    from snakebot_ros.genome import read_json_file
    where = os.fspath(path_or_dict)
    return controller_from_dict(read_json_file(where, what='controller'), source=where,
                                max_range_cm=max_range_cm)


def save_controller(spec: ControllerSpec, path: str | os.PathLike[str], *,
                    max_range_cm: float | None = None) -> None:
    """Write a controller file of either kind atomically, checked first as its reader reads
    it (a genome's LRF ranges up to ``max_range_cm``; None: the paper's body length)."""
    from snakebot_ros.genome import Genome, save_genome
    if isinstance(spec, Genome):
        if max_range_cm is None:
            save_genome(spec, path)
        else:
            save_genome(spec, path, max_range_cm=max_range_cm)
        return
    from snakebot_ros.sim.controllers.steered import save_steered
    save_steered(spec, path)


def make_controller(spec: ControllerSpec, config: TrialConfig = TrialConfig(), *,
                    ablate_lrf: bool = False) -> Controller:
    """The controller of ``spec`` for trials of ``config``; ``ablate_lrf`` blinds its range
    finders (a genome's ``lrf`` terminal held at 0; a steered gait's estimator sees nothing)."""
    from snakebot_ros.genome import Genome
    if isinstance(spec, Genome):
        from snakebot_ros.sim.controllers.genome import GenomeController
        return GenomeController(spec, config, ablate_lrf=ablate_lrf)
    from snakebot_ros.sim.controllers.steered import SteeredController, SteeredGait
    if isinstance(spec, SteeredGait):
        return SteeredController(spec, config, ablate_lrf=ablate_lrf)
    raise TypeError(f'not a controller: {type(spec).__name__}')


def load_controller(path_or_dict: str | os.PathLike[str] | Mapping[str, Any],
                    config: TrialConfig = TrialConfig(), *,
                    ablate_lrf: bool = False) -> Controller:
    """Read a controller file of either kind and build its controller for ``config``."""
    return make_controller(read_controller(path_or_dict), config, ablate_lrf=ablate_lrf)
