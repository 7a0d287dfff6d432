/*
 * The Snakebot in the Open Dynamics Engine: the world, its collisions, its servos and its rays,
 * stepped a whole control period per call.
 *
 * Why C: a trial is 500 control periods of several physics steps each, and every step runs
 * ODE's collision callback once per touching pair. Through a Python binding every callback and
 * every contact joint is a foreign call, which costs more than the physics. Here Python makes
 * five calls per control period (servo targets, step, state, rays, contacts) and ODE does the
 * rest. Everything the model is made of (sizes, masses, limits, frictions, solver settings)
 * comes from Python's configuration objects through OdeParams; nothing is decided here.
 *
 * Loaded with ctypes by snakebot_ros/physics/ode_engine.py, which mirrors OdeParams.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <ode/ode.h>

#define MAX_SEGMENTS 64
#define MAX_CONTACTS 4
#define N_SIDES 3

enum { ACTUATOR_UNIVERSAL = 0, ACTUATOR_AMOTOR_EULER = 1 };
enum { SOLVER_STEP = 0, SOLVER_QUICKSTEP = 1 };

/* Kinds of geom, kept in the geom's data pointer: a segment is its index (0...), the rest are
 * negative. */
#define KIND_GROUND (-1)
#define KIND_WALL(side) (-10 - (side))
#define IS_WALL(kind) ((kind) <= -10)
#define WALL_SIDE(kind) (-10 - (kind))

typedef struct {
    int n_segments;
    double radius_m;
    double spacing_m;
    double joint_limit_rad;
    double gravity_m_s2;
    double timestep_s;
    int substeps;
    int solver;             /* SOLVER_STEP or SOLVER_QUICKSTEP */
    int iterations;         /* quickstep iterations */
    double sor_w;           /* quickstep over-relaxation */
    double erp;             /* world error reduction (joints) */
    double cfm;             /* world constraint force mixing (joints) */
    double stop_erp;        /* error reduction of the joint stops */
    double stop_cfm;        /* constraint force mixing of the joint stops */
    double contact_erp;
    double contact_cfm;
    double surface_layer_m;
    double max_correcting_vel_m_s;
    double ground_mu;
    double wall_mu;
    double self_mu;
    int friction_approx1;   /* 1: dContactApprox1 (friction bound from the normal force) */
    double friction_yaw_rad;/* turns the ground's friction box about Z (0: ODE's own axes) */
    int actuator;           /* ACTUATOR_UNIVERSAL or ACTUATOR_AMOTOR_EULER */
    double period_s;
    double start_quat[4];   /* w, x, y, z */
} OdeParams;

typedef struct {
    OdeParams p;
    dWorldID world;
    dSpaceID space;
    dJointGroupID contacts;
    dGeomID ray;
    dGeomID ground;
    dGeomID terrain;
    dHeightfieldDataID terrain_data;
    int n_boxes;
    dGeomID *boxes;
    dBodyID bodies[MAX_SEGMENTS];
    dGeomID spheres[MAX_SEGMENTS];
    dJointID joints[MAX_SEGMENTS];
    dJointID motors[MAX_SEGMENTS];
    double torque_nm[2 * MAX_SEGMENTS];  /* per actuator: 0 for a limp one */
    double max_speed_rad_s;
    int record_contacts;
    unsigned char touching[MAX_SEGMENTS * N_SIDES];
    int blown_up;
    unsigned long rand_seed;  /* this world's own stream of ODE's generator */
    /* ray cast scratch */
    double ray_best;
} Sim;

static int ode_ready = 0;

static void quiet_message(int errnum, const char *msg, va_list ap) {
    (void)errnum; (void)msg; (void)ap;  /* LCP warnings: a failure shows as a blown-up state */
}

static void ensure_ode(void) {
    if (!ode_ready) {
        dInitODE2(0);
        dAllocateODEDataForThread(dAllocateMaskAll);
        dSetMessageHandler(quiet_message);
        ode_ready = 1;
    }
}

static intptr_t kind_of(dGeomID g) { return (intptr_t)dGeomGetData(g); }

static void near_callback(void *data, dGeomID a, dGeomID b) {
    Sim *sim = (Sim *)data;
    dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
    if (!ba && !bb) return;                    /* ground and walls never move */
    if (ba && bb && dAreConnected(ba, bb)) return;  /* overlapping neighbours */
    dContact contact[MAX_CONTACTS];
    int n = dCollide(a, b, MAX_CONTACTS, &contact[0].geom, sizeof(dContact));
    if (n <= 0) return;
    intptr_t ka = kind_of(a), kb = kind_of(b);
    double mu = sim->p.self_mu;
    intptr_t other = ka >= 0 ? kb : ka;        /* what the segment touches */
    intptr_t segment = ka >= 0 ? ka : kb;
    int ground = 0;
    if (other == KIND_GROUND) {
        mu = sim->p.ground_mu;
        ground = 1;
    } else if (IS_WALL(other)) {
        mu = sim->p.wall_mu;
        if (sim->record_contacts && segment >= 0 && segment < sim->p.n_segments)
            sim->touching[segment * N_SIDES + WALL_SIDE(other)] = 1;
    }
    for (int i = 0; i < n; i++) {
        dSurfaceParameters *s = &contact[i].surface;
        memset(s, 0, sizeof(*s));
        s->mode = dContactSoftERP | dContactSoftCFM;
        if (sim->p.friction_approx1) s->mode |= dContactApprox1;
        s->mu = mu;
        s->soft_erp = sim->p.contact_erp;
        s->soft_cfm = sim->p.contact_cfm;
        if (ground && sim->p.friction_yaw_rad != 0.0) {
            /* The friction box turned about the vertical: first direction at the yaw. */
            contact[i].fdir1[0] = cos(sim->p.friction_yaw_rad);
            contact[i].fdir1[1] = sin(sim->p.friction_yaw_rad);
            contact[i].fdir1[2] = 0.0;
            contact[i].fdir1[3] = 0.0;
            s->mode |= dContactFDir1;
        }
        dJointID j = dJointCreateContact(sim->world, sim->contacts, &contact[i]);
        dJointAttach(j, ba, bb);
    }
}

void ode_sim_free(Sim *sim);

/* Builds the world. masses: (n,) kg; rest: (n, 3) sphere centres; boxes: (n_boxes, 6) centre
 * and half extents, box_sides: (n_boxes,) side index; torques: (2 (n-1),) per actuator;
 * heights: terrain grid (rows along Y, lowest Y first; columns along X) or NULL. */
Sim *ode_sim_new(const OdeParams *params, const double *masses, const double *rest,
                 int n_boxes, const double *boxes, const int *box_sides,
                 const double *torques, double max_speed_rad_s,
                 int terrain_rows, int terrain_cols, const double *heights,
                 const double *terrain_box /* x0, x1, y0, y1 */) {
    if (params->n_segments < 2 || params->n_segments > MAX_SEGMENTS) return NULL;
    ensure_ode();
    Sim *sim = (Sim *)calloc(1, sizeof(Sim));
    if (!sim) return NULL;
    sim->p = *params;
    const OdeParams *p = &sim->p;
    int n = p->n_segments, nj = n - 1;
    sim->world = dWorldCreate();
    dWorldSetGravity(sim->world, 0, 0, -p->gravity_m_s2);
    dWorldSetERP(sim->world, p->erp);
    dWorldSetCFM(sim->world, p->cfm);
    dWorldSetQuickStepNumIterations(sim->world, p->iterations);
    dWorldSetQuickStepW(sim->world, p->sor_w);
    dWorldSetContactSurfaceLayer(sim->world, p->surface_layer_m);
    if (p->max_correcting_vel_m_s > 0)
        dWorldSetContactMaxCorrectingVel(sim->world, p->max_correcting_vel_m_s);
    dWorldSetAutoDisableFlag(sim->world, 0);
    /* A simple space tests every pair in insertion order: deterministic, and cheap for 40
     * geoms. */
    sim->space = dSimpleSpaceCreate(0);
    sim->contacts = dJointGroupCreate(0);
    sim->ground = dCreatePlane(sim->space, 0, 0, 1, 0);
    dGeomSetData(sim->ground, (void *)(intptr_t)KIND_GROUND);
    if (heights && terrain_rows >= 2 && terrain_cols >= 2) {
        /* ODE's height field is Y-up in its own frame: width along local X (our columns),
         * depth along local Z, which the rotation below points along world -Y, so its first
         * depth sample is our last row. */
        double *flipped = (double *)malloc(sizeof(double) * terrain_rows * terrain_cols);
        for (int r = 0; r < terrain_rows; r++)
            memcpy(flipped + r * terrain_cols, heights + (terrain_rows - 1 - r) * terrain_cols,
                   sizeof(double) * terrain_cols);
        double width = terrain_box[1] - terrain_box[0], depth = terrain_box[3] - terrain_box[2];
        sim->terrain_data = dGeomHeightfieldDataCreate();
        dGeomHeightfieldDataBuildDouble(sim->terrain_data, flipped, 1, width, depth,
                                        terrain_cols, terrain_rows, 1.0, 0.0, 0.01, 0);
        free(flipped);
        sim->terrain = dCreateHeightfield(sim->space, sim->terrain_data, 1);
        dMatrix3 R = {1, 0, 0, 0,  0, 0, -1, 0,  0, 1, 0, 0};
        dGeomSetRotation(sim->terrain, R);
        dGeomSetPosition(sim->terrain, (terrain_box[0] + terrain_box[1]) / 2,
                         (terrain_box[2] + terrain_box[3]) / 2, 0);
        dGeomSetData(sim->terrain, (void *)(intptr_t)KIND_GROUND);
    }
    sim->n_boxes = n_boxes;
    sim->boxes = (dGeomID *)calloc(n_boxes > 0 ? n_boxes : 1, sizeof(dGeomID));
    for (int k = 0; k < n_boxes; k++) {
        const double *b = boxes + 6 * k;
        dGeomID g = dCreateBox(sim->space, 2 * b[3], 2 * b[4], 2 * b[5]);
        dGeomSetPosition(g, b[0], b[1], b[2]);
        dGeomSetData(g, (void *)(intptr_t)KIND_WALL(box_sides[k]));
        sim->boxes[k] = g;
    }
    dQuaternion q = {p->start_quat[0], p->start_quat[1], p->start_quat[2], p->start_quat[3]};
    for (int i = 0; i < n; i++) {
        dBodyID body = dBodyCreate(sim->world);
        dMass m;
        dMassSetSphereTotal(&m, masses[i], p->radius_m);
        dBodySetMass(body, &m);
        dBodySetPosition(body, rest[3 * i], rest[3 * i + 1], rest[3 * i + 2]);
        dBodySetQuaternion(body, q);
        dGeomID g = dCreateSphere(sim->space, p->radius_m);
        dGeomSetBody(g, body);
        dGeomSetData(g, (void *)(intptr_t)i);
        sim->bodies[i] = body;
        sim->spheres[i] = g;
    }
    /* The head's frame: X is the horizontal actuators' axis at rest, Z the vertical ones'. */
    dMatrix3 R0;
    dRfromQ(R0, q);
    double ax[3] = {R0[0], R0[4], R0[8]}, az[3] = {R0[2], R0[6], R0[10]};
    for (int i = 1; i < n; i++) {
        /* Body 1 is the child, body 2 the parent: ODE measures a joint's angles as body 1's
         * turn relative to body 2, which makes a positive angle the child's positive turn about
         * the axis, as in the other engines. Axis 1 (on the child) is the vertical actuator's,
         * axis 2 (on the parent) the horizontal one's: the child turns first about the parent's
         * X, then about its own Z. */
        dJointID j = dJointCreateUniversal(sim->world, 0);
        dJointAttach(j, sim->bodies[i], sim->bodies[i - 1]);
        const double *a = rest + 3 * (i - 1), *c = rest + 3 * i;
        dJointSetUniversalAnchor(j, (a[0] + c[0]) / 2, (a[1] + c[1]) / 2, (a[2] + c[2]) / 2);
        dJointSetUniversalAxis1(j, az[0], az[1], az[2]);
        dJointSetUniversalAxis2(j, ax[0], ax[1], ax[2]);
        double lim = p->joint_limit_rad;
        dJointSetUniversalParam(j, dParamLoStop, -lim);
        dJointSetUniversalParam(j, dParamHiStop, lim);
        dJointSetUniversalParam(j, dParamLoStop2, -lim);
        dJointSetUniversalParam(j, dParamHiStop2, lim);
        dJointSetUniversalParam(j, dParamStopERP, p->stop_erp);
        dJointSetUniversalParam(j, dParamStopERP2, p->stop_erp);
        dJointSetUniversalParam(j, dParamStopCFM, p->stop_cfm);
        dJointSetUniversalParam(j, dParamStopCFM2, p->stop_cfm);
        sim->joints[i] = j;
        if (p->actuator == ACTUATOR_AMOTOR_EULER) {
            /* Table 2's dAMotorEuler: Euler axis 0 on the first body (child, Z), axis 2 on
             * the second (parent, X); ODE keeps axis 1 perpendicular to both. */
            dJointID m = dJointCreateAMotor(sim->world, 0);
            dJointAttach(m, sim->bodies[i], sim->bodies[i - 1]);
            dJointSetAMotorMode(m, dAMotorEuler);
            dJointSetAMotorAxis(m, 0, 1, az[0], az[1], az[2]);
            dJointSetAMotorAxis(m, 2, 2, ax[0], ax[1], ax[2]);
            sim->motors[i] = m;
        }
    }
    for (int k = 0; k < 2 * nj; k++) sim->torque_nm[k] = torques[k];
    sim->max_speed_rad_s = max_speed_rad_s;
    sim->ray = dCreateRay(0, 1.0);  /* not in the space: it never takes part in the physics */
    return sim;
}

void ode_sim_free(Sim *sim) {
    if (!sim) return;
    if (sim->ray) dGeomDestroy(sim->ray);
    if (sim->contacts) dJointGroupDestroy(sim->contacts);
    if (sim->space) dSpaceDestroy(sim->space);  /* destroys its geoms */
    if (sim->terrain_data) dGeomHeightfieldDataDestroy(sim->terrain_data);
    if (sim->world) dWorldDestroy(sim->world);  /* destroys bodies and joints */
    free(sim->boxes);
    free(sim);
}

/* angles: (2 nj,) horizontal actuators of joints 1..nj, then vertical ones. */
static void joint_angles(const Sim *sim, double *angles, double *rates) {
    int nj = sim->p.n_segments - 1;
    for (int i = 1; i <= nj; i++) {
        dJointID j = sim->joints[i];
        angles[i - 1] = dJointGetUniversalAngle2(j);
        angles[nj + i - 1] = dJointGetUniversalAngle1(j);
        if (rates) {
            rates[i - 1] = dJointGetUniversalAngle2Rate(j);
            rates[nj + i - 1] = dJointGetUniversalAngle1Rate(j);
        }
    }
}

/* The servos: each target (clipped to the stops) becomes the speed that reaches it by the end
 * of the control period, capped at the top speed, which the joint's motor holds with at most
 * the servo's torque. */
void ode_sim_servo(Sim *sim, const double *targets) {
    int nj = sim->p.n_segments - 1;
    double angles[2 * MAX_SEGMENTS];
    joint_angles(sim, angles, NULL);
    double lim = sim->p.joint_limit_rad, top = sim->max_speed_rad_s, T = sim->p.period_s;
    for (int k = 0; k < 2 * nj; k++) {
        double target = targets[k];
        if (!(target >= -lim)) target = -lim;  /* NaN too */
        if (target > lim) target = lim;
        double speed = (target - angles[k]) / T;
        if (speed > top) speed = top;
        if (speed < -top) speed = -top;
        int i = (k % nj) + 1, horizontal = k < nj;
        if (sim->p.actuator == ACTUATOR_AMOTOR_EULER) {
            dJointID m = sim->motors[i];
            dJointSetAMotorParam(m, horizontal ? dParamVel3 : dParamVel, speed);
            dJointSetAMotorParam(m, horizontal ? dParamFMax3 : dParamFMax, sim->torque_nm[k]);
        } else {
            dJointID j = sim->joints[i];
            dJointSetUniversalParam(j, horizontal ? dParamVel2 : dParamVel, speed);
            dJointSetUniversalParam(j, horizontal ? dParamFMax2 : dParamFMax,
                                    sim->torque_nm[k]);
        }
    }
}

static int finite_state(const Sim *sim) {
    for (int i = 0; i < sim->p.n_segments; i++) {
        const dReal *x = dBodyGetPosition(sim->bodies[i]);
        if (!isfinite(x[0]) || !isfinite(x[1]) || !isfinite(x[2])) return 0;
    }
    return 1;
}

/* One control period of sub-steps. Returns 0, or 1 once the state is no longer finite (the
 * world is then left as it is, and further steps do nothing). Wall contacts are those of the
 * period's last sub-step. */
int ode_sim_step(Sim *sim) {
    if (sim->blown_up) return 1;
    int last = sim->p.substeps - 1;
    for (int s = 0; s <= last; s++) {
        sim->record_contacts = s == last;
        if (sim->record_contacts) memset(sim->touching, 0, sizeof(sim->touching));
        dSpaceCollide(sim->space, sim, near_callback);
        if (sim->p.solver == SOLVER_STEP) {
            dWorldStep(sim->world, sim->p.timestep_s);
        } else {
            /* Quickstep reorders its constraints with ODE's global generator: each world
             * keeps its own stream, so a trial never depends on another world's steps. */
            dRandSetSeed(sim->rand_seed);
            dWorldQuickStep(sim->world, sim->p.timestep_s);
            sim->rand_seed = dRandGetSeed();
        }
        dJointGroupEmpty(sim->contacts);
        if (!finite_state(sim)) {
            sim->blown_up = 1;
            return 1;
        }
    }
    return 0;
}

/* positions (n, 3), rotations (n, 3, 3) row-major (columns: the segment's X, Y, Z axes),
 * angles and rates (2 nj,). */
void ode_sim_state(const Sim *sim, double *positions, double *rotations, double *angles,
                   double *rates) {
    int n = sim->p.n_segments;
    for (int i = 0; i < n; i++) {
        const dReal *x = dBodyGetPosition(sim->bodies[i]);
        const dReal *R = dBodyGetRotation(sim->bodies[i]);  /* 3 x 4, row-major */
        for (int a = 0; a < 3; a++) {
            positions[3 * i + a] = x[a];
            for (int b = 0; b < 3; b++) rotations[9 * i + 3 * a + b] = R[4 * a + b];
        }
    }
    joint_angles(sim, angles, rates);
}

void ode_sim_wall_contacts(const Sim *sim, unsigned char *out) {
    memcpy(out, sim->touching, sizeof(unsigned char) * sim->p.n_segments * N_SIDES);
}

static void ray_callback(void *data, dGeomID ray, dGeomID g) {
    Sim *sim = (Sim *)data;
    dContactGeom hit[MAX_CONTACTS];
    int n = dCollide(ray, g, MAX_CONTACTS, hit, sizeof(dContactGeom));
    for (int i = 0; i < n; i++)
        if (hit[i].depth < sim->ray_best) sim->ray_best = hit[i].depth;
}

/* Rays from starts to ends ((n, 3) each) against everything in the space; fractions of each
 * ray's length (1 where nothing was hit) and hit flags. */
void ode_sim_rays(Sim *sim, int n, const double *starts, const double *ends,
                  double *fractions, unsigned char *hit) {
    for (int k = 0; k < n; k++) {
        const double *a = starts + 3 * k, *b = ends + 3 * k;
        double d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double length = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        fractions[k] = 1.0;
        hit[k] = 0;
        if (!(length > 0)) continue;
        dGeomRaySetLength(sim->ray, length);
        dGeomRaySet(sim->ray, a[0], a[1], a[2], d[0] / length, d[1] / length, d[2] / length);
        sim->ray_best = INFINITY;
        dSpaceCollide2(sim->ray, (dGeomID)sim->space, sim, ray_callback);
        if (sim->ray_best <= length) {
            fractions[k] = sim->ray_best / length;
            hit[k] = 1;
        }
    }
}

int ode_sim_params_size(void) { return (int)sizeof(OdeParams); }

/* An importable (empty) module, so that the extension is a well-formed part of the package;
 * the stepper's functions are reached through ctypes. */
static struct PyModuleDef odesim_module = {
    PyModuleDef_HEAD_INIT, "_odesim",
    "The ODE engine's C stepper; used through ctypes by snakebot_ros.physics.ode_engine.", -1,
    NULL, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__odesim(void) { return PyModule_Create(&odesim_module); }
