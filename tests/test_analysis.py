"""Analysis core: numbers from traces, cycle peaks, physics checks, strategy labels, ablation,
figures and renders. Short trials (75 periods, 3 s) in the real corridor."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg
from PIL import Image

from snakebot_ros.analysis import figures, render, strategies
from snakebot_ros.analysis.metrics import (MAX_COM_SPEED_M_S, TRACKED_SEGMENTS, cycle_peaks,
                                           escapes, horizontal_column, physics_checks,
                                           principal_instants, trial_summary)
from snakebot_ros.analysis.runs import RunStatistics
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome, genome_from_dict, load_genome
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.trial import Trace, TrialResult, run_trial
from tests.conftest import GENOMES, ROBOT

PERIODS = 75
CONFIG = TrialConfig(periods=PERIODS)
LRF_GENOME = {
    'format': 'snakebot-genome/1',
    # Pointing straight down at the ground 3 cm below the sphere's centre: every firing holds a
    # near reading, so the lrf terminal is far from 0 whenever the sensors fire.
    'lrf': {'orientation_deg': -90.0, 'range_cm': 15.0, 'threshold_deg': 0.0},
    'horizontal': '(* (+ 0.1 (* 0.4 lrf)) (cos (+ (* 4.0 time) (* 0.6 segment_id))))',
    'vertical': '(* (* 1.2 lrf) (sin (+ (* 4.0 time) (* 0.6 segment_id))))',
}
"""A genome whose wave amplitudes depend on lrf: held at 0, the vertical wave vanishes."""


@pytest.fixture(scope='module')
def scene() -> Scene:
    return load_scene('corridor', length_m=ROBOT.length_m)


@pytest.fixture(scope='module')
def sidewinder() -> Genome:
    return load_genome(GENOMES / 'sidewinder.json')


@pytest.fixture(scope='module')
def trial(sidewinder: Genome, scene: Scene) -> TrialResult:
    return run_trial(sidewinder, CONFIG, scene=scene)


def _trace(result: TrialResult) -> Trace:
    assert result.trace is not None
    return result.trace


def _onsets(touched: np.ndarray) -> int:
    # Independent of contact_events: count False -> True transitions, the first period included.
    padded = np.concatenate([[False], touched])
    return int(np.sum(padded[1:] & ~padded[:-1]))


def test_summary_numbers_equal_the_trace(trial: TrialResult, scene: Scene) -> None:
    trace = _trace(trial)
    summary = trial_summary(trace, scene, period_s=CONFIG.period_s)
    dx = trace.com[-1, 0] - trace.com[0, 0]
    assert summary['fitness'] == pytest.approx(150.0 * dx / (7 * ROBOT.length_m), abs=1e-9)
    assert summary['fitness'] == pytest.approx(trial.fitness, abs=1e-9)
    assert summary['distance_cm'] == pytest.approx(100.0 * dx, abs=1e-9)
    assert summary['reached_end'] is (summary['fitness'] >= 150.0)
    assert summary['periods'] == PERIODS
    assert summary['duration_s'] == pytest.approx(PERIODS * 0.04)
    for j, side in enumerate(('left', 'right', 'back')):
        touched = trace.contacts[:, :, j].any(axis=1)
        assert summary['wall_contacts_by_side'][side] == _onsets(touched)
        assert summary['contact_periods_by_side'][side] == int(touched.sum())
    assert summary['wall_contacts'] == (summary['wall_contacts_by_side']['left']
                                        + summary['wall_contacts_by_side']['right'])
    for segment in TRACKED_SEGMENTS:
        lrf = summary['lrf'][str(segment)]
        assert lrf['fired'] == int(trace.fired[:, segment].sum())
        raw = trace.raw_lrf[:, segment]
        assert lrf['hit_fraction'] == pytest.approx(np.isfinite(raw).mean())
        if np.isfinite(raw).any():
            assert lrf['mean_raw_cm'] == pytest.approx(100 * raw[np.isfinite(raw)].mean())
        peaks = summary['horizontal_peaks'][str(segment)]
        angle = np.degrees(trace.joint_angles[:, segment - 1])
        # Every peak is a recorded angle, at its recorded time, and none exceeds the maximum.
        for t, value in zip(peaks['peak_times_s'], peaks['peaks_deg'], strict=True):
            k = int(round(t / 0.04))
            assert value == pytest.approx(angle[k])
            assert value <= angle.max() + 1e-12
    assert summary['physics']['plausible'] is True


def test_cycle_peaks_of_a_sinusoid() -> None:
    t = np.arange(500) * 0.04
    omega, amplitude = 4.0, 0.3
    rng = np.random.default_rng(5)
    signal = amplitude * np.sin(omega * t) + 0.1 + rng.normal(0.0, 0.005, t.size)
    peaks = cycle_peaks(t, signal)
    full_cycles = math.floor(t[-1] * omega / (2 * math.pi))
    assert full_cycles - 1 <= peaks.values.size <= full_cycles
    assert np.all(np.abs(peaks.values - (amplitude + 0.1)) < 0.03)
    assert np.allclose(np.diff(peaks.times_s), 2 * math.pi / omega, atol=0.09)
    assert cycle_peaks(t, np.full(t.size, 0.2)).values.size == 0  # flat: no cycles


def test_instants_scale_with_the_trace(trial: TrialResult) -> None:
    trace = _trace(trial)
    instants = principal_instants(trace, 0.04)
    assert instants[-1] == PERIODS - 1
    assert instants == sorted(instants)
    # The paper's 5.05 s of 20 s, as a fraction of this 3 s trial.
    assert trace.time_s[instants[0]] == pytest.approx(5.05 / 20 * PERIODS * 0.04, abs=0.021)
    assert horizontal_column(0) == horizontal_column(1) == 0


def test_physics_checks_flag_a_flung_bot(trial: TrialResult, scene: Scene) -> None:
    trace = _trace(trial)
    flung = replace(trace, com=trace.com.copy(), positions=trace.positions.copy())
    flung.com[40:, 0] += MAX_COM_SPEED_M_S * 0.04 * 2  # one period twice too fast
    checks = physics_checks(flung, scene, period_s=0.04)
    assert not checks['plausible'] and 'm/s' in checks['reasons'][0]
    # Move the whole body beyond the outer face of the first left wall at period 30.
    left = next(box for box in scene.boxes if box.side == 'left')
    flung.positions[30, :, 0] = left.centre_m[0]
    flung.positions[30, :, 1] = left.centre_m[1] + left.half_extents_m[1] + 0.05
    assert escapes(flung, scene)[30] and not escapes(trace, scene).any()


@pytest.mark.parametrize(('numbers', 'label'), [
    ({'fitness': 149.99, 'ablated_fitness': 0.0, 'left_contacts': 0, 'right_contacts': 0},
     strategies.NOT_REACHED),
    ({'fitness': 400.0, 'ablated_fitness': 400.0, 'left_contacts': 0, 'right_contacts': 0,
      'plausible': False}, strategies.IMPLAUSIBLE),
    ({'fitness': 160.0, 'ablated_fitness': 150.0, 'left_contacts': 1, 'right_contacts': 0},
     strategies.CONTACTLESS_SENSING),
    ({'fitness': 160.0, 'ablated_fitness': 150.01, 'left_contacts': 0, 'right_contacts': 1},
     strategies.CONTACTLESS_OPEN_LOOP),
    ({'fitness': 160.0, 'ablated_fitness': 20.0, 'left_contacts': 8, 'right_contacts': 2},
     strategies.LEFT_WALL),
    ({'fitness': 160.0, 'ablated_fitness': 160.0, 'left_contacts': 7, 'right_contacts': 3},
     strategies.EITHER_WALL),
    ({'fitness': 160.0, 'ablated_fitness': 160.0, 'left_contacts': 0, 'right_contacts': 5},
     strategies.EITHER_WALL),
    ({'fitness': 200.0, 'ablated_fitness': 0.0, 'left_contacts': 0, 'right_contacts': 0,
      'blew_up': True}, strategies.NOT_REACHED),
    # A 30-point drop is noise for a genome that chaos alone moves by 15 points.
    ({'fitness': 180.0, 'ablated_fitness': 150.0, 'left_contacts': 0, 'right_contacts': 0,
      'chaos_floor': 15.0}, strategies.CONTACTLESS_OPEN_LOOP),
    ({'fitness': 180.0, 'ablated_fitness': 150.0, 'left_contacts': 0, 'right_contacts': 0,
      'chaos_floor': 14.9}, strategies.CONTACTLESS_SENSING),
])
def test_labels_at_their_thresholds(numbers: dict[str, float], label: str) -> None:
    assert strategies.classify(**numbers) == label  # type: ignore[arg-type]


def test_ablation_changes_fitness_only_for_a_genome_using_lrf(trial: TrialResult,
                                                             sidewinder: Genome,
                                                             scene: Scene) -> None:
    open_loop, intact, ablated = strategies.assess(sidewinder, CONFIG, scene=scene,
                                                   intact=trial)
    assert not open_loop.uses_lrf_terminal
    assert open_loop.sensor_effect == 0.0 and ablated.fitness == trial.fitness
    assert np.array_equal(_trace(ablated).joint_angles, _trace(intact).joint_angles)

    sensing = genome_from_dict(LRF_GENOME)
    result, intact, ablated = strategies.assess(sensing, CONFIG, scene=scene)
    assert result.uses_lrf_terminal and result.chaos_fitness is not None
    assert _trace(intact).held_lrf[np.isfinite(_trace(intact).held_lrf)].size > 0
    # Held at 0, the vertical wave is gone: the bot lies still; with its sensors it sidewinds.
    assert abs(result.ablated_fitness) < 0.01
    assert abs(result.sensor_effect) > 1.0
    vertical = slice(ROBOT.n_joints, 2 * ROBOT.n_joints)
    assert np.abs(_trace(ablated).joint_angles[:, vertical]).max() < 0.01
    assert np.abs(_trace(intact).joint_angles[:, vertical]).max() > 0.2


def _not_blank(png: Path, *, min_bytes: int = 8000) -> np.ndarray:
    assert png.stat().st_size > min_bytes
    pixels = mpimg.imread(png)[:, :, :3]
    assert pixels.std() > 0.02
    assert len(np.unique(pixels.reshape(-1, 3).round(2), axis=0)) > 20
    return pixels


def test_trial_figures_are_drawn(trial: TrialResult, scene: Scene, sidewinder: Genome,
                                 tmp_path: Path) -> None:
    trace = _trace(trial)
    instants = principal_instants(trace, 0.04)
    _not_blank(figures.plot_trajectory(trace, scene, instants, tmp_path / 't.png'))
    _not_blank(figures.plot_lrf(trace, instants, tmp_path / 'l.png',
                                range_cm=sidewinder.lrf.range_cm))
    _not_blank(figures.plot_angles(trace, instants, tmp_path / 'a.png'))


def test_convergence_figure(tmp_path: Path) -> None:
    runs = [RunStatistics(name=f'run_{r:02d}', directory=tmp_path, generations=np.arange(6),
                          best=np.maximum.accumulate(np.linspace(10, 40 * r, 6)),
                          mean=np.full(6, np.nan), best_genome=None, config={})
            for r in range(5)]
    _not_blank(figures.plot_convergence(runs, tmp_path / 'c.png'))


def test_renders_show_the_recorded_body(trial: TrialResult, scene: Scene,
                                        tmp_path: Path) -> None:
    trace = _trace(trial)
    frame = render.render_frames(trace, scene, [0], width=160, height=120)[0]
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    red = (frame[:, :, 0] > 150) & (frame[:, :, 1] < 90) & (frame[:, :, 2] < 90)
    green = (frame[:, :, 1] > 100) & (frame[:, :, 0] < 100) & (frame[:, :, 2] < 110)
    assert red.sum() > 5 and green.sum() > 50  # the head and the body are in view
    _not_blank(render.render_snapshots(trace, scene, principal_instants(trace, 0.04),
                                       tmp_path / 's.png'))
    gif = render.render_gif(trace, scene, tmp_path / 'a.gif', every=15, width=160, height=120)
    with Image.open(gif) as animation:
        assert animation.n_frames == math.ceil(PERIODS / 15)
        first = np.asarray(animation.convert('RGB'))
        animation.seek(animation.n_frames - 1)
        last = np.asarray(animation.convert('RGB'))
    assert np.abs(first.astype(int) - last.astype(int)).sum() > 0  # the bot moved
