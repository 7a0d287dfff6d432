"""MuJoCo implementation of :class:`~snakebot_ros.physics.engine.PhysicsEngine`: the fast engine.

The model is generated in code (``mujoco.MjSpec``) from the same :class:`RobotConfig` and
:class:`Scene` as PyBullet's, so there is one source of every number. Segment 0 (the head) is a
free body; each later segment is a child body of the one before, attached by two hinges that both
pass through the joint point halfway between the sphere centres: first the horizontal actuator
(axis X at rest), then the vertical one (axis Z of the frame the first has turned), which makes a
universal joint. MuJoCo never lets a child collide with its parent, so neighbours do not collide
and every other pair does.

The servos are velocity loops closed at the control rate, the way a hobby servo behaves: each
period the target is turned into the speed that reaches it by the end of the period, capped at
the servo's top speed, and a stiff velocity actuator with the servo's torque limit follows that
speed. The speed limit is therefore a limit on the joint's actual speed, as in PyBullet, and the
position loop is anchored on the actual angle every period, so a blocked joint does not wind up.
All state lives in ``mjData``; a build from scratch is a reset of it, so a trial does not depend on
what the engine simulated before.
"""
from __future__ import annotations


import mujoco
import numpy as np

from snakebot_ros.config import (NOMINAL_WORLD, MujocoSettings, PhysicsConfig, RobotConfig,
                                 WorldVariation)
from snakebot_ros.physics.engine import (BodyState, RayHits, choice, rest_positions,
                                         start_quaternion, substeps_per_period)
from snakebot_ros.scene import SIDES, Scene

INTEGRATORS = {'euler': mujoco.mjtIntegrator.mjINT_EULER,
               'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT}
SOLVERS = {'newton': mujoco.mjtSolver.mjSOL_NEWTON, 'cg': mujoco.mjtSolver.mjSOL_CG,
           'pgs': mujoco.mjtSolver.mjSOL_PGS}
_FREE_QPOS, _FREE_QVEL = 7, 6
# MuJoCo prints a warning per numerical failure straight to the terminal; here a failure ends the
# trial through the physics watchdog, which reports it, so the printout is noise.
mujoco.set_mju_user_warning(lambda message: None)
"""Coordinates of the head's free joint before the hinges' in ``qpos`` and ``qvel``."""


def _check(settings: MujocoSettings, period_s: float) -> int:
    """Sub-steps per control period; refuses settings that cannot run, naming the field."""
    choice(settings.integrator, INTEGRATORS, 'physics.mujoco.integrator')
    choice(settings.solver, SOLVERS, 'physics.mujoco.solver')
    return substeps_per_period(settings.timestep_s, period_s, 'physics.mujoco.timestep_s')


def build_spec(robot: RobotConfig, settings: MujocoSettings, scene: Scene,
               period_s: float, gravity_m_s2: float,
               world: WorldVariation = NOMINAL_WORLD) -> mujoco.MjSpec:
    """The MuJoCo model of the Snakebot in ``scene``, generated from the configuration, with
    the body's part of ``world`` applied."""
    substeps = _check(settings, period_s)
    spec = mujoco.MjSpec()
    spec.modelname = 'snakebot'
    spec.compiler.degree = False  # every angle here is in radians
    opt = spec.option
    opt.timestep = period_s / substeps
    opt.integrator = INTEGRATORS[settings.integrator]
    opt.solver = SOLVERS[settings.solver]
    opt.iterations = settings.iterations
    opt.impratio = settings.impratio
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL  # SPEC 1: pyramid approximation of Coulomb
    opt.gravity = (0.0, 0.0, -gravity_m_s2)
    # A numerical failure must end the trial through the watchdog, never silently restart the
    # body at its rest pose, which MuJoCo does by default.
    opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    solref = [settings.contact_timeconst_s * world.contact_timeconst_scale,
              settings.contact_dampratio]
    # condim 3: sliding friction only (no torsional or rolling friction), as in PyBullet.
    friction = [robot.friction, 0.0, 0.0]
    ground_mu = robot.friction if world.ground_friction is None else world.ground_friction
    wall_mu = (world.wall_friction if world.wall_friction is not None else
               scene.wall_friction if scene.wall_friction is not None else robot.friction)
    # MuJoCo takes the larger friction of two geoms unless one has priority: the ground and
    # the walls have it, so their own friction is what a segment meets.
    top = spec.worldbody
    top.add_geom(name='ground', type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                 friction=[ground_mu, 0.0, 0.0], solref=solref, condim=3, priority=1)
    if scene.terrain is not None:
        terrain = scene.terrain
        grid = terrain.grid()
        top_m = max(float(grid.max()), 1e-6)
        (x0, x1), (y0, y1) = terrain.x_range_m, terrain.y_range_m
        # Row 0 of a MuJoCo height field lies at its lowest Y, column 0 at its lowest X.
        spec.add_hfield(name='terrain', nrow=terrain.shape[0], ncol=terrain.shape[1],
                        size=[(x1 - x0) / 2, (y1 - y0) / 2, top_m, 0.01],
                        userdata=list((grid / top_m).ravel()))
        top.add_geom(name='terrain', type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname='terrain',
                     pos=[(x0 + x1) / 2, (y0 + y1) / 2, 0.0], friction=[ground_mu, 0.0, 0.0],
                     solref=solref, condim=3, priority=1)
    for k, box in enumerate(scene.boxes):
        top.add_geom(name=f'wall_{box.side}_{k}', type=mujoco.mjtGeom.mjGEOM_BOX,
                     pos=list(box.centre_m), size=list(box.half_extents_m),
                     friction=[wall_mu, 0.0, 0.0], solref=solref, condim=3, priority=1)
    half = robot.spacing_m / 2
    masses = world.segment_mass_scale or (1.0,) * robot.n_segments
    parent = top
    for i, centre in enumerate(rest_positions(robot, world)):
        pos = centre if i == 0 else [0.0, -robot.spacing_m, 0.0]
        body = parent.add_body(name=f'segment_{i:02d}', pos=list(pos))
        if i == 0:
            body.quat = list(start_quaternion(world))
        if i == 0:
            body.add_freejoint(name='root')
        else:
            for suffix, axis in (('horizontal', [1.0, 0.0, 0.0]), ('vertical', [0.0, 0.0, 1.0])):
                body.add_joint(name=f'joint_{i:02d}_{suffix}', type=mujoco.mjtJoint.mjJNT_HINGE,
                               pos=[0.0, half, 0.0], axis=axis,
                               limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                               range=[-robot.joint_limit_rad, robot.joint_limit_rad],
                               armature=settings.armature_kg_m2 * world.rotor_inertia_scale)
        body.add_geom(name=f'sphere_{i:02d}', type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[robot.radius_m, 0, 0], mass=robot.mass_kg * masses[i],
                      friction=friction,
                      solref=solref, condim=3)
        parent = body
    torque = robot.max_torque_nm * world.torque_scale
    speed = robot.max_speed_rad_s * world.speed_scale
    stiffness = settings.servo_stiffness * world.servo_stiffness_scale
    index = 0
    for suffix in ('horizontal', 'vertical'):
        for i in range(1, robot.n_segments):
            actuator = spec.add_actuator(name=f'servo_{i:02d}_{suffix}',
                                         target=f'joint_{i:02d}_{suffix}',
                                         trntype=mujoco.mjtTrn.mjTRN_JOINT)
            limp = index in world.limp_actuators
            index += 1
            # A limp servo gives no torque at all: its joint swings freely.
            actuator.set_to_velocity(kv=0.0 if limp else stiffness * torque / speed)
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            actuator.ctrlrange = [-speed, speed]
            if stiffness > 1.0:
                actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
                actuator.forcerange = [-torque, torque]
    return spec


class MujocoEngine:
    """One MuJoCo model and its data running the Snakebot in a scene."""

    def __init__(self) -> None:
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._key: tuple[object, ...] | None = None

    # -- building -------------------------------------------------------------------------------
    def build(self, robot: RobotConfig, physics: PhysicsConfig, scene: Scene,
              period_s: float, world: WorldVariation = NOMINAL_WORLD) -> None:
        """Create ground, walls and the robot at rest; the model is compiled once per
        configuration, world and scene, and every later build only resets the data."""
        key = (robot, physics.mujoco, physics.gravity_m_s2, scene, period_s, world)
        if key != self._key:
            spec = build_spec(robot, physics.mujoco, scene, period_s, physics.gravity_m_s2,
                              world)
            self.model = spec.compile()
            self.data = mujoco.MjData(self.model)
            self._key = key
            self._index(robot, scene)
        assert self.model is not None and self.data is not None
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_kinematics(self.model, self.data)
        self._period_s = period_s
        self._substeps = round(period_s / self.model.opt.timestep)
        top, limit = robot.max_speed_rad_s * world.speed_scale, robot.joint_limit_rad
        # The bounds as arrays and one buffer: a ufunc is cheaper on arrays than on Python
        # floats, twice per period (the values are the same, so are the results).
        count = 2 * robot.n_joints
        self._stops = (np.full(count, -limit), np.full(count, limit))
        self._top = (np.full(count, -top), np.full(count, top))
        self._speed = np.empty(count)

    def _index(self, robot: RobotConfig, scene: Scene) -> None:
        model = self.model
        assert model is not None
        n, nj = robot.n_segments, robot.n_joints
        self._n_segments = n
        self._bodies = np.array([model.body(f'segment_{i:02d}').id for i in range(n)])
        # The segments are bodies 1...n in order (each the child of the one before): a slice
        # reads them, cheaper than an index array (which is kept as the check of it).
        first = int(self._bodies[0])
        if not np.array_equal(self._bodies, np.arange(first, first + n)):
            raise RuntimeError('the MuJoCo model does not number its segments in order')
        self._body_slice = slice(first, first + n)
        self._qpos = np.concatenate([_FREE_QPOS + 2 * np.arange(nj),
                                     _FREE_QPOS + 2 * np.arange(nj) + 1])
        self._qvel = np.concatenate([_FREE_QVEL + 2 * np.arange(nj),
                                     _FREE_QVEL + 2 * np.arange(nj) + 1])
        # Per geom: which wall side it belongs to and which segment it is (-1: neither).
        side = np.full(model.ngeom, -1)
        segment = np.full(model.ngeom, -1)
        for k, box in enumerate(scene.boxes):
            side[model.geom(f'wall_{box.side}_{k}').id] = SIDES.index(box.side)
        for i in range(n):
            segment[model.geom(f'sphere_{i:02d}').id] = i
        self._side_of_geom, self._segment_of_geom = side, segment
        self._ray_geom = np.zeros(1, dtype=np.int32)

    # -- the control loop -----------------------------------------------------------------------
    def apply_commands(self, targets_rad: np.ndarray) -> None:
        """Turn the 28 targets into the speeds that reach them by the end of the period,
        capped at the servos' top speed, for the velocity loops to follow."""
        data = self.data
        assert data is not None
        # The servo's firmware never asks for more than its stops (ufuncs: np.clip's checks
        # cost more than the arithmetic here).
        speed, (low, high), (slowest, fastest) = self._speed, self._stops, self._top
        np.maximum(targets_rad, low, out=speed)
        np.minimum(speed, high, out=speed)
        speed -= data.qpos[self._qpos]
        speed /= self._period_s
        np.minimum(np.maximum(speed, slowest, out=speed), fastest, out=data.ctrl)

    def step_period(self) -> None:
        """Run the physics sub-steps of one control period."""
        mujoco.mj_step(self.model, self.data, nstep=self._substeps)

    def read_state(self) -> BodyState:
        """Sphere centres and frames, and the 28 actuators' angles and speeds."""
        model, data = self.model, self.data
        assert model is not None and data is not None
        # mj_step leaves the frames of the state before its last integration: bring them to
        # the current state (kinematics only; nothing the next step depends on).
        mujoco.mj_kinematics(model, data)
        bodies = self._body_slice
        return BodyState(positions=data.xpos[bodies].copy(),
                         rotations=data.xmat[bodies].reshape(-1, 3, 3).copy(),
                         joint_angles=data.qpos[self._qpos],
                         joint_velocities=data.qvel[self._qvel])

    def cast_rays(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Ray tests against everything in the world (ground, walls, every segment)."""
        model, data = self.model, self.data
        n = len(starts)
        fractions = np.ones(n)
        hit = np.zeros(n, dtype=bool)
        geom = self._ray_geom
        vectors = np.asarray(ends, dtype=float) - starts
        for i in range(n):
            # With an unnormalised direction mj_ray returns the distance in units of its
            # length: the fraction of the ray, as PyBullet reports it.
            fraction = mujoco.mj_ray(model, data, starts[i], vectors[i], None, 1, -1, geom)
            if 0.0 <= fraction <= 1.0:
                fractions[i], hit[i] = fraction, True
        return RayHits(fractions=fractions, hit=hit)

    def wall_contacts(self) -> np.ndarray:
        """Which segment touches which wall side, from the contacts of the last step."""
        data = self.data
        assert data is not None
        out = np.zeros((self._n_segments, len(SIDES)), dtype=bool)
        if data.ncon:
            pairs = data.contact.geom[:data.ncon]
            for a, b in ((0, 1), (1, 0)):
                side = self._side_of_geom[pairs[:, a]]
                segment = self._segment_of_geom[pairs[:, b]]
                touching = (side >= 0) & (segment >= 0)
                out[segment[touching], side[touching]] = True
        return out

    def close(self) -> None:
        """Drop the model and its data."""
        self.model = self.data = None
        self._key = None

    def __enter__(self) -> MujocoEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
