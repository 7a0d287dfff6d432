"""Fitness (SPEC section 5): a pure function of the recorded centre-of-mass path."""
from __future__ import annotations

import numpy as np

REACHED_FITNESS = 150.0
"""Fitness of a bot whose displacement equals the scene's goal distance (7 L) in one trial."""


def displacement_m(com_start: np.ndarray, com_end: np.ndarray, *, planar: bool) -> float:
    """Displacement of the centre of mass: along +X, or in the ground plane when ``planar``."""
    delta = np.asarray(com_end, dtype=float) - np.asarray(com_start, dtype=float)
    if planar:
        return float(np.hypot(delta[0], delta[1]))
    return float(delta[0])


def fitness(com_start: np.ndarray, com_end: np.ndarray, *, goal_distance_m: float,
            planar: bool) -> float:
    """``150 × displacement / goal distance``: 150 means the goal was reached in the trial."""
    return REACHED_FITNESS * displacement_m(com_start, com_end, planar=planar) / goal_distance_m


def centres_of_mass(positions: np.ndarray) -> np.ndarray:
    """Centre of mass of each state of equal spheres: positions (..., n, 3) to (..., 3).
    Metres. The same sum as the watchdog's, so that a live world's samples are the same
    numbers as those taken afterwards from a recorded trace."""
    positions = np.asarray(positions, dtype=float)
    return np.add.reduce(positions, axis=-2) / positions.shape[-2]


def path_length_m(com: np.ndarray) -> float:
    """Planar length of the path through the centre-of-mass samples ``com`` (K + 1, 3), taken
    at the start of each control period and after the last: the sum of the horizontal
    distances between consecutive samples. Metres; 0 for fewer than two samples."""
    samples = np.asarray(com, dtype=float)
    if len(samples) < 2:
        return 0.0
    step = np.diff(samples[:, :2], axis=0)
    return float(np.hypot(step[:, 0], step[:, 1]).sum())


def path_fitness(com: np.ndarray, *, goal_distance_m: float) -> float:
    """The ``path`` reading (SPEC 10): ``150 × path length / goal distance``, the same in the
    corridor and on the open plane; ``com`` as :func:`path_length_m` takes it."""
    return REACHED_FITNESS * path_length_m(com) / goal_distance_m
