"""What the figures say and show, read off the matplotlib objects as drawn: whole generations on
generation axes, legend colours that are those of what they name, rounded numbers in titles,
titles inside the figure, one colour per engine, and words that fit the scene (no corridor on
the open plane). Short trials (2 s)."""
from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from snakebot_ros.analysis import diagnostics, figures, render, transfer
from snakebot_ros.analysis.metrics import principal_instants
from snakebot_ros.analysis.runs import RunStatistics
from snakebot_ros.config import ENGINES, TrialConfig
from snakebot_ros.evolution import plot
from snakebot_ros.evolution.run import adaptation_figure
from snakebot_ros.genome import load_genome
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.trial import Trace, run_trial
from tests.conftest import GENOMES, ROBOT

matplotlib.use('Agg')
PERIODS = 50
FEW_GENERATIONS = np.arange(4)
"""Generations 0 to 3: matplotlib's own ticks for them are 0, 0.5, 1, ..., 3."""


@pytest.fixture(autouse=True)
def _closed() -> Iterator[None]:
    import matplotlib.pyplot as plt
    yield
    plt.close('all')


@pytest.fixture(scope='module')
def open_trace() -> Trace:
    genome = load_genome(GENOMES / 'sidewinder.json')
    result = run_trial(genome, TrialConfig(periods=PERIODS, scene='open'))
    assert result.trace is not None
    return result.trace


def _whole_ticks(figure: Figure) -> list[list[float]]:
    """The x ticks in view of every axes whose x label is 'generation', drawn."""
    figure.canvas.draw()
    found = []
    for axes in figure.axes:
        if axes.get_xlabel() == 'generation':
            low, high = sorted(axes.get_xlim())
            found.append([float(t) for t in axes.get_xticks() if low <= t <= high])
    assert found, 'no generation axis'
    return found


def _runs() -> list[RunStatistics]:
    return [RunStatistics(name=f'run_{r:02d}', directory=Path('.'),
                          generations=FEW_GENERATIONS,
                          best=np.array([10.0, 20.0, 30.0 + r, 40.0 + r]),
                          mean=np.full(4, np.nan), best_genome=None, config={})
            for r in range(2)]


def test_generation_axes_count_whole_generations() -> None:
    diagnosis = diagnostics.Diagnosis(
        report={'run': 'run_00', 'recorded_fitness': 40.0, 'best_fitness': 40.0,
                'command_speed_over_limit_share': 0.1, 'new_offspring_share': [0.5] * 4,
                'servo_top_speed_rad_s': np.radians(100.0), 'max_rate_deg_s': None},
        asked_rad_s=np.abs(np.random.default_rng(0).normal(size=(20, 28))),
        generations=FEW_GENERATIONS, best=np.array([1.0, 2.0, 3.0, 4.0]),
        mean=np.array([0.5, 1.0, 1.5, 2.0]))
    drawn = [figures.convergence_figure(_runs()),
             plot.best_fitness_figure([('run_00', [0, 1, 2, 3], [1.0, 2.0, 3.0, 4.0])], 150.0,
                                      'tiny'),
             diagnostics.diagnosis_figure(diagnosis),
             adaptation_figure([10.0, 20.0, 25.0, 30.0], 40.0, 10.0, 0.67)]
    for figure in drawn:
        for ticks in _whole_ticks(figure):
            assert len(ticks) >= 2 and all(t.is_integer() for t in ticks), ticks


def _colour(artist: object) -> tuple[float, float, float]:
    if isinstance(artist, Line2D):
        return to_rgb(artist.get_color())
    return to_rgb(artist.get_facecolor())  # type: ignore[attr-defined]


def test_the_trajectory_legend_shows_the_colours_it_names(open_trace: Trace) -> None:
    scene = load_scene('open', length_m=ROBOT.length_m)
    instants = principal_instants(open_trace, 0.04)
    figure = figures.trajectory_figure(open_trace, scene, instants)
    axes = figure.axes[0]
    legend = axes.get_legend()
    labels = [text.get_text() for text in legend.get_texts()]
    handles = dict(zip(labels, legend.legend_handles, strict=True))
    # Every body pose is drawn in its colour: the legend entry naming it has that colour.
    pose_colours = []
    for k in instants:
        label = f'body at t = {open_trace.time_s[k]:.2f} s'
        assert label in handles, labels
        pose_colours.append(_colour(handles[label]))
        assert to_rgb(handles[label].get_markerfacecolor()) == pose_colours[-1]
    drawn = {to_rgb(patch.get_facecolor()) for patch in axes.patches
             if isinstance(patch, Circle)}
    assert set(pose_colours) == drawn and len(drawn) == len(instants)
    # The start has its entry, black square as drawn.
    assert 'start' in handles and handles['start'].get_marker() == 's'
    start = [line for line in axes.lines if line.get_label() == 'start']
    assert len(start) == 1 and _colour(start[0]) == _colour(handles['start'])
    assert _colour(handles['centre of mass']) == (0.0, 0.0, 0.0)
    # On the open plane there is no corridor to go along.
    assert 'corridor' not in axes.get_xlabel()


def test_the_corridor_s_axis_still_says_along_the_corridor(open_trace: Trace) -> None:
    corridor = load_scene('corridor', length_m=ROBOT.length_m)
    figure = figures.trajectory_figure(open_trace, corridor, [0])
    assert figure.axes[0].get_xlabel() == 'x (m): along the corridor'
    open_x = load_scene('open_x', length_m=ROBOT.length_m)
    assert figures.x_axis_label(open_x) == 'x (m): the direction the fitness counts'


def test_numbers_in_titles_are_rounded(open_trace: Trace) -> None:
    figure = figures.lrf_figure(open_trace, [0, 10], range_cm=14.588235294)
    titles = [axes.get_title() for axes in figure.axes if axes.get_title()]
    assert titles == ['Sensor readings (range 14.6 cm; gaps: nothing seen)']
    assert figures.rounded(45.0) == '45' and figures.rounded(14.5882) == '14.6'


def test_snapshot_titles_are_inside_the_figure() -> None:
    frames = [np.full((360, 480, 3), 200, dtype=np.uint8)] * 4
    figure = render.snapshots_figure(frames, [0.0, 5.0, 10.0, 15.0])
    figure.set_dpi(110)  # as render_snapshots saves it
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    box = figure.bbox
    titles = [axes.title for axes in figure.axes if axes.get_title()]
    assert len(titles) == 4
    for title in titles:
        extent = title.get_window_extent(renderer)
        assert box.x0 <= extent.x0 and extent.x1 <= box.x1, title.get_text()
        assert box.y0 <= extent.y0 and extent.y1 <= box.y1, title.get_text()


def _rows() -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for n, engine in enumerate(ENGINES):
        rows += [{'engine': engine, 'row': 'nominal', 'fitness': [40.0 + n]},
                 {'engine': engine, 'row': 'perturbed (3 worlds, default)',
                  'fitness': [30.0, 35.0 + n, 38.0], 'median': 35.0 + n},
                 {'engine': engine, 'row': 'lrf held at 0', 'fitness': [40.0 + n]}]
    return rows


def test_the_transfer_figure_has_one_colour_per_engine_and_says_what_150_is() -> None:
    figure = transfer.transfer_figure(_rows(), goal='7 L of planar displacement in 20 s')
    axes = figure.axes[0]
    by_row = [tuple(np.round(collection.get_facecolor()[0][:3], 6))
              for collection in axes.collections]
    engines = [label.get_text().split(':')[0] for label in axes.get_yticklabels()]
    assert len(by_row) == len(engines) == 3 * len(ENGINES)
    colours = {engine: {colour for colour, e in zip(by_row, engines, strict=True)
                        if e == engine} for engine in ENGINES}
    assert all(len(found) == 1 for found in colours.values()), colours
    assert len({next(iter(found)) for found in colours.values()}) == len(ENGINES)
    legend = axes.get_legend()
    named = dict(zip((t.get_text() for t in legend.get_texts()), legend.legend_handles,
                     strict=True))
    for engine in ENGINES:
        handle_colour = tuple(np.round(named[engine].get_facecolor()[0][:3], 6))
        assert {handle_colour} == colours[engine]
    assert '150: 7 L of planar displacement in 20 s' in named
    assert not any('corridor' in text for text in named)
    assert axes.get_xlabel() == 'fitness (by displacement)'
    by_path = transfer.transfer_figure(_rows(), goal='a path of 7 L in 20 s',
                                       fitness_reading='path')
    assert by_path.axes[0].get_xlabel() == 'fitness (by path)'


def test_the_convergence_line_says_what_150_is() -> None:
    for goal, text in (('the end of the corridor', '150: the end of the corridor'),
                       ('150 (7 L of planar displacement)', '150 (7 L of planar displacement)')):
        figure = figures.convergence_figure(_runs(), goal=goal)
        assert [t.get_text() for t in figure.axes[0].texts] == [text]


def test_every_title_and_label_of_a_trial_s_figures_is_rounded(open_trace: Trace) -> None:
    # No number with more than two decimals anywhere a person reads one.
    scene = load_scene('open', length_m=ROBOT.length_m)
    instants = principal_instants(open_trace, 0.04)
    for figure in (figures.trajectory_figure(open_trace, scene, instants),
                   figures.lrf_figure(open_trace, instants, range_cm=33.333333),
                   figures.convergence_figure(_runs())):
        words = [figure.texts, *(axes.texts for axes in figure.axes)]
        texts = [axes.get_title() for axes in figure.axes]
        texts += [axes.get_xlabel() for axes in figure.axes]
        texts += [axes.get_ylabel() for axes in figure.axes]
        texts += [t.get_text() for group in words for t in group]
        for axes in figure.axes:
            if axes.get_legend() is not None:
                texts += [t.get_text() for t in axes.get_legend().get_texts()]
        for text in texts:
            assert not re.search(r'\d\.\d{3,}', text), text


def test_a_planar_scene_s_goal_words(open_trace: Trace) -> None:
    config = replace(TrialConfig(), scene='open')
    goal, corridor_end = transfer.goal_text(config)
    assert (goal, corridor_end) == ('7 L of planar displacement in 20 s', False)
    goal, corridor_end = transfer.goal_text(replace(config, scene='corridor'))
    assert (goal, corridor_end) == ('end of the corridor in 20 s', True)
    goal, _ = transfer.goal_text(replace(config, fitness_reading='path'))
    assert goal == 'a path of 7 L in 20 s'


def test_the_evolver_plot_s_success_line_says_what_150_is(tmp_path: Path) -> None:
    import json

    for scene, reading, words in (('open', 'displacement', '7 L of planar displacement'),
                                  ('corridor', 'displacement', 'the end of the corridor'),
                                  ('corridor', 'path', 'a path of 7 L')):
        experiment = tmp_path / f'{scene}_{reading}'
        experiment.mkdir()
        (experiment / 'experiment.json').write_text(json.dumps({'config': {
            'success_fitness': 150.0,
            'trial': {'scene': scene, 'fitness_reading': reading}}}))
        assert plot.success_words(experiment, 150.0) == words
        figure = plot.best_fitness_figure([('run_00', [0, 1], [1.0, 2.0])], 150.0, 'x', words)
        labels = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
        assert f'150: {words}' in labels
    assert plot.success_words(tmp_path / 'none', 150.0) == 'the success fitness'
