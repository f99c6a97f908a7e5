/*
 * RoseTrajectoryNative: the RoseTrajectory FMU (rapm_cosim.fmu.components.TrajectoryComponent)
 * in C, FMI 2.0 co-simulation, no Python at run time.
 *
 * The four-leaf rose of paper eq. 25 (rapm_cosim/model/trajectory.py, RoseCurve.evaluate):
 *     r(t) = amplitude sin(petal_factor omega t)
 *     x_d = center_x + r cos(omega t),  y_d = center_y + r sin(omega t)
 * with its analytic velocity and acceleration, valued at the start time in initialization
 * mode and at the end t + h of each step. The arithmetic is a line-by-line port in the same
 * order of operations (compiled with -ffp-contract=off; sin and cos are the C library's, as
 * Python's math.sin and math.cos), so that both give the same doubles.
 *
 * The checks are those of the Python FMU: the parameters as RoseCurve checks them (centre
 * finite; amplitude, petal factor and omega finite and > 0), refused with the parameter's
 * name, its value and what is allowed; fmi2DoStep as rapm_cosim.fmu.components.step_problem
 * (a finite step > 0, a finite communication point equal to the FMU's time within 1e-9
 * relative to max(1 s, |t|)), refused with fmi2Discard and the same message (the instance
 * unchanged, as the Python FMU does).
 *
 * Value references, names, types, causalities, start values and the GUID come from the
 * header generated at build time from rapm_cosim.fmu.interface.TRAJECTORY by
 * rapm_cosim/build/native.py (one source of truth). The FMI state machine, logging, Get/Set,
 * FMU state and serialization are the glue of fmu_src/native/native_fmi2.c, which calls this
 * file through NATIVE_FMU (at the end).
 */

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "rose_trajectory_native_vars.h"
#include "native_fmi2.h"

/* ------------------------------------------------------------------------ types */

typedef struct {
    double center_x, center_y, amplitude, petal_factor, omega;
} Model;

/* this FMU's own state in the glue's NativeCore */
typedef struct {
    Model model;
} State;

NATIVE_CHECK_FMU(State);
#define ST(core) NATIVE_STATE(core, State)

/* --------------------------------------------------------------- the rose */

/* RoseCurve.evaluate, the same operations in the same order */
static void rose_evaluate(const Model *m, double t, double out[6]) {
    double a = m->amplitude, k = m->petal_factor, w = m->omega;
    double kw = k * w;
    double r = a * sin(kw * t);
    double rd = a * kw * cos(kw * t);
    double rdd = -kw * kw * r;
    double c = cos(w * t), s = sin(w * t);
    out[0] = m->center_x + r * c;
    out[1] = m->center_y + r * s;
    out[2] = rd * c - r * w * s;
    out[3] = rd * s + r * w * c;
    out[4] = rdd * c - 2.0 * rd * w * s - r * w * w * c;
    out[5] = rdd * s + 2.0 * rd * w * c - r * w * w * s;
}

/* ------------------------------------------------------------- parameters */

static int param_error(char *err, size_t nerr, const char *name, double value, const char *allowed) {
    char v[40];
    native_fmt_double(v, sizeof v, value);
    snprintf(err, nerr, "parameter %s = %s is invalid: expected %s", name, v, allowed);
    return 1;
}

/* RoseCurve.__post_init__: finite, and > 0 where asked, in its order. */
static int build_model(const NativeCore *c, Model *m, char *err, size_t nerr) {
    static const int vrs[5] = {VR_center_x, VR_center_y, VR_amplitude, VR_petal_factor, VR_omega};
    static const int positive[5] = {0, 0, 1, 1, 1};
    int j;
    for (j = 0; j < 5; j++) {
        double v = c->r[vrs[j]];
        if (!isfinite(v)) return param_error(err, nerr, RAPM_NAMES[vrs[j]], v, "a finite real number");
        if (positive[j] && v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vrs[j]], v, "a number > 0");
    }
    m->center_x = c->r[VR_center_x];
    m->center_y = c->r[VR_center_y];
    m->amplitude = c->r[VR_amplitude];
    m->petal_factor = c->r[VR_petal_factor];
    m->omega = c->r[VR_omega];
    return 0;
}

/* ------------------------------------------------------------------- hooks */

static void write_outputs(NativeCore *c, double t) {
    static const int out_vrs[6] = {VR_x_d, VR_y_d, VR_vx_d, VR_vy_d, VR_ax_d, VR_ay_d};
    double ref[6];
    int j;
    rose_evaluate(&ST(c)->model, t, ref);
    for (j = 0; j < 6; j++) c->r[out_vrs[j]] = ref[j];
}

/* TrajectoryComponent.outputs_at_start: build from the parameters, write the outputs at the
 * start time. Returns 0 or 1 with a message. */
static int outputs_at_start(NativeCore *c, char *err, size_t nerr) {
    Model m;
    if (c->dirty) {
        if (build_model(c, &m, err, nerr)) return 1;
        ST(c)->model = m;
        c->built = 1;
        c->dirty = 0;
    }
    write_outputs(c, c->start_time);
    return 0;
}

/* check the generated table against what this file relies on */
static int self_check(char *err, size_t nerr) {
    static const int reals[] = {VR_x_d, VR_y_d, VR_vx_d, VR_vy_d, VR_ax_d, VR_ay_d, VR_center_x, VR_center_y,
                                VR_amplitude, VR_petal_factor, VR_omega};
    size_t k;
    for (k = 0; k < sizeof reals / sizeof reals[0]; k++)
        if (RAPM_TYPES[reals[k]] != RAPM_REAL) {
            snprintf(err, nerr, "variable table: %s is not Real", RAPM_NAMES[reals[k]]);
            return 1;
        }
    if (RAPM_N_INPUTS != 0) {
        snprintf(err, nerr, "variable table: the trajectory has no inputs");
        return 1;
    }
    return 0;
}

/* fmi2DoStep: step_problem, then TrajectoryComponent.step (the reference at t + h) */
static fmi2Status do_step(NativeInstance *in, double t, double h) {
    NativeCore *core = &in->core;
    if (native_step_problem(in, t, h)) return fmi2Discard;
    if (native_ensure_built(in, t)) return fmi2Error;
    write_outputs(core, t + h);
    core->time = t + h;
    return fmi2OK;
}

/* the FMU's own state in the serialized layout */
static void serialize(NativeCursor *cur, NativeCore *c) {
    Model *m = &ST(c)->model;
    native_ser_double(cur, &m->center_x);
    native_ser_double(cur, &m->center_y);
    native_ser_double(cur, &m->amplitude);
    native_ser_double(cur, &m->petal_factor);
    native_ser_double(cur, &m->omega);
}

const NativeFmu NATIVE_FMU = {
    RAPM_MODEL_IDENTIFIER, RAPM_GUID, 0x52544e31u /* "RTN1" */, 0x52545331u /* "RTS1" */,
    RAPM_NVARS, RAPM_NAMES, RAPM_TYPES, RAPM_CAUSALITY, RAPM_REAL_START, RAPM_INT_START,
    self_check, outputs_at_start, do_step, serialize, NULL,
};
