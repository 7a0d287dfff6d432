"""The physics watchdog: tells a blow-up from locomotion, period by period (SPEC section 5).

Evolution rewards distance by any means, and a solver explosion that flings the body is the
easiest distance there is. A trial therefore ends, scored 0 with the reason, as soon as the state
is not believable: a non-finite position, a segment far out of the scene or sunk through the
ground, the centre of mass moving faster than a servo-driven body can move it or rising above the
walls, or a sphere centre beyond the outer face of a wall (it can only get there through or over
it). The offline trial, the ROS simulation node and the analysis all use this one definition.
"""
from __future__ import annotations

import math

import numpy as np

from snakebot_ros.scene import Scene

MAX_EXCURSION_M = 100.0
"""A segment farther than this from the origin along any axis has left the scene. Metres."""
MIN_HEIGHT_M = -1.0
"""A segment centre below this has sunk through the ground. Metres."""
MAX_COM_SPEED_M_S = 3.0
"""Fastest believable speed of the centre of mass over one control period, in the ground plane.
Servos limited to 100 °/s move the tip of a 69 cm body at most about 1.2 m/s about a joint;
hand-made gaits peak near 1 m/s and clearing the corridor in 20 s needs 0.24 m/s. m/s."""
MAX_COM_HEIGHT_M = 0.3
"""Highest believable centre of mass: a body on the ground (centre of mass at 3 cm) that lifts
some segments stays far below this; above it the whole bot is above the 20 cm walls. Metres."""


class WallFaces:
    """The outer faces of a scene's walls, for finding sphere centres beyond them."""

    def __init__(self, scene: Scene) -> None:
        def table(side: str) -> np.ndarray:
            rows = []
            for box in scene.boxes:
                if box.side != side:
                    continue
                (cx, cy, _), (hx, hy, _) = box.centre_m, box.half_extents_m
                if side == 'back':  # spans Y, outer face at low X
                    rows.append((cy - hy, cy + hy, cx - hx))
                else:  # spans X; outer face at high Y (left) or low Y (right)
                    rows.append((cx - hx, cx + hx, cy + hy if side == 'left' else cy - hy))
            return np.array(rows, dtype=float).reshape(-1, 3)

        self._left, self._right, self._back = table('left'), table('right'), table('back')

    def beyond(self, positions: np.ndarray) -> np.ndarray:
        """For positions (..., n, 3), whether any centre is beyond an outer face: bool (...)."""
        x = positions[..., :, 0, None]
        y = positions[..., :, 1, None]
        out = np.zeros(positions.shape[:-2], dtype=bool)
        for faces, along, across, sign in ((self._left, x, y, 1.0), (self._right, x, y, -1.0),
                                           (self._back, y, x, -1.0)):
            if len(faces):
                inside = (along >= faces[:, 0]) & (along <= faces[:, 1])
                out |= (inside & (sign * (across - faces[:, 2]) > 0)).any(axis=(-1, -2))
        return out


WALL_REASON = 'implausible physics: a segment passed through or over a wall'


class Watchdog:
    """Checks each new state of one trial; :meth:`check` returns why it is a blow-up, or ''.

    :meth:`check` is cheap enough for every period of the offline trial, which looks for
    segments beyond the walls once over the whole trace afterwards (:meth:`first_beyond_walls`);
    :meth:`check_walls` does the same for a single state, for a loop that keeps no trace.
    """

    def __init__(self, scene: Scene, period_s: float, start_positions: np.ndarray) -> None:
        self._faces = WallFaces(scene) if scene.boxes else None
        self._period_s = period_s
        self._n = len(start_positions)
        self._com = np.add.reduce(start_positions, axis=0) / self._n

    @property
    def com(self) -> np.ndarray:
        """Centre of mass of the last state checked. Metres."""
        return self._com

    def check(self, positions: np.ndarray) -> str:
        """The reason ``positions`` (n, 3), one period after the last state, is not physics."""
        # NaN fails the comparison too, so one reduction covers the common case's first test.
        if not np.abs(positions).max() <= MAX_EXCURSION_M:
            if not np.isfinite(positions).all():
                return 'non-finite segment position'
            return 'a segment left the scene'
        if positions[:, 2].min() < MIN_HEIGHT_M:
            return 'a segment sank through the ground'
        com = np.add.reduce(positions, axis=0) / self._n  # = positions.mean(axis=0), faster
        speed = math.hypot(com[0] - self._com[0], com[1] - self._com[1]) / self._period_s
        self._com = com
        if speed > MAX_COM_SPEED_M_S:
            return (f'implausible physics: centre of mass at {speed:.1f} m/s (more than '
                    f'{MAX_COM_SPEED_M_S:g} m/s)')
        if com[2] > MAX_COM_HEIGHT_M:
            return (f'implausible physics: centre of mass {com[2]:.2f} m above the ground (more '
                    f'than {MAX_COM_HEIGHT_M:g} m)')
        return ''

    def first_failure(self, positions: np.ndarray) -> tuple[int, str]:
        """The first of the states (K, n, 3) that :meth:`check` refuses, and why: states one
        period apart, the first one period after the last state checked; ``(-1, '')`` if none.

        The same tests as :meth:`check`, for a whole trace at once: the offline trial only
        guards each period against non-finite or runaway positions and leaves the rest to this.
        """
        if not len(positions):
            return -1, ''
        com = np.add.reduce(positions, axis=1) / self._n
        before = np.vstack([self._com[None], com[:-1]])
        speed = np.hypot(com[:, 0] - before[:, 0], com[:, 1] - before[:, 1]) / self._period_s
        bad = ~(np.abs(positions).max(axis=(1, 2)) <= MAX_EXCURSION_M)
        bad |= positions[:, :, 2].min(axis=1) < MIN_HEIGHT_M
        bad |= (speed > MAX_COM_SPEED_M_S) | (com[:, 2] > MAX_COM_HEIGHT_M)
        found = np.flatnonzero(bad)
        if not found.size:
            return -1, ''
        first = int(found[0])
        self._com = before[first]
        return first, self.check(positions[first]) or 'implausible physics'

    def check_walls(self, positions: np.ndarray) -> str:
        """The reason one state (n, 3) is not physics because of the walls, or ''."""
        if self._faces is not None and self._faces.beyond(positions):
            return WALL_REASON
        return ''

    def first_beyond_walls(self, positions: np.ndarray) -> int:
        """Index of the first state in (K, n, 3) with a segment beyond a wall, or -1."""
        if self._faces is None or not len(positions):
            return -1
        beyond = np.flatnonzero(self._faces.beyond(positions))
        return int(beyond[0]) if beyond.size else -1
