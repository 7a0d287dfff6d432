"""LRF geometry, range gating and threshold-gated sample-and-hold (SPEC section 2)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from snakebot_ros.physics.pybullet_engine import PyBulletEngine
from snakebot_ros.scene import Box
from snakebot_ros.config import WorldVariation
from snakebot_ros.sensing.lrf import (LrfMounting, ReadingNoise, SampleAndHold, corrupt_readings,
                                      gate_range, proximity, read_sensors,
                                      readings_from_fractions, sensor_rays)
from tests.conftest import build, wall_scene


def _readings(engine: PyBulletEngine, mounting: LrfMounting) -> np.ndarray:
    state = engine.read_state()
    starts, ends, _ = sensor_rays(state.positions, state.rotations, mounting)
    hits = engine.cast_rays(starts, ends)
    return readings_from_fractions(hits.fractions, hits.hit, mounting)


@pytest.mark.parametrize('distance_m', [0.05, 0.137, 0.25])
def test_wall_on_the_sensor_axis_reads_its_distance(engine: PyBulletEngine,
                                                    distance_m: float) -> None:
    # Sensors at orientation 0 point along +X from x = 3 cm; a wall across the whole body.
    face = 0.03 + distance_m
    build(engine, wall_scene(Box((face + 0.05, 0.0, 0.1), (0.05, 1.0, 0.1), 'back')))
    raw = _readings(engine, LrfMounting(0.0, 0.30))
    np.testing.assert_allclose(raw, distance_m, atol=1e-3)


def test_beyond_range_reads_nothing(engine: PyBulletEngine) -> None:
    build(engine, wall_scene(Box((0.03 + 0.25 + 0.05, 0.0, 0.1), (0.05, 1.0, 0.1), 'back')))
    assert np.isinf(_readings(engine, LrfMounting(0.0, 0.20))).all()
    assert np.isfinite(_readings(engine, LrfMounting(0.0, 0.26))).all()


def test_orientation_turns_about_the_longitudinal_axis(engine: PyBulletEngine) -> None:
    build(engine, wall_scene())
    # Tilted down by a, the sensor sits r (1 - sin a) above the ground and its ray meets the
    # ground after r (1 - sin a) / sin a.
    for tilt_deg in (30.0, 45.0, 70.0):
        a = math.radians(tilt_deg)
        down = _readings(engine, LrfMounting(-a, 0.2))
        np.testing.assert_allclose(down, 0.03 * (1 - math.sin(a)) / math.sin(a), atol=1e-4)
    up = _readings(engine, LrfMounting(math.radians(60.0), 0.6))
    assert np.isinf(up).all()  # nothing above an open plane


def test_range_gate_and_proximity() -> None:
    raw = np.array([0.1, 0.3, np.inf, 0.45, -1.0, np.nan])
    gated = gate_range(raw, 0.4)
    assert gated[0] == 0.1 and gated[1] == 0.3
    assert np.isinf(gated[2:]).all()
    np.testing.assert_allclose(proximity(np.array([0.0, 0.1, 0.4, np.inf]), 0.4),
                               [1.0, 0.75, 0.0, 0.0])


def test_held_value_changes_only_on_ascending_crossings() -> None:
    threshold = math.radians(30.0)
    sampler = SampleAndHold(n_segments=3, threshold_rad=threshold)
    # Joint angles (joints 1 and 2): segment 0 and 1 follow joint 1, segment 2 joint 2.
    script = [
        ([0.0, 0.0], [1.0, 1.0, 1.0], [False, False, False]),     # first period: never fires
        ([0.6, 0.0], [2.0, 2.0, 2.0], [True, True, False]),      # joint 1 rises through 30°
        ([0.7, 0.0], [3.0, 3.0, 3.0], [False, False, False]),    # above: no new crossing
        ([0.1, 0.6], [4.0, 4.0, 4.0], [False, False, True]),     # joint 1 descends: no fire
        ([threshold, 0.7], [5.0, 5.0, 5.0], [True, True, False]),  # reaching it counts
    ]
    held_history = []
    for angles, raw, expect in script:
        fired = sampler.update(np.array(raw), np.array(angles))
        assert fired.tolist() == expect
        held_history.append(sampler.held_m.copy())
    assert np.isinf(held_history[0]).all()
    assert held_history[1].tolist()[:2] == [2.0, 2.0] and np.isinf(held_history[1][2])
    assert held_history[2].tolist()[:2] == [2.0, 2.0]
    assert held_history[3].tolist() == [2.0, 2.0, 4.0]
    assert held_history[4].tolist() == [5.0, 5.0, 4.0]


def test_reading_noise_is_the_worlds_own_stream_drawn_once_per_period() -> None:
    raw = np.array([0.1, 0.2, np.inf, 0.3])
    perfect = ReadingNoise(4, WorldVariation())
    perfect.draw()
    assert not perfect.active and perfect.corrupt(raw, 0.4) is raw
    world = WorldVariation(lrf_noise_m=0.01, lrf_dropout=0.3, noise_seed=7)
    first, second = ReadingNoise(4, world), ReadingNoise(4, world)
    draws = []
    for noise in (first, second):
        noise.draw()
        draws.append((noise.noise.copy(), noise.dropped.copy()))
    np.testing.assert_array_equal(draws[0][0], draws[1][0])
    np.testing.assert_array_equal(draws[0][1], draws[1][1])
    expected = corrupt_readings(raw, first.noise, first.dropped, 0.4)
    np.testing.assert_array_equal(first.corrupt(raw, 0.4), expected)
    # A mask reads only those sensors, with their own draws.
    mask = np.array([True, False, False, True])
    np.testing.assert_array_equal(first.corrupt(raw[mask], 0.4, mask), expected[mask])
    # The stream is the world's own: normal noise, then the dropouts, for all sensors.
    stream = np.random.default_rng([7, 0x15E4])
    np.testing.assert_array_equal(draws[0][0], stream.normal(0.0, 0.01, 4))
    np.testing.assert_array_equal(draws[0][1], stream.random(4) < 0.3)
    first.draw()
    assert not np.array_equal(first.noise, draws[0][0])
    other = ReadingNoise(4, WorldVariation(lrf_noise_m=0.01, lrf_dropout=0.3, noise_seed=8))
    other.draw()
    assert not np.array_equal(other.noise, draws[0][0])


def test_reading_a_subset_of_sensors_reads_what_all_of_them_would(engine: PyBulletEngine
                                                                  ) -> None:
    build(engine, wall_scene(Box((0.03 + 0.15 + 0.05, 0.0, 0.1), (0.05, 1.0, 0.1), 'back')))
    state = engine.read_state()
    mounting = LrfMounting(0.0, 0.3)
    world = WorldVariation(lrf_noise_m=0.005, noise_seed=3)
    noise = ReadingNoise(len(state.positions), world)
    noise.draw()
    everything, directions = read_sensors(engine, state.positions, state.rotations, mounting,
                                          noise)
    np.testing.assert_allclose(everything, 0.15, atol=0.03)
    assert not np.allclose(everything, _readings(engine, mounting))  # the noise is applied
    np.testing.assert_array_equal(directions, sensor_rays(state.positions, state.rotations,
                                                          mounting)[2])
    mask = np.zeros(len(state.positions), dtype=bool)
    mask[[2, 5, 11]] = True
    some, some_directions = read_sensors(engine, state.positions, state.rotations, mounting,
                                         noise, mask)
    np.testing.assert_array_equal(some, everything[mask])
    np.testing.assert_array_equal(some_directions, directions[mask])
