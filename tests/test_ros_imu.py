"""``/snakebot/imu`` (SPEC 10): ``sim_node`` publishes the middle segment's IMU each period as
``sensor_msgs/Imu``, in that segment's frame, the orientation in ROS's (x, y, z, w) order; in
lockstep each message is the reading of :mod:`snakebot_ros.sensing.imu` in the offline trial's
period, to the bit."""
from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import genome_from_dict
from snakebot_ros.scene import load_scene
from snakebot_ros.sensing.imu import DEFAULT_IMU_SEGMENT
from snakebot_ros.sensing.lrf import LrfMounting
from snakebot_ros.sim.trial import run_trial
from snakebot_ros.sim.world import SimWorld
from snakebot_ros.topics import IMU_TOPIC, ros_quaternion

SENSING = {
    'format': 'snakebot-genome/1',
    'lrf': {'orientation_deg': 180.0, 'range_cm': 40.0, 'threshold_deg': 5.0},
    'horizontal': '(* -0.3 (cos (+ (* 4.0 time) (* 0.6 segment_id))))',
    'vertical': '(+ (* 0.5 (sin (+ (* 4.0 time) (* 0.6 segment_id)))) (* 0.4 lrf))',
}
PERIODS = 25


def test_ros_order_puts_w_last() -> None:
    assert ros_quaternion(np.array([0.5, 0.1, 0.2, 0.3])) == (0.1, 0.2, 0.3, 0.5)


@pytest.fixture(scope='module')
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    ros_support = pytest.importorskip('tests.ros_support')
    yield from ros_support.ros_graph(tmp_path_factory, 'imu')


def _offline_readings() -> list[Any]:
    """The IMU reading at the start of each period of the offline trial of ``SENSING``."""
    config = TrialConfig(periods=PERIODS)
    trace = run_trial(genome_from_dict(SENSING), config).trace
    assert trace is not None
    lrf = SENSING['lrf']
    assert isinstance(lrf, dict)
    mounting = LrfMounting.from_genes(lrf['orientation_deg'], lrf['range_cm'],
                                      config.robot.radius_m)
    world = SimWorld(config, mounting, load_scene(config.scene, length_m=config.robot.length_m),
                     imu_segment=DEFAULT_IMU_SEGMENT)
    try:
        readings = []
        for k in range(PERIODS):
            np.testing.assert_array_equal(world.state.joint_angles, trace.joint_angles[k])
            readings.append(world.imu())
            world.step(trace.commands[k])
        return readings
    finally:
        world.close()


def test_lockstep_imu_is_the_offline_reading_of_each_period(graph: Any, tmp_path: Path) -> None:
    from sensor_msgs.msg import Imu

    from snakebot_ros.ros.messages import time_of
    from tests.ros_support import PROBE_QOS, run_heard_trial

    genome = tmp_path / 'sensing.json'
    genome.write_text(json.dumps(SENSING), encoding='utf-8')
    received: list[Any] = []
    subscription = graph.probe.node.create_subscription(Imu, IMU_TOPIC, received.append,
                                                        PROBE_QOS)
    try:
        run_heard_trial(graph, genome, '--duration', str(PERIODS * 0.04), topic=IMU_TOPIC,
                        publisher='IMU')
    finally:
        graph.probe.node.destroy_subscription(subscription)
        graph.stop_all()
    offline = _offline_readings()
    by_period: dict[int, Any] = {}
    for msg in received:
        k, rest = divmod(time_of(msg.header.stamp), 40_000_000)
        assert rest == 0
        by_period[k] = msg
    assert sorted(by_period) == list(range(PERIODS)), sorted(by_period)
    for k, msg in by_period.items():
        reading = offline[k]
        assert msg.header.frame_id == f'segment_{DEFAULT_IMU_SEGMENT:02d}'
        o = msg.orientation
        assert (o.x, o.y, o.z, o.w) == ros_quaternion(reading.orientation), k
        v, a = msg.angular_velocity, msg.linear_acceleration
        assert [v.x, v.y, v.z] == reading.angular_velocity_rad_s.tolist(), k
        assert [a.x, a.y, a.z] == reading.linear_acceleration_m_s2.tolist(), k
    # The body moves: the middle segment turns and accelerates during the trial.
    assert len({by_period[k].orientation.z for k in by_period}) > 1
    assert by_period[0].linear_acceleration.z != 0.0
