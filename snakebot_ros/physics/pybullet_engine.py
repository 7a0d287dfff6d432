"""PyBullet implementation of :class:`~snakebot_ros.physics.engine.PhysicsEngine`.

The chain is one multibody: segment 0 (the head) is the base; each universal joint i is two
revolute joints through a massless-in-spirit cardan link, first the horizontal actuator (axis X at
rest, bends in the vertical plane), then the vertical actuator (axis Z at rest, bends in the
horizontal plane). Both axes pass through the joint point halfway between the two sphere centres,
as in a real universal joint. One engine owns one PyBullet client (``DIRECT``: no display).
"""
from __future__ import annotations

import math

import numpy as np

from snakebot_ros.config import PhysicsConfig, RobotConfig, NOMINAL_WORLD, WorldVariation
from snakebot_ros.physics.engine import BodyState, RayHits, rest_positions, start_quaternion
from snakebot_ros.physics.quiet import silenced_output, silenced_stdout
from snakebot_ros.scene import SIDES, Scene

with silenced_output():
    import pybullet as pb  # noqa: E402

CARDAN_MASS_KG = 1e-3
"""Mass of the link between a joint's two actuators: PyBullet needs a positive mass; 1 % of a
segment keeps the chain's dynamics those of the spheres."""
CARDAN_INERTIA_KG_M2 = 1e-7
SOLVERS = {'dantzig': pb.CONSTRAINT_SOLVER_LCP_DANTZIG, 'pgs': pb.CONSTRAINT_SOLVER_LCP_SI}
"""The direct solver keeps the servos' speed limit and is faster on this chain than 50 PGS
iterations (``studies/physics_convergence.py``)."""
GLOBAL_CFM = 1e-6
"""A little constraint-force mixing keeps the direct solver's matrices well conditioned."""


class PyBulletEngine:
    """One PyBullet client running the Snakebot in a scene."""

    def __init__(self) -> None:
        self._client = pb.connect(pb.DIRECT)
        self._robot_id = -1
        self._wall_side: dict[int, int] = {}
        self._n_segments = 0
        self._motor_force = 0.0
        self._forces: list[float] = []
        self._max_speed = 0.0
        self._gain = 0.0

    # -- building -------------------------------------------------------------------------------
    def build(self, robot: RobotConfig, physics: PhysicsConfig, scene: Scene,
              period_s: float, world: WorldVariation = NOMINAL_WORLD) -> None:
        """Reset the client and create ground, walls and the robot at rest.

        A full reset every time: PyBullet's saveState/restoreState snapshot was tried and does
        not reproduce a fresh build bit for bit (solver caches survive it), so trials would
        depend on what the client simulated before.
        """
        c = self._client
        pb.resetSimulation(physicsClientId=c)
        # Bullet multiplies the two bodies' coefficients; sqrt on every body gives mu for
        # every pair (ground, wall and segment-segment alike).
        mu = math.sqrt(robot.friction)
        if physics.solver not in SOLVERS:
            raise ValueError(f'physics.solver: expected one of {sorted(SOLVERS)}, '
                             f'got {physics.solver!r}')
        with silenced_stdout():
            pb.setPhysicsEngineParameter(
                constraintSolverType=SOLVERS[physics.solver], globalCFM=GLOBAL_CFM,
                physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=period_s / physics.substeps, numSubSteps=0,
            numSolverIterations=physics.solver_iterations,
            enableConeFriction=0,  # pyramid approximation of Coulomb friction (SPEC 1)
            deterministicOverlappingPairs=1, physicsClientId=c)
        self._substeps = physics.substeps
        pb.setGravity(0, 0, -physics.gravity_m_s2, physicsClientId=c)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        ground = pb.createMultiBody(0, plane, physicsClientId=c)
        # A pair's friction is the product of its bodies': the ground's and the walls' own
        # coefficients are divided by the robot's share, so a segment meets theirs.
        ground_mu = mu if world.ground_friction is None else world.ground_friction / mu
        wall_given = world.wall_friction if world.wall_friction is not None else \
            scene.wall_friction
        wall_mu = mu if wall_given is None else wall_given / mu
        pb.changeDynamics(ground, -1, lateralFriction=ground_mu, restitution=0.0,
                          physicsClientId=c)
        if scene.terrain is not None:
            terrain = scene.terrain
            grid = terrain.grid()
            rows, columns = terrain.shape
            (x0, x1), (y0, y1) = terrain.x_range_m, terrain.y_range_m
            # Bullet's height field: X along its "rows", Y along its "columns", point (i, j) at
            # index i + j * rows (our grid is row = Y), centred on its middle height.
            shape = pb.createCollisionShape(
                pb.GEOM_HEIGHTFIELD, meshScale=[(x1 - x0) / (columns - 1),
                                                (y1 - y0) / (rows - 1), 1.0],
                heightfieldData=grid.ravel().tolist(), numHeightfieldRows=columns,
                numHeightfieldColumns=rows, physicsClientId=c)
            body = pb.createMultiBody(0, shape, basePosition=[
                (x0 + x1) / 2, (y0 + y1) / 2, (float(grid.min()) + float(grid.max())) / 2],
                physicsClientId=c)
            pb.changeDynamics(body, -1, lateralFriction=ground_mu, restitution=0.0,
                              physicsClientId=c)
        self._wall_side = {}
        # One static body per wall side, its boxes one compound shape: fewer bodies to build
        # and a contact query per side instead of per box.
        for side in SIDES:
            boxes = [box for box in scene.boxes if box.side == side]
            if not boxes:
                continue
            shape = pb.createCollisionShapeArray(
                [pb.GEOM_BOX] * len(boxes), halfExtents=[b.half_extents_m for b in boxes],
                collisionFramePositions=[b.centre_m for b in boxes], physicsClientId=c)
            body = pb.createMultiBody(0, shape, physicsClientId=c)
            pb.changeDynamics(body, -1, lateralFriction=wall_mu, restitution=0.0,
                              physicsClientId=c)
            self._wall_side[body] = SIDES.index(side)
        self._build_robot(robot, mu, world)
        self._motor_force = robot.max_torque_nm * world.torque_scale
        self._max_speed = robot.max_speed_rad_s * world.speed_scale
        self._forces = [0.0 if k in world.limp_actuators else self._motor_force
                        for k in range(2 * robot.n_joints)]
        self._gain = physics.servo_position_gain
        self.apply_commands(np.zeros(2 * robot.n_joints))

    def _build_robot(self, robot: RobotConfig, mu: float, world: WorldVariation) -> None:
        c = self._client
        n, half = robot.n_segments, robot.spacing_m / 2
        base_pos = rest_positions(robot, world)[0]
        w, x, y, z = start_quaternion(world)
        scales = world.segment_mass_scale or (1.0,) * n
        # Sphere links keep their frame at the joint point and their centre half a spacing
        # further down the chain, so both actuators of a joint pivot about the same point.
        head_shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=robot.radius_m,
                                             physicsClientId=c)
        link_shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=robot.radius_m,
                                             collisionFramePosition=[0, -half, 0],
                                             physicsClientId=c)
        masses, shapes, positions, inertial, parents, types, axes = [], [], [], [], [], [], []
        for i in range(1, n):
            sphere_parent = 2 * (i - 1)  # link index + 1 of segment i-1 (0 is the base)
            masses += [CARDAN_MASS_KG, robot.mass_kg * scales[i]]
            shapes += [-1, link_shape]
            # Link frames sit at joint points: the first one half a spacing past the head's
            # centre, every later one a full spacing past the previous joint point.
            positions += [[0, -half if i == 1 else -robot.spacing_m, 0], [0, 0, 0]]
            inertial += [[0, 0, 0], [0, -half, 0]]
            parents += [sphere_parent, 2 * (i - 1) + 1]
            types += [pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE]
            axes += [[1, 0, 0], [0, 0, 1]]
        count = len(masses)
        self._robot_id = pb.createMultiBody(
            baseMass=robot.mass_kg * scales[0], baseCollisionShapeIndex=head_shape,
            basePosition=base_pos, baseOrientation=[x, y, z, w],
            linkMasses=masses, linkCollisionShapeIndices=shapes,
            linkVisualShapeIndices=[-1] * count, linkPositions=positions,
            linkOrientations=[[0, 0, 0, 1]] * count, linkInertialFramePositions=inertial,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * count, linkParentIndices=parents,
            linkJointTypes=types, linkJointAxis=axes, flags=pb.URDF_USE_SELF_COLLISION,
            physicsClientId=c)
        body = self._robot_id
        self._n_segments = n
        self._sphere_links = [-1] + [2 * i - 1 for i in range(1, n)]
        self._segment_of_link = {link: k for k, link in enumerate(self._sphere_links)}
        self._joints = list(range(0, count, 2)) + list(range(1, count, 2))
        for link in range(-1, count):
            pb.changeDynamics(body, link, lateralFriction=mu, restitution=0.0,
                              linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        for link in range(0, count, 2):
            pb.changeDynamics(body, link, localInertiaDiagonal=[CARDAN_INERTIA_KG_M2] * 3,
                              physicsClientId=c)
        for joint in range(count):
            pb.changeDynamics(body, joint, jointLowerLimit=-robot.joint_limit_rad,
                              jointUpperLimit=robot.joint_limit_rad, physicsClientId=c)
        # Neighbouring spheres overlap by design: no collision between them.
        for i in range(n - 1):
            pb.setCollisionFilterPair(body, body, self._sphere_links[i],
                                      self._sphere_links[i + 1], 0, physicsClientId=c)

    # -- the control loop -----------------------------------------------------------------------
    def apply_commands(self, targets_rad: np.ndarray) -> None:
        """Hand the 28 targets to PyBullet's position servos (torque and speed limited)."""
        c, body = self._client, self._robot_id
        speed, gain = self._max_speed, self._gain
        for joint, target, force in zip(self._joints, targets_rad.tolist(), self._forces,
                                        strict=True):
            pb.setJointMotorControl2(body, joint, pb.POSITION_CONTROL, targetPosition=target,
                                     force=force, maxVelocity=speed, positionGain=gain,
                                     physicsClientId=c)

    def step_period(self) -> None:
        """Run the physics sub-steps of one control period."""
        for _ in range(self._substeps):
            pb.stepSimulation(physicsClientId=self._client)

    def read_state(self) -> BodyState:
        """Sphere centres and frames, and the 28 actuators' angles and speeds."""
        c, body = self._client, self._robot_id
        base_pos, base_quat = pb.getBasePositionAndOrientation(body, physicsClientId=c)
        links = pb.getLinkStates(body, self._sphere_links[1:], physicsClientId=c)
        positions = np.array([base_pos] + [s[0] for s in links])
        matrix = pb.getMatrixFromQuaternion
        rotations = np.array([matrix(base_quat)] + [matrix(s[1]) for s in links])
        joints = pb.getJointStates(body, self._joints, physicsClientId=c)
        angles = np.array([j[0] for j in joints])
        speeds = np.array([j[1] for j in joints])
        return BodyState(positions=positions, rotations=rotations.reshape(-1, 3, 3),
                         joint_angles=angles, joint_velocities=speeds)

    def cast_rays(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Batch ray test against everything in the world."""
        results = pb.rayTestBatch(starts, ends, physicsClientId=self._client)
        # (object id, hit fraction) per ray; the id is -1 where nothing was hit.
        table = np.array([(r[0], r[2]) for r in results])
        hit = table[:, 0] >= 0
        fractions = np.where(hit, table[:, 1], 1.0)
        return RayHits(fractions=fractions, hit=hit)

    def wall_contacts(self) -> np.ndarray:
        """Which segment touches which wall side at this instant."""
        out = np.zeros((self._n_segments, len(SIDES)), dtype=bool)
        if not self._wall_side:
            return out
        segment_of = self._segment_of_link
        for body, side in self._wall_side.items():
            for point in pb.getContactPoints(bodyA=self._robot_id, bodyB=body,
                                             physicsClientId=self._client):
                out[segment_of[point[3]], side] = True
        return out

    def close(self) -> None:
        """Disconnect the client."""
        if self._client >= 0:
            pb.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> PyBulletEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
