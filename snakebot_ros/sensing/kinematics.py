"""The body's shape from its joint angles alone: forward kinematics of the Snakebot (SPEC 1).

A robot knows where its segments are relative to one another from its joint encoders: this is
that knowledge, with nothing read from a simulator. The chain is the engines' (see
``physics/mujoco_engine.py``): segment i hangs behind segment i-1 along the parent's -Y
(longitudinal) axis, at the spacing of the sphere centres, through a universal joint halfway
between the centres, which turns first about the parent's X axis by the horizontal actuator's
angle, then about the Z axis of the frame that first turn made by the vertical actuator's
angle. So ``R_i = R_{i-1} Rx(h_i) Rz(v_i)`` and ``p_i = p_{i-1} + R_{i-1} (0, -s/2, 0) +
R_i (0, -s/2, 0)``, with s the spacing.
"""
from __future__ import annotations

import math

import numpy as np

from snakebot_ros.config import RobotConfig


def body_shape(joint_angles_rad: np.ndarray, robot: RobotConfig = RobotConfig(),
               reference: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Sphere centres (n, 3) and segment frames (n, 3, 3) of the body in the frame of segment
    ``reference`` (its centre at the origin, its axes the coordinate axes), from the 28 joint
    angles (horizontal actuators of joints 1..14, then vertical). Metres; a frame's columns
    are the segment's horizontal-actuator, longitudinal and vertical-actuator axes, as in
    :class:`snakebot_ros.physics.engine.BodyState`."""
    angles = np.asarray(joint_angles_rad, dtype=float)
    nj = robot.n_joints
    if angles.shape != (2 * nj,):
        raise ValueError(f'joint_angles_rad: expected {2 * nj} angles, got shape {angles.shape}')
    n = robot.n_segments
    positions = np.zeros((n, 3))
    rotations = np.empty((n, 3, 3))
    rotations[0] = np.eye(3)
    half = np.array([0.0, -robot.spacing_m / 2, 0.0])
    for i in range(1, n):
        h, v = angles[i - 1], angles[nj + i - 1]
        ch, sh, cv, sv = math.cos(h), math.sin(h), math.cos(v), math.sin(v)
        # Rx(h) @ Rz(v), written out.
        turn = np.array([[cv, -sv, 0.0], [ch * sv, ch * cv, -sh], [sh * sv, sh * cv, ch]])
        parent = rotations[i - 1]
        rotations[i] = parent @ turn
        positions[i] = positions[i - 1] + parent @ half + rotations[i] @ half
    if reference:
        frame = rotations[reference]
        positions = (positions - positions[reference]) @ frame
        rotations = np.einsum('ji,njk->nik', frame, rotations)
    return positions, rotations
