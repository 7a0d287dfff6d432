"""The topic contract without a ROS graph: joint order, what a message must hold to be used, and
the stamp arithmetic the lockstep controller relies on."""
from __future__ import annotations

import math

import numpy as np
import pytest

from snakebot_ros.topics import (JOINT_NAMES, MessageError, check_command, check_ranges,
                                 joint_positions, period_index, stamp_ns, stamp_parts)


def test_joint_order_is_horizontal_then_vertical() -> None:
    assert len(JOINT_NAMES) == 28 and len(set(JOINT_NAMES)) == 28
    assert JOINT_NAMES[0] == 'joint_01_horizontal' and JOINT_NAMES[13] == 'joint_14_horizontal'
    assert JOINT_NAMES[14] == 'joint_01_vertical' and JOINT_NAMES[27] == 'joint_14_vertical'


def test_a_driver_may_list_its_joints_in_any_order_and_more_of_them() -> None:
    angles = np.linspace(-1.0, 1.0, 28)
    names = [*reversed(JOINT_NAMES), 'gripper']
    positions = [*reversed(angles.tolist()), 7.0]
    np.testing.assert_array_equal(joint_positions(names, positions), angles)
    # The sim's own order, and no names at all, give the same array.
    np.testing.assert_array_equal(joint_positions(list(JOINT_NAMES), angles), angles)
    np.testing.assert_array_equal(joint_positions([], angles), angles)


@pytest.mark.parametrize(('names', 'positions', 'words'), [
    (list(JOINT_NAMES[:27]), [0.0] * 27, "1 joints missing, first 'joint_14_vertical'"),
    (list(JOINT_NAMES), [0.0] * 27, '28 joint names but 27 positions'),
    ([], [0.0] * 29, 'expected 28 joint positions, got 29'),
    (list(JOINT_NAMES), [0.0] * 20 + [math.nan] + [0.0] * 7,
     'non-finite position nan of joint_07_vertical'),
])
def test_unusable_joint_states_are_refused_saying_why(names: list[str], positions: list[float],
                                                      words: str) -> None:
    with pytest.raises(MessageError, match=words):
        joint_positions(names, positions)


def test_commands_are_taken_whole_or_refused() -> None:
    command = np.linspace(-0.5, 0.5, 28)
    taken = check_command(command.tolist())
    np.testing.assert_array_equal(taken, command)
    with pytest.raises(MessageError, match='expected 28 joint commands, got 27'):
        check_command([0.0] * 27)
    with pytest.raises(MessageError, match='non-finite command inf for joint_03_vertical'):
        check_command([0.0] * 16 + [math.inf] + [0.0] * 11)


def test_readings_need_the_right_count_but_may_be_infinite() -> None:
    ranges = [math.inf, -math.inf, math.nan] + [0.2] * 12
    assert check_ranges(ranges).shape == (15,)
    with pytest.raises(MessageError, match='expected 15 LRF readings'):
        check_ranges([0.2] * 14)


def test_stamps_round_trip_and_give_back_the_period() -> None:
    for k in (0, 1, 499, 10**7):
        time_ns = k * 40_000_000
        assert stamp_ns(*stamp_parts(time_ns)) == time_ns
        assert period_index(time_ns, 40_000_000) == k
        # A stamp a little off (a robot's clock) still names the nearest period.
        assert period_index(time_ns + 19_999_999, 40_000_000) == k


def test_an_imu_message_reads_back_to_the_reading_it_was_made_of() -> None:
    from snakebot_ros.sensing.imu import ImuReading
    from snakebot_ros.topics import imu_reading, ros_quaternion

    reading = ImuReading(orientation=np.array([0.5, 0.5, -0.5, 0.5]),
                         angular_velocity_rad_s=np.array([0.1, -0.2, 0.3]),
                         linear_acceleration_m_s2=np.array([0.0, 0.5, 9.81]))
    back = imu_reading(ros_quaternion(reading.orientation), (0.1, -0.2, 0.3), (0.0, 0.5, 9.81))
    np.testing.assert_array_equal(back.orientation, reading.orientation)
    np.testing.assert_array_equal(back.angular_velocity_rad_s, reading.angular_velocity_rad_s)
    np.testing.assert_array_equal(back.linear_acceleration_m_s2,
                                  reading.linear_acceleration_m_s2)
    with pytest.raises(MessageError, match='zero quaternion'):
        imu_reading((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81))
    with pytest.raises(MessageError, match='non-finite IMU angular velocity'):
        imu_reading((0.0, 0.0, 0.0, 1.0), (math.nan, 0.0, 0.0), (0.0, 0.0, 9.81))
