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
