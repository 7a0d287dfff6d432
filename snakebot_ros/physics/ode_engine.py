"""ODE implementation of :class:`~snakebot_ros.physics.engine.PhysicsEngine`: the paper's engine.

The Open Dynamics Engine 0.16 runs the model of the paper's Table 2: 15 spheres, 14 universal
joints with stops at ±55°, two actuators per joint (the universal joint's own motors, or a
``dAMotorEuler`` angular motor as the paper names it: ``OdeSettings.actuator``), and contacts
with the pyramid approximation of Coulomb friction (``dContactApprox1``: each of two friction
forces bounded by mu times the normal force, along tangent directions ODE takes from the contact
normal, which on the ground are world X and Y). Neighbouring spheres are connected by a joint
and never collide; every other pair does.

The world lives in a small C stepper (``_odesim.c``, built with the package against libode)
that ctypes drives a control period at a time: ODE's collision callback runs for every touching
pair in every physics step, and through a Python binding those callbacks cost more than the
physics. The servos are the MuJoCo engine's: each period a target becomes the speed that
reaches it by the period's end, capped at the top speed, which the joint motor then holds with
at most the servo's torque. Every build starts from a new ODE world, so a trial does not depend
on what the engine simulated before.
"""
from __future__ import annotations

import ctypes
import importlib.util
import math
from pathlib import Path

import numpy as np

from snakebot_ros.config import (NOMINAL_WORLD, ODE_ACTUATORS, ODE_SOLVERS, OdeSettings,
                                 PhysicsConfig, RobotConfig, WorldVariation)
from snakebot_ros.physics.engine import (BodyState, RayHits, choice, rest_positions,
                                         start_quaternion, substeps_per_period)
from snakebot_ros.scene import SIDES, Scene

MISSING_MESSAGE = ('the ODE engine needs the Open Dynamics Engine 0.16 and its headers '
                   '(Debian/Ubuntu: apt-get install libode-dev), then the package built again '
                   '(make, or pip install -e .)')

_F64 = ctypes.POINTER(ctypes.c_double)
_U8 = ctypes.POINTER(ctypes.c_uint8)


class _Params(ctypes.Structure):
    """Mirror of ``OdeParams`` in ``_odesim.c`` (checked against its size at load)."""

    _fields_ = [('n_segments', ctypes.c_int), ('radius_m', ctypes.c_double),
                ('spacing_m', ctypes.c_double), ('joint_limit_rad', ctypes.c_double),
                ('gravity_m_s2', ctypes.c_double), ('timestep_s', ctypes.c_double),
                ('substeps', ctypes.c_int), ('solver', ctypes.c_int),
                ('iterations', ctypes.c_int), ('sor_w', ctypes.c_double),
                ('erp', ctypes.c_double), ('cfm', ctypes.c_double),
                ('stop_erp', ctypes.c_double), ('stop_cfm', ctypes.c_double),
                ('contact_erp', ctypes.c_double), ('contact_cfm', ctypes.c_double),
                ('surface_layer_m', ctypes.c_double),
                ('max_correcting_vel_m_s', ctypes.c_double),
                ('ground_mu', ctypes.c_double), ('wall_mu', ctypes.c_double),
                ('self_mu', ctypes.c_double), ('friction_approx1', ctypes.c_int),
                ('friction_yaw_rad', ctypes.c_double), ('actuator', ctypes.c_int),
                ('period_s', ctypes.c_double), ('start_quat', ctypes.c_double * 4)]


_SOLVER_CODES = {'step': 0, 'quickstep': 1}
"""The stepper's codes of :data:`ODE_SOLVERS`."""
_LIBRARY: ctypes.CDLL | None = None


def library_path() -> Path | None:
    """Where the built stepper is, or None when the package was built without ODE."""
    spec = importlib.util.find_spec('snakebot_ros.physics._odesim')
    return Path(spec.origin) if spec is not None and spec.origin else None


def load_library() -> ctypes.CDLL:
    """The built stepper, loaded once; ``RuntimeError`` with what to install when it cannot be."""
    global _LIBRARY
    if _LIBRARY is not None:
        return _LIBRARY
    path = library_path()
    if path is None:
        raise RuntimeError(f'--engine ode: the ODE stepper is not built; {MISSING_MESSAGE}')
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as error:
        raise RuntimeError(f'--engine ode: cannot load {path.name} ({error}); '
                           f'{MISSING_MESSAGE}') from None
    lib.ode_sim_params_size.restype = ctypes.c_int
    if lib.ode_sim_params_size() != ctypes.sizeof(_Params):
        raise RuntimeError(f'--engine ode: {path.name} is out of date; build the package again '
                           '(make, or pip install -e .)')
    lib.ode_sim_new.restype = ctypes.c_void_p
    lib.ode_sim_new.argtypes = [ctypes.POINTER(_Params), _F64, _F64, ctypes.c_int, _F64,
                                ctypes.POINTER(ctypes.c_int), _F64, ctypes.c_double,
                                ctypes.c_int, ctypes.c_int, _F64, _F64]
    lib.ode_sim_free.argtypes = [ctypes.c_void_p]
    lib.ode_sim_servo.argtypes = [ctypes.c_void_p, _F64]
    lib.ode_sim_step.argtypes = [ctypes.c_void_p]
    lib.ode_sim_step.restype = ctypes.c_int
    lib.ode_sim_state.argtypes = [ctypes.c_void_p, _F64, _F64, _F64, _F64]
    lib.ode_sim_wall_contacts.argtypes = [ctypes.c_void_p, _U8]
    lib.ode_sim_rays.argtypes = [ctypes.c_void_p, ctypes.c_int, _F64, _F64, _F64, _U8]
    _LIBRARY = lib
    return lib


def _f64(array: np.ndarray) -> ctypes._Pointer[ctypes.c_double]:
    return array.ctypes.data_as(_F64)


def substeps_of(settings: OdeSettings, period_s: float) -> int:
    """Physics steps per control period; refuses settings that cannot run, naming the field."""
    choice(settings.solver, ODE_SOLVERS, 'physics.ode.solver')
    choice(settings.actuator, ODE_ACTUATORS, 'physics.ode.actuator')
    return substeps_per_period(settings.timestep_s, period_s, 'physics.ode.timestep_s')


class OdeEngine:
    """One ODE world running the Snakebot in a scene."""

    def __init__(self) -> None:
        self._lib = load_library()
        self._sim: int | None = None
        self._n = 0

    # -- building -------------------------------------------------------------------------------
    def build(self, robot: RobotConfig, physics: PhysicsConfig, scene: Scene,
              period_s: float, world: WorldVariation = NOMINAL_WORLD) -> None:
        """Create ground, walls and the robot at rest in a new ODE world."""
        settings = physics.ode
        substeps = substeps_of(settings, period_s)
        self._free()
        n, nj = robot.n_segments, robot.n_joints
        wall_mu = (world.wall_friction if world.wall_friction is not None else
                   scene.wall_friction if scene.wall_friction is not None else robot.friction)
        params = _Params(
            n_segments=n, radius_m=robot.radius_m, spacing_m=robot.spacing_m,
            joint_limit_rad=robot.joint_limit_rad, gravity_m_s2=physics.gravity_m_s2,
            timestep_s=period_s / substeps, substeps=substeps,
            solver=_SOLVER_CODES[settings.solver],
            iterations=settings.iterations, sor_w=settings.sor_w, erp=settings.erp,
            cfm=settings.cfm, stop_erp=settings.stop_erp, stop_cfm=settings.stop_cfm,
            contact_erp=settings.contact_erp,
            contact_cfm=settings.contact_cfm, surface_layer_m=settings.surface_layer_m,
            max_correcting_vel_m_s=settings.max_correcting_speed_m_s,
            ground_mu=robot.friction if world.ground_friction is None else
            world.ground_friction, wall_mu=wall_mu, self_mu=robot.friction,
            friction_approx1=int(settings.friction_approx1),
            friction_yaw_rad=math.radians(settings.friction_yaw_deg),
            actuator=ODE_ACTUATORS.index(settings.actuator), period_s=period_s,
            start_quat=(ctypes.c_double * 4)(*start_quaternion(world)))
        masses = robot.mass_kg * np.asarray(world.segment_mass_scale or (1.0,) * n, dtype=float)
        rest = np.ascontiguousarray(rest_positions(robot, world), dtype=float)
        boxes = np.array([[*b.centre_m, *b.half_extents_m] for b in scene.boxes],
                         dtype=float).reshape(-1, 6)
        sides = (ctypes.c_int * max(len(scene.boxes), 1))(
            *[SIDES.index(b.side) for b in scene.boxes])
        torque = robot.max_torque_nm * world.torque_scale
        torques = np.array([0.0 if k in world.limp_actuators else torque
                            for k in range(2 * nj)])
        rows = columns = 0
        heights = extent = np.zeros(4)
        if scene.terrain is not None:
            grid = scene.terrain.grid()
            rows, columns = grid.shape
            heights = np.ascontiguousarray(grid, dtype=float)
            extent = np.array([*scene.terrain.x_range_m, *scene.terrain.y_range_m])
        handle = self._lib.ode_sim_new(
            ctypes.byref(params), _f64(masses), _f64(rest), len(scene.boxes),
            _f64(np.ascontiguousarray(boxes)), sides, _f64(torques),
            robot.max_speed_rad_s * world.speed_scale, rows, columns, _f64(heights),
            _f64(extent))
        if not handle:
            raise ValueError(f'ode: cannot build a chain of {n} segments')
        self._sim = handle
        self._n, self._nj = n, nj
        self._positions = np.zeros((n, 3))
        self._rotations = np.zeros((n, 3, 3))
        self._angles = np.zeros(2 * nj)
        self._rates = np.zeros(2 * nj)
        self._targets = np.zeros(2 * nj)
        self._contacts = np.zeros((n, len(SIDES)), dtype=np.uint8)
        # The rays' buffers, one ray a segment; other counts get buffers of their own.
        self._ray_starts, self._ray_ends = np.zeros((n, 3)), np.zeros((n, 3))
        self._fractions, self._hits = np.ones(n), np.zeros(n, dtype=np.uint8)
        # ctypes pointers made once: casting every buffer anew each period cost about 6 % of
        # a 20 s trial.
        self._pointers = {name: _f64(getattr(self, f'_{name}')) for name in (
            'positions', 'rotations', 'angles', 'rates', 'targets', 'ray_starts', 'ray_ends',
            'fractions')}
        self._hits_pointer = self._hits.ctypes.data_as(_U8)
        self._contacts_pointer = self._contacts.ctypes.data_as(_U8)
        self.apply_commands(np.zeros(2 * nj))

    # -- the control loop -----------------------------------------------------------------------
    def apply_commands(self, targets_rad: np.ndarray) -> None:
        """The 28 servo targets; the stepper turns them into capped motor speeds."""
        self._targets[:] = targets_rad
        self._lib.ode_sim_servo(self._sim, self._pointers['targets'])

    def step_period(self) -> None:
        """Run the physics sub-steps of one control period (a non-finite state stops the
        world where it is, and the trial's watchdog reports it)."""
        self._lib.ode_sim_step(self._sim)

    def read_state(self) -> BodyState:
        """Sphere centres and frames, and the 28 actuators' angles and speeds."""
        pointers = self._pointers
        self._lib.ode_sim_state(self._sim, pointers['positions'], pointers['rotations'],
                                pointers['angles'], pointers['rates'])
        return BodyState(positions=self._positions.copy(), rotations=self._rotations.copy(),
                         joint_angles=self._angles.copy(), joint_velocities=self._rates.copy())

    def cast_rays(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Ray tests against everything in the world (ground, walls, every segment)."""
        n = len(starts)
        if n != len(self._fractions):
            a = np.ascontiguousarray(starts, dtype=float)
            b = np.ascontiguousarray(ends, dtype=float)
            fractions, hit = np.ones(n), np.zeros(n, dtype=np.uint8)
            self._lib.ode_sim_rays(self._sim, n, _f64(a), _f64(b), _f64(fractions),
                                   hit.ctypes.data_as(_U8))
            return RayHits(fractions=fractions, hit=hit.astype(bool))
        self._ray_starts[:] = starts
        self._ray_ends[:] = ends
        pointers = self._pointers
        self._lib.ode_sim_rays(self._sim, n, pointers['ray_starts'], pointers['ray_ends'],
                               pointers['fractions'], self._hits_pointer)
        return RayHits(fractions=self._fractions.copy(), hit=self._hits.astype(bool))

    def wall_contacts(self) -> np.ndarray:
        """Which segment touches which wall side, from the contacts of the last step."""
        self._lib.ode_sim_wall_contacts(self._sim, self._contacts_pointer)
        return self._contacts.astype(bool)

    def _free(self) -> None:
        if getattr(self, '_sim', None) is not None:
            self._lib.ode_sim_free(self._sim)
            self._sim = None

    def close(self) -> None:
        """Destroy the world."""
        self._free()

    def __del__(self) -> None:
        self._free()

    def __enter__(self) -> OdeEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
