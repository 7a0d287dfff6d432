"""The URDF made from the robot configuration: read back by an independent parser (yourdfpy), its
joints are the topics' 28 with the servos' limits, and its forward kinematics of recorded joint
angles puts every sphere and range finder where the simulated trial had them."""
from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yourdfpy

from snakebot_ros.cli.analyze import main as analyze
from snakebot_ros.config import PhysicsConfig, RobotConfig, TrialConfig
from snakebot_ros.description import (CARDAN_INERTIA_KG_M2, CARDAN_MASS_KG,
                                      ROBOT_DESCRIPTION_TOPIC, link_origins, lrf_frame,
                                      robot_urdf, segment_link, segment_rotations,
                                      sphere_offset_m)
from snakebot_ros.genome import load_genome
from snakebot_ros.physics.engine import BodyState, PhysicsEngine, RayHits, make_engine
from snakebot_ros.sensing.lrf import RAY_START_OFFSET_M, LrfMounting, sensor_rays
from snakebot_ros.sim.trial import Trace, run_trial
from snakebot_ros.topics import JOINT_NAMES
from tests.conftest import GENOMES

ROBOT = RobotConfig()
PERIODS = 40


def _parse(text: str) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(io.StringIO(text), load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False)


def test_joints_are_the_topics_28_with_the_servo_limits() -> None:
    urdf = _parse(robot_urdf())
    assert urdf.validate()
    assert urdf.base_link == 'segment_00'
    assert tuple(urdf.actuated_joint_names) == JOINT_NAMES
    assert len(JOINT_NAMES) == 28
    for i in range(1, 15):
        horizontal = urdf.joint_map[f'joint_{i:02d}_horizontal']
        vertical = urdf.joint_map[f'joint_{i:02d}_vertical']
        # Horizontal actuator first, about X; then the vertical one, about the turned Z.
        assert (horizontal.parent, horizontal.child) == (segment_link(i - 1), f'cardan_{i:02d}')
        assert (vertical.parent, vertical.child) == (f'cardan_{i:02d}', segment_link(i))
        np.testing.assert_array_equal(horizontal.axis, [1, 0, 0])
        np.testing.assert_array_equal(vertical.axis, [0, 0, 1])
    for name in JOINT_NAMES:
        joint = urdf.joint_map[name]
        assert joint.type == 'revolute'
        assert joint.limit.lower == pytest.approx(-math.radians(55.0), abs=1e-9)
        assert joint.limit.upper == pytest.approx(math.radians(55.0), abs=1e-9)
        assert joint.limit.effort == pytest.approx(1.177, abs=1e-3)
        assert joint.limit.effort == pytest.approx(ROBOT.max_torque_nm, rel=1e-9)
        assert joint.limit.velocity == pytest.approx(math.radians(100.0), rel=1e-9)


def test_links_are_the_configured_spheres_and_light_cardans() -> None:
    from snakebot_ros.physics import pybullet_engine

    urdf = _parse(robot_urdf())
    assert len(urdf.link_map) == 15 + 14
    moment = 0.4 * ROBOT.mass_kg * ROBOT.radius_m ** 2  # a solid sphere
    for i in range(15):
        link = urdf.link_map[segment_link(i)]
        assert link.inertial.mass == pytest.approx(0.1)
        np.testing.assert_allclose(link.inertial.inertia, moment * np.eye(3), rtol=1e-9)
        for shape in (link.visuals[0], link.collisions[0]):
            assert shape.geometry.sphere.radius == pytest.approx(0.03)
            np.testing.assert_allclose(shape.origin[:3, 3], sphere_offset_m(i), atol=1e-12)
        np.testing.assert_allclose(link.inertial.origin[:3, 3], sphere_offset_m(i), atol=1e-12)
    # The same light link between a joint's actuators as the PyBullet model.
    assert (CARDAN_MASS_KG, CARDAN_INERTIA_KG_M2) == (pybullet_engine.CARDAN_MASS_KG,
                                                      pybullet_engine.CARDAN_INERTIA_KG_M2)
    assert urdf.link_map['cardan_07'].inertial.mass == pytest.approx(CARDAN_MASS_KG)
    # At rest: along Y, head at +Y, neighbours 4.5 cm apart.
    urdf.update_cfg(np.zeros(28))
    centres = np.array([_sphere_centre(urdf, np.eye(4), i) for i in range(15)])
    np.testing.assert_allclose(centres[:, [0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diff(centres[:, 1]), -0.045, atol=1e-12)


@pytest.mark.parametrize('orientation', [-180.5, 181.0, math.nan, math.inf])
def test_an_orientation_outside_the_genome_range_is_refused(orientation: float) -> None:
    with pytest.raises(ValueError, match='lrf_orientation_deg'):
        robot_urdf(lrf_orientation_deg=orientation)


# -- forward kinematics against simulated trials ------------------------------------------------
@dataclass
class RecordingEngine:
    """An engine that keeps every state the trial loop reads: state k is the one the trace
    records for period k, with the segment frames the trace leaves out."""

    engine: PhysicsEngine
    states: list[BodyState] = field(default_factory=list)

    def build(self, *args: Any, **kwargs: Any) -> None:
        self.states.clear()
        self.engine.build(*args, **kwargs)

    def apply_commands(self, targets_rad: np.ndarray) -> None:
        self.engine.apply_commands(targets_rad)

    def step_period(self) -> None:
        self.engine.step_period()

    def read_state(self) -> BodyState:
        state = self.engine.read_state()
        self.states.append(state)
        return state

    def cast_rays(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        return self.engine.cast_rays(starts, ends)

    def wall_contacts(self) -> np.ndarray:
        return self.engine.wall_contacts()

    def close(self) -> None:
        self.engine.close()


@dataclass
class Recorded:
    trace: Trace
    states: list[BodyState]
    engine: PhysicsEngine


_TRIALS: dict[str, Recorded] = {}


@pytest.fixture(scope='module')
def trials() -> Iterator[dict[str, Recorded]]:
    """Sidewinder trials of 40 periods on the open plane, one per engine, run when first asked
    for; their engines stay open (at the end of the trial) until the module is done."""
    yield _TRIALS
    for recorded in _TRIALS.values():
        recorded.engine.close()
    _TRIALS.clear()


def _trial(trials: dict[str, Recorded], engine: str) -> Recorded:
    if engine not in trials:
        genome = load_genome(GENOMES / 'sidewinder.json')
        recording = RecordingEngine(make_engine(engine))
        config = TrialConfig(scene='open', periods=PERIODS, physics=PhysicsConfig(engine=engine))
        result = run_trial(genome, config, engine=recording)
        assert result.trace is not None and not result.blew_up
        trials[engine] = Recorded(result.trace, recording.states, recording.engine)
    return trials[engine]


def _head_pose(state: BodyState) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = state.rotations[0], state.positions[0]
    return pose


def _sphere_centre(urdf: yourdfpy.URDF, base: np.ndarray, index: int) -> np.ndarray:
    frame = base @ urdf.get_transform(segment_link(index))
    return frame[:3, :3] @ np.array(sphere_offset_m(index)) + frame[:3, 3]


@pytest.mark.parametrize('engine', [
    'mujoco',
    pytest.param('pybullet', marks=pytest.mark.xfail(
        strict=True, reason="PyBullet's read_state takes the links' frames from "
        'getLinkStates without computeForwardKinematics: the frames of the last sub-step but '
        'one, up to 5 mm behind the joint angles and the base pose it reports with them')),
])
def test_forward_kinematics_puts_the_spheres_where_the_trial_recorded(
        trials: dict[str, Recorded], engine: str) -> None:
    recorded = _trial(trials, engine)
    trace, urdf = recorded.trace, _parse(robot_urdf())
    assert len(recorded.states) == PERIODS + 1
    # A bent, moving body: a wrong axis, sign or joint order could not pass.
    assert np.abs(trace.joint_angles[PERIODS // 2:]).max() > 0.3
    assert np.linalg.norm(trace.positions[-1, 0] - trace.positions[0, 0]) > 0.01
    worst = 0.0
    for k in range(PERIODS):
        state = recorded.states[k]
        np.testing.assert_array_equal(state.positions, trace.positions[k])
        np.testing.assert_array_equal(state.joint_angles, trace.joint_angles[k])
        # The joint angles in the topics' order, horizontal 1..14 then vertical 1..14.
        urdf.update_cfg(trace.joint_angles[k])
        base = _head_pose(state)
        centres = np.array([_sphere_centre(urdf, base, i) for i in range(15)])
        worst = max(worst, float(np.linalg.norm(centres - trace.positions[k], axis=1).max()))
    assert worst < 1e-3, f'a sphere {1000 * worst:.2f} mm from where the trial had it'


def test_forward_kinematics_is_pybullets_own(trials: dict[str, Recorded]) -> None:
    """The URDF's chain is the PyBullet engine's: the engine's up-to-date kinematics of its
    current joint angles and base pose give every sphere centre and frame."""
    import pybullet as pb

    recorded = _trial(trials, 'pybullet')
    engine: Any = recorded.engine
    state = engine.read_state()
    links = pb.getLinkStates(engine._robot_id, engine._sphere_links[1:],
                             computeForwardKinematics=1, physicsClientId=engine._client)
    urdf = _parse(robot_urdf())
    urdf.update_cfg(state.joint_angles)
    base = _head_pose(state)
    assert np.abs(state.joint_angles).max() > 0.3
    for i, link in enumerate(links, start=1):
        np.testing.assert_allclose(_sphere_centre(urdf, base, i), link[0], atol=1e-9)
        frame = (base @ urdf.get_transform(segment_link(i)))[:3, :3]
        np.testing.assert_allclose(frame, np.reshape(pb.getMatrixFromQuaternion(link[1]),
                                                     (3, 3)), atol=1e-9)


@pytest.mark.parametrize('orientation_deg', [51.0, -120.0])
def test_lrf_frames_lie_on_the_rays_the_trial_casts(trials: dict[str, Recorded],
                                                    orientation_deg: float) -> None:
    recorded = _trial(trials, 'mujoco')
    urdf = _parse(robot_urdf(lrf_orientation_deg=orientation_deg))
    assert len(urdf.link_map) == 29 + 15 and urdf.num_actuated_joints == 28
    mounting = LrfMounting.from_genes(orientation_deg, 30.0, ROBOT.radius_m)
    for k in (0, PERIODS // 2, PERIODS - 1):
        state = recorded.states[k]
        starts, _, directions = sensor_rays(state.positions, state.rotations, mounting)
        urdf.update_cfg(state.joint_angles)
        base = _head_pose(state)
        for i in range(15):
            frame = base @ urdf.get_transform(lrf_frame(i))
            # On the surface where the ray starts (just outside it), x along the ray (REP 103),
            # y along the body, z completing a right-handed frame.
            np.testing.assert_allclose(frame[:3, 3] + RAY_START_OFFSET_M * directions[i],
                                       starts[i], atol=1e-9)
            np.testing.assert_allclose(frame[:3, 0], directions[i], atol=1e-9)
            np.testing.assert_allclose(frame[:3, 1], state.rotations[i][:, 1], atol=1e-9)
            assert np.linalg.det(frame[:3, :3]) == pytest.approx(1.0)


def test_the_frames_come_back_from_the_recorded_centres_and_angles(
        trials: dict[str, Recorded]) -> None:
    # A trace records centres and angles, not frames: the bags' /tf recovers them. On MuJoCo,
    # whose chain is rigid, they are the engine's own; the links sit where the URDF puts them.
    recorded = _trial(trials, 'mujoco')
    urdf = _parse(robot_urdf())
    for k in range(0, PERIODS, 3):
        state = recorded.states[k]
        rotations = segment_rotations(state.positions, state.joint_angles)
        np.testing.assert_allclose(rotations, state.rotations, atol=1e-6)
        urdf.update_cfg(state.joint_angles)
        base = _head_pose(state)
        expected = np.array([(base @ urdf.get_transform(segment_link(i)))[:3, 3]
                             for i in range(15)])
        np.testing.assert_allclose(link_origins(state.positions, rotations), expected,
                                   atol=1e-6)
    # A straight chain leaves the roll open: it is taken upright, as the robot starts.
    straight = np.array([[0.2, -i * ROBOT.spacing_m, 0.03] for i in range(15)])
    np.testing.assert_allclose(segment_rotations(straight, np.zeros(28)),
                               np.tile(np.eye(3), (15, 1, 1)), atol=1e-9)


# -- analyze --urdf -----------------------------------------------------------------------------
def _analyze(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = analyze(argv)
    except SystemExit as stop:
        code = int(stop.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def _genome_file(directory: Path, orientation_deg: float) -> Path:
    data = json.loads((GENOMES / 'sidewinder.json').read_text(encoding='utf-8'))
    data['lrf']['orientation_deg'] = orientation_deg
    path = directory / f'lrf_{orientation_deg:g}.json'
    path.write_text(json.dumps(data), encoding='utf-8')
    return path


def test_analyze_writes_the_urdf_and_never_overwrites(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    plain = tmp_path / 'snakebot.urdf'
    code, out, _ = _analyze(['--urdf', str(plain)], capsys)
    assert code == 0 and str(plain) in out
    assert plain.read_text(encoding='utf-8') == robot_urdf()
    assert 'lrf_00' not in _parse(plain.read_text(encoding='utf-8')).link_map

    framed = tmp_path / 'framed.urdf'
    genome = _genome_file(tmp_path, 51.0)
    code, _, _ = _analyze(['--urdf', str(framed), '--genome', str(genome)], capsys)
    assert code == 0
    assert framed.read_text(encoding='utf-8') == robot_urdf(lrf_orientation_deg=51.0)
    assert 'lrf_14' in _parse(framed.read_text(encoding='utf-8')).link_map

    plain.write_text('mine', encoding='utf-8')
    for argv in (['--urdf', str(plain)], ['--urdf', str(plain), '--genome', str(genome)]):
        code, out, err = _analyze(argv, capsys)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1, err
        assert lines[0].startswith('analyze: error: --urdf') and 'exists' in lines[0], err
        assert plain.read_text(encoding='utf-8') == 'mine'
    code, _, err = _analyze(['--urdf', str(tmp_path / 'no_such_dir' / 'x.urdf')], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err


# -- sim_node publishes it latched --------------------------------------------------------------
@pytest.fixture(scope='module')
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    ros_support = pytest.importorskip('tests.ros_support')
    yield from ros_support.ros_graph(tmp_path_factory, 'description')


def _latched_description(graph: Any, sim: Any) -> list[str]:
    """What a subscriber that joins after ``sim`` published its description receives."""
    from std_msgs.msg import String

    from snakebot_ros.ros.sim_node import DESCRIPTION_QOS

    probe = graph.probe
    # The node logs its start after publishing the description: a later subscriber.
    probe.spin_until(lambda: ' trial of ' in sim.log() or not sim.alive(), 60,
                     'sim_node to start')
    assert sim.alive(), sim.log()
    received: list[str] = []
    subscription = probe.node.create_subscription(
        String, ROBOT_DESCRIPTION_TOPIC, lambda msg: received.append(msg.data), DESCRIPTION_QOS)
    try:
        probe.spin_until(lambda: bool(received), 60, 'the latched robot description')
        probe.spin(0.5)  # anything more would come now
    finally:
        probe.node.destroy_subscription(subscription)
    return received


@pytest.mark.parametrize('source', ['genome', 'parameter'])
def test_sim_node_publishes_the_description_latched(graph: Any, tmp_path: Path,
                                                     source: str) -> None:
    genome = _genome_file(tmp_path, 51.0)
    extra = [] if source == 'genome' else ['--ros-args', '-p', 'lrf_orientation_deg:=-30.0']
    expected = 51.0 if source == 'genome' else -30.0  # parameters override the genome
    sim = graph.sim('--genome', str(genome), '--mode', 'lockstep', '--duration', '1', *extra,
                    name=f'sim_{source}')
    try:
        received = _latched_description(graph, sim)
    finally:
        graph.stop_all()
    assert received == [robot_urdf(lrf_orientation_deg=expected)]
    assert 'lrf_07' in _parse(received[0]).link_map
