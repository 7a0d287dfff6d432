"""Active sensing with one laser range finder per segment (SPEC section 2).

The same functions serve the offline trial and the ROS controller, so a genome senses the same way
through ROS and without it: :func:`sensor_rays` gives each sensor's ray from the segments' poses,
:func:`gate_range` applies the evolved range to raw readings, :class:`SampleAndHold` fires a sensor
on an ascending crossing of its joint's horizontal angle through the evolved threshold, and
:func:`proximity` turns held readings into the ``lrf`` terminal's values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from snakebot_ros.config import WorldVariation
    from snakebot_ros.physics.engine import PhysicsEngine

RAY_START_OFFSET_M = 1e-6
"""Rays start this far outside their own sphere so that they never report their own segment;
the offset is added back to the distance, so readings stay measured from the sphere's surface."""


@dataclass(frozen=True)
class LrfMounting:
    """Where the sensors point and how far they see (shared by all segments)."""

    orientation_rad: float
    """Angle of the sensor's axis from the segment's horizontal-actuator axis (world X at rest),
    about its longitudinal axis; positive tilts the axis towards the vertical-actuator axis
    (world +Z, up, at rest). Radians."""
    range_m: float
    """Objects farther than this from the sensor are not seen. Metres."""
    radius_m: float = 0.03
    """Radius of the segment sphere the sensor sits on. Metres."""

    @classmethod
    def from_genes(cls, orientation_deg: float, range_cm: float,
                   radius_m: float = 0.03) -> LrfMounting:
        """Mounting from a genome's ``lrf`` chromosome (degrees, centimetres)."""
        return cls(math.radians(orientation_deg), range_cm / 100.0, radius_m)


def sensor_rays(positions: np.ndarray, rotations: np.ndarray,
                mounting: LrfMounting) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(starts, ends, directions)`` of every segment's sensor ray, (n, 3) each.

    ``positions`` are sphere centres (n, 3) and ``rotations`` segment frames (n, 3, 3) whose
    columns are the horizontal-actuator, longitudinal and vertical-actuator axes. The sensor sits
    on the sphere where the plane of the two joint axes cuts it and points radially outward.
    """
    c, s = math.cos(mounting.orientation_rad), math.sin(mounting.orientation_rad)
    directions = c * rotations[:, :, 0] + s * rotations[:, :, 2]
    starts = positions + (mounting.radius_m + RAY_START_OFFSET_M) * directions
    ends = positions + (mounting.radius_m + mounting.range_m) * directions
    return starts, ends, directions


def readings_from_fractions(fractions: np.ndarray, hit: np.ndarray,
                            mounting: LrfMounting) -> np.ndarray:
    """Raw readings in metres from the surface (``+inf`` where nothing is within range).

    Readings are rounded to float32, the precision of ``sensor_msgs/LaserScan.ranges``, so the
    offline trial senses exactly what a controller receives over ROS (a 0.1 µm quantum, far
    below any real range finder's resolution).
    """
    span = mounting.range_m - RAY_START_OFFSET_M
    raw = np.where(hit, RAY_START_OFFSET_M + fractions * span, np.inf)
    return raw.astype(np.float32).astype(np.float64)


def corrupt_readings(raw_m: np.ndarray, noise_m: np.ndarray, dropped: np.ndarray,
                     range_m: float) -> np.ndarray:
    """Readings as an imperfect range finder gives them: ``noise_m`` added to each reading,
    ``dropped`` ones lost, anything then beyond the range (or below 0) read as nothing, at
    ``LaserScan``'s float32 precision. ``raw_m`` holds exact readings (``inf`` for none)."""
    noisy = np.where(dropped, np.inf, np.asarray(raw_m, dtype=float) + noise_m)
    gated = np.where(np.isfinite(noisy) & (noisy >= 0.0) & (noisy <= range_m), noisy, np.inf)
    return gated.astype(np.float32).astype(np.float64)


class ReadingNoise:
    """A world's imperfect range finders: noise and dropouts for all sensors, drawn once per
    period from the world's own stream (its noise seed), so that every loop that reads them
    (the offline trial's two, the ROS simulation's, the evidence scripts') senses alike."""

    def __init__(self, n_sensors: int, world: WorldVariation) -> None:
        self.noise_m, self.dropout = world.lrf_noise_m, world.lrf_dropout
        self.active = self.noise_m > 0.0 or self.dropout > 0.0
        self._rng = np.random.default_rng([world.noise_seed, 0x15E4])
        self.noise = np.zeros(n_sensors)
        self.dropped = np.zeros(n_sensors, dtype=bool)

    def draw(self) -> None:
        """This period's noise and dropouts (nothing is drawn for perfect sensors)."""
        if self.active:
            n = len(self.noise)
            self.noise = self._rng.normal(0.0, self.noise_m, n)
            self.dropped = self._rng.random(n) < self.dropout

    def corrupt(self, raw_m: np.ndarray, range_m: float,
                which: np.ndarray | None = None) -> np.ndarray:
        """Exact readings of the sensors ``which`` (a mask; all by default) as this period's
        imperfect range finders give them (:func:`corrupt_readings`)."""
        if not self.active:
            return raw_m
        if which is None:
            return corrupt_readings(raw_m, self.noise, self.dropped, range_m)
        return corrupt_readings(raw_m, self.noise[which], self.dropped[which], range_m)


def read_sensors(engine: PhysicsEngine, positions: np.ndarray, rotations: np.ndarray,
                 mounting: LrfMounting, noise: ReadingNoise,
                 which: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cast the rays of the sensors ``which`` (a mask; all by default) and read them as the
    range finders do: the raw readings (:func:`readings_from_fractions`, then this period's
    ``noise``) and the rays' directions."""
    if which is not None:
        positions, rotations = positions[which], rotations[which]
    starts, ends, directions = sensor_rays(positions, rotations, mounting)
    hits = engine.cast_rays(starts, ends)
    raw = readings_from_fractions(hits.fractions, hits.hit, mounting)
    return noise.corrupt(raw, mounting.range_m, which), directions


def gate_range(raw_m: np.ndarray, range_m: float) -> np.ndarray:
    """Raw readings with everything beyond ``range_m`` (or not finite) turned into ``+inf``.

    A real sensor may see farther than the evolved range; the controller applies the genome's
    range here so a robot only has to publish what its sensors measure.
    """
    raw = np.asarray(raw_m, dtype=float)
    return np.where(np.isfinite(raw) & (raw >= 0.0) & (raw <= range_m), raw, np.inf)


def trigger_joint_index(n_segments: int) -> np.ndarray:
    """For each segment i, the 0-based index of joint max(i, 1) among joints 1..n-1."""
    return np.maximum(np.arange(n_segments), 1) - 1


class SampleAndHold:
    """Threshold-gated sample-and-hold of the readings of all segments.

    The sensor of segment i fires when the actual angle of the horizontal actuator of joint
    max(i, 1) rises through the threshold (previous angle below it, current at or above it); the
    reading taken then is held until the next firing. Before a sensor first fires it holds
    "nothing" (``+inf``).
    """

    def __init__(self, n_segments: int, threshold_rad: float) -> None:
        self.threshold_rad = threshold_rad
        self._trigger = trigger_joint_index(n_segments)
        self._prev: np.ndarray | None = None
        self.held_m = np.full(n_segments, np.inf)

    def reset(self) -> None:
        """Forget the angle history and the held readings."""
        self._prev = None
        self.held_m = np.full(len(self._trigger), np.inf)

    def update(self, raw_m: np.ndarray, horizontal_angles_rad: np.ndarray) -> np.ndarray:
        """Take one period's raw readings and joint angles; return which sensors fired.

        ``horizontal_angles_rad`` holds the actual angles of the horizontal actuators of joints
        1..n-1. The held readings are in :attr:`held_m` afterwards.
        """
        fired = self.fire(horizontal_angles_rad)
        if fired.any():
            self.held_m = np.where(fired, raw_m, self.held_m)
        return fired

    def fire(self, horizontal_angles_rad: np.ndarray) -> np.ndarray:
        """Which sensors fire in this period, from the joint angles alone; the caller then
        stores their readings with :meth:`hold`. Lets a loop read only the sensors that fire,
        the only readings a held value is ever made of."""
        angles = np.asarray(horizontal_angles_rad, dtype=float)[self._trigger]
        if self._prev is None:
            fired = np.zeros(len(angles), dtype=bool)
        else:
            fired = (self._prev < self.threshold_rad) & (angles >= self.threshold_rad)
        self._prev = angles
        return fired

    def hold(self, fired: np.ndarray, raw_fired_m: np.ndarray) -> None:
        """Hold ``raw_fired_m``, the readings of the sensors ``fired`` (in segment order)."""
        held = self.held_m.copy()
        held[fired] = raw_fired_m
        self.held_m = held


def proximity(held_m: np.ndarray, range_m: float) -> np.ndarray:
    """The ``lrf`` terminal: ``1 - d / range`` in [0, 1] for a held reading d, 0 for nothing."""
    held = np.asarray(held_m, dtype=float)
    # Held readings are gated distances in [0, range] or inf; inf (and NaN) fail the test.
    return np.where(held <= range_m, 1.0 - np.fmax(held, 0.0) / range_m, 0.0)
