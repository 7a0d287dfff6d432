"""Numbers of one trial, pure functions of its :class:`~snakebot_ros.sim.trial.Trace`.

The same functions serve a trial simulated here and one read back from a bag, so a figure or a
summary never depends on where the trace came from. Fitness and contact counts reuse the
trial's own definitions (:mod:`snakebot_ros.sim.fitness`, :func:`contact_events`), so a summary
made from a bag equals what ``evaluate`` printed for the same trial.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from snakebot_ros.scene import SIDES, Scene
from snakebot_ros.sim.fitness import (REACHED_FITNESS, displacement_m, fitness, path_fitness,
                                      path_length_m)
from snakebot_ros.sim.trial import Trace, contact_events
from snakebot_ros.sim.watchdog import MAX_COM_HEIGHT_M, MAX_COM_SPEED_M_S, WallFaces

TRACKED_SEGMENTS = (1, 7, 13)
"""Segments the paper follows in Figure 7: next to the head, the centre, next to the tail
(0-based, head = 0, so these are the paper's #1, #7 and #13)."""
PAPER_INSTANTS_S = (5.05, 10.0, 13.0, 20.0)
"""The paper's four principal instants of its 20 s trial (Figure 7). Seconds."""
PAPER_TRIAL_S = 20.0
"""Length of the paper's trial, against which :data:`PAPER_INSTANTS_S` are scaled. Seconds."""
PEAK_HYSTERESIS = 0.25
"""Half-width of the dead band of the cycle detector, as a fraction of the angle's standard
deviation (0.18 of the amplitude of a sinusoid): wide enough that servo jitter around the mean
does not start a new cycle, narrow enough that a lopsided evolved wave still counts."""


def horizontal_column(segment: int) -> int:
    """Column of ``Trace.joint_angles`` holding the horizontal actuator that moves ``segment``.

    Joint i links segments i-1 and i, so segment i is driven by joint i; the head, which has no
    joint of its own, is given joint 1, as its sensor's trigger is (SPEC section 2).
    """
    return max(int(segment), 1) - 1


def principal_instants(trace: Trace, period_s: float) -> list[int]:
    """Period indices of the paper's four instants, scaled to the trace's length.

    A 20 s trace gets 5.05, 10, 13 and 20 s (the last one is the final period); a shorter or cut
    off trace gets the same fractions of its own length, so its figures show four poses too.
    """
    count = len(trace.time_s)
    if count == 0:
        return []
    duration = count * period_s
    return [min(count - 1, max(0, round(t * duration / PAPER_TRIAL_S / period_s)))
            for t in PAPER_INSTANTS_S]


@dataclass(frozen=True)
class CyclePeaks:
    """The largest value of a signal in each of its complete cycles."""

    times_s: np.ndarray
    """Time of each peak. Seconds."""
    values: np.ndarray
    """Peak values, in the signal's unit (radians for joint angles)."""


def cycle_starts(values: np.ndarray, hysteresis: float = PEAK_HYSTERESIS) -> np.ndarray:
    """Indices where a cycle of ``values`` begins: upward crossings of the mean with a dead band.

    A Schmitt trigger around the mean: a cycle starts where the signal rises above
    ``mean + h`` after having been below ``mean - h``, with ``h = hysteresis × std``. A flat
    signal has no cycles.
    """
    signal = np.asarray(values, dtype=float)
    finite = signal[np.isfinite(signal)]
    if finite.size < 3:
        return np.zeros(0, dtype=int)
    centre, band = float(finite.mean()), hysteresis * float(finite.std())
    if band <= 0.0:
        return np.zeros(0, dtype=int)
    starts: list[int] = []
    armed = False
    for index, value in enumerate(signal.tolist()):
        if value < centre - band:
            armed = True
        elif value > centre + band and armed:
            starts.append(index)
            armed = False
    return np.asarray(starts, dtype=int)


def cycle_peaks(time_s: np.ndarray, values: np.ndarray,
                hysteresis: float = PEAK_HYSTERESIS) -> CyclePeaks:
    """Peak of ``values`` in every complete cycle (between two consecutive cycle starts).

    Only complete cycles count: the part before the first start and after the last one would
    report a partial wave's maximum, which is not the amplitude the paper's Figure 7e compares.
    """
    signal = np.asarray(values, dtype=float)
    times = np.asarray(time_s, dtype=float)
    starts = cycle_starts(signal, hysteresis)
    peak_times, peak_values = [], []
    for begin, end in zip(starts[:-1], starts[1:], strict=True):
        index = begin + int(np.nanargmax(signal[begin:end]))
        peak_times.append(float(times[index]))
        peak_values.append(float(signal[index]))
    return CyclePeaks(np.asarray(peak_times), np.asarray(peak_values))


def escapes(trace: Trace, scene: Scene) -> np.ndarray:
    """(K,) bool: some segment centre is beyond the outer face of a wall, within its extent."""
    return WallFaces(scene).beyond(trace.positions)


def physics_checks(trace: Trace, scene: Scene, *, period_s: float) -> dict[str, Any]:
    """Whether the trace is believable locomotion: speed, height, and staying inside the walls.

    Evolution rewards distance by any means, and a solver explosion that flings the bot is a
    great distance; these checks keep such a trial from being read as a strategy.
    """
    com = trace.com[:len(trace.time_s) + 1]
    speeds = np.linalg.norm(np.diff(com[:, :2], axis=0), axis=1) / period_s
    max_speed = float(speeds.max()) if speeds.size else 0.0
    max_height = float(com[:, 2].max()) if com.size else 0.0
    escaped = escapes(trace, scene)
    reasons = []
    if max_speed > MAX_COM_SPEED_M_S:
        at = float(trace.time_s[int(np.argmax(speeds))])
        reasons.append(f'centre of mass at {max_speed:.1f} m/s at t = {at:.2f} s (more than '
                       f'{MAX_COM_SPEED_M_S:g} m/s)')
    if max_height > MAX_COM_HEIGHT_M:
        at = float(trace.time_s[min(int(np.argmax(com[:, 2])), len(trace.time_s) - 1)])
        reasons.append(f'centre of mass {max_height:.2f} m above the ground at t = {at:.2f} s '
                       f'(more than {MAX_COM_HEIGHT_M:g} m)')
    if escaped.any():
        at = float(trace.time_s[int(np.argmax(escaped))])
        reasons.append(f'a segment passed through or over a wall at t = {at:.2f} s')
    return {'plausible': not reasons, 'reasons': reasons, 'max_com_speed_m_s': max_speed,
            'max_com_height_m': max_height,
            'escaped_at_s': float(trace.time_s[int(np.argmax(escaped))])
            if escaped.any() else None}


def _finite_mean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else None


def lrf_summary(trace: Trace, segment: int) -> dict[str, Any]:
    """What one segment's sensor saw: how often it fired, how often a ray hit, mean distances."""
    raw, held = trace.raw_lrf[:, segment], trace.held_lrf[:, segment]
    mean_raw, mean_held = _finite_mean(raw), _finite_mean(held)
    return {
        'fired': int(trace.fired[:, segment].sum()),
        'hit_fraction': float(np.isfinite(raw).mean()) if raw.size else 0.0,
        'mean_raw_cm': None if mean_raw is None else 100.0 * mean_raw,
        'mean_held_cm': None if mean_held is None else 100.0 * mean_held,
    }


def peaks_summary(trace: Trace, segment: int) -> dict[str, Any]:
    """Per-cycle peaks of the horizontal angle driving ``segment``, in degrees."""
    peaks = cycle_peaks(trace.time_s, trace.joint_angles[:, horizontal_column(segment)])
    degrees = np.degrees(peaks.values)
    return {
        'joint': horizontal_column(segment) + 1,
        'cycles': int(degrees.size),
        'mean_peak_deg': float(degrees.mean()) if degrees.size else None,
        'peak_times_s': peaks.times_s.tolist(),
        'peaks_deg': degrees.tolist(),
    }


def trial_summary(trace: Trace, scene: Scene, *, period_s: float,
                  complete: bool = True, fitness_reading: str = 'displacement') -> dict[str, Any]:
    """Summary of a trace: fitness (by ``fitness_reading``, both readings beside it),
    distance, path length, reached end, wall contacts, sensing, peaks.

    ``complete`` is False for a trial cut off before its end (a partial bag): its fitness is
    then what the bot had achieved when the recording stopped.
    """
    periods = len(trace.time_s)
    last = min(periods, len(trace.com) - 1)
    start, end = trace.com[0], trace.com[last]
    score = fitness(start, end, goal_distance_m=scene.goal_distance_m,
                    planar=scene.planar_fitness)
    # The trace's centre of mass is sampled as the trial's is: the same path reading.
    samples = trace.com[:last + 1]
    along = path_fitness(samples, goal_distance_m=scene.goal_distance_m)
    distance = displacement_m(start, end, planar=scene.planar_fitness)
    events = contact_events(trace.contacts) if periods else {side: 0 for side in SIDES}
    touching = np.asarray(trace.contacts.any(axis=1), dtype=bool)
    duration = periods * period_s
    return {
        'fitness': float(along if fitness_reading == 'path' else score),
        'fitness_reading': fitness_reading,
        'fitness_displacement': float(score),
        'fitness_path': float(along),
        'distance_cm': 100.0 * distance,
        'path_cm': 100.0 * path_length_m(samples),
        'reached_end': bool(score >= REACHED_FITNESS),
        'wall_contacts': int(events['left'] + events['right']),
        'wall_contacts_by_side': {side: int(events[side]) for side in SIDES},
        'contact_periods_by_side': {side: int(touching[:, j].sum())
                                    for j, side in enumerate(SIDES)},
        'periods': periods,
        'complete': bool(complete),
        'duration_s': duration,
        'speed_cm_s': 100.0 * distance / duration if duration > 0 else 0.0,
        'com_start_m': [float(v) for v in start],
        'com_end_m': [float(v) for v in end],
        'lateral_drift_cm': 100.0 * float(end[1] - start[1]),
        'scene': scene.name,
        'instants_s': [float(trace.time_s[k]) for k in principal_instants(trace, period_s)],
        'lrf': {str(s): lrf_summary(trace, s) for s in TRACKED_SEGMENTS},
        'horizontal_peaks': {str(s): peaks_summary(trace, s) for s in TRACKED_SEGMENTS},
        'physics': physics_checks(trace, scene, period_s=period_s),
    }


def json_ready(value: Any) -> Any:
    """``value`` with NaN and infinities turned into ``None``, so strict JSON can hold it."""
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
