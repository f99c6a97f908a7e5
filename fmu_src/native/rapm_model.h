/*
 * rapm_model.h: the manipulator model shared by the native FMUs that hold one (RapmPlantNative,
 * CtcControllerNative, RafsmscControllerNative), as static inline functions: a line-by-line
 * port of the Python model in the same order of operations (compiled with -ffp-contract=off;
 * Python's x**2 is pow(x, 2.0); sin, cos, atan2, acos, sqrt are the C library's, as Python's
 * math module's):
 *   rapm_cosim/model/kinematics.py  chain_pose, chain_jacobian, chain_jacobian_derivative
 *   rapm_cosim/model/dynamics.py    Manipulator.evaluate, Manipulator.regressor, distribute_torque
 *   rapm_cosim/model/parameters.py  ManipulatorParams (build_mechanism), Chain.p1, p2, p3
 *   rapm_cosim/control/base.py      saturate
 * and CPython 3.11's math.hypot (py_hypot), with the parameter checks of
 * rapm_cosim/common/validation.py. Include it after the FMU's generated header (build_mechanism
 * uses its VR_ names) and native_fmi2.h.
 */

#ifndef RAPM_MODEL_H
#define RAPM_MODEL_H

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "native_fmi2.h"

typedef struct {
    int index;                /* 1, 2, 3 */
    double ax, ay, la, lb;    /* ChainGeometry */
    double mode;              /* +1 or -1 */
    double p1, p2, p3;        /* dynamic parameters */
    double fc, fv;            /* friction at the actuated joint */
} ChainModel;

/* ManipulatorParams as the model uses it: the chains, the payload and the singularity margin */
typedef struct {
    ChainModel ch[3];
    double m_payload;
    double min_sin;
} Mechanism;

/* TaskSpaceState: the chains' Jacobians and their rates, joint rates, cos/sin of q_b - q_a, M_e, C_e */
typedef struct {
    double jac[3][4], jac_dot[3][4];
    double wa[3], wb[3], c[3], s[3]; /* ChainState: qa_dot, qb_dot, cos_rel, sin_rel */
    double me11, me12, me22, ce11, ce12, ce21, ce22;
} TaskSpace;

/* Python's x**2 for floats calls the C library's pow(x, 2.0); the volatile exponent keeps
 * the compiler from replacing the call by x * x (which may differ in the last bit). */
static inline double py_square(double x) {
    volatile double two = 2.0;
    return pow(x, two);
}

/* One chain's inverse kinematics (kinematics.chain_pose). Returns 0 and fills out[8] =
 * (qa, qb, ca, sa, cb, sb, c, s), or 1 with a message (WorkspaceError / SingularityError). */
static inline int chain_pose(const ChainModel *g, double x, double y, double min_sin, double out[8],
                      char *err, size_t nerr) {
    double dx = x - g->ax;
    double dy = y - g->ay;
    double d2 = dx * dx + dy * dy;
    double dist = sqrt(d2);
    double la = g->la, lb = g->lb;
    double cos_arg, qa, ca, sa, cb, sb, qb, s;
    char px[40], py[40], a[40], b[40];
    if (!(isfinite(x) && isfinite(y))) {
        native_fmt_g(px, sizeof px, "%.6g", x);
        native_fmt_g(py, sizeof py, "%.6g", y);
        snprintf(err, nerr, "chain %d cannot reach P = (%s, %s) m: the pose is not finite", g->index, px, py);
        return 1;
    }
    if (dist > la + lb) {
        native_fmt_g(px, sizeof px, "%.6g", x);
        native_fmt_g(py, sizeof py, "%.6g", y);
        native_fmt_g(a, sizeof a, "%.6g", dist);
        native_fmt_g(b, sizeof b, "%.6g", la + lb);
        snprintf(err, nerr, "chain %d cannot reach P = (%s, %s) m: distance to the base %s m > l_a + l_b = %s m",
                 g->index, px, py, a, b);
        return 1;
    }
    if (dist < fabs(la - lb) || dist < 1e-12) {
        native_fmt_g(px, sizeof px, "%.6g", x);
        native_fmt_g(py, sizeof py, "%.6g", y);
        native_fmt_g(a, sizeof a, "%.6g", dist);
        native_fmt_g(b, sizeof b, "%.6g", fabs(la - lb));
        snprintf(err, nerr, "chain %d cannot reach P = (%s, %s) m: distance to the base %s m < |l_a - l_b| = %s m",
                 g->index, px, py, a, b);
        return 1;
    }
    cos_arg = (d2 + la * la - lb * lb) / (2.0 * la * dist);
    cos_arg = cos_arg > 1.0 ? 1.0 : (cos_arg < -1.0 ? -1.0 : cos_arg);
    qa = atan2(dy, dx) + g->mode * acos(cos_arg);
    ca = cos(qa);
    sa = sin(qa);
    cb = (dx - la * ca) / lb;
    sb = (dy - la * sa) / lb;
    qb = atan2(sb, cb);
    s = sb * ca - cb * sa;
    if (fabs(s) < min_sin) {
        native_fmt_g(px, sizeof px, "%.6g", x);
        native_fmt_g(py, sizeof py, "%.6g", y);
        native_fmt_g(a, sizeof a, "%.3g", fabs(s));
        native_fmt_g(b, sizeof b, "%g", min_sin);
        snprintf(err, nerr, "chain %d cannot reach P = (%s, %s) m: |sin(q_b - q_a)| = %s < %s (serial singularity)",
                 g->index, px, py, a, b);
        return 1;
    }
    out[0] = qa;
    out[1] = qb;
    out[2] = ca;
    out[3] = sa;
    out[4] = cb;
    out[5] = sb;
    out[6] = cb * ca + sb * sa;
    out[7] = s;
    return 0;
}

/* kinematics.chain_jacobian */
static inline void chain_jacobian(const ChainModel *g, double ca, double sa, double cb, double sb, double j[4]) {
    double s = sb * ca - cb * sa;
    double ia = 1.0 / (g->la * s);
    double ib = 1.0 / (g->lb * s);
    j[0] = cb * ia;
    j[1] = sb * ia;
    j[2] = -ca * ib;
    j[3] = -sa * ib;
}

/* kinematics.chain_jacobian_derivative: Jdot_i = -J_i Bdot_i J_i */
static inline void chain_jacobian_derivative(const ChainModel *g, double ca, double sa, double cb, double sb,
                                      const double j[4], double wa, double wb, double d[4]) {
    double j11 = j[0], j12 = j[1], j21 = j[2], j22 = j[3];
    double ka = g->la * wa;
    double kb = g->lb * wb;
    double b11 = -ka * ca, b12 = -kb * cb;
    double b21 = -ka * sa, b22 = -kb * sb;
    double t11 = b11 * j11 + b12 * j21;
    double t12 = b11 * j12 + b12 * j22;
    double t21 = b21 * j11 + b22 * j21;
    double t22 = b21 * j12 + b22 * j22;
    d[0] = -(j11 * t11 + j12 * t21);
    d[1] = -(j11 * t12 + j12 * t22);
    d[2] = -(j21 * t11 + j22 * t21);
    d[3] = -(j21 * t12 + j22 * t22);
}


/* Manipulator.evaluate: M_e, C_e and the chains' Jacobians at (P, Pdot); 0, or 1 with a message */
static inline int evaluate(const Mechanism *m, double x, double y, double vx, double vy, TaskSpace *st, char *err,
                    size_t nerr) {
    double me11 = m->m_payload, me22 = m->m_payload, me12 = 0.0;
    double ce11 = 0.0, ce12 = 0.0, ce21 = 0.0, ce22 = 0.0;
    int k;
    for (k = 0; k < 3; k++) {
        const ChainModel *g = &m->ch[k];
        double pose[8], jac[4], jd[4];
        double p1 = g->p1, p2 = g->p2, p3 = g->p3;
        double j11, j12, j21, j22, wa, wb, d11, d12, d21, d22, c, sr, m12;
        double mj11, mj12, mj21, mj22, kb, ka, n11, n12, n21, n22;
        if (chain_pose(g, x, y, m->min_sin, pose, err, nerr)) return 1;
        chain_jacobian(g, pose[2], pose[3], pose[4], pose[5], jac);
        j11 = jac[0];
        j12 = jac[1];
        j21 = jac[2];
        j22 = jac[3];
        wa = j11 * vx + j12 * vy;
        wb = j21 * vx + j22 * vy;
        chain_jacobian_derivative(g, pose[2], pose[3], pose[4], pose[5], jac, wa, wb, jd);
        d11 = jd[0];
        d12 = jd[1];
        d21 = jd[2];
        d22 = jd[3];
        c = pose[6];
        sr = pose[7];
        m12 = p2 * c;
        mj11 = p1 * j11 + m12 * j21;
        mj12 = p1 * j12 + m12 * j22;
        mj21 = m12 * j11 + p3 * j21;
        mj22 = m12 * j12 + p3 * j22;
        me11 += j11 * mj11 + j21 * mj21;
        me12 += j11 * mj12 + j21 * mj22;
        me22 += j12 * mj12 + j22 * mj22;
        kb = -p2 * sr * wb;
        ka = p2 * sr * wa;
        n11 = p1 * d11 + m12 * d21 + kb * j21;
        n12 = p1 * d12 + m12 * d22 + kb * j22;
        n21 = m12 * d11 + p3 * d21 + ka * j11;
        n22 = m12 * d12 + p3 * d22 + ka * j12;
        ce11 += j11 * n11 + j21 * n21;
        ce12 += j11 * n12 + j21 * n22;
        ce21 += j12 * n11 + j22 * n21;
        ce22 += j12 * n12 + j22 * n22;
        memcpy(st->jac[k], jac, sizeof jac);
        memcpy(st->jac_dot[k], jd, sizeof jd);
        st->wa[k] = wa;
        st->wb[k] = wb;
        st->c[k] = c;
        st->s[k] = sr;
    }
    st->me11 = me11;
    st->me12 = me12;
    st->me22 = me22;
    st->ce11 = ce11;
    st->ce12 = ce12;
    st->ce21 = ce21;
    st->ce22 = ce22;
    return 0;
}

/* dynamics.distribute_torque: tau_a = S (S^T S)^-1 tau_e */
static inline void distribute_torque(const TaskSpace *st, double tex, double tey, double tau[3]) {
    const double(*s)[4] = st->jac;
    double g11 = py_square(s[0][0]) + py_square(s[1][0]) + py_square(s[2][0]);
    double g12 = s[0][0] * s[0][1] + s[1][0] * s[1][1] + s[2][0] * s[2][1];
    double g22 = py_square(s[0][1]) + py_square(s[1][1]) + py_square(s[2][1]);
    double det = g11 * g22 - g12 * g12;
    double ux = (g22 * tex - g12 * tey) / det;
    double uy = (g11 * tey - g12 * tex) / det;
    tau[0] = s[0][0] * ux + s[0][1] * uy;
    tau[1] = s[1][0] * ux + s[1][1] * uy;
    tau[2] = s[2][0] * ux + s[2][1] * uy;
}

/* Manipulator.regressor: Y (2 x 9) with Y Theta = M_e a_r + C_e v_r (payload excluded) */
static inline void regressor(const TaskSpace *st, double vrx, double vry, double arx, double ary, double yx[9],
                      double yy[9]) {
    int k;
    for (k = 0; k < 3; k++) {
        double j11 = st->jac[k][0], j12 = st->jac[k][1], j21 = st->jac[k][2], j22 = st->jac[k][3];
        double d11 = st->jac_dot[k][0], d12 = st->jac_dot[k][1], d21 = st->jac_dot[k][2], d22 = st->jac_dot[k][3];
        double wa = st->wa[k], wb = st->wb[k], c = st->c[k], s = st->s[k];
        double va = j11 * vrx + j12 * vry;
        double vb = j21 * vrx + j22 * vry;
        double aa = j11 * arx + j12 * ary + d11 * vrx + d12 * vry;
        double ab = j21 * arx + j22 * ary + d21 * vrx + d22 * vry;
        double w12 = c * ab - s * wb * vb;
        double w22 = c * aa + s * wa * va;
        yx[3 * k] = j11 * aa;
        yx[3 * k + 1] = j11 * w12 + j21 * w22;
        yx[3 * k + 2] = j21 * ab;
        yy[3 * k] = j12 * aa;
        yy[3 * k + 1] = j12 * w12 + j22 * w22;
        yy[3 * k + 2] = j22 * ab;
    }
}

/* base.saturate: min(tau_max, max(-tau_max, t)) as Python's min and max compare */
static inline double saturate(double t, double tau_max) {
    double lo;
    if (isinf(tau_max)) return t;
    lo = t > -tau_max ? t : -tau_max;
    return lo < tau_max ? lo : tau_max;
}

/* Python's math.hypot (CPython 3.11 Modules/mathmodule.c, vector_norm for two values:
 * lossless scaling by a power of 2, Dekker's exact squares, a compensated sum and one
 * correction step), ported so that e_norm is the Python FMU's to the bit; the C library's
 * hypot differs from it in the last bit for about 1 pair in 1000. */
typedef struct { double hi, lo; } DL;
static inline DL dl_split(double x) { double t = x * 134217729.0; double hi = t - (t - x); DL r = {hi, x - hi}; return r; }
static inline DL dl_mul(double x, double y) {
    DL xx = dl_split(x), yy = dl_split(y);
    double p = xx.hi * yy.hi;
    double q = xx.hi * yy.lo + xx.lo * yy.hi;
    double z = p + q;
    double zz = p - z + q + xx.lo * yy.lo;
    DL r = {z, zz}; return r;
}
static inline DL dl_fast_sum(double a, double b) { double x = a + b; double z = x - a; double y = b - z; DL r = {x, y}; return r; }
static inline double vector_norm(int n, double *vec, double max, int found_nan) {
    double x, h, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0;
    DL pr, sm; int max_e, i;
    if (isinf(max)) return max;
    if (found_nan) return NAN;
    if (max == 0.0 || n <= 1) return max;
    frexp(max, &max_e);
    if (max_e < -1023) {
        for (i = 0; i < n; i++) vec[i] /= DBL_MIN;
        return DBL_MIN * vector_norm(n, vec, max / DBL_MIN, found_nan);
    }
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < n; i++) {
        x = vec[i] * scale;
        pr = dl_mul(x, x);
        sm = dl_fast_sum(csum, pr.hi);
        csum = sm.hi; frac1 += pr.lo; frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = dl_mul(-h, h);
    sm = dl_fast_sum(csum, pr.hi);
    csum = sm.hi; frac1 += pr.lo; frac2 += sm.lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}
static inline double py_hypot(double a, double b) {
    double v[2] = {fabs(a), fabs(b)};
    double max = v[0] > v[1] ? v[0] : v[1];
    int nan = isnan(a) || isnan(b);
    if (isnan(v[0]) || isnan(v[1])) max = isnan(v[0]) ? v[1] : v[0];
    return vector_norm(2, v, max, nan);
}

static inline int param_error(char *err, size_t nerr, const char *name, double value, const char *allowed) {
    char v[40];
    native_fmt_double(v, sizeof v, value);
    snprintf(err, nerr, "parameter %s = %s is invalid: expected %s", name, v, allowed);
    return 1;
}

/* SAMPLE_TOLERANCE and MAX_SAMPLES_PER_STEP of rapm_cosim.fmu.components, MIN_SAMPLE_PERIOD of
 * rapm_cosim.control.base */
#define RAPM_SAMPLE_TOLERANCE 1e-9
#define RAPM_MAX_SAMPLES_PER_STEP 10000
#define RAPM_MIN_SAMPLE_PERIOD 1e-6

/* Controller.__init__'s check of the sample period h (vr): finite, > 0 and >= MIN_SAMPLE_PERIOD */
static inline int check_sample_period(const NativeCore *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (isnan(v)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a real number");
    if (isinf(v)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number");
    if (v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a number > 0");
    if (v < RAPM_MIN_SAMPLE_PERIOD)
        return param_error(err, nerr, RAPM_NAMES[vr], v, "a sample period >= MIN_SAMPLE_PERIOD = 1e-06 s");
    return 0;
}

/* A controller twin's check of its generated variable table against what its code relies on:
 * `n_outs` outputs in the order `outs` and 10 inputs, the variables `ints` Integer and `bools`
 * Boolean. 0, or 1 with the message in err. */
static inline int check_controller_table(const int *outs, int n_outs, const int *ints, size_t n_ints,
                                         const int *bools, size_t n_bools, char *err, size_t nerr) {
    size_t k;
    if (RAPM_N_OUTPUTS != n_outs || RAPM_N_INPUTS != 10) {
        snprintf(err, nerr, "variable table: %d outputs and %d inputs, expected %d and 10", RAPM_N_OUTPUTS,
                 RAPM_N_INPUTS, n_outs);
        return 1;
    }
    for (k = 0; k < (size_t)n_outs; k++)
        if (RAPM_OUTPUT_VRS[k] != outs[k]) {
            snprintf(err, nerr, "variable table: output %lu is %s, expected %s", (unsigned long)k,
                     RAPM_NAMES[RAPM_OUTPUT_VRS[k]], RAPM_NAMES[outs[k]]);
            return 1;
        }
    for (k = 0; k < n_ints; k++)
        if (RAPM_TYPES[ints[k]] != RAPM_INTEGER) {
            snprintf(err, nerr, "variable table: %s is not Integer", RAPM_NAMES[ints[k]]);
            return 1;
        }
    for (k = 0; k < n_bools; k++)
        if (RAPM_TYPES[bools[k]] != RAPM_BOOLEAN) {
            snprintf(err, nerr, "variable table: %s is not Boolean", RAPM_NAMES[bools[k]]);
            return 1;
        }
    return 0;
}

/* A controller twin's fmi2DoStep up to its law (ControllerComponent.step's checks and words):
 * step_problem, the state built, the step n sample periods `period` (samples_per_step: Python's
 * round, half to even), and check_inputs: the 10 inputs `in_vrs` (4 measurements, then 6
 * references) finite, read into `inputs` (per sample in the Python FMU: they are held, so
 * once). 0 with *n set, or 1 with *status what fmi2DoStep returns (logged). */
static inline int controller_step_start(NativeInstance *in, double t, double h, double period, const int in_vrs[10],
                                        double inputs[10], double *n, fmi2Status *status) {
    NativeCore *core = &in->core;
    char hs[40], ps[40], vs[40];
    int k;
    *status = fmi2Discard;
    if (native_step_problem(in, t, h)) return 1;
    if (native_ensure_built(in, t)) {
        *status = fmi2Error;
        return 1;
    }
    if (h / period > RAPM_MAX_SAMPLES_PER_STEP + 0.5) { /* check_samples_per_step: before the count is cast */
        native_fmt_double(hs, sizeof hs, h);
        native_fmt_double(ps, sizeof ps, period);
        snprintf(in->msg, sizeof in->msg, "communication step = %s is invalid: expected at most "
                 "MAX_SAMPLES_PER_STEP = %d sample periods of the controller's h = %s s (set parameter h, or step "
                 "by a shorter step)", hs, RAPM_MAX_SAMPLES_PER_STEP, ps);
        *status = native_refuse_step(in, t, in->msg);
        return 1;
    }
    *n = nearbyint(h / period);
    if (*n < 1.0 || fabs(*n * period - h) > RAPM_SAMPLE_TOLERANCE * h) {
        native_fmt_double(hs, sizeof hs, h);
        native_fmt_double(ps, sizeof ps, period);
        snprintf(in->msg, sizeof in->msg, "communication step = %s is invalid: expected an integer multiple of "
                 "the controller's sample period h = %s s (set parameter h, or step by n * h)", hs, ps);
        *status = native_refuse_step(in, t, in->msg);
        return 1;
    }
    for (k = 0; k < 10; k++) {
        inputs[k] = core->r[in_vrs[k]];
        if (!isfinite(inputs[k])) {
            native_fmt_double(vs, sizeof vs, inputs[k]);
            snprintf(in->msg, sizeof in->msg, "%s %s = %s is not finite", k < 4 ? "measurement" : "reference",
                     RAPM_NAMES[in_vrs[k]], vs);
            *status = native_refuse_step(in, t, in->msg);
            return 1;
        }
    }
    return 0;
}

/* NoiseSpec (noise_pos, noise_vel >= 0, noise_seed >= 0) of a controller twin that has no noise
 * generator: any noise but 0 is refused, naming the Python FMU (`python_fmu`) that has one */
static inline int check_no_noise(const NativeCore *c, int vr_pos, int vr_vel, int vr_seed, const char *python_fmu,
                                 char *err, size_t nerr) {
    const int noise_vr[2] = {vr_pos, vr_vel};
    char allowed[256];
    int k;
    for (k = 0; k < 2; k++) {
        double v = c->r[noise_vr[k]];
        if (isnan(v)) return param_error(err, nerr, RAPM_NAMES[noise_vr[k]], v, "a real number");
        if (isinf(v)) return param_error(err, nerr, RAPM_NAMES[noise_vr[k]], v, "a finite number");
        if (v < 0.0) return param_error(err, nerr, RAPM_NAMES[noise_vr[k]], v, "a number >= 0");
        if (v != 0.0) {
            snprintf(allowed, sizeof allowed, "0: %s has no measurement noise (the Python FMU's numpy generator is "
                     "not reproduced in C); use %s for noisy measurements", RAPM_MODEL_IDENTIFIER, python_fmu);
            return param_error(err, nerr, RAPM_NAMES[noise_vr[k]], v, allowed);
        }
    }
    if (c->iv[vr_seed] < 0) {
        snprintf(err, nerr, "parameter noise_seed = %d is invalid: expected an integer >= 0", c->iv[vr_seed]);
        return 1;
    }
    return 0;
}

static inline int check_positive(const NativeCore *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (!isfinite(v) || v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number > 0");
    return 0;
}

static inline int check_non_negative(const NativeCore *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (!isfinite(v) || v < 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number >= 0");
    return 0;
}

static inline int check_finite(const NativeCore *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (!isfinite(v)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite real number");
    return 0;
}

/* One link (parameters.Link): m, l, I > 0, lc finite with 0 <= lc <= l. */
static inline int check_link(const NativeCore *c, int vm, int vl, int vlc, int vI, char *err, size_t nerr) {
    char allowed[128], l[40];
    if (check_positive(c, vm, err, nerr) || check_positive(c, vl, err, nerr) || check_positive(c, vI, err, nerr)
        || check_finite(c, vlc, err, nerr))
        return 1;
    if (!(0.0 <= c->r[vlc] && c->r[vlc] <= c->r[vl])) {
        native_fmt_double(l, sizeof l, c->r[vl]);
        snprintf(allowed, sizeof allowed, "a distance within the link, 0 <= lc <= l = %s", l);
        return param_error(err, nerr, RAPM_NAMES[vlc], c->r[vlc], allowed);
    }
    return 0;
}

/* check_scalar(positive, allow_inf as asked) */
static inline int check_gain(const NativeCore *c, int vr, int allow_inf, char *err, size_t nerr) {
    double v = c->r[vr];
    if (isnan(v)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a real number");
    if (isinf(v) && !(allow_inf && v > 0)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number");
    if (v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a number > 0");
    return 0;
}


/* ManipulatorParams.from_flat from the FMU's parameters, in its order (chain by chain: the links,
 * the base, the mode, the friction; then the payload), into `m`. 0, or 1 with a message naming
 * the parameter. Needs the generated header's VR_ names (included before this one). */
static inline int build_mechanism(const NativeCore *c, Mechanism *m, char *err, size_t nerr) {
    static const int link_vr[3][2][4] = {
        {{VR_m_a1, VR_l_a1, VR_lc_a1, VR_I_a1}, {VR_m_b1, VR_l_b1, VR_lc_b1, VR_I_b1}},
        {{VR_m_a2, VR_l_a2, VR_lc_a2, VR_I_a2}, {VR_m_b2, VR_l_b2, VR_lc_b2, VR_I_b2}},
        {{VR_m_a3, VR_l_a3, VR_lc_a3, VR_I_a3}, {VR_m_b3, VR_l_b3, VR_lc_b3, VR_I_b3}},
    };
    static const int base_vr[3][2] = {{VR_base_x1, VR_base_y1}, {VR_base_x2, VR_base_y2}, {VR_base_x3, VR_base_y3}};
    static const int mode_vr[3] = {VR_mode_1, VR_mode_2, VR_mode_3};
    static const int fric_vr[3][2] = {{VR_fc_1, VR_fv_1}, {VR_fc_2, VR_fv_2}, {VR_fc_3, VR_fv_3}};
    int k;
    for (k = 0; k < 3; k++) {
        const int *a = link_vr[k][0], *b = link_vr[k][1];
        ChainModel *g = &m->ch[k];
        double am, al, alc, aI, bm, bl, blc, bI;
        if (check_link(c, a[0], a[1], a[2], a[3], err, nerr) || check_link(c, b[0], b[1], b[2], b[3], err, nerr)
            || check_finite(c, base_vr[k][0], err, nerr) || check_finite(c, base_vr[k][1], err, nerr))
            return 1;
        if (c->iv[mode_vr[k]] != 1 && c->iv[mode_vr[k]] != -1) {
            snprintf(err, nerr, "parameter %s = %d is invalid: expected +1 or -1", RAPM_NAMES[mode_vr[k]],
                     c->iv[mode_vr[k]]);
            return 1;
        }
        if (check_non_negative(c, fric_vr[k][0], err, nerr) || check_non_negative(c, fric_vr[k][1], err, nerr))
            return 1;
        am = c->r[a[0]];
        al = c->r[a[1]];
        alc = c->r[a[2]];
        aI = c->r[a[3]];
        bm = c->r[b[0]];
        bl = c->r[b[1]];
        blc = c->r[b[2]];
        bI = c->r[b[3]];
        g->index = k + 1;
        g->ax = c->r[base_vr[k][0]];
        g->ay = c->r[base_vr[k][1]];
        g->la = al;
        g->lb = bl;
        g->mode = (double)c->iv[mode_vr[k]];
        g->p1 = aI + am * py_square(alc) + bm * py_square(al);
        g->p2 = bm * al * blc;
        g->p3 = bI + bm * py_square(blc);
        g->fc = c->r[fric_vr[k][0]];
        g->fv = c->r[fric_vr[k][1]];
    }
    if (check_non_negative(c, VR_m_payload, err, nerr)) return 1;
    m->m_payload = c->r[VR_m_payload];
    m->min_sin = RAPM_DEFAULT_MIN_SIN;
    return 0;
}

/* the serialization of a mechanism (the FMUs' serialize hooks) */
static inline void ser_mechanism(NativeCursor *cur, Mechanism *m) {
    int k;
    for (k = 0; k < 3; k++) {
        ChainModel *g = &m->ch[k];
        native_ser_int(cur, &g->index);
        native_ser_double(cur, &g->ax);
        native_ser_double(cur, &g->ay);
        native_ser_double(cur, &g->la);
        native_ser_double(cur, &g->lb);
        native_ser_double(cur, &g->mode);
        native_ser_double(cur, &g->p1);
        native_ser_double(cur, &g->p2);
        native_ser_double(cur, &g->p3);
        native_ser_double(cur, &g->fc);
        native_ser_double(cur, &g->fv);
    }
    native_ser_double(cur, &m->m_payload);
    native_ser_double(cur, &m->min_sin);
}

#endif
