/*
 * RapmPlantNative: the RapmPlant FMU (rapm_cosim.fmu.components.PlantComponent) in C,
 * FMI 2.0 co-simulation, no Python at run time.
 *
 * The plant: the end-effector state (x, y, vx, vy) of the planar 2-DOF manipulator
 * with three actuated 2R chains, integrated over each communication step [t, t + h]
 * with `substeps` classical RK4 steps, the torques tau_a1..3, the external force
 * f_ext and the built-in disturbance force (evaluated at t) held constant.
 *
 * The arithmetic is a line-by-line port of the Python plant, in the same order of
 * operations, so that both give the same doubles:
 *   rapm_cosim/model/kinematics.py  chain_pose, chain_jacobian
 *   rapm_cosim/model/dynamics.py    Manipulator.forward_dynamics (the velocity-product form the
 *                             plant integrates, equal to evaluate + acceleration to 1e-12)
 *   rapm_cosim/model/plant.py       Plant.step, rk4
 *   rapm_cosim/model/disturbance.py ForceProfile.force
 *   rapm_cosim/model/parameters.py  the parameter checks and p1, p2, p3 (with pow(x, 2) as
 *                             Python's x**2 calls the C library's pow)
 *
 * Value references, names, types, causalities, start values, the GUID and
 * DEFAULT_MIN_SIN come from the header generated at build time from
 * rapm_cosim.fmu.interface.PLANT by rapm_cosim/build/native.py (one source of truth).
 *
 * FMI state machine (FMI 2.0 section 4.2.4): instantiated -> (setupExperiment)
 * -> initialization mode -> step complete <-> doStep -> terminated; error after a
 * failed step or invalid parameters; fmi2Reset goes back to instantiated with the
 * default values. A call out of sequence returns fmi2Error with a log message and
 * leaves the instance unchanged. Errors and warnings are always passed to the
 * logger callback; debug messages (category logCalls) only with logging on.
 *
 * Every instance owns all its data (no global mutable state). Memory: calloc/free
 * (canNotUseMemoryManagementFunctions="true").
 *
 * The kinematics and the parameter checks are fmu_src/native/rapm_model.h (shared with the
 * controllers); the FMI state machine, logging, Get/Set, FMU state and serialization are the
 * glue of fmu_src/native/native_fmi2.c, which calls this file through NATIVE_FMU (at the end).
 */

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "rapm_plant_native_vars.h"
#include "native_fmi2.h"
#include "rapm_model.h"

static const double PI = 3.141592653589793; /* math.pi */

/* ------------------------------------------------------------------------ types */

typedef struct {
    Mechanism mech;
    int substeps;
    double pulse_fx, pulse_fy, pulse_start, pulse_duration;
    double sine_ax, sine_ay, sine_freq, sine_start;
} Model;

/* this FMU's own state in the glue's NativeCore */
typedef struct {
    Model model;   /* valid with core->built */
    double s[4];   /* integrator state (x, y, vx, vy) */
    double s0[4];  /* initial state (x0, y0, vx0, vy0) */
} State;

NATIVE_CHECK_FMU(State);
#define ST(core) NATIVE_STATE(core, State)

/* ----------------------------------------------------------- the Python plant */

/* Manipulator.forward_dynamics, the velocity-product form the plant integrates:
 * M_e Pddot = S^T (tau_a + tau_friction) + F_ext - C_e Pdot, with C_e Pdot accumulated as
 * sum_i J_i^T (M_i Jdot_i Pdot + C_i w_i), Jdot_i Pdot = -J_i (Bdot_i w_i) and
 * Bdot_i w_i = -(l_a w_a^2 e(q_a) + l_b w_b^2 e(q_b)). Returns 0, or 1 with a message
 * (a pose out of the workspace or at a singularity). */
static int forward_dynamics(const Model *m, double x, double y, double vx, double vy, const double tau[3],
                            const double f_ext[2], double *ax_out, double *ay_out, char *err, size_t nerr) {
    double me11, me12, me22, fx, fy, det;
    int k;
    me11 = me22 = m->mech.m_payload;
    me12 = 0.0;
    fx = f_ext[0];
    fy = f_ext[1];
    for (k = 0; k < 3; k++) {
        const ChainModel *g = &m->mech.ch[k];
        double pose[8], jac[4];
        double p1 = g->p1, p2 = g->p2, p3 = g->p3, fc = g->fc, fv = g->fv, t = tau[k];
        double ca, sa, cb, sb, c, s, j11, j12, j21, j22, wa, wb, ka, kb, bx, by, da, db, m12, na, nb, tt;
        double mj11, mj12, mj21, mj22;
        if (chain_pose(g, x, y, m->mech.min_sin, pose, err, nerr)) return 1;
        ca = pose[2];
        sa = pose[3];
        cb = pose[4];
        sb = pose[5];
        c = pose[6];
        s = pose[7];
        chain_jacobian(g, ca, sa, cb, sb, jac);
        j11 = jac[0];
        j12 = jac[1];
        j21 = jac[2];
        j22 = jac[3];
        wa = j11 * vx + j12 * vy;
        wb = j21 * vx + j22 * vy;
        ka = g->la * wa * wa;
        kb = g->lb * wb * wb;
        bx = -(ka * ca + kb * cb); /* Bdot_i w_i */
        by = -(ka * sa + kb * sb);
        da = -(j11 * bx + j12 * by); /* Jdot_i Pdot = -J_i Bdot_i w_i */
        db = -(j21 * bx + j22 * by);
        m12 = p2 * c;
        na = p1 * da + m12 * db - p2 * s * wb * wb; /* M_i Jdot_i Pdot + C_i w_i */
        nb = m12 * da + p3 * db + p2 * s * wa * wa;
        /* actuator torque plus friction -(fc sign(w) + fv w), sign(0) = 0 */
        tt = t - fv * wa - (wa > 0.0 ? fc : (wa < 0.0 ? -fc : 0.0));
        fx += j11 * tt - (j11 * na + j21 * nb);
        fy += j12 * tt - (j12 * na + j22 * nb);
        mj11 = p1 * j11 + m12 * j21;
        mj12 = p1 * j12 + m12 * j22;
        mj21 = m12 * j11 + p3 * j21;
        mj22 = m12 * j12 + p3 * j22;
        me11 += j11 * mj11 + j21 * mj21;
        me12 += j11 * mj12 + j21 * mj22;
        me22 += j12 * mj12 + j22 * mj22;
    }
    det = me11 * me22 - me12 * me12;
    *ax_out = (me22 * fx - me12 * fy) / det;
    *ay_out = (me11 * fy - me12 * fx) / det;
    return 0;
}

/* Plant.derivative */
static int derivative(const Model *m, const double s[4], const double tau[3], const double f[2], double d[4],
                      char *err, size_t nerr) {
    double ax, ay;
    if (forward_dynamics(m, s[0], s[1], s[2], s[3], tau, f, &ax, &ay, err, nerr)) return 1;
    d[0] = s[2];
    d[1] = s[3];
    d[2] = ax;
    d[3] = ay;
    return 0;
}

/* plant.rk4: `substeps` classical RK4 steps over [0, h], written out for the 4-state as
 * in Python; `out` is written only on success. */
static int rk4(const Model *m, const double state[4], double h, const double tau[3], const double f[2],
               double out[4], char *err, size_t nerr) {
    int substeps = m->substeps;
    double dt = h / substeps;
    double half = 0.5 * dt;
    double sixth = dt / 6.0;
    double x = state[0], y = state[1], vx = state[2], vy = state[3];
    double k1[4], k2[4], k3[4], k4[4], s[4];
    int n;
    for (n = 0; n < substeps; n++) {
        s[0] = x;
        s[1] = y;
        s[2] = vx;
        s[3] = vy;
        if (derivative(m, s, tau, f, k1, err, nerr)) return 1;
        s[0] = x + half * k1[0];
        s[1] = y + half * k1[1];
        s[2] = vx + half * k1[2];
        s[3] = vy + half * k1[3];
        if (derivative(m, s, tau, f, k2, err, nerr)) return 1;
        s[0] = x + half * k2[0];
        s[1] = y + half * k2[1];
        s[2] = vx + half * k2[2];
        s[3] = vy + half * k2[3];
        if (derivative(m, s, tau, f, k3, err, nerr)) return 1;
        s[0] = x + dt * k3[0];
        s[1] = y + dt * k3[1];
        s[2] = vx + dt * k3[2];
        s[3] = vy + dt * k3[3];
        if (derivative(m, s, tau, f, k4, err, nerr)) return 1;
        x += sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
        y += sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
        vx += sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]);
        vy += sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]);
    }
    out[0] = x;
    out[1] = y;
    out[2] = vx;
    out[3] = vy;
    return 0;
}

/* ForceProfile.force */
static void disturbance_force(const Model *m, double t, double *fx_out, double *fy_out) {
    double fx = 0.0, fy = 0.0;
    if (m->pulse_duration > 0.0 && m->pulse_start <= t && t < m->pulse_start + m->pulse_duration) {
        fx += m->pulse_fx;
        fy += m->pulse_fy;
    }
    if (m->sine_freq > 0.0 && t >= m->sine_start) {
        double w = sin(2.0 * PI * m->sine_freq * (t - m->sine_start));
        fx += m->sine_ax * w;
        fy += m->sine_ay * w;
    }
    *fx_out = fx;
    *fy_out = fy;
}

/* Joint angles at (x, y) (Plant.joint_angles): q[0..2] = q_a1..3, q[3..5] = q_b1..3. */
static int joint_angles(const Model *m, double x, double y, double q[6], char *err, size_t nerr) {
    int k;
    for (k = 0; k < 3; k++) {
        double pose[8];
        if (chain_pose(&m->mech.ch[k], x, y, m->mech.min_sin, pose, err, nerr)) return 1;
        q[k] = pose[0];
        q[3 + k] = pose[1];
    }
    return 0;
}

/* ------------------------------------------------------------- parameters */

/* Build the model from the parameter values, checked in the order the Python plant checks
 * them (ForceProfile, then ManipulatorParams.from_flat chain by chain, then Plant: substeps,
 * the initial state and its pose). Returns 0, or 1 with a message naming the parameter. */
static int build_model(const NativeCore *c, Model *m, double s0[4], char *err, size_t nerr) {
    static const int dist_vr[8] = {VR_dist_pulse_fx, VR_dist_pulse_fy, VR_dist_pulse_start, VR_dist_pulse_duration,
                                   VR_dist_sine_ax, VR_dist_sine_ay, VR_dist_sine_freq, VR_dist_sine_start};
    static const int start_vr[4] = {VR_x0, VR_y0, VR_vx0, VR_vy0};
    Model mm;
    int j;
    double pose_dummy_a, pose_dummy_b, zero[3] = {0.0, 0.0, 0.0}, f0[2] = {0.0, 0.0};
    memset(&mm, 0, sizeof mm);
    /* ForceProfile */
    for (j = 0; j < 8; j++)
        if (check_finite(c, dist_vr[j], err, nerr)) return 1;
    if (c->r[VR_dist_pulse_duration] < 0.0)
        return param_error(err, nerr, RAPM_NAMES[VR_dist_pulse_duration], c->r[VR_dist_pulse_duration],
                           "a number >= 0");
    if (c->r[VR_dist_sine_freq] < 0.0)
        return param_error(err, nerr, RAPM_NAMES[VR_dist_sine_freq], c->r[VR_dist_sine_freq], "a number >= 0");
    mm.pulse_fx = c->r[VR_dist_pulse_fx];
    mm.pulse_fy = c->r[VR_dist_pulse_fy];
    mm.pulse_start = c->r[VR_dist_pulse_start];
    mm.pulse_duration = c->r[VR_dist_pulse_duration];
    mm.sine_ax = c->r[VR_dist_sine_ax];
    mm.sine_ay = c->r[VR_dist_sine_ay];
    mm.sine_freq = c->r[VR_dist_sine_freq];
    mm.sine_start = c->r[VR_dist_sine_start];
    /* ManipulatorParams */
    if (build_mechanism(c, &mm.mech, err, nerr)) return 1;
    /* Plant */
    /* the bound of Plant.__init__ (rapm_cosim.model.plant.MAX_SUBSTEPS): a step stays short */
    if (c->iv[VR_substeps] < 1 || c->iv[VR_substeps] > RAPM_MAX_SUBSTEPS) {
        snprintf(err, nerr, "parameter substeps = %d is invalid: expected an integer from 1 to MAX_SUBSTEPS = %d",
                 c->iv[VR_substeps], RAPM_MAX_SUBSTEPS);
        return 1;
    }
    mm.substeps = c->iv[VR_substeps];
    for (j = 0; j < 4; j++)
        if (check_finite(c, start_vr[j], err, nerr)) return 1;
    /* the start must be reachable (Plant.__init__ evaluates the model there) */
    {
        char inner[NATIVE_MSG_LEN / 2];
        if (forward_dynamics(&mm, c->r[VR_x0], c->r[VR_y0], c->r[VR_vx0], c->r[VR_vy0], zero, f0, &pose_dummy_a,
                             &pose_dummy_b, inner, sizeof inner)) {
            snprintf(err, nerr, "parameters x0, y0: the initial pose is not reachable: %s", inner);
            return 1;
        }
    }
    *m = mm;
    for (j = 0; j < 4; j++) s0[j] = c->r[start_vr[j]];
    return 0;
}

/* ------------------------------------------------------------------- hooks */

static void write_outputs(NativeCore *c, const double q[6]) {
    c->r[VR_x] = ST(c)->s[0];
    c->r[VR_y] = ST(c)->s[1];
    c->r[VR_vx] = ST(c)->s[2];
    c->r[VR_vy] = ST(c)->s[3];
    c->r[VR_q_a1] = q[0];
    c->r[VR_q_a2] = q[1];
    c->r[VR_q_a3] = q[2];
    c->r[VR_q_b1] = q[3];
    c->r[VR_q_b2] = q[4];
    c->r[VR_q_b3] = q[5];
}

/* PlantComponent.outputs_at_start: build from the parameters, reset to the initial
 * state, write the outputs. Returns 0 or 1 with a message. */
static int outputs_at_start(NativeCore *c, char *err, size_t nerr) {
    Model m;
    double s0[4], q[6];
    int j;
    if (c->dirty) {
        if (build_model(c, &m, s0, err, nerr)) return 1;
        ST(c)->model = m;
        for (j = 0; j < 4; j++) ST(c)->s0[j] = s0[j];
        c->built = 1;
        c->dirty = 0;
    }
    for (j = 0; j < 4; j++) ST(c)->s[j] = ST(c)->s0[j];
    if (joint_angles(&ST(c)->model, ST(c)->s[0], ST(c)->s[1], q, err, nerr)) return 1;
    write_outputs(c, q);
    return 0;
}

/* check the generated table against what this file relies on */
static int self_check(char *err, size_t nerr) {
    static const int reals[] = {VR_tau_a1, VR_tau_a2, VR_tau_a3, VR_f_ext_x, VR_f_ext_y, VR_x, VR_y, VR_vx, VR_vy,
                                VR_q_a1, VR_q_a2, VR_q_a3, VR_q_b1, VR_q_b2, VR_q_b3, VR_x0, VR_y0, VR_vx0, VR_vy0,
                                VR_m_payload};
    static const int ints[] = {VR_mode_1, VR_mode_2, VR_mode_3, VR_substeps};
    size_t k;
    for (k = 0; k < sizeof reals / sizeof reals[0]; k++)
        if (RAPM_TYPES[reals[k]] != RAPM_REAL) {
            snprintf(err, nerr, "variable table: %s is not Real", RAPM_NAMES[reals[k]]);
            return 1;
        }
    for (k = 0; k < sizeof ints / sizeof ints[0]; k++)
        if (RAPM_TYPES[ints[k]] != RAPM_INTEGER) {
            snprintf(err, nerr, "variable table: %s is not Integer", RAPM_NAMES[ints[k]]);
            return 1;
        }
    for (k = 0; k < RAPM_N_INPUTS; k++)
        if (RAPM_CAUSALITY[RAPM_INPUT_VRS[k]] != RAPM_INPUT) {
            snprintf(err, nerr, "variable table: %s is not an input", RAPM_NAMES[RAPM_INPUT_VRS[k]]);
            return 1;
        }
    return 0;
}

/* fmi2DoStep: Plant.step (RK4 over [t, t + h] on the held inputs) */
static fmi2Status do_step(NativeInstance *in, double t, double h) {
    static const int in_vrs[5] = {VR_tau_a1, VR_tau_a2, VR_tau_a3, VR_f_ext_x, VR_f_ext_y};
    double tau[3], f[2], dx, dy, next[4], q[6];
    char ts[40], hs[40], vs[40];
    NativeCore *core = &in->core;
    int k;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        native_fmt_double(ts, sizeof ts, t);
        native_fmt_double(hs, sizeof hs, h);
        LOG_ERROR(in, "%s: fmi2DoStep: invalid communication point %s s or step size %s s (must be finite, "
                      "step > 0)", RAPM_MODEL_IDENTIFIER, ts, hs);
        return fmi2Error;
    }
    if (native_ensure_built(in, t)) return fmi2Error;
    /* Plant.step: the inputs must be finite */
    for (k = 0; k < 5; k++) {
        double v = core->r[in_vrs[k]];
        if (!isfinite(v)) {
            native_fmt_double(ts, sizeof ts, t);
            native_fmt_double(vs, sizeof vs, v);
            LOG_ERROR(in, "%s at t = %s s: input %s = %s is not finite", RAPM_MODEL_IDENTIFIER, ts,
                      RAPM_NAMES[in_vrs[k]], vs);
            core->mode = MODE_ERROR;
            return fmi2Error;
        }
    }
    tau[0] = core->r[VR_tau_a1];
    tau[1] = core->r[VR_tau_a2];
    tau[2] = core->r[VR_tau_a3];
    disturbance_force(&ST(core)->model, t, &dx, &dy);
    f[0] = core->r[VR_f_ext_x] + dx;
    f[1] = core->r[VR_f_ext_y] + dy;
    /* integrate into `next`; the state changes only if the step and the joint angles at
     * its end succeed (a failed step keeps the state at its start) */
    if (rk4(&ST(core)->model, ST(core)->s, h, tau, f, next, in->msg, sizeof in->msg)
        || joint_angles(&ST(core)->model, next[0], next[1], q, in->msg, sizeof in->msg)) {
        native_fmt_double(ts, sizeof ts, t);
        LOG_ERROR(in, "%s at t = %s s: %s", RAPM_MODEL_IDENTIFIER, ts, in->msg);
        core->mode = MODE_ERROR;
        return fmi2Error;
    }
    for (k = 0; k < 4; k++) ST(core)->s[k] = next[k];
    write_outputs(core, q);
    core->time = t + h;
    return fmi2OK;
}

/* the FMU's own state in the serialized layout */
static void serialize(NativeCursor *cur, NativeCore *c) {
    State *st = ST(c);
    Model *m = &st->model;
    int k;
    for (k = 0; k < 4; k++) native_ser_double(cur, &st->s[k]);
    for (k = 0; k < 4; k++) native_ser_double(cur, &st->s0[k]);
    ser_mechanism(cur, &m->mech);
    native_ser_int(cur, &m->substeps);
    native_ser_double(cur, &m->pulse_fx);
    native_ser_double(cur, &m->pulse_fy);
    native_ser_double(cur, &m->pulse_start);
    native_ser_double(cur, &m->pulse_duration);
    native_ser_double(cur, &m->sine_ax);
    native_ser_double(cur, &m->sine_ay);
    native_ser_double(cur, &m->sine_freq);
    native_ser_double(cur, &m->sine_start);
}

static int state_valid(const NativeCore *c) {
    return !(c->built && !c->dirty && NATIVE_STATE(c, const State)->model.substeps < 1);
}

const NativeFmu NATIVE_FMU = {
    RAPM_MODEL_IDENTIFIER, RAPM_GUID, 0x52504e31u /* "RPN1" */, 0x52505331u /* "RPS1" */,
    RAPM_NVARS, RAPM_NAMES, RAPM_TYPES, RAPM_CAUSALITY, RAPM_REAL_START, RAPM_INT_START,
    self_check, outputs_at_start, do_step, serialize, state_valid,
};
