"""The paper's figures, drawn with matplotlib's Agg backend (files only, no display).

- :func:`plot_trajectory`: top view of the centre of mass inside the drawn corridor, with the
  body's pose at the four principal instants (Figure 7a/b);
- :func:`plot_lrf`: readings of the sensors of segments 1, 7 and 13 over time (Figure 7c);
- :func:`plot_angles`: actual horizontal angles of the same segments and their per-cycle peaks
  (Figure 7d/e);
- :func:`plot_convergence`: best fitness per generation of every run, with the 150 line
  (Figure 5).

Each function takes plain data (a trace, a scene, run statistics) and a PNG path, and returns
the path it wrote; ``trajectory_figure``, ``lrf_figure`` and ``convergence_figure`` return the
same figures unsaved, for a caller (a test) that reads what they show.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use('Agg')  # files only: no display on a build machine or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from snakebot_ros.analysis.metrics import (TRACKED_SEGMENTS, cycle_peaks,  # noqa: E402
                                           horizontal_column)
from snakebot_ros.scene import Scene  # noqa: E402
from snakebot_ros.sim.fitness import REACHED_FITNESS  # noqa: E402
from snakebot_ros.sim.trial import Trace  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from snakebot_ros.analysis.runs import RunStatistics

SEGMENT_COLOURS = {1: 'tab:red', 7: 'tab:green', 13: 'tab:blue'}
"""One colour per tracked segment, the same in every figure."""
POSE_COLOURS = ('tab:orange', 'tab:purple', 'tab:cyan', 'tab:brown')
"""Colours of the four poses of the trajectory figure."""
WALL_COLOURS = {'left': '#8c8c8c', 'right': '#5a5a5a', 'back': '#b0b0b0'}
DPI = 110


def _save(figure: plt.Figure, png: Path) -> Path:
    png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png, dpi=DPI)
    plt.close(figure)
    return png


def _mark_instants(axes: Axes, trace: Trace, instants: Sequence[int]) -> None:
    # The paper marks the principal instants by circles on the abscissa of every panel.
    times = [float(trace.time_s[k]) for k in instants]
    axes.plot(times, [0.0] * len(times), linestyle='none', marker='o', markersize=7,
              markerfacecolor='none', markeredgecolor='black', clip_on=False,
              transform=axes.get_xaxis_transform(), zorder=5)


def draw_scene(axes: Axes, scene: Scene) -> None:
    """Draw the scene's wall boxes seen from above, in metres."""
    for box in scene.boxes:
        (cx, cy, _), (hx, hy, _) = box.centre_m, box.half_extents_m
        axes.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, linewidth=0,
                                 facecolor=WALL_COLOURS.get(box.side, 'grey'), zorder=1))


def rounded(value: float, digits: int = 1) -> str:
    """``value`` for a title or a label: at most ``digits`` decimals, no trailing zeros
    (``14.6``, ``45``), never the seven significant digits a sensor gene carries."""
    text = f'{value:.{digits}f}'
    return text.rstrip('0').rstrip('.') if '.' in text else text


def x_axis_label(scene: Scene) -> str:
    """What the top view's x axis is in ``scene``: along its corridor, the direction its
    fitness counts, or only x on a plane scored in both directions."""
    if scene.corridor:
        return 'x (m): along the corridor'
    return 'x (m)' if scene.planar_fitness else 'x (m): the direction the fitness counts'


def trajectory_figure(trace: Trace, scene: Scene, instants: Sequence[int], *,
                      radius_m: float = 0.03, title: str = '') -> plt.Figure:
    """The figure of :func:`plot_trajectory`, not yet saved."""
    figure, axes = plt.subplots(figsize=(11.0, 3.8))
    draw_scene(axes, scene)
    path = trace.com[:len(trace.time_s) + 1]
    axes.plot(path[:, 0], path[:, 1], color='black', linewidth=1.3, zorder=3,
              label='centre of mass')
    axes.plot(path[0, 0], path[0, 1], marker='s', color='black', markersize=5, zorder=4,
              linestyle='none', label='start')
    poses: list[Line2D] = []
    for n, k in enumerate(instants):
        colour = POSE_COLOURS[n % len(POSE_COLOURS)]
        body = trace.positions[k]
        axes.plot(body[:, 0], body[:, 1], color=colour, linewidth=0.8, zorder=3)
        for centre in body:
            axes.add_patch(Circle((centre[0], centre[1]), radius_m, facecolor=colour,
                                  edgecolor='black', linewidth=0.3, alpha=0.75, zorder=3))
        axes.plot(body[0, 0], body[0, 1], marker='o', color='black', markersize=3, zorder=4)
        axes.plot(trace.com[k, 0], trace.com[k, 1], marker='o', markersize=8, color=colour,
                  markerfacecolor='none', markeredgecolor=colour, markeredgewidth=1.5,
                  linestyle='none', zorder=4)
        # The legend shows a pose as it is drawn: spheres of its colour on a line of it.
        poses.append(Line2D([], [], color=colour, linewidth=0.8, marker='o', markersize=6,
                            markerfacecolor=colour, markeredgecolor='black',
                            markeredgewidth=0.3, label=f'body at t = {trace.time_s[k]:.2f} s'))
    # Frame the corridor and the bot, wherever it went.
    xs = np.concatenate([path[:, 0], trace.positions[:, :, 0].ravel()])
    ys = np.concatenate([path[:, 1], trace.positions[:, :, 1].ravel()])
    for box in scene.boxes:
        xs = np.append(xs, [box.centre_m[0] - box.half_extents_m[0],
                            box.centre_m[0] + box.half_extents_m[0]])
        ys = np.append(ys, [box.centre_m[1] - box.half_extents_m[1],
                            box.centre_m[1] + box.half_extents_m[1]])
    finite_x, finite_y = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    margin = 0.05
    axes.set_xlim(finite_x.min() - margin, finite_x.max() + margin)
    axes.set_ylim(finite_y.min() - margin, finite_y.max() + margin)
    axes.set_aspect('equal')
    axes.set_xlabel(x_axis_label(scene))
    axes.set_ylabel('y (m): +y is left')
    axes.set_title(title or 'Trajectory of the centre of mass and body poses (head: black dot)')
    handles, _ = axes.get_legend_handles_labels()
    axes.legend(handles=[*handles, *poses], fontsize=7, loc='upper center',
                bbox_to_anchor=(0.5, -0.2), ncol=6)
    axes.grid(alpha=0.25)
    figure.tight_layout()
    return figure


def plot_trajectory(trace: Trace, scene: Scene, instants: Sequence[int], png: Path, *,
                    radius_m: float = 0.03, title: str = '') -> Path:
    """Top view: corridor, path of the centre of mass, body poses at ``instants`` (7a/b)."""
    return _save(trajectory_figure(trace, scene, instants, radius_m=radius_m, title=title),
                 png)


def plot_lrf(trace: Trace, instants: Sequence[int], png: Path, *, range_cm: float,
             segments: Sequence[int] = TRACKED_SEGMENTS) -> Path:
    """Readings of the sensors of ``segments`` over time (Figure 7c), as
    :func:`lrf_figure` draws them."""
    return _save(lrf_figure(trace, instants, range_cm=range_cm, segments=segments), png)


def lrf_figure(trace: Trace, instants: Sequence[int], *, range_cm: float,
               segments: Sequence[int] = TRACKED_SEGMENTS) -> plt.Figure:
    """Readings of the sensors of ``segments`` over time, not yet saved.

    The thin line is the raw reading (gaps: nothing within range); the step line is the reading
    held since the sensor last fired, which is what the controller's ``lrf`` terminal sees;
    ticks at the top mark the firings.
    """
    figure, panels = plt.subplots(len(segments), 1, sharex=True, figsize=(8.0, 6.0),
                                  squeeze=False)
    t = trace.time_s
    for axes, segment in zip(panels[:, 0], segments, strict=True):
        colour = SEGMENT_COLOURS.get(segment, 'black')
        raw = np.where(np.isfinite(trace.raw_lrf[:, segment]), trace.raw_lrf[:, segment],
                       np.nan) * 100.0
        held = np.where(np.isfinite(trace.held_lrf[:, segment]), trace.held_lrf[:, segment],
                        np.nan) * 100.0
        axes.plot(t, raw, color=colour, alpha=0.35, linewidth=0.8, label='raw')
        axes.step(t, held, where='post', color=colour, linewidth=1.5, label='held')
        fired = t[trace.fired[:, segment]]
        axes.plot(fired, np.full(fired.shape, 0.97), linestyle='none', marker='|',
                  color='black', markersize=5, transform=axes.get_xaxis_transform(),
                  label='fired')
        axes.set_ylim(0.0, range_cm * 1.05)
        axes.set_ylabel(f'LRF #{segment} (cm)')
        axes.grid(alpha=0.3)
        _mark_instants(axes, trace, instants)
    panels[0, 0].legend(fontsize=7, loc='upper right', ncol=3)
    panels[0, 0].set_title(f'Sensor readings (range {rounded(range_cm)} cm; gaps: nothing '
                           'seen)')
    panels[-1, 0].set_xlabel('time (s)')
    figure.tight_layout()
    return figure


def plot_angles(trace: Trace, instants: Sequence[int], png: Path, *,
                segments: Sequence[int] = TRACKED_SEGMENTS) -> Path:
    """Actual horizontal angles of ``segments`` (7d) and their per-cycle peaks (7e)."""
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8.0, 6.0))
    t = trace.time_s
    drawn: list[float] = []
    for segment in segments:
        colour = SEGMENT_COLOURS.get(segment, 'black')
        column = horizontal_column(segment)
        angle = trace.joint_angles[:, column]
        top.plot(t, np.degrees(angle), color=colour, linewidth=1.0,
                 label=f'#{segment} (joint {column + 1})')
        peaks = cycle_peaks(t, angle)
        bottom.plot(peaks.times_s, np.degrees(peaks.values), color=colour, marker='o',
                    markersize=3, linewidth=1.0, label=f'#{segment}')
        drawn += np.degrees(peaks.values).tolist()
    if drawn:
        # At least 5 degrees of axis: differences of hundredths of a degree (servo ripple)
        # would otherwise fill the panel and look like differential steering.
        middle, half = (max(drawn) + min(drawn)) / 2, max(2.5, (max(drawn) - min(drawn)) * 0.6)
        bottom.set_ylim(middle - half, middle + half)
    top.set_ylabel('horizontal angle (deg)')
    top.set_title('(d) actual angle of the horizontal actuators')
    bottom.set_ylabel('peak per cycle (deg)')
    bottom.set_title('(e) peak value of each cycle')
    bottom.set_xlabel('time (s)')
    for axes in (top, bottom):
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7, loc='upper right', ncol=3)
        _mark_instants(axes, trace, instants)
    figure.tight_layout()
    return _save(figure, png)


def integer_ticks(axes: Axes) -> None:
    """Whole numbers only on ``axes``' x axis: generations have no halves."""
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))


def convergence_figure(runs: Sequence[RunStatistics], *,
                       success_fitness: float = REACHED_FITNESS, title: str = '',
                       goal: str = 'the end of the corridor') -> plt.Figure:
    """The figure of :func:`plot_convergence`, not yet saved."""
    figure, axes = plt.subplots(figsize=(7.5, 4.5))
    successes = 0
    for run in runs:
        axes.plot(run.generations, run.best, marker='o', markersize=2.5, linewidth=1.2,
                  label=run.name)
        successes += bool(run.best.size and run.best.max() >= success_fitness)
    axes.axhline(success_fitness, color='black', linestyle='--', linewidth=1.0)
    # The line says what the number stands for: "150 (7 L of ...)" already does.
    reached = goal if goal.startswith(f'{success_fitness:g}') else f'{success_fitness:g}: {goal}'
    axes.annotate(reached, (0.01, success_fitness), xycoords=('axes fraction', 'data'),
                  textcoords='offset points', xytext=(0, 4), fontsize=8)
    axes.set_xlabel('generation')
    integer_ticks(axes)
    axes.set_ylabel('best fitness')
    axes.set_title(title or f'Fitness convergence: {successes} of {len(runs)} runs reached '
                   f'{success_fitness:g}')
    axes.grid(alpha=0.3)
    if len(runs) <= 20:
        axes.legend(fontsize=7, loc='lower right', ncol=2)
    figure.tight_layout()
    return figure


def plot_convergence(runs: Sequence[RunStatistics], png: Path, *,
                     success_fitness: float = REACHED_FITNESS, title: str = '',
                     goal: str = 'the end of the corridor') -> Path:
    """Best fitness per generation of every run with the dashed success line (Figure 5),
    labelled with what it stands for (``goal``)."""
    return _save(convergence_figure(runs, success_fitness=success_fitness, title=title,
                                    goal=goal), png)
