"""The trial: fitness definition, determinism, blow-ups, and the shipped sidewinder's speed."""
from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, RobotConfig, TrialConfig
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.physics.engine import BodyState, RayHits
from snakebot_ros.physics.engine import rest_positions
from snakebot_ros.physics.pybullet_engine import PyBulletEngine
from snakebot_ros.scene import SIDES, Scene, load_scene
from snakebot_ros.sim.fitness import fitness
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, wall_scene

ROBOT = RobotConfig()
L = ROBOT.length_m


class ScriptedEngine:
    """A stand-in engine that slides the straight body by a scripted velocity: any engine that
    implements the six calls plugs into the trial."""

    def __init__(self, velocity_m_s: tuple[float, float, float],
                 blow_up_at: int | None = None) -> None:
        self.velocity = np.array(velocity_m_s)
        self.blow_up_at = blow_up_at

    def build(self, robot: RobotConfig, physics: PhysicsConfig, scene: Scene,
              period_s: float, world: object = None) -> None:
        self.positions = rest_positions(robot)
        self.period_s = period_s
        self.k = 0

    def apply_commands(self, targets_rad: np.ndarray) -> None:
        assert targets_rad.shape == (28,)

    def step_period(self) -> None:
        self.k += 1
        self.positions = self.positions + self.velocity * self.period_s
        if self.blow_up_at is not None and self.k >= self.blow_up_at:
            self.positions[3, 0] = np.nan

    def read_state(self) -> BodyState:
        n = len(self.positions)
        return BodyState(self.positions.copy(), np.broadcast_to(np.eye(3), (n, 3, 3)).copy(),
                         np.zeros(28), np.zeros(28))

    def cast_rays(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        return RayHits(np.ones(len(starts)), np.zeros(len(starts), dtype=bool))

    def wall_contacts(self) -> np.ndarray:
        return np.zeros((len(self.positions), len(SIDES)), dtype=bool)

    def close(self) -> None:
        pass


@pytest.fixture
def sidewinder() -> Genome:
    return load_genome(GENOMES / 'sidewinder.json')


def test_fitness_definition() -> None:
    start = np.zeros(3)
    assert fitness(start, np.array([7 * L, 0.3, 0]), goal_distance_m=7 * L,
                   planar=False) == pytest.approx(150.0)
    assert fitness(start, np.array([-L, 0, 0]), goal_distance_m=7 * L,
                   planar=False) == pytest.approx(-150.0 / 7)
    assert fitness(start, np.array([0.3, 0.4, 0]), goal_distance_m=1.0,
                   planar=True) == pytest.approx(75.0)


@pytest.mark.parametrize('planar,velocity,expected', [
    # 7 L in 20 s along +X is the paper's 150; a little more reaches the end.
    (False, (7.07 * 0.69 / 20, 0.0, 0.0), 151.5),
    # Sideways motion does not count in a corridor-type scene ...
    (False, (0.05, 0.5, 0.0), 150.0 * 1.0 / (7 * 0.69)),
    # ... but does on the open plane (planar displacement 3-4-5).
    (True, (0.03, 0.04, 0.0), 150.0 * 1.0 / (7 * 0.69)),
])
def test_trial_scores_a_scripted_displacement(sidewinder: Genome, planar: bool,
                                              velocity: tuple[float, float, float],
                                              expected: float) -> None:
    # A scene of no walls: the stand-in engine slides the body straight through anything.
    scene = dataclasses.replace(wall_scene(), planar_fitness=planar)
    result = run_trial(sidewinder, TrialConfig(), scene=scene, engine=ScriptedEngine(velocity))
    assert result.fitness == pytest.approx(expected, rel=1e-9)
    assert result.reached_end == (expected >= 150.0 - 1e-9)
    assert not result.blew_up


@pytest.mark.parametrize('velocity,fragment,periods', [
    # Sliding sideways through the corridor's wall: centres get beyond its outer face.
    ((0.0, 1.0, 0.0), 'through or over a wall', 4),
    # 4 m/s along the corridor: faster than servos can move the body.
    ((4.0, 0.0, 0.0), 'm/s', 1),
    # Rising: the centre of mass above the walls.
    ((0.0, 0.0, 1.0), 'above the ground', 7),
])
def test_implausible_motion_is_a_blow_up(sidewinder: Genome,
                                         velocity: tuple[float, float, float],
                                         fragment: str, periods: int) -> None:
    result = run_trial(sidewinder, TrialConfig(scene='corridor'),
                       engine=ScriptedEngine(velocity))
    assert result.blew_up and result.fitness == 0.0
    assert fragment in result.blow_up_reason and result.periods == periods


def test_blow_up_scores_zero_and_says_so(sidewinder: Genome) -> None:
    result = run_trial(sidewinder, TrialConfig(scene='open'),
                       engine=ScriptedEngine((1.0, 0, 0), blow_up_at=10))
    assert result.blew_up and result.fitness == 0.0
    assert 'non-finite' in result.blow_up_reason and '0.40 s' in result.blow_up_reason
    assert result.trace is not None and len(result.trace.time_s) == 9


def test_sinking_through_the_ground_is_a_blow_up(sidewinder: Genome) -> None:
    # 1 m/s downwards: below -1 m after the 26th period (the spheres start 3 cm up).
    result = run_trial(sidewinder, TrialConfig(scene='open'), engine=ScriptedEngine((0, 0, -1.0)))
    assert result.blew_up and result.fitness == 0.0
    assert 'sank' in result.blow_up_reason and result.periods == 26


def test_same_genome_twice_gives_identical_traces(sidewinder: Genome) -> None:
    config = replace(TrialConfig(scene='corridor'), periods=100)
    first = run_trial(sidewinder, config)
    # A reused client: after a trial in another scene (a full rebuild), and again in the same
    # scene (restored from the engine's snapshot).
    with PyBulletEngine() as engine:
        run_trial(sidewinder, replace(config, scene='open'), engine=engine)
        second = run_trial(sidewinder, config, engine=engine)
        third = run_trial(sidewinder, config, engine=engine)
    for other in (second, third):
        assert first.trace is not None and other.trace is not None
        for name in ('com', 'positions', 'joint_angles', 'commands', 'raw_lrf', 'held_lrf',
                     'fired', 'contacts'):
            assert np.array_equal(getattr(first.trace, name), getattr(other.trace, name)), name
        assert first.fitness == other.fitness


def test_trace_has_every_period(sidewinder: Genome) -> None:
    config = replace(TrialConfig(scene='corridor'), periods=30)
    result = run_trial(sidewinder, config)
    trace = result.trace
    assert trace is not None and result.periods == 30
    assert trace.com.shape == (31, 3) and trace.positions.shape == (30, 15, 3)
    assert trace.joint_angles.shape == trace.commands.shape == (30, 28)
    assert trace.raw_lrf.shape == trace.held_lrf.shape == (30, 15)
    np.testing.assert_allclose(np.diff(trace.time_s), 0.04)
    # Held readings only ever take values the raw readings had.
    finite = np.isfinite(trace.held_lrf)
    assert np.isin(trace.held_lrf[finite], trace.raw_lrf[np.isfinite(trace.raw_lrf)]).all()


def test_shipped_sidewinder_moves_at_15_cm_per_second_on_the_open_plane(
        sidewinder: Genome) -> None:
    # 8 s of the 20 s trial: long enough for a steady gait (the README gives the 20 s figure).
    config = replace(TrialConfig(scene='open'), periods=200)
    result = run_trial(sidewinder, config)
    assert not result.blew_up
    assert result.speed_cm_s >= 15.0


def test_corridor_scene_numbers() -> None:
    scene = load_scene('corridor', length_m=L)
    pairs = scene.corridor
    assert len(pairs) == 8
    widths = [left - right for _, _, right, left in pairs]
    assert widths[0] == pytest.approx(L)
    assert widths[1:] == pytest.approx([0.9 * L] * 7)
    assert pairs[-1][1] == pytest.approx(7 * L)  # open end 7 L from the start
    protrusion = pairs[-1][2] - pairs[1][2]
    assert protrusion == pytest.approx(0.45 * 0.9 * L)
    assert all(b.half_extents_m[2] * 2 >= 0.15 for b in scene.boxes)
    assert scene.goal_distance_m == pytest.approx(7 * L)
    assert {b.side for b in scene.boxes} == {'left', 'right', 'back'}


def test_the_open_x_scene_counts_only_progress_along_x(sidewinder: Genome) -> None:
    # No walls, and sideways motion earns nothing there, as in the corridor.
    length = TrialConfig().robot.length_m
    open_x, open_plane = load_scene('open_x', length_m=length), load_scene('open', length_m=length)
    assert open_x.boxes == () and not open_x.planar_fitness
    assert open_x.goal_distance_m == open_plane.goal_distance_m
    velocity = (0.03, 0.04, 0.0)
    along = run_trial(sidewinder, TrialConfig(scene='open_x'), engine=ScriptedEngine(velocity))
    planar = run_trial(sidewinder, TrialConfig(scene='open'), engine=ScriptedEngine(velocity))
    assert along.fitness == pytest.approx(planar.fitness * 3 / 5, rel=1e-9)
