/*
 * CtcControllerNative: the CtcController FMU (rapm_cosim.fmu.components.CtcComponent, the
 * computed-torque controller of rapm_cosim/control/ctc.py) in C, FMI 2.0 co-simulation, no
 * Python at run time.
 *
 *     tau_e = M_e (Pddot_d + Kp e + Kd edot) + C_e Pdot,   tau_a = sat(S (S^T S)^-1 tau_e)
 *
 * with M_e, C_e, S of the nominal model (the controller's parameters) at the measured state,
 * one sample per communication step (a step of n sample periods runs n samples on the held
 * inputs: the law has no memory, so the outputs are those of one sample), and the diagnostics
 * of rapm_cosim.control.base.tracking_diagnostics.
 *
 * The arithmetic is a line-by-line port in the same order of operations (compiled with
 * -ffp-contract=off; Python's x**2 is pow(x, 2.0) as in the plant; sin, cos, atan2, acos,
 * sqrt are the C library's, as Python's math module's):
 *   rapm_cosim/model/kinematics.py  chain_pose, chain_jacobian, chain_jacobian_derivative
 *   rapm_cosim/model/dynamics.py    Manipulator.evaluate, distribute_torque
 *   rapm_cosim/control/ctc.py       ComputedTorqueController._step
 *   rapm_cosim/control/base.py      check_inputs, saturate, tracking_diagnostics
 *   rapm_cosim/control/contour.py   contour_matrix, contour_error, normal_distance
 * and e_norm = math.hypot(e_x, e_y) is CPython's own algorithm (not the C library's hypot),
 * ported below (py_hypot).
 *
 * Measurement noise (noise_pos, noise_vel > 0) is not implemented: the Python FMU draws it
 * from numpy's PCG64 generator, which is not reproduced here, so a value other than 0 is
 * refused with a message saying so (use CtcController.fmu for noisy measurements).
 *
 * The checks: the parameters as the Python FMU checks them (gains, tau_max, h, the nominal
 * model as ManipulatorParams), refused at fmi2ExitInitializationMode naming the parameter,
 * its value and what is allowed; fmi2DoStep as rapm_cosim.fmu.components.step_problem and
 * ControllerComponent.step (the step an integer multiple of h, finite inputs, a reachable
 * measured pose, a moving reference), refused with fmi2Discard and the message (nothing
 * changed), as the Python FMU does. The manipulator model is fmu_src/native/rapm_model.h;
 * the FMI state machine, logging, Get/Set, FMU state and serialization are the glue of
 * fmu_src/native/native_fmi2.c, which calls this file through NATIVE_FMU (at the end).
 */

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ctc_controller_native_vars.h"
#include "native_fmi2.h"
#include "rapm_model.h"

/* ------------------------------------------------------------------------ types */

typedef struct {
    Mechanism mech; /* the nominal model */
    double kp[2], kd[2], tau_max;
    double h; /* the sample period */
} Model;

/* this FMU's own state in the glue's NativeCore: the law has no memory */
typedef struct {
    Model model;
} State;

NATIVE_CHECK_FMU(State);
#define ST(core) NATIVE_STATE(core, State)

/* ------------------------------------------------------------------ the law */

/* ComputedTorqueController._step (after check_inputs; no noise): torques and diagnostics
 * (e_x, e_y, e_norm, es_x, es_y, e_contour, tau_ex, tau_ey); 0, or 1 with a message. */
static int ctc_law(const Model *m, const double in[10], double tau[3], double diag[8], char *err, size_t nerr) {
    double x = in[0], y = in[1], vx = in[2], vy = in[3], x_d = in[4], y_d = in[5], vx_d = in[6], vy_d = in[7];
    double ax_d = in[8], ay_d = in[9];
    double ex, ey, edx, edy, ux, uy, tex, tey, dist[3], v2, theta, s, c, h11, h12, h22;
    TaskSpace st;
    int k;
    if (evaluate(&m->mech, x, y, vx, vy, &st, err, nerr)) return 1;
    ex = x_d - x;
    ey = y_d - y;
    edx = vx_d - vx;
    edy = vy_d - vy;
    ux = ax_d + m->kp[0] * ex + m->kd[0] * edx;
    uy = ay_d + m->kp[1] * ey + m->kd[1] * edy;
    tex = st.me11 * ux + st.me12 * uy + st.ce11 * vx + st.ce12 * vy;
    tey = st.me12 * ux + st.me22 * uy + st.ce21 * vx + st.ce22 * vy;
    distribute_torque(&st, tex, tey, dist);
    for (k = 0; k < 3; k++) tau[k] = saturate(dist[k], m->tau_max);
    /* tracking_diagnostics: trajectory.tangent_angle, contour_matrix, contour_error, normal_distance */
    v2 = vx_d * vx_d + vy_d * vy_d;
    if (!(v2 > 1e-24)) {
        char v[40];
        native_fmt_double(v, sizeof v, isfinite(v2) ? sqrt(v2) : v2);
        snprintf(err, nerr, "reference speed = %s is invalid: expected a non-zero speed (the tangent angle is "
                 "undefined at rest)", v);
        return 1;
    }
    theta = atan2(vy_d, vx_d);
    s = sin(theta);
    c = cos(theta);
    h11 = s * s;
    h12 = -s * c;
    h22 = c * c;
    diag[0] = ex;
    diag[1] = ey;
    diag[2] = py_hypot(ex, ey);
    diag[3] = h11 * ex + h12 * ey;
    diag[4] = h12 * ex + h22 * ey;
    diag[5] = -sin(theta) * ex + cos(theta) * ey;
    diag[6] = tex;
    diag[7] = tey;
    return 0;
}

/* ------------------------------------------------------------- parameters */

/* Build the controller from the parameter values, checked in the order the Python FMU builds
 * it (rapm_cosim.fmu.objects.controller: the nominal ManipulatorParams chain by chain, the
 * noise, the gains, h). Returns 0, or 1 with a message naming the parameter. */
static int build_model(const NativeCore *c, Model *m, char *err, size_t nerr) {
    Model mm;
    int k;
    memset(&mm, 0, sizeof mm);
    /* ManipulatorParams (the nominal model) */
    if (build_mechanism(c, &mm.mech, err, nerr)) return 1;
    /* NoiseSpec: >= 0; and this twin has no noise generator */
    if (check_no_noise(c, VR_noise_pos, VR_noise_vel, VR_noise_seed, "CtcController.fmu", err, nerr)) return 1;
    /* CtcGains: kp, kd (2 finite numbers > 0), tau_max (> 0, +inf allowed) */
    {
        static const int vec_vr[4] = {VR_kp_x, VR_kp_y, VR_kd_x, VR_kd_y};
        for (k = 0; k < 4; k++) {
            double v = c->r[vec_vr[k]];
            if (!isfinite(v)) return param_error(err, nerr, RAPM_NAMES[vec_vr[k]], v, "2 finite numbers");
            if (v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vec_vr[k]], v, "2 numbers > 0");
        }
    }
    if (check_gain(c, VR_tau_max, 1, err, nerr)) return 1;
    mm.kp[0] = c->r[VR_kp_x];
    mm.kp[1] = c->r[VR_kp_y];
    mm.kd[0] = c->r[VR_kd_x];
    mm.kd[1] = c->r[VR_kd_y];
    mm.tau_max = c->r[VR_tau_max];
    /* Controller: h */
    if (check_sample_period(c, VR_h, err, nerr)) return 1;
    mm.h = c->r[VR_h];
    *m = mm;
    return 0;
}

/* ------------------------------------------------------------------- hooks */

/* ControllerComponent.outputs_at_start: build from the parameters (refusing bad ones), the
 * outputs 0 until the first step. Returns 0 or 1 with a message. */
static int outputs_at_start(NativeCore *c, char *err, size_t nerr) {
    Model m;
    int k;
    if (c->dirty) {
        if (build_model(c, &m, err, nerr)) return 1;
        ST(c)->model = m;
        c->built = 1;
        c->dirty = 0;
    }
    for (k = 0; k < RAPM_N_OUTPUTS; k++) c->r[RAPM_OUTPUT_VRS[k]] = 0.0;
    return 0;
}

/* check the generated table against what this file relies on */
static int self_check(char *err, size_t nerr) {
    static const int outs[11] = {VR_tau_a1, VR_tau_a2, VR_tau_a3, VR_e_x, VR_e_y, VR_e_norm, VR_es_x, VR_es_y,
                                 VR_e_contour, VR_tau_ex, VR_tau_ey};
    static const int ints[] = {VR_mode_1, VR_mode_2, VR_mode_3, VR_noise_seed};
    return check_controller_table(outs, 11, ints, sizeof ints / sizeof ints[0], NULL, 0, err, nerr);
}

/* fmi2DoStep: step_problem, then ControllerComponent.step */
static fmi2Status do_step(NativeInstance *in, double t, double h) {
    static const int in_vrs[10] = {VR_x, VR_y, VR_vx, VR_vy, VR_x_d, VR_y_d, VR_vx_d, VR_vy_d, VR_ax_d, VR_ay_d};
    double inputs[10], tau[3], diag[8], n;
    NativeCore *core = &in->core;
    fmi2Status refused;
    int k;
    if (controller_step_start(in, t, h, ST(core)->model.h, in_vrs, inputs, &n, &refused)) return refused;
    /* the law has no memory: the n samples on the held inputs all give the same outputs */
    if (ctc_law(&ST(core)->model, inputs, tau, diag, in->msg, sizeof in->msg))
        return native_refuse_step(in, t, in->msg);
    for (k = 0; k < 3; k++) core->r[RAPM_OUTPUT_VRS[k]] = tau[k];
    for (k = 0; k < 8; k++) core->r[RAPM_OUTPUT_VRS[3 + k]] = diag[k];
    core->time = t + h;
    return fmi2OK;
}

/* the FMU's own state in the serialized layout */
static void serialize(NativeCursor *cur, NativeCore *c) {
    Model *m = &ST(c)->model;
    int k;
    ser_mechanism(cur, &m->mech);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->kp[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->kd[k]);
    native_ser_double(cur, &m->tau_max);
    native_ser_double(cur, &m->h);
}

static int state_valid(const NativeCore *c) {
    return !(c->built && !c->dirty && !(NATIVE_STATE(c, const State)->model.h > 0.0));
}

const NativeFmu NATIVE_FMU = {
    RAPM_MODEL_IDENTIFIER, RAPM_GUID, 0x43544e31u /* "CTN1" */, 0x43545331u /* "CTS1" */,
    RAPM_NVARS, RAPM_NAMES, RAPM_TYPES, RAPM_CAUSALITY, RAPM_REAL_START, RAPM_INT_START,
    self_check, outputs_at_start, do_step, serialize, state_valid,
};
