"""A rate limit on the controller's commands: what a genome with ``max_rate_deg_s`` sends.

Each control period the command of every actuator moves towards the expressions' value by at
most ``rate * dt``, from the previous command (0 rad, the rest pose, before the first). The
servos are then never asked to move faster than the rate. Past the servos' top speed (100 deg/s)
MuJoCo's DC motor and PyBullet's speed-clamped servo are two different robots, and every
optimiser finds that regime; the limit keeps gaits out of it (``studies/engine_speed_sweep.py
--max-rate``), which narrows the engines' disagreement but does not end it: waves the limit
turns into fast triangles can still part (docs/transfer-and-steering.md, "Gaits that
transfer"). The offline trial, the lockstep controller and the real-time controller share this
class, so their commands are the same floats.
"""
from __future__ import annotations

import math

import numpy as np


class RateLimiter:
    """Rate-limits a stream of command vectors of ``size`` actuators to ``max_rate_deg_s``."""

    def __init__(self, size: int, max_rate_deg_s: float) -> None:
        if not max_rate_deg_s > 0.0:
            raise ValueError(f'max_rate_deg_s: must be positive, got {max_rate_deg_s!r}')
        self.max_rate_rad_s = math.radians(max_rate_deg_s)
        self._previous = np.zeros(size)

    def reset(self) -> None:
        """Start again from the rest pose (all commands 0 rad)."""
        self._previous[:] = 0.0

    def limit(self, command: np.ndarray, dt_s: float) -> np.ndarray:
        """The command to send ``dt_s`` seconds after the previous one, given the wanted
        ``command`` (radians); also becomes the previous command. A new array."""
        step = self.max_rate_rad_s * max(dt_s, 0.0)
        previous = self._previous
        sent = previous + np.minimum(np.maximum(command - previous, -step), step)
        self._previous = sent.copy()
        return sent
