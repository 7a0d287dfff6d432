"""What every engine must do alike (SPEC 1, 2 and 8): stops that hold, rays that read a wall's
distance and never their own sphere, and wall contacts that lie where the walls are."""
from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.physics.engine import PhysicsEngine, make_engine
from snakebot_ros.scene import SIDES, Box, load_scene
from snakebot_ros.sensing.lrf import LrfMounting, readings_from_fractions, sensor_rays
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, ROBOT, wall_scene

STOP_SLACK_DEG = {'pybullet': 1.0, 'mujoco': 1.0, 'ode': 2.0}
"""How far past 55 degrees a folded body may push a joint: measured worst 56.0 on ODE with
its rigid stops (104 with ODE's default soft ones)."""


@pytest.fixture(params=ENGINES)
def engine(request: pytest.FixtureRequest) -> Iterator[PhysicsEngine]:
    eng = make_engine(request.param)
    eng.name = request.param  # type: ignore[attr-defined]
    yield eng
    eng.close()


def build(engine: PhysicsEngine, *boxes: Box) -> None:
    engine.build(ROBOT, PhysicsConfig(engine=engine.name),  # type: ignore[attr-defined]
                 wall_scene(*boxes), 0.04)


@pytest.mark.parametrize('target', [1.5, -1.5])
def test_commands_beyond_the_stops_stay_within_them(engine: PhysicsEngine,
                                                    target: float) -> None:
    build(engine)
    zigzag = np.where(np.arange(28) % 2 == 0, target, -target)
    worst = 0.0
    for _ in range(50):
        engine.apply_commands(zigzag)
        engine.step_period()
        worst = max(worst, float(np.abs(engine.read_state().joint_angles).max()))
    assert math.degrees(worst) <= 55.0 + STOP_SLACK_DEG[engine.name]  # type: ignore
    assert math.degrees(worst) >= 50.0


@pytest.mark.parametrize('distance_m', [0.05, 0.137, 0.25])
def test_a_wall_on_the_sensor_axis_reads_its_distance(engine: PhysicsEngine,
                                                      distance_m: float) -> None:
    face = 0.03 + distance_m
    build(engine, Box((face + 0.05, 0.0, 0.1), (0.05, 1.0, 0.1), 'back'))
    state = engine.read_state()
    mounting = LrfMounting(0.0, 0.30)
    starts, ends, _ = sensor_rays(state.positions, state.rotations, mounting)
    hits = engine.cast_rays(starts, ends)
    np.testing.assert_allclose(readings_from_fractions(hits.fractions, hits.hit, mounting),
                               distance_m, atol=1e-6)
    short = LrfMounting(0.0, distance_m - 0.01)  # out of range: nothing
    starts, ends, _ = sensor_rays(state.positions, state.rotations, short)
    assert not engine.cast_rays(starts, ends).hit.any()


def test_rays_see_the_other_segments_but_never_their_own(engine: PhysicsEngine) -> None:
    build(engine)
    state = engine.read_state()
    # From above the head straight down: the first hit is the head's top.
    start = state.positions[0] + [0.0, 0.0, 0.2]
    hits = engine.cast_rays(start[None], (state.positions[0] - [0.0, 0.0, 0.2])[None])
    assert hits.hit[0]
    np.testing.assert_allclose(hits.fractions[0] * 0.4, 0.2 - 0.03, atol=1e-6)
    # Sensors pointing sideways and up from every sphere's surface see nothing of their own,
    # nor anything else over an open plane.
    for orientation in (0.0, math.pi, math.pi / 2):
        mounting = LrfMounting(orientation, 0.5)
        starts, ends, _ = sensor_rays(state.positions, state.rotations, mounting)
        hits = engine.cast_rays(starts, ends)
        assert not hits.hit.any()
        assert np.isinf(readings_from_fractions(hits.fractions, hits.hit, mounting)).all()
    # A ray along the body from beyond the head meets the head first.
    head = state.positions[0]
    hits = engine.cast_rays((head + [0.0, 0.2, 0.0])[None], (head + [0.0, -0.2, 0.0])[None])
    np.testing.assert_allclose(hits.fractions[0] * 0.4, 0.2 - 0.03, atol=1e-6)


@pytest.mark.parametrize('name', ENGINES)
def test_wall_contacts_lie_next_to_a_wall_of_their_side(name: str) -> None:
    # The sidewinder wedges itself in the corridor: every contact reported must be a sphere
    # within touching distance of a wall of that side, and the walls do get touched.
    scene = load_scene('corridor', length_m=ROBOT.length_m)
    config = TrialConfig(scene='corridor', periods=250, physics=PhysicsConfig(engine=name))
    result = run_trial(load_genome(GENOMES / 'sidewinder.json'), config, scene=scene)
    assert result.trace is not None
    contacts, positions = result.trace.contacts, result.trace.positions
    for index, side in enumerate(SIDES):
        near = np.zeros(positions.shape[:2], dtype=bool)
        for box in (b for b in scene.boxes if b.side == side):
            lo = np.subtract(box.centre_m, box.half_extents_m)
            hi = np.add(box.centre_m, box.half_extents_m)
            outside = np.maximum(np.maximum(lo - positions, positions - hi), 0.0)
            near |= np.linalg.norm(outside, axis=-1) <= ROBOT.radius_m + 0.01
        assert not (contacts[:, :, index] & ~near).any(), side
    assert sum(result.wall_contacts.values()) > 0
