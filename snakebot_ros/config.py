"""Frozen configuration of the robot, the physics and the trial (SPEC sections 1 and 5).

Every number that shapes a trial lives here, with its unit, so that a run is a pure function of a
configuration and a genome. Angles are radians unless a name says ``_deg``; lengths are metres
unless a name says ``_cm``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

N_SEGMENTS = 15
N_JOINTS = N_SEGMENTS - 1


@dataclass(frozen=True)
class RobotConfig:
    """The Snakebot of the paper's Table 2."""

    n_segments: int = N_SEGMENTS
    """Spheres in the chain, indexed 0 (head) to n-1 (tail)."""
    radius_m: float = 0.03
    """Sphere radius. Metres."""
    mass_kg: float = 0.1
    """Mass of one sphere. Kilograms."""
    spacing_m: float = 0.045
    """Centre-to-centre distance of neighbours (25 % overlap of the diameter). Metres."""
    max_torque_nm: float = 12000e-5 * 9.80665
    """Servo torque limit: 12000 g·cm = 1.177 N·m."""
    max_speed_rad_s: float = math.radians(100.0)
    """Servo speed limit: 100 °/s."""
    joint_limit_rad: float = math.radians(55.0)
    """Symmetric stop of both actuators of every joint: ±55°."""
    friction: float = 0.5
    """Coulomb friction against ground and walls (pyramid approximation)."""

    @property
    def n_joints(self) -> int:
        """Universal joints: one between each pair of neighbours."""
        return self.n_segments - 1

    @property
    def length_m(self) -> float:
        """Tip-to-tip length L of the straight body. Metres."""
        return self.spacing_m * (self.n_segments - 1) + 2.0 * self.radius_m


ENGINES = ('pybullet', 'mujoco', 'ode')
"""Physics engines a trial can run on: PyBullet (the reference), MuJoCo (fast) and ODE (the
Open Dynamics Engine the paper used)."""


@dataclass(frozen=True)
class MujocoSettings:
    """MuJoCo's integration, contact and servo settings, chosen by
    ``studies/mujoco_convergence.py`` and calibrated against PyBullet
    (``studies/engine_calibration.py``; see README)."""

    timestep_s: float = 0.008
    """Physics step; a whole number of them makes one control period. Seconds."""
    integrator: str = 'implicitfast'
    """``euler``, ``implicitfast`` or ``implicit``: the implicit ones integrate the stiff servo
    damping unconditionally stably."""
    solver: str = 'newton'
    """Constraint solver: ``newton``, ``cg`` or ``pgs``."""
    iterations: int = 20
    """Most constraint-solver iterations per step."""
    contact_timeconst_s: float = 0.02
    """Contact softness: time constant of the contacts' spring-damper (solref[0]). Seconds."""
    contact_dampratio: float = 1.0
    """Damping ratio of the contacts' spring-damper (solref[1]); 1 is critical."""
    impratio: float = 1.0
    """Ratio of frictional to normal constraint impedance: above 1 friction is stiffer than
    the soft normal contact, so feet creep less under static load."""
    servo_stiffness: float = 1.0
    """Slope of the servos' torque-speed line in units of stall torque / top speed: 1 is a DC
    motor's line (full torque at stall, none at top speed); above 1 the torque is capped at the
    stall torque and falls to 0 over the last 1/stiffness of the speed range."""
    armature_kg_m2: float = 1e-3
    """Reflected rotor inertia of the geared servo, added to every actuated hinge (a rotor of
    about 1e-8 kg·m² behind a 1:300 gear train). Without it the hinges of the light distal
    spheres are driven far past the top speed by the rest of the body. kg·m²."""


FITNESS_READINGS = ('displacement', 'path')
"""Readings of a trial's fitness (SPEC 5 and 10): 150 x the centre of mass's displacement / the
goal distance (the paper's), or 150 x the planar length of its path / the goal distance."""


ODE_SOLVERS = ('quickstep', 'step')
"""ODE's steppers: ``quickstep`` (iterative, SOR-LCP) and ``step`` (the direct Dantzig LCP)."""
ODE_ACTUATORS = ('universal', 'amotor_euler')
"""How the ODE model drives a joint's two actuators: the universal joint's own two motors, or a
``dAMotorEuler`` angular motor beside it (the paper's Table 2)."""


@dataclass(frozen=True)
class OdeSettings:
    """The Open Dynamics Engine's stepping, contact and actuator settings, chosen by
    ``studies/ode_convergence.py`` (see ``docs/ode.md``)."""

    timestep_s: float = 0.01
    """Physics step; a whole number of them makes one control period (here 4). Seconds. From 1
    to 20 ms the direct solver's fitness error on the reference gaits is within the chaos
    floor's band (at 40 ms it is not); what rules out coarser steps is generation 0 of a run,
    whose random trees slam joints against their stops and fold the body onto itself: at
    13.3 ms their joints are forced far past the stops (to 178 degrees), at 10 ms with rigid
    stops by at most 14 degrees (``studies/ode_convergence.py``)."""
    solver: str = 'step'
    """One of :data:`ODE_SOLVERS`. Quickstep's 20 iterations do not hold the servos' motor
    constraints along the chain (joints run at up to 3 x their top speed) and its fitness error
    is 3 to 5 x the direct solver's at every step."""
    iterations: int = 20
    """Quickstep's iterations per step."""
    sor_w: float = 1.3
    """Quickstep's over-relaxation factor."""
    erp: float = 0.2
    """Error reduction of the joints (share of a joint error corrected per step)."""
    cfm: float = 1e-5
    """Constraint force mixing of the joints (softness)."""
    stop_erp: float = 0.95
    """Error reduction of the joints' stops at +-55 degrees: a stop is a hard end of travel,
    corrected almost at once (at ODE's default of 0.2, a folded body pushes its joints tens of
    degrees past the stops)."""
    stop_cfm: float = 0.0
    """Constraint force mixing of the joints' stops (0: rigid)."""
    contact_erp: float = 0.2
    """Error reduction of the contacts."""
    contact_cfm: float = 1e-5
    """Constraint force mixing of the contacts."""
    surface_layer_m: float = 0.001
    """Depth contacts may sink before they are corrected: keeps resting contacts steady.
    Metres."""
    max_correcting_speed_m_s: float = 0.0
    """Fastest speed at which ODE pushes penetrating contacts apart (0: no limit, ODE's
    default). m/s."""
    friction_approx1: bool = True
    """``dContactApprox1``: each friction force bounded by mu times the contact's normal
    force, along two tangent directions that ODE picks from the normal (world X and Y on the
    ground): a friction box. False: ODE's approximation 0, a force bound of mu in newtons."""
    friction_yaw_deg: float = 0.0
    """Turns the ground contacts' friction box about the vertical by this angle (0: ODE's own
    directions, world X and Y). For the heading study. Degrees."""
    actuator: str = 'universal'
    """One of :data:`ODE_ACTUATORS`. The universal joint's own two motors act about exactly
    the two axes whose angles the servos read; ``amotor_euler`` adds a separate angular motor
    per joint for the same two Euler axes and gives the same fitness within the chaos floor
    (``studies/ode_convergence.py``) at no gain."""


@dataclass(frozen=True)
class PhysicsConfig:
    """Integration settings, chosen by ``studies/physics_convergence.py`` (see README)."""

    engine: str = 'pybullet'
    """Which physics engine runs the trial: one of :data:`ENGINES`."""
    substeps: int = 5
    """Physics steps inside one 40 ms control period."""
    solver: str = 'dantzig'
    """Constraint solver: ``dantzig`` (Bullet's direct MLCP solver) or ``pgs`` (iterative
    projected Gauss-Seidel, PyBullet's default), which leaves the servo speed limit loose."""
    solver_iterations: int = 50
    """Constraint solver iterations per physics step (``pgs``; a fallback for ``dantzig``)."""
    gravity_m_s2: float = 9.80665
    """Downward gravity. m/s²."""
    servo_position_gain: float = 0.3
    """PyBullet position-servo gain (error-reduction fraction per step)."""
    mujoco: MujocoSettings = field(default_factory=MujocoSettings)
    """Settings of the MuJoCo engine (unused by the others)."""
    ode: OdeSettings = field(default_factory=OdeSettings)
    """Settings of the ODE engine (unused by the others)."""


@dataclass(frozen=True)
class WorldVariation:
    """How one world differs from the nominal model: a draw from a perturbation set
    (``snakebot_ros.perturb``), damage, or nothing (the defaults). Engines apply the body's part
    when they build; the trial loop applies the sensing and timing part."""

    segment_mass_scale: tuple[float, ...] = ()
    """Factor on the mass of each segment, head to tail; empty: all 1."""
    ground_friction: float | None = None
    """Coulomb friction against the ground; None: the robot's nominal friction."""
    wall_friction: float | None = None
    """Coulomb friction against the walls; None: the robot's nominal friction."""
    torque_scale: float = 1.0
    """Factor on every servo's torque limit."""
    speed_scale: float = 1.0
    """Factor on every servo's top speed."""
    limp_actuators: tuple[int, ...] = ()
    """Actuators (0..27: horizontal of joints 1..14, then vertical) that give no torque."""
    stuck_actuators: tuple[int, ...] = ()
    """Actuators held at 0 rad whatever they are commanded."""
    lrf_noise_m: float = 0.0
    """Standard deviation of Gaussian noise on every raw reading. Metres."""
    lrf_dropout: float = 0.0
    """Probability that a reading is lost (reads nothing)."""
    delay_periods: int = 0
    """Control periods between a command being computed and reaching the servos."""
    start_x_m: float = 0.0
    """Shift of the start pose along world X. Metres."""
    start_y_m: float = 0.0
    """Shift of the start pose along world Y. Metres."""
    start_heading_rad: float = 0.0
    """Turn of the start pose about world Z. Radians."""
    corridor_width_scale: float = 1.0
    """Factor on the width of every wall pair (about its centre line)."""
    servo_stiffness_scale: float = 1.0
    """Factor on the slope of the servos' torque-speed line (``MujocoSettings.servo_stiffness``:
    how hard the servo's position loop drives its motor, a firmware gain no datasheet gives).
    Model uncertainty of MuJoCo's servo; PyBullet's speed-clamped servo has no such slope."""
    rotor_inertia_scale: float = 1.0
    """Factor on the servos' reflected rotor inertia (``MujocoSettings.armature_kg_m2``).
    MuJoCo only: PyBullet's model has none."""
    contact_timeconst_scale: float = 1.0
    """Factor on the contacts' time constant (``MujocoSettings.contact_timeconst_s``, their
    softness; MuJoCo never goes below two steps). MuJoCo only: PyBullet's contacts are rigid."""
    noise_seed: int = 0
    """Seed of the sensor noise and dropouts of the trial."""
    imu_attitude_noise_rad: float = 0.0
    """Standard deviation of the IMU orientation's noise, about each of the segment's axes,
    per reading. Radians."""
    imu_yaw_drift_rad_s: float = 0.0
    """Rate at which the IMU's orientation drifts about the world's vertical. rad/s."""
    imu_gyro_noise_rad_s: float = 0.0
    """Standard deviation of the IMU angular velocity's noise, each axis. rad/s."""
    imu_gyro_bias_rad_s: tuple[float, ...] = ()
    """Constant bias of the IMU angular velocity, about the segment's three axes; empty: none.
    rad/s."""
    imu_accel_noise_m_s2: float = 0.0
    """Standard deviation of the IMU linear acceleration's noise, each axis. m/s²."""
    imu_accel_bias_m_s2: tuple[float, ...] = ()
    """Constant bias of the IMU linear acceleration, along the segment's three axes; empty:
    none. m/s²."""
    passage_width_scale: float = 1.0
    """Factor on the width of every wall pair after the first, about its centre line (the pair
    around the start keeps its width, so the body lying across it still fits)."""
    corridor_bend_scale: float = 1.0
    """Factor on the corridor's bend: on the Y of every wall pair's centre line (1: the scene's
    own; 0 straightens the corridor; -1 bends it the other way)."""

    @property
    def nominal(self) -> bool:
        """True when nothing differs from the nominal world."""
        return self == WorldVariation()


NOMINAL_WORLD = WorldVariation()
"""The nominal world: nothing perturbed, nothing damaged."""


@dataclass(frozen=True)
class TrialConfig:
    """One trial of a genome in a scene."""

    period_s: float = 0.04
    """Control period. Seconds (25 Hz)."""
    periods: int = 500
    """Control periods in a trial (500 × 40 ms = 20 s)."""
    scene: str = 'corridor'
    """Scene name (``corridor``, ``open``) or path of a scene JSON file."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    world: WorldVariation = field(default_factory=WorldVariation)
    """How this trial's world differs from the nominal one (nothing, by default)."""
    fitness_reading: str = 'displacement'
    """What the trial's ``fitness`` scores, one of :data:`FITNESS_READINGS`: the displacement
    of the centre of mass (SPEC 5), or the planar length of its path sampled once a control
    period (SPEC 10). A result carries both readings whichever this is."""

    def __post_init__(self) -> None:
        if self.fitness_reading not in FITNESS_READINGS:
            raise ValueError(f'fitness_reading: expected one of {", ".join(FITNESS_READINGS)}, '
                             f'got {self.fitness_reading!r}')

    @property
    def period_ns(self) -> int:
        """Control period in integer nanoseconds, the clock both the trial and ROS use."""
        return round(self.period_s * 1e9)

    @property
    def duration_s(self) -> float:
        """Length of the trial. Seconds."""
        return self.periods * self.period_ns / 1e9
