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
 */

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "rapm_plant_native_vars.h"

#define INSTANCE_MAGIC 0x52504e31u /* "RPN1" */
#define SNAPSHOT_MAGIC 0x52505331u /* "RPS1" */
#define FREED_MAGIC 0xdeadbeefu
#define MSG_LEN 1024

static const double PI = 3.141592653589793; /* math.pi */

/* ------------------------------------------------------------------------ types */

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,
    MODE_STEP = 3, /* step complete: ready for fmi2DoStep */
    MODE_TERMINATED = 4,
    MODE_ERROR = 5
} Mode;

typedef struct {
    int index;                /* 1, 2, 3 */
    double ax, ay, la, lb;    /* ChainGeometry */
    double mode;              /* +1 or -1 */
    double p1, p2, p3;        /* dynamic parameters */
    double fc, fv;            /* friction at the actuated joint */
} ChainModel;

typedef struct {
    ChainModel ch[3];
    double m_payload;
    int substeps;
    double pulse_fx, pulse_fy, pulse_start, pulse_duration;
    double sine_ax, sine_ay, sine_freq, sine_start;
    double min_sin;
} Model;

/* Everything that shapes what the instance does next: the FMU state. */
typedef struct {
    int mode;          /* Mode */
    int dirty;         /* a parameter changed since `model` was built */
    int built;         /* `model` and `s0` are valid */
    int stop_defined;
    double time;       /* last communication point reached */
    double start_time;
    double stop_time;
    double r[RAPM_NVARS]; /* Real values by value reference */
    int iv[RAPM_NVARS];   /* Integer values by value reference */
    double s[4];          /* integrator state (x, y, vx, vy) */
    double s0[4];         /* initial state (x0, y0, vx0, vy0) */
    Model model;
} Core;

typedef struct {
    unsigned magic;
    Core core;
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
    int log_calls; /* category logCalls enabled */
    char msg[MSG_LEN];
} Instance;

typedef struct {
    unsigned magic;
    Core core;
} Snapshot;

/* ------------------------------------------------------------------ messages */

/* Shortest "%.Ng" that reads back as the same double, like Python's repr. */
static void fmt_double(char *buf, size_t n, double v) {
    int p;
    if (isnan(v)) {
        snprintf(buf, n, "nan");
        return;
    }
    if (isinf(v)) {
        snprintf(buf, n, v > 0 ? "inf" : "-inf");
        return;
    }
    for (p = 15; p <= 17; p++) {
        snprintf(buf, n, "%.*g", p, v);
        if (strtod(buf, NULL) == v) return;
    }
}

/* %g, but "nan" / "inf" whatever the sign bit (Python's :.6g). */
static void fmt_g(char *buf, size_t n, const char *spec, double v) {
    if (isnan(v)) snprintf(buf, n, "nan");
    else if (isinf(v)) snprintf(buf, n, v > 0 ? "inf" : "-inf");
    else snprintf(buf, n, spec, v);
}

/* Pass `text` to the printf-like logger callback with every '%' doubled. */
static void emit(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, fmi2Status status,
                 const char *category, const char *text) {
    char escaped[2 * MSG_LEN];
    size_t i, j;
    if (logger == NULL) return;
    for (i = 0, j = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    logger(env, name, status, category, escaped);
}

static void log_msg(Instance *in, fmi2Status status, const char *category, const char *fmt, ...) {
    char text[MSG_LEN];
    va_list ap;
    if (in == NULL || in->logger == NULL) return;
    if (status == fmi2OK && !(in->logging_on && in->log_calls)) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(in->logger, in->env, in->name, status, category, text);
}

#define LOG_ERROR(in, ...) log_msg((in), fmi2Error, "logStatusError", __VA_ARGS__)
#define LOG_WARNING(in, ...) log_msg((in), fmi2Warning, "logStatusWarning", __VA_ARGS__)
#define LOG_CALL(in, ...) log_msg((in), fmi2OK, "logCalls", __VA_ARGS__)

static const char *mode_name(int mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INIT: return "initialization mode";
    case MODE_STEP: return "step complete";
    case MODE_TERMINATED: return "terminated";
    case MODE_ERROR: return "error";
    default: return "unknown";
    }
}

/* ----------------------------------------------------------- the Python plant */

/* One chain's inverse kinematics (kinematics.chain_pose). Returns 0 and fills out[8] =
 * (qa, qb, ca, sa, cb, sb, c, s), or 1 with a message (WorkspaceError / SingularityError). */
static int chain_pose(const ChainModel *g, double x, double y, double min_sin, double out[8],
                      char *err, size_t nerr) {
    double dx = x - g->ax;
    double dy = y - g->ay;
    double d2 = dx * dx + dy * dy;
    double dist = sqrt(d2);
    double la = g->la, lb = g->lb;
    double cos_arg, qa, ca, sa, cb, sb, qb, s;
    char px[40], py[40], a[40], b[40];
    if (!(isfinite(x) && isfinite(y))) {
        fmt_g(px, sizeof px, "%.6g", x);
        fmt_g(py, sizeof py, "%.6g", y);
        snprintf(err, nerr, "chain %d cannot reach P = (%s, %s) m: the pose is not finite", g->index, px, py);
        return 1;
    }
    if (dist > la + lb) {
        fmt_g(px, sizeof px, "%.6g", x);
        fmt_g(py, sizeof py, "%.6g", y);
        fmt_g(a, sizeof a, "%.6g", dist);
        fmt_g(b, sizeof b, "%.6g", la + lb);
        snprintf(err, nerr, "chain %d cannot reach P = (%s, %s) m: distance to the base %s m > l_a + l_b = %s m",
                 g->index, px, py, a, b);
        return 1;
    }
    if (dist < fabs(la - lb) || dist < 1e-12) {
        fmt_g(px, sizeof px, "%.6g", x);
        fmt_g(py, sizeof py, "%.6g", y);
        fmt_g(a, sizeof a, "%.6g", dist);
        fmt_g(b, sizeof b, "%.6g", fabs(la - lb));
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
        fmt_g(px, sizeof px, "%.6g", x);
        fmt_g(py, sizeof py, "%.6g", y);
        fmt_g(a, sizeof a, "%.3g", fabs(s));
        fmt_g(b, sizeof b, "%g", min_sin);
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
static void chain_jacobian(const ChainModel *g, double ca, double sa, double cb, double sb, double j[4]) {
    double s = sb * ca - cb * sa;
    double ia = 1.0 / (g->la * s);
    double ib = 1.0 / (g->lb * s);
    j[0] = cb * ia;
    j[1] = sb * ia;
    j[2] = -ca * ib;
    j[3] = -sa * ib;
}

/* Manipulator.forward_dynamics, the velocity-product form the plant integrates:
 * M_e Pddot = S^T (tau_a + tau_friction) + F_ext - C_e Pdot, with C_e Pdot accumulated as
 * sum_i J_i^T (M_i Jdot_i Pdot + C_i w_i), Jdot_i Pdot = -J_i (Bdot_i w_i) and
 * Bdot_i w_i = -(l_a w_a^2 e(q_a) + l_b w_b^2 e(q_b)). Returns 0, or 1 with a message
 * (a pose out of the workspace or at a singularity). */
static int forward_dynamics(const Model *m, double x, double y, double vx, double vy, const double tau[3],
                            const double f_ext[2], double *ax_out, double *ay_out, char *err, size_t nerr) {
    double me11, me12, me22, fx, fy, det;
    int k;
    me11 = me22 = m->m_payload;
    me12 = 0.0;
    fx = f_ext[0];
    fy = f_ext[1];
    for (k = 0; k < 3; k++) {
        const ChainModel *g = &m->ch[k];
        double pose[8], jac[4];
        double p1 = g->p1, p2 = g->p2, p3 = g->p3, fc = g->fc, fv = g->fv, t = tau[k];
        double ca, sa, cb, sb, c, s, j11, j12, j21, j22, wa, wb, ka, kb, bx, by, da, db, m12, na, nb, tt;
        double mj11, mj12, mj21, mj22;
        if (chain_pose(g, x, y, m->min_sin, pose, err, nerr)) return 1;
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
        if (chain_pose(&m->ch[k], x, y, m->min_sin, pose, err, nerr)) return 1;
        q[k] = pose[0];
        q[3 + k] = pose[1];
    }
    return 0;
}

/* ------------------------------------------------------------- parameters */

/* Python's x**2 for floats calls the C library's pow(x, 2.0); the volatile exponent keeps
 * the compiler from replacing the call by x * x (which may differ in the last bit). */
static double py_square(double x) {
    volatile double two = 2.0;
    return pow(x, two);
}

static int param_error(char *err, size_t nerr, const char *name, double value, const char *allowed) {
    char v[40];
    fmt_double(v, sizeof v, value);
    snprintf(err, nerr, "parameter %s = %s is invalid: expected %s", name, v, allowed);
    return 1;
}

static int check_positive(const Core *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (!isfinite(v) || v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number > 0");
    return 0;
}

static int check_non_negative(const Core *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (!isfinite(v) || v < 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number >= 0");
    return 0;
}

static int check_finite(const Core *c, int vr, char *err, size_t nerr) {
    double v = c->r[vr];
    if (!isfinite(v)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite real number");
    return 0;
}

/* One link (parameters.Link): m, l, I > 0, lc finite with 0 <= lc <= l. */
static int check_link(const Core *c, int vm, int vl, int vlc, int vI, char *err, size_t nerr) {
    char allowed[128], l[40];
    if (check_positive(c, vm, err, nerr) || check_positive(c, vl, err, nerr) || check_positive(c, vI, err, nerr)
        || check_finite(c, vlc, err, nerr))
        return 1;
    if (!(0.0 <= c->r[vlc] && c->r[vlc] <= c->r[vl])) {
        fmt_double(l, sizeof l, c->r[vl]);
        snprintf(allowed, sizeof allowed, "a distance within the link, 0 <= lc <= l = %s", l);
        return param_error(err, nerr, RAPM_NAMES[vlc], c->r[vlc], allowed);
    }
    return 0;
}

/* Build the model from the parameter values, checked in the order the Python plant checks
 * them (ForceProfile, then ManipulatorParams.from_flat chain by chain, then Plant: substeps,
 * the initial state and its pose). Returns 0, or 1 with a message naming the parameter. */
static int build_model(const Core *c, Model *m, double s0[4], char *err, size_t nerr) {
    static const int link_vr[3][2][4] = {
        {{VR_m_a1, VR_l_a1, VR_lc_a1, VR_I_a1}, {VR_m_b1, VR_l_b1, VR_lc_b1, VR_I_b1}},
        {{VR_m_a2, VR_l_a2, VR_lc_a2, VR_I_a2}, {VR_m_b2, VR_l_b2, VR_lc_b2, VR_I_b2}},
        {{VR_m_a3, VR_l_a3, VR_lc_a3, VR_I_a3}, {VR_m_b3, VR_l_b3, VR_lc_b3, VR_I_b3}},
    };
    static const int base_vr[3][2] = {{VR_base_x1, VR_base_y1}, {VR_base_x2, VR_base_y2}, {VR_base_x3, VR_base_y3}};
    static const int mode_vr[3] = {VR_mode_1, VR_mode_2, VR_mode_3};
    static const int fric_vr[3][2] = {{VR_fc_1, VR_fv_1}, {VR_fc_2, VR_fv_2}, {VR_fc_3, VR_fv_3}};
    static const int dist_vr[8] = {VR_dist_pulse_fx, VR_dist_pulse_fy, VR_dist_pulse_start, VR_dist_pulse_duration,
                                   VR_dist_sine_ax, VR_dist_sine_ay, VR_dist_sine_freq, VR_dist_sine_start};
    static const int start_vr[4] = {VR_x0, VR_y0, VR_vx0, VR_vy0};
    Model mm;
    int k, j;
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
    for (k = 0; k < 3; k++) {
        const int *a = link_vr[k][0], *b = link_vr[k][1];
        ChainModel *g = &mm.ch[k];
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
        /* Chain.p1, p2, p3 */
        g->p1 = aI + am * py_square(alc) + bm * py_square(al);
        g->p2 = bm * al * blc;
        g->p3 = bI + bm * py_square(blc);
        g->fc = c->r[fric_vr[k][0]];
        g->fv = c->r[fric_vr[k][1]];
    }
    if (check_non_negative(c, VR_m_payload, err, nerr)) return 1;
    mm.m_payload = c->r[VR_m_payload];
    /* Plant */
    /* the bound of Plant.__init__ (rapm_cosim.model.plant.MAX_SUBSTEPS): a step stays short */
    if (c->iv[VR_substeps] < 1 || c->iv[VR_substeps] > RAPM_MAX_SUBSTEPS) {
        snprintf(err, nerr, "parameter substeps = %d is invalid: expected an integer from 1 to MAX_SUBSTEPS = %d",
                 c->iv[VR_substeps], RAPM_MAX_SUBSTEPS);
        return 1;
    }
    mm.substeps = c->iv[VR_substeps];
    mm.min_sin = RAPM_DEFAULT_MIN_SIN;
    for (j = 0; j < 4; j++)
        if (check_finite(c, start_vr[j], err, nerr)) return 1;
    /* the start must be reachable (Plant.__init__ evaluates the model there) */
    {
        char inner[MSG_LEN / 2];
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

/* ------------------------------------------------------------------- core */

static void core_defaults(Core *c) {
    int v;
    memset(c, 0, sizeof *c);
    c->mode = MODE_INSTANTIATED;
    c->dirty = 1;
    for (v = 0; v < RAPM_NVARS; v++) {
        c->r[v] = RAPM_REAL_START[v];
        c->iv[v] = RAPM_INT_START[v];
    }
}

static void write_outputs(Core *c, const double q[6]) {
    c->r[VR_x] = c->s[0];
    c->r[VR_y] = c->s[1];
    c->r[VR_vx] = c->s[2];
    c->r[VR_vy] = c->s[3];
    c->r[VR_q_a1] = q[0];
    c->r[VR_q_a2] = q[1];
    c->r[VR_q_a3] = q[2];
    c->r[VR_q_b1] = q[3];
    c->r[VR_q_b2] = q[4];
    c->r[VR_q_b3] = q[5];
}

/* PlantComponent.outputs_at_start: build from the parameters, reset to the initial
 * state, write the outputs. Returns 0 or 1 with a message. */
static int outputs_at_start(Core *c, char *err, size_t nerr) {
    Model m;
    double s0[4], q[6];
    int j;
    if (c->dirty) {
        if (build_model(c, &m, s0, err, nerr)) return 1;
        c->model = m;
        for (j = 0; j < 4; j++) c->s0[j] = s0[j];
        c->built = 1;
        c->dirty = 0;
    }
    for (j = 0; j < 4; j++) c->s[j] = c->s0[j];
    if (joint_angles(&c->model, c->s[0], c->s[1], q, err, nerr)) return 1;
    write_outputs(c, q);
    return 0;
}

/* ------------------------------------------------------------ instance */

static Instance *as_instance(fmi2Component comp) {
    Instance *in = (Instance *)comp;
    if (in == NULL || in->magic != INSTANCE_MAGIC) return NULL;
    return in;
}

#define GET_INSTANCE(fname)                                                                   \
    Instance *in = as_instance(c);                                                             \
    if (in == NULL) return fmi2Error;                                                          \
    LOG_CALL(in, "%s", fname)

static int allowed(Instance *in, const char *fname, int mask) {
    if (mask & (1 << in->core.mode)) return 1;
    LOG_ERROR(in, "%s: %s is not allowed in state '%s'", RAPM_MODEL_IDENTIFIER, fname, mode_name(in->core.mode));
    return 0;
}

#define M_INST (1 << MODE_INSTANTIATED)
#define M_INIT (1 << MODE_INIT)
#define M_STEP (1 << MODE_STEP)
#define M_TERM (1 << MODE_TERMINATED)
#define M_ERR (1 << MODE_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)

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

/* ============================================================ FMI 2.0 API */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t k;
    int calls = 0;
    GET_INSTANCE("fmi2SetDebugLogging");
    if (nCategories > 0 && categories == NULL) {
        LOG_ERROR(in, "fmi2SetDebugLogging: categories is NULL but nCategories = %lu", (unsigned long)nCategories);
        return fmi2Error;
    }
    for (k = 0; k < nCategories; k++) {
        const char *cat = categories[k];
        if (cat == NULL) {
            LOG_ERROR(in, "fmi2SetDebugLogging: category %lu is NULL", (unsigned long)k);
            return fmi2Error;
        }
        if (strcmp(cat, "logCalls") == 0 || strcmp(cat, "logAll") == 0) calls = 1;
        else if (strcmp(cat, "logStatusError") != 0 && strcmp(cat, "logStatusWarning") != 0) {
            LOG_ERROR(in, "fmi2SetDebugLogging: unknown log category '%s' (categories: logCalls, logAll, "
                          "logStatusError, logStatusWarning)", cat);
            return fmi2Error;
        }
    }
    in->logging_on = loggingOn ? 1 : 0;
    in->log_calls = nCategories == 0 ? 1 : calls;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *in;
    char err[MSG_LEN], why[MSG_LEN / 2];
    fmi2CallbackLogger logger = functions != NULL ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions != NULL ? functions->componentEnvironment : NULL;
    const char *name = instanceName != NULL ? instanceName : "?";
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
#define INST_FAIL(...)                                                                        \
    do {                                                                                      \
        if (logger != NULL) {                                                                 \
            snprintf(err, sizeof err, __VA_ARGS__);                                           \
            emit(logger, env, name, fmi2Error, "logStatusError", err);                        \
        }                                                                                     \
        return NULL;                                                                          \
    } while (0)
    if (instanceName == NULL || instanceName[0] == '\0')
        INST_FAIL("%s: fmi2Instantiate: instanceName is NULL or empty", RAPM_MODEL_IDENTIFIER);
    if (fmuType != fmi2CoSimulation)
        INST_FAIL("%s: fmi2Instantiate: this FMU implements co-simulation only (fmuType = %d, expected "
                  "fmi2CoSimulation = %d)", RAPM_MODEL_IDENTIFIER, (int)fmuType, (int)fmi2CoSimulation);
    if (fmuGUID == NULL || strcmp(fmuGUID, RAPM_GUID) != 0)
        INST_FAIL("%s: fmi2Instantiate: GUID %s does not match this binary's %s", RAPM_MODEL_IDENTIFIER,
                  fmuGUID != NULL ? fmuGUID : "(NULL)", RAPM_GUID);
    if (self_check(why, sizeof why)) INST_FAIL("%s: fmi2Instantiate: %s", RAPM_MODEL_IDENTIFIER, why);
    in = (Instance *)calloc(1, sizeof *in);
    if (in == NULL) INST_FAIL("%s: fmi2Instantiate: out of memory", RAPM_MODEL_IDENTIFIER);
    in->name = (char *)malloc(strlen(instanceName) + 1);
    if (in->name == NULL) {
        free(in);
        INST_FAIL("%s: fmi2Instantiate: out of memory", RAPM_MODEL_IDENTIFIER);
    }
#undef INST_FAIL
    strcpy(in->name, instanceName);
    in->magic = INSTANCE_MAGIC;
    in->logger = logger;
    in->env = env;
    in->logging_on = loggingOn ? 1 : 0;
    in->log_calls = 0; /* call tracing only through fmi2SetDebugLogging (category logCalls) */
    core_defaults(&in->core);
    LOG_CALL(in, "fmi2Instantiate: %s, GUID %s", RAPM_MODEL_IDENTIFIER, RAPM_GUID);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *in = as_instance(c);
    if (in == NULL) return;
    LOG_CALL(in, "fmi2FreeInstance");
    in->magic = FREED_MAGIC;
    free(in->name);
    in->name = NULL;
    free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    GET_INSTANCE("fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    if (!allowed(in, "fmi2SetupExperiment", M_INST)) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        LOG_ERROR(in, "%s: fmi2SetupExperiment: invalid times (startTime %g, stopTime %g)", RAPM_MODEL_IDENTIFIER,
                  startTime, stopTime);
        return fmi2Error;
    }
    in->core.start_time = startTime;
    in->core.time = startTime;
    in->core.stop_defined = stopTimeDefined ? 1 : 0;
    in->core.stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GET_INSTANCE("fmi2EnterInitializationMode");
    if (!allowed(in, "fmi2EnterInitializationMode", M_INST)) return fmi2Error;
    in->core.mode = MODE_INIT;
    in->core.time = in->core.start_time;
    if (outputs_at_start(&in->core, in->msg, sizeof in->msg)) {
        LOG_WARNING(in, "%s: %s (fmi2ExitInitializationMode will fail unless it is corrected)",
                    RAPM_MODEL_IDENTIFIER, in->msg);
        return fmi2Warning;
    }
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GET_INSTANCE("fmi2ExitInitializationMode");
    if (!allowed(in, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    if (in->core.dirty || !in->core.built) {
        if (outputs_at_start(&in->core, in->msg, sizeof in->msg)) {
            LOG_ERROR(in, "%s: %s", RAPM_MODEL_IDENTIFIER, in->msg);
            in->core.mode = MODE_ERROR;
            return fmi2Error;
        }
    }
    in->core.mode = MODE_STEP;
    in->core.time = in->core.start_time;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GET_INSTANCE("fmi2Terminate");
    if (!allowed(in, "fmi2Terminate", M_STEP | M_ERR)) return fmi2Error;
    in->core.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    GET_INSTANCE("fmi2Reset");
    core_defaults(&in->core);
    return fmi2OK;
}

/* ---- getters and setters */

static int check_vr_args(Instance *in, const char *fname, const fmi2ValueReference vr[], size_t nvr,
                         const void *value) {
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(in, "%s: %s: vr or value is NULL (nvr = %lu)", RAPM_MODEL_IDENTIFIER, fname, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

static int check_vr(Instance *in, const char *fname, fmi2ValueReference v, int type) {
    if (v >= RAPM_NVARS) {
        LOG_ERROR(in, "%s: %s: no variable with value reference %u", RAPM_MODEL_IDENTIFIER, fname, v);
        return 0;
    }
    if (RAPM_TYPES[v] != type) {
        LOG_ERROR(in, "%s: %s: %s (value reference %u) is not %s variable", RAPM_MODEL_IDENTIFIER, fname,
                  RAPM_NAMES[v], v, type == RAPM_REAL ? "a Real" : "an Integer");
        return 0;
    }
    return 1;
}

/* In initialization mode the outputs follow the parameters set so far. */
static fmi2Status refresh_initial_outputs(Instance *in) {
    if (in->core.mode == MODE_INIT && in->core.dirty) {
        if (outputs_at_start(&in->core, in->msg, sizeof in->msg)) {
            LOG_WARNING(in, "%s: the outputs cannot be computed from the parameters: %s", RAPM_MODEL_IDENTIFIER,
                        in->msg);
            return fmi2Warning;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t k;
    fmi2Status status;
    GET_INSTANCE("fmi2GetReal");
    if (!allowed(in, "fmi2GetReal", M_INIT | M_STEP | M_TERM | M_ERR)) return fmi2Error;
    if (!check_vr_args(in, "fmi2GetReal", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2GetReal", vr[k], RAPM_REAL)) return fmi2Error;
    status = refresh_initial_outputs(in);
    for (k = 0; k < nvr; k++) value[k] = in->core.r[vr[k]];
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t k;
    GET_INSTANCE("fmi2GetInteger");
    if (!allowed(in, "fmi2GetInteger", M_INIT | M_STEP | M_TERM | M_ERR)) return fmi2Error;
    if (!check_vr_args(in, "fmi2GetInteger", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2GetInteger", vr[k], RAPM_INTEGER)) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = in->core.iv[vr[k]];
    return fmi2OK;
}

static fmi2Status no_such_type(Instance *in, const char *fname, const char *type, const fmi2ValueReference vr[],
                               size_t nvr, const void *value, int mask) {
    if (!allowed(in, fname, mask)) return fmi2Error;
    if (!check_vr_args(in, fname, vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR(in, "%s: %s: value reference %u: this FMU has no %s variables", RAPM_MODEL_IDENTIFIER, fname,
                  vr[0], type);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GET_INSTANCE("fmi2GetBoolean");
    return no_such_type(in, "fmi2GetBoolean", "Boolean", vr, nvr, value, M_INIT | M_STEP | M_TERM | M_ERR);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GET_INSTANCE("fmi2GetString");
    return no_such_type(in, "fmi2GetString", "String", vr, nvr, value, M_INIT | M_STEP | M_TERM | M_ERR);
}

/* Inputs can be set before, during and after initialization; parameters (variability
 * fixed) only before fmi2ExitInitializationMode; outputs never. */
static int check_settable(Instance *in, const char *fname, fmi2ValueReference v) {
    int caus = RAPM_CAUSALITY[v];
    if (caus == RAPM_OUTPUT) {
        LOG_ERROR(in, "%s: %s: %s is an output and cannot be set", RAPM_MODEL_IDENTIFIER, fname, RAPM_NAMES[v]);
        return 0;
    }
    if (caus == RAPM_PARAMETER && in->core.mode == MODE_STEP) {
        LOG_ERROR(in, "%s: %s: parameter %s is fixed: it can be set only before fmi2ExitInitializationMode",
                  RAPM_MODEL_IDENTIFIER, fname, RAPM_NAMES[v]);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t k;
    GET_INSTANCE("fmi2SetReal");
    if (!allowed(in, "fmi2SetReal", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (!check_vr_args(in, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2SetReal", vr[k], RAPM_REAL) || !check_settable(in, "fmi2SetReal", vr[k]))
            return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->core.r[vr[k]] = value[k];
        if (RAPM_CAUSALITY[vr[k]] == RAPM_PARAMETER) in->core.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t k;
    GET_INSTANCE("fmi2SetInteger");
    if (!allowed(in, "fmi2SetInteger", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (!check_vr_args(in, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2SetInteger", vr[k], RAPM_INTEGER) || !check_settable(in, "fmi2SetInteger", vr[k]))
            return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->core.iv[vr[k]] = value[k];
        if (RAPM_CAUSALITY[vr[k]] == RAPM_PARAMETER) in->core.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    GET_INSTANCE("fmi2SetBoolean");
    return no_such_type(in, "fmi2SetBoolean", "Boolean", vr, nvr, value, M_INST | M_INIT | M_STEP);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    GET_INSTANCE("fmi2SetString");
    return no_such_type(in, "fmi2SetString", "String", vr, nvr, value, M_INST | M_INIT | M_STEP);
}

/* ---- FMU state */

static Snapshot *as_snapshot(fmi2FMUstate s) {
    Snapshot *snap = (Snapshot *)s;
    if (snap == NULL || snap->magic != SNAPSHOT_MAGIC) return NULL;
    return snap;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    GET_INSTANCE("fmi2GetFMUstate");
    if (!allowed(in, "fmi2GetFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL) {
        LOG_ERROR(in, "%s: fmi2GetFMUstate: FMUstate is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        snap = as_snapshot(*FMUstate);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2GetFMUstate: *FMUstate is neither NULL nor a state of this FMU",
                      RAPM_MODEL_IDENTIFIER);
            return fmi2Error;
        }
    } else {
        snap = (Snapshot *)calloc(1, sizeof *snap);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2GetFMUstate: out of memory", RAPM_MODEL_IDENTIFIER);
            return fmi2Error;
        }
        snap->magic = SNAPSHOT_MAGIC;
    }
    snap->core = in->core;
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Snapshot *snap;
    GET_INSTANCE("fmi2SetFMUstate");
    if (!allowed(in, "fmi2SetFMUstate", M_ANY)) return fmi2Error;
    snap = as_snapshot(FMUstate);
    if (snap == NULL) {
        LOG_ERROR(in, "%s: fmi2SetFMUstate: not a state of this FMU (NULL or freed)", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    in->core = snap->core;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    GET_INSTANCE("fmi2FreeFMUstate");
    if (FMUstate == NULL) {
        LOG_ERROR(in, "%s: fmi2FreeFMUstate: FMUstate is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (*FMUstate == NULL) return fmi2OK;
    snap = as_snapshot(*FMUstate);
    if (snap == NULL) {
        LOG_ERROR(in, "%s: fmi2FreeFMUstate: not a state of this FMU (already freed?)", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    snap->magic = FREED_MAGIC;
    free(snap);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialization: a fixed layout written and read by the same visitor, so both directions
 * agree field by field: magic, layout version, GUID, number of variables, then the core. */
#define SER_MAGIC "RAPMNATS"
#define SER_VERSION 1u
#define SER_GUID_LEN 64

typedef struct {
    unsigned char *buf;
    size_t pos, size;
    int writing;
    int ok;
} Cursor;

static void ser_bytes(Cursor *cur, void *p, size_t n) {
    if (!cur->ok) return;
    if (cur->buf != NULL) {
        if (cur->pos + n > cur->size) {
            cur->ok = 0;
            return;
        }
        if (cur->writing) memcpy(cur->buf + cur->pos, p, n);
        else memcpy(p, cur->buf + cur->pos, n);
    }
    cur->pos += n;
}

static void ser_int(Cursor *cur, int *v) {
    int32_t x = (int32_t)*v; /* fixed width */
    ser_bytes(cur, &x, sizeof x);
    *v = (int)x;
}

static void ser_double(Cursor *cur, double *v) { ser_bytes(cur, v, sizeof *v); }

static void ser_chain(Cursor *cur, ChainModel *g) {
    ser_int(cur, &g->index);
    ser_double(cur, &g->ax);
    ser_double(cur, &g->ay);
    ser_double(cur, &g->la);
    ser_double(cur, &g->lb);
    ser_double(cur, &g->mode);
    ser_double(cur, &g->p1);
    ser_double(cur, &g->p2);
    ser_double(cur, &g->p3);
    ser_double(cur, &g->fc);
    ser_double(cur, &g->fv);
}

static void ser_core(Cursor *cur, Core *c) {
    char magic[8];
    char guid[SER_GUID_LEN];
    int version = (int)SER_VERSION, nvars = RAPM_NVARS, k;
    memcpy(magic, SER_MAGIC, 8);
    memset(guid, 0, sizeof guid);
    strncpy(guid, RAPM_GUID, sizeof guid - 1);
    ser_bytes(cur, magic, 8);
    if (!cur->writing && cur->ok && memcmp(magic, SER_MAGIC, 8) != 0) cur->ok = 0;
    ser_int(cur, &version);
    if (!cur->writing && cur->ok && version != (int)SER_VERSION) cur->ok = 0;
    ser_bytes(cur, guid, sizeof guid);
    if (!cur->writing && cur->ok && (guid[sizeof guid - 1] != '\0' || strcmp(guid, RAPM_GUID) != 0)) cur->ok = 0;
    ser_int(cur, &nvars);
    if (!cur->writing && cur->ok && nvars != RAPM_NVARS) cur->ok = 0;
    if (!cur->ok) return;
    ser_int(cur, &c->mode);
    ser_int(cur, &c->dirty);
    ser_int(cur, &c->built);
    ser_int(cur, &c->stop_defined);
    ser_double(cur, &c->time);
    ser_double(cur, &c->start_time);
    ser_double(cur, &c->stop_time);
    for (k = 0; k < RAPM_NVARS; k++) ser_double(cur, &c->r[k]);
    for (k = 0; k < RAPM_NVARS; k++) ser_int(cur, &c->iv[k]);
    for (k = 0; k < 4; k++) ser_double(cur, &c->s[k]);
    for (k = 0; k < 4; k++) ser_double(cur, &c->s0[k]);
    for (k = 0; k < 3; k++) ser_chain(cur, &c->model.ch[k]);
    ser_double(cur, &c->model.m_payload);
    ser_int(cur, &c->model.substeps);
    ser_double(cur, &c->model.pulse_fx);
    ser_double(cur, &c->model.pulse_fy);
    ser_double(cur, &c->model.pulse_start);
    ser_double(cur, &c->model.pulse_duration);
    ser_double(cur, &c->model.sine_ax);
    ser_double(cur, &c->model.sine_ay);
    ser_double(cur, &c->model.sine_freq);
    ser_double(cur, &c->model.sine_start);
    ser_double(cur, &c->model.min_sin);
}

static size_t serialized_size(void) {
    Cursor cur;
    Core dummy;
    memset(&dummy, 0, sizeof dummy);
    cur.buf = NULL;
    cur.pos = 0;
    cur.size = 0;
    cur.writing = 1;
    cur.ok = 1;
    ser_core(&cur, &dummy);
    return cur.pos;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    GET_INSTANCE("fmi2SerializedFMUstateSize");
    if (!allowed(in, "fmi2SerializedFMUstateSize", M_ANY)) return fmi2Error;
    if (size == NULL || as_snapshot(FMUstate) == NULL) {
        LOG_ERROR(in, "%s: fmi2SerializedFMUstateSize: size is NULL or FMUstate is not a state of this FMU",
                  RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Snapshot *snap;
    Core copy;
    Cursor cur;
    size_t need = serialized_size();
    GET_INSTANCE("fmi2SerializeFMUstate");
    if (!allowed(in, "fmi2SerializeFMUstate", M_ANY)) return fmi2Error;
    snap = as_snapshot(FMUstate);
    if (snap == NULL || serializedState == NULL || size < need) {
        LOG_ERROR(in, "%s: fmi2SerializeFMUstate: invalid state, NULL buffer or buffer too small (%lu < %lu bytes)",
                  RAPM_MODEL_IDENTIFIER, (unsigned long)size, (unsigned long)need);
        return fmi2Error;
    }
    copy = snap->core;
    memset(serializedState, 0, size);
    cur.buf = (unsigned char *)serializedState;
    cur.pos = 0;
    cur.size = size;
    cur.writing = 1;
    cur.ok = 1;
    ser_core(&cur, &copy);
    if (!cur.ok) {
        LOG_ERROR(in, "%s: fmi2SerializeFMUstate: buffer too small", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    Core core;
    Cursor cur;
    GET_INSTANCE("fmi2DeSerializeFMUstate");
    if (!allowed(in, "fmi2DeSerializeFMUstate", M_ANY)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL) {
        LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: serializedState or FMUstate is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (size != serialized_size()) {
        LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: %lu bytes, expected %lu", RAPM_MODEL_IDENTIFIER,
                  (unsigned long)size, (unsigned long)serialized_size());
        return fmi2Error;
    }
    memset(&core, 0, sizeof core);
    cur.buf = (unsigned char *)(void *)serializedState;
    cur.pos = 0;
    cur.size = size;
    cur.writing = 0;
    cur.ok = 1;
    ser_core(&cur, &core);
    if (!cur.ok || core.mode < MODE_INSTANTIATED || core.mode > MODE_ERROR
        || (core.built && !core.dirty && core.model.substeps < 1)) {
        LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: not a serialized state of this FMU (wrong magic, GUID, layout "
                      "or content)", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        snap = as_snapshot(*FMUstate);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a state of this FMU",
                      RAPM_MODEL_IDENTIFIER);
            return fmi2Error;
        }
    } else {
        snap = (Snapshot *)calloc(1, sizeof *snap);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: out of memory", RAPM_MODEL_IDENTIFIER);
            return fmi2Error;
        }
        snap->magic = SNAPSHOT_MAGIC;
    }
    snap->core = core;
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    GET_INSTANCE("fmi2GetDirectionalDerivative");
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    LOG_ERROR(in, "%s: fmi2GetDirectionalDerivative is not provided (providesDirectionalDerivative=false)",
              RAPM_MODEL_IDENTIFIER);
    return fmi2Error;
}

/* ---- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    GET_INSTANCE("fmi2SetRealInputDerivatives");
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    LOG_ERROR(in, "%s: fmi2SetRealInputDerivatives: inputs are held constant over a step "
                  "(canInterpolateInputs=false)", RAPM_MODEL_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    GET_INSTANCE("fmi2GetRealOutputDerivatives");
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    LOG_ERROR(in, "%s: fmi2GetRealOutputDerivatives is not provided (maxOutputDerivativeOrder=0)",
              RAPM_MODEL_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    static const int in_vrs[5] = {VR_tau_a1, VR_tau_a2, VR_tau_a3, VR_f_ext_x, VR_f_ext_y};
    double t = currentCommunicationPoint, h = communicationStepSize;
    double tau[3], f[2], dx, dy, next[4], q[6];
    char ts[40], hs[40], vs[40];
    Core *core;
    int k;
    GET_INSTANCE("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(in, "fmi2DoStep", M_STEP)) return fmi2Error;
    core = &in->core;
    fmt_double(ts, sizeof ts, t);
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        fmt_double(hs, sizeof hs, h);
        LOG_ERROR(in, "%s: fmi2DoStep: invalid communication point %s s or step size %s s (must be finite, "
                      "step > 0)", RAPM_MODEL_IDENTIFIER, ts, hs);
        return fmi2Error;
    }
    if (core->dirty || !core->built) { /* only after fmi2SetFMUstate of an unusual state */
        if (outputs_at_start(core, in->msg, sizeof in->msg)) {
            LOG_ERROR(in, "%s at t = %s s: %s", RAPM_MODEL_IDENTIFIER, ts, in->msg);
            core->mode = MODE_ERROR;
            return fmi2Error;
        }
    }
    /* Plant.step: the inputs must be finite */
    for (k = 0; k < 5; k++) {
        double v = core->r[in_vrs[k]];
        if (!isfinite(v)) {
            fmt_double(vs, sizeof vs, v);
            LOG_ERROR(in, "%s at t = %s s: input %s = %s is not finite", RAPM_MODEL_IDENTIFIER, ts,
                      RAPM_NAMES[in_vrs[k]], vs);
            core->mode = MODE_ERROR;
            return fmi2Error;
        }
    }
    tau[0] = core->r[VR_tau_a1];
    tau[1] = core->r[VR_tau_a2];
    tau[2] = core->r[VR_tau_a3];
    disturbance_force(&core->model, t, &dx, &dy);
    f[0] = core->r[VR_f_ext_x] + dx;
    f[1] = core->r[VR_f_ext_y] + dy;
    /* integrate into `next`; the state changes only if the step and the joint angles at
     * its end succeed (a failed step keeps the state at its start) */
    if (rk4(&core->model, core->s, h, tau, f, next, in->msg, sizeof in->msg)
        || joint_angles(&core->model, next[0], next[1], q, in->msg, sizeof in->msg)) {
        LOG_ERROR(in, "%s at t = %s s: %s", RAPM_MODEL_IDENTIFIER, ts, in->msg);
        core->mode = MODE_ERROR;
        return fmi2Error;
    }
    for (k = 0; k < 4; k++) core->s[k] = next[k];
    write_outputs(core, q);
    core->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    GET_INSTANCE("fmi2CancelStep");
    LOG_ERROR(in, "%s: fmi2CancelStep: there is no asynchronous step to cancel (fmi2DoStep never returns "
                  "fmi2Pending)", RAPM_MODEL_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    GET_INSTANCE("fmi2GetStatus");
    (void)s;
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetStatus: value is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    /* fmi2DoStepStatus only makes sense after fmi2Pending, which this FMU never returns */
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    GET_INSTANCE("fmi2GetRealStatus");
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetRealStatus: value is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = in->core.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    GET_INSTANCE("fmi2GetIntegerStatus");
    (void)s;
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetIntegerStatus: value is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    GET_INSTANCE("fmi2GetBooleanStatus");
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetBooleanStatus: value is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = fmi2False; /* the FMU never asks to stop */
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    GET_INSTANCE("fmi2GetStringStatus");
    (void)s;
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetStringStatus: value is NULL", RAPM_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    return fmi2Discard;
}
