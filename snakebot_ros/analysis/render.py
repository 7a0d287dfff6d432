"""Pictures of the robot itself: PyBullet's CPU renderer on a recorded trace.

The renderer builds its own PyBullet ``DIRECT`` client holding only visual shapes: the ground,
the scene's walls and one sphere per segment, placed at the positions the trace recorded. It
never simulates, so a bag renders exactly as it was recorded, on a machine without a display
(``ER_TINY_RENDERER`` needs no OpenGL).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.physics.quiet import silenced_output, silenced_stdout
from snakebot_ros.scene import Scene
from snakebot_ros.sim.trial import Trace


with silenced_output():
    import pybullet as pb  # noqa: E402

HEAD_RGBA = (0.85, 0.15, 0.1, 1.0)
BODY_RGBA = (0.2, 0.55, 0.25, 1.0)
TAIL_RGBA = (0.1, 0.3, 0.7, 1.0)
WALL_RGBA = {'left': (0.75, 0.72, 0.65, 1.0), 'right': (0.6, 0.58, 0.52, 1.0),
             'back': (0.8, 0.8, 0.8, 1.0)}
GROUND_RGBA = (0.93, 0.93, 0.9, 1.0)
GROUND_HALF_M = 20.0
"""Half size of the visual ground slab. Metres."""


class TraceRenderer:
    """A display-free PyBullet client drawing a scene and the Snakebot at recorded poses."""

    def __init__(self, scene: Scene, *, n_segments: int, radius_m: float = 0.03) -> None:
        with silenced_stdout():
            self._client = pb.connect(pb.DIRECT)
        c = self._client
        ground = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[GROUND_HALF_M, GROUND_HALF_M,
                                                                0.005],
                                      rgbaColor=GROUND_RGBA, physicsClientId=c)
        pb.createMultiBody(0, -1, ground, basePosition=[0, 0, -0.005], physicsClientId=c)
        for box in scene.boxes:
            shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=box.half_extents_m,
                                         rgbaColor=WALL_RGBA.get(box.side, (0.7, 0.7, 0.7, 1)),
                                         physicsClientId=c)
            pb.createMultiBody(0, -1, shape, basePosition=box.centre_m, physicsClientId=c)
        self._spheres: list[int] = []
        for index in range(n_segments):
            colour = HEAD_RGBA if index == 0 else TAIL_RGBA if index == n_segments - 1 \
                else BODY_RGBA
            shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius_m, rgbaColor=colour,
                                         physicsClientId=c)
            self._spheres.append(pb.createMultiBody(0, -1, shape, physicsClientId=c))

    def pose(self, positions: np.ndarray) -> None:
        """Place the spheres at one period's recorded centres, (n, 3) metres."""
        for body, centre in zip(self._spheres, np.asarray(positions).tolist(), strict=True):
            pb.resetBasePositionAndOrientation(body, centre, [0, 0, 0, 1],
                                               physicsClientId=self._client)

    def image(self, target: Sequence[float], *, width: int = 480, height: int = 360,
              distance_m: float = 1.0, yaw_deg: float = 25.0,
              pitch_deg: float = -62.0) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 of the current pose, camera aimed at
        ``target``; yaw 0 looks along +X (the way the bot should go) with the left wall on the
        left; a positive yaw moves the camera round to the right-hand side (-Y)."""
        c = self._client
        # PyBullet's yaw 0 looks along +Y; -90 looks along +X, the corridor's direction.
        view = pb.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(target), distance=distance_m, yaw=yaw_deg - 90.0,
            pitch=pitch_deg, roll=0.0, upAxisIndex=2, physicsClientId=c)
        projection = pb.computeProjectionMatrixFOV(fov=50.0, aspect=width / height,
                                                   nearVal=0.02, farVal=30.0,
                                                   physicsClientId=c)
        _, _, rgba, _, _ = pb.getCameraImage(width, height, view, projection,
                                             renderer=pb.ER_TINY_RENDERER,
                                             lightDirection=[0.4, -0.3, 1.0],
                                             physicsClientId=c)
        pixels = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(pixels[:, :, :3])

    def close(self) -> None:
        """Disconnect the client."""
        if self._client >= 0:
            pb.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> TraceRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _target(trace: Trace, k: int) -> list[float]:
    centre = trace.positions[k].mean(axis=0)
    return [float(centre[0]), float(centre[1]), 0.03]


def render_frames(trace: Trace, scene: Scene, periods: Sequence[int], *, width: int = 480,
                  height: int = 360, radius_m: float = 0.03) -> list[np.ndarray]:
    """Pictures of the bot at the given period indices, each camera centred on the body."""
    with TraceRenderer(scene, n_segments=trace.positions.shape[1], radius_m=radius_m) as view:
        frames = []
        for k in periods:
            view.pose(trace.positions[k])
            frames.append(view.image(_target(trace, k), width=width, height=height))
    return frames


def snapshots_figure(frames: Sequence[np.ndarray], times_s: Sequence[float]) -> Any:
    """The figure of :func:`render_snapshots`, from its pictures and their times, not yet
    saved (a matplotlib ``Figure``)."""
    import matplotlib
    matplotlib.use('Agg')  # files only: no display on a build machine or in CI
    import matplotlib.pyplot as plt

    columns = max(1, min(4, len(frames)))
    rows = max(1, math.ceil(len(frames) / columns))
    # 'compressed' lays out a grid of fixed-aspect pictures with their titles inside the
    # figure (tight_layout left the titles cut at the top edge).
    figure, panels = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.6 * rows),
                                  squeeze=False, layout='compressed')
    for axes in panels.ravel():
        axes.axis('off')
    for axes, frame, time_s in zip(panels.ravel(), frames, times_s, strict=False):
        axes.imshow(frame)
        axes.set_title(f't = {time_s:.2f} s (head red, tail blue)', fontsize=8)
    return figure


def render_snapshots(trace: Trace, scene: Scene, instants: Sequence[int], png: Path, *,
                     radius_m: float = 0.03) -> Path:
    """One PNG with the rendered bot at each of ``instants`` (the paper's Figure 7a)."""
    frames = render_frames(trace, scene, instants, radius_m=radius_m)
    figure = snapshots_figure(frames, [float(trace.time_s[k]) for k in instants])
    import matplotlib.pyplot as plt
    png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png, dpi=110)
    plt.close(figure)
    return png


def render_gif(trace: Trace, scene: Scene, gif: Path, *, every: int = 4, width: int = 320,
               height: int = 240, period_s: float = 0.04, radius_m: float = 0.03) -> Path:
    """An animated GIF of the trial, one frame every ``every`` periods, played in real time."""
    from PIL import Image

    periods = list(range(0, len(trace.time_s), max(1, every)))
    if not periods:
        raise ValueError('an empty trace has nothing to animate')
    frames = render_frames(trace, scene, periods, width=width, height=height,
                           radius_m=radius_m)
    images = [Image.fromarray(frame) for frame in frames]
    gif.parent.mkdir(parents=True, exist_ok=True)
    # GIF frame times are in milliseconds; real time keeps the gait's speed readable.
    images[0].save(gif, save_all=True, append_images=images[1:],
                   duration=max(20, round(1000 * period_s * max(1, every))), loop=0,
                   optimize=False)
    return gif
