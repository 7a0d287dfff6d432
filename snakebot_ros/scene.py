"""Scenes: the corridor of the paper, an open plane, or any layout in a JSON file (SPEC section 4).

A scene file describes walls in units of the robot's tip-to-tip length L, so the same file fits a
longer or shorter robot. :func:`load_scene` turns it into metric boxes the physics engine builds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.files import read_data_file, shipped_names

SCENE_FORMAT = 'snakebot-scene/1'
SIDES = ('left', 'right', 'back')
"""Wall sides: left is +Y (to the left of a bot moving along +X), right is -Y, back closes -X."""
BUILTIN_SCENES = shipped_names('scenes')
"""The shipped scenes, by name: the files in ``snakebot_ros/data/scenes/``."""


class SceneError(ValueError):
    """A scene file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Box:
    """One immobile wall box."""

    centre_m: tuple[float, float, float]
    """Centre in the world. Metres."""
    half_extents_m: tuple[float, float, float]
    """Half sizes along X, Y, Z. Metres."""
    side: str
    """Which wall it belongs to: one of :data:`SIDES`."""


@dataclass(frozen=True)
class Terrain:
    """Rough ground: a height field over a rectangle, on top of the flat ground."""

    x_range_m: tuple[float, float]
    """Extent along X. Metres."""
    y_range_m: tuple[float, float]
    """Extent along Y. Metres."""
    shape: tuple[int, int]
    """Grid points along Y (rows) and X (columns)."""
    heights_m: tuple[float, ...]
    """Height of every grid point above the flat ground, row by row (row 0 at the lowest Y,
    column 0 at the lowest X). Metres."""

    def grid(self) -> np.ndarray:
        """The heights as a (rows, columns) array. Metres."""
        return np.array(self.heights_m, dtype=float).reshape(self.shape)


def make_terrain(*, x_range_m: tuple[float, float], y_range_m: tuple[float, float],
                 cell_m: float, amplitude_m: float, seed: int,
                 flat_start_m: float) -> Terrain:
    """Random bumps up to ``amplitude_m`` on a ``cell_m`` grid (smoothed over 3 x 3 cells),
    flat within ``flat_start_m`` of the origin so the bot starts on level ground."""
    nx = max(2, int(round((x_range_m[1] - x_range_m[0]) / cell_m)) + 1)
    ny = max(2, int(round((y_range_m[1] - y_range_m[0]) / cell_m)) + 1)
    rng = np.random.default_rng(seed)
    raw = rng.uniform(0.0, 1.0, (ny + 2, nx + 2))
    smooth = np.zeros((ny, nx))
    for i in range(3):
        for j in range(3):
            smooth += raw[i:i + ny, j:j + nx] / 9.0
    smooth = (smooth - smooth.min()) / max(float(np.ptp(smooth)), 1e-12)
    x = np.linspace(*x_range_m, nx)
    y = np.linspace(*y_range_m, ny)
    distance = np.hypot(*np.meshgrid(x, y))
    ramp = np.clip((distance - flat_start_m) / max(cell_m * 2, 1e-9), 0.0, 1.0)
    heights = amplitude_m * smooth * ramp
    return Terrain(x_range_m=(float(x[0]), float(x[-1])), y_range_m=(float(y[0]), float(y[-1])),
                   shape=(ny, nx), heights_m=tuple(float(h) for h in heights.ravel()))


@dataclass(frozen=True)
class Scene:
    """A metric scene ready to build."""

    name: str
    boxes: tuple[Box, ...]
    goal_distance_m: float
    """Displacement that earns fitness 150 (7 L for the paper's corridor). Metres."""
    planar_fitness: bool
    """True: fitness counts planar displacement (open plane); False: displacement along +X."""
    corridor: tuple[tuple[float, float, float, float], ...] = ()
    """For drawing: (x_start, x_end, y_right_face, y_left_face) of every wall pair. Metres."""
    wall_friction: float | None = None
    """Coulomb friction of the walls; None: the robot's (0.5, as the ground's)."""
    terrain: Terrain | None = None
    """Rough ground on top of the flat one; None: flat ground only."""

    def goal_words(self, length_m: float,
                   fitness_reading: str = 'displacement') -> tuple[str, str]:
        """What fitness 150 stands for here (a robot ``length_m`` long) by ``fitness_reading``,
        and the label of the line that says whether a trial got there (by its displacement,
        whatever the reading): the end of a corridor, or a displacement in units of L in a
        scene without walls or scored in the plane; by the path reading, a path that long."""
        goal = f'{self.goal_distance_m / length_m:.3g} L'
        if fitness_reading == 'path':
            return (f'a path of {goal}', 'reached end' if self.corridor and
                    not self.planar_fitness else f'reached {goal}')
        if self.corridor and not self.planar_fitness:
            return 'end of the corridor', 'reached end'
        return (f'{goal} of {"planar displacement" if self.planar_fitness else "travel along +X"}',
                f'reached {goal}')


def _number(data: dict[str, Any], key: str, where: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(f'{where}.{key}: expected a finite number, got {value!r}')
    return float(value)


def scene_from_dict(data: object, *, length_m: float, source: str = '<scene>') -> Scene:
    """Build a metric :class:`Scene` from parsed scene JSON, for a robot of length ``length_m``.

    Wall pairs are given in units of L as ``x_start``, ``x_end`` (along the corridor), ``width``
    (between inner faces) and ``offset`` (Y of the corridor's centre line); ``back_wall_x`` closes
    the start end. Raises :class:`SceneError` naming ``source`` and the field on bad input.
    """
    if not isinstance(data, dict):
        raise SceneError(f'{source}: a scene file must hold a JSON object')
    if data.get('format') != SCENE_FORMAT:
        raise SceneError(f'{source}: format: expected {SCENE_FORMAT!r}, '
                         f'got {data.get("format")!r}')
    name = str(data.get('name', Path(source).stem))
    goal = _number(data, 'goal_distance', source) * length_m
    if goal <= 0:
        raise SceneError(f'{source}.goal_distance: must be positive')
    planar = data.get('fitness', 'x') == 'planar'
    wall = data.get('wall', {})
    height = _number(wall, 'height_m', f'{source}.wall') if wall else 0.2
    thick = _number(wall, 'thickness_m', f'{source}.wall') if wall else 0.1
    boxes: list[Box] = []
    drawn: list[tuple[float, float, float, float]] = []
    pairs = data.get('pairs', [])
    if not isinstance(pairs, list):
        raise SceneError(f'{source}.pairs: expected a list')
    for k, pair in enumerate(pairs):
        where = f'{source}.pairs[{k}]'
        if not isinstance(pair, dict):
            raise SceneError(f'{where}: expected an object')
        x0, x1 = (_number(pair, key, where) * length_m for key in ('x_start', 'x_end'))
        width = _number(pair, 'width', where) * length_m
        offset = _number(pair, 'offset', where) * length_m
        if x1 <= x0 or width <= 0:
            raise SceneError(f'{where}: needs x_end > x_start and a positive width')
        right_face, left_face = offset - width / 2, offset + width / 2
        cx, hx = (x0 + x1) / 2, (x1 - x0) / 2
        boxes.append(Box((cx, left_face + thick / 2, height / 2), (hx, thick / 2, height / 2),
                         'left'))
        boxes.append(Box((cx, right_face - thick / 2, height / 2), (hx, thick / 2, height / 2),
                         'right'))
        drawn.append((x0, x1, right_face, left_face))
    if 'back_wall_x' in data and drawn:
        xb = _number(data, 'back_wall_x', source) * length_m
        y_lo = min(d[2] for d in drawn) - thick
        y_hi = max(d[3] for d in drawn) + thick
        boxes.append(Box((xb - thick / 2, (y_lo + y_hi) / 2, height / 2),
                         (thick / 2, (y_hi - y_lo) / 2, height / 2), 'back'))
    wall_friction = None
    if 'wall_friction' in data:
        wall_friction = _number(data, 'wall_friction', source)
        if wall_friction < 0:
            raise SceneError(f'{source}.wall_friction: must not be negative')
    terrain = None
    if 'terrain' in data:
        spec = data['terrain']
        where = f'{source}.terrain'
        if not isinstance(spec, dict):
            raise SceneError(f'{where}: expected an object')
        ranges = []
        for key in ('x_range', 'y_range'):
            value = spec.get(key)
            if not (isinstance(value, list) and len(value) == 2):
                raise SceneError(f'{where}.{key}: expected [low, high] in units of L')
            low, high = (_number({'v': v}, 'v', f'{where}.{key}') * length_m for v in value)
            if high <= low:
                raise SceneError(f'{where}.{key}: high must exceed low')
            ranges.append((low, high))
        cell = _number(spec, 'cell_m', where)
        amplitude = _number(spec, 'amplitude_m', where)
        if not 0.005 <= cell <= 1.0 or not 0.0 <= amplitude <= 0.1:
            raise SceneError(f'{where}: needs 0.005 <= cell_m <= 1 and 0 <= amplitude_m <= 0.1')
        seed = spec.get('seed', 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise SceneError(f'{where}.seed: expected a non-negative integer')
        flat = _number(spec, 'flat_start_m', where) if 'flat_start_m' in spec else 0.45
        terrain = make_terrain(x_range_m=ranges[0], y_range_m=ranges[1], cell_m=cell,
                               amplitude_m=amplitude, seed=seed, flat_start_m=flat)
    return Scene(name=name, boxes=tuple(boxes), goal_distance_m=goal, planar_fitness=planar,
                 corridor=tuple(drawn), wall_friction=wall_friction, terrain=terrain)


def load_scene(name_or_path: str | Path, *, length_m: float) -> Scene:
    """Load a shipped scene (one of :data:`BUILTIN_SCENES`: ``corridor``, ``open``, ...) or a
    scene JSON file by path; an unknown name is a :class:`SceneError` listing the shipped ones."""
    data, text_source = read_data_file(name_or_path, folder='scenes', builtin=BUILTIN_SCENES,
                                       what='scene', error=SceneError)
    return scene_from_dict(data, length_m=length_m, source=text_source)


def with_width_scale(scene: Scene, scale: float, *, from_pair: int = 0) -> Scene:
    """``scene`` with every wall pair from the ``from_pair``-th on (0: all of them) ``scale``
    times as wide about its centre line (the back wall stretched to match); the same scene when
    ``scale`` is 1 or it has no pairs."""
    if scale == 1.0 or not scene.corridor:
        return scene
    boxes = list(scene.boxes)
    drawn = []
    for k, (x0, x1, right_face, left_face) in enumerate(scene.corridor):
        if k < from_pair:
            drawn.append((x0, x1, right_face, left_face))
            continue
        centre, half = (left_face + right_face) / 2, (left_face - right_face) / 2
        shift = half * (scale - 1.0)
        for index, sign in ((2 * k, 1.0), (2 * k + 1, -1.0)):  # left, then right, per pair
            box = boxes[index]
            cx, cy, cz = box.centre_m
            boxes[index] = Box((cx, cy + sign * shift, cz), box.half_extents_m, box.side)
        drawn.append((x0, x1, centre - half * scale, centre + half * scale))
    for index, box in enumerate(boxes):
        if box.side == 'back' and scale > 1.0:  # still closes the wider corridor
            (cx, cy, cz), (hx, hy, hz) = box.centre_m, box.half_extents_m
            boxes[index] = Box((cx, cy, cz), (hx, hy * scale, hz), 'back')
    return replace(scene, boxes=tuple(boxes), corridor=tuple(drawn))


def with_bend_scale(scene: Scene, scale: float) -> Scene:
    """``scene`` with its corridor's bend ``scale`` times as large: every wall pair moved across
    so that its centre line's Y is ``scale`` times the scene's (0: a straight corridor; -1: the
    bend mirrored), the back wall stretched to close it; the same scene when ``scale`` is 1 or
    it has no pairs."""
    if scale == 1.0 or not scene.corridor:
        return scene
    boxes = list(scene.boxes)
    drawn = []
    for k, (x0, x1, right_face, left_face) in enumerate(scene.corridor):
        shift = (left_face + right_face) / 2 * (scale - 1.0)
        for index in (2 * k, 2 * k + 1):  # left, then right, per pair
            box = boxes[index]
            cx, cy, cz = box.centre_m
            boxes[index] = Box((cx, cy + shift, cz), box.half_extents_m, box.side)
        drawn.append((x0, x1, right_face + shift, left_face + shift))
    thick = 2 * boxes[0].half_extents_m[1]
    y_lo = min(pair[2] for pair in drawn) - thick
    y_hi = max(pair[3] for pair in drawn) + thick
    for index, box in enumerate(boxes):
        if box.side == 'back':
            (cx, _, cz), (hx, _, hz) = box.centre_m, box.half_extents_m
            boxes[index] = Box((cx, (y_lo + y_hi) / 2, cz), (hx, (y_hi - y_lo) / 2, hz), 'back')
    return replace(scene, boxes=tuple(boxes), corridor=tuple(drawn))
