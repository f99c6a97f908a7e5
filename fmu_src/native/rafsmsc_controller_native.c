/*
 * RafsmscControllerNative: the RafsmscController FMU (rapm_cosim.fmu.components.RafsmscComponent,
 * the robust adaptive fuzzy sliding-mode synchronous controller of rapm_cosim/control/rafsmsc.py)
 * in C, FMI 2.0 co-simulation, no Python at run time.
 *
 * One sample at t_k (eqs. 9-24, rapm_cosim/control/rafsmsc.py's module docstring): e = P_d - P,
 * e_s = H e, e_c = e + R int(e_s), ec' = edot + R e_s, s = ec' + A e_c, the reference motion v_r,
 * a_r, the regressor Y at the measured state, tau_e = Y (Theta_hat + r) + m_p a_r + eps_term +
 * k_term (the fuzzy surface of section IV, or eps theta(s) + K s with fuzzy = false), tau_a =
 * sat(S (S^T S)^-1 tau_e); then the internal state advances (the integral of e_s, Theta_hat by
 * an Euler step projected on its box, s and the filtered sdot estimate). A communication step of
 * n sample periods runs n samples on the held inputs, as the Python FMU does.
 *
 * The arithmetic is a line-by-line port in the same order of operations (compiled with
 * -ffp-contract=off; Python's x**2 is pow(x, 2.0) as in the plant; sin, cos, atan2, acos,
 * sqrt are the C library's, as Python's math module's; sum() of floats is left to right as in
 * CPython 3.11):
 *   rapm_cosim/model/kinematics.py     chain_pose, chain_jacobian, chain_jacobian_derivative
 *   rapm_cosim/model/dynamics.py       Manipulator.evaluate, Manipulator.regressor, distribute_torque
 *   rapm_cosim/control/rafsmsc.py      RafsmscController._step, robust_scale, boundary_layer_sign
 *   rapm_cosim/control/base.py         check_inputs, saturate, tracking_diagnostics
 *   rapm_cosim/control/contour.py      contour_matrix, contour_matrix_rate, contour_error, ...
 *   rapm_cosim/model/trajectory.py     tangent_angle
 *   rapm_cosim/control/fuzzy/surface.py  FuzzySurface.evaluate (bilinear), FuzzyGains.evaluate
 * and e_norm = math.hypot(e_x, e_y) is CPython's own algorithm, ported (py_hypot).
 *
 * The fuzzy surface is the shipped table rapm_cosim/control/fuzzy/fuzzy_surface_129.npz,
 * written at build time into rafsmsc_fuzzy_surface.h (padded as FuzzySurface pads it) with the
 * fingerprint it was built for; the generated rafsmsc_controller_native_vars.h holds the
 * fingerprint of the fuzzy system of rapm_cosim/control/fuzzy/rules.py at build time, and a
 * table of another fingerprint does not compile (#error below).
 *
 * Measurement noise (noise_pos, noise_vel > 0) is not implemented: the Python FMU draws it
 * from numpy's PCG64 generator, which is not reproduced here, so a value other than 0 is
 * refused with a message saying so (use RafsmscController.fmu for noisy measurements).
 *
 * The checks: the parameters as the Python FMU checks them (the nominal model as
 * ManipulatorParams, the noise, the fuzzy scaling, the gains as RafsmscGains, h), refused at
 * fmi2ExitInitializationMode naming the parameter, its value and what is allowed; fmi2DoStep
 * as rapm_cosim.fmu.components.step_problem and ControllerComponent.step (the step an integer
 * multiple of h, finite inputs, a reachable measured pose, a moving reference), refused with
 * fmi2Discard and the message, the instance unchanged. The manipulator model is
 * fmu_src/native/rapm_model.h; the FMI state machine, logging, Get/Set, FMU state and
 * serialization are the glue of fmu_src/native/native_fmi2.c, which calls this file through
 * NATIVE_FMU (at the end).
 */

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "rafsmsc_controller_native_vars.h"
#include "rafsmsc_fuzzy_surface.h"
#include "native_fmi2.h"
#include "rapm_model.h"

/* the table must be the one of the fuzzy system this code was generated with */
#ifndef RAPM_FUZZY_TABLE_IS_CURRENT
#error "rafsmsc_fuzzy_surface.h is stale: its fingerprint is not that of the fuzzy system of rapm_cosim.control.fuzzy.rules (regenerate the table with rapm-cosim fuzzy-table --regenerate, then rebuild)"
#endif

/* ------------------------------------------------------------------------ types */

typedef struct {
    Mechanism mech;            /* the nominal model */
    double theta_nominal[9];   /* Theta of the nominal model */
    double lo[9], hi[9];       /* the projection box of Theta_hat */
    double R[2], A[2], delta[2], rho, delta_r, gamma, tau_max, sdot_filter;
    int fuzzy, adapt;
    double eps[2], k[2];
    double inv_s, inv_sdot, eps_scale, k_scale; /* FuzzyGains */
    double h; /* the sample period */
} Model;

/* RafsmscController's internal state */
typedef struct {
    double integral_es[2];
    double theta_hat[9];
    double s_prev[2];
    double sdot[2];
    int started;
} Memory;

/* this FMU's own state in the glue's NativeCore */
typedef struct {
    Model model;
    Memory mem;
} State;

NATIVE_CHECK_FMU(State);
#define ST(core) NATIVE_STATE(core, State)

/* ------------------------------------------------------------------ the law */

/* FuzzySurface.evaluate's clip_unit: NaN is refused (InputError), else clipped to [-1, 1] */
static int clip_unit(double *x, const char *name, char *err, size_t nerr) {
    if (-1.0 <= *x && *x <= 1.0) return 0;
    if (*x > 1.0) *x = 1.0;
    else if (*x < -1.0) *x = -1.0;
    else {
        snprintf(err, nerr, "%s = nan is not a number", name);
        return 1;
    }
    return 0;
}

/* FuzzyGains.evaluate -> FuzzySurface.evaluate: (eps_term, k_term), bilinear on the padded table */
static int fuzzy_terms(const Model *m, double s, double sdot, double *eps_term, double *k_term, char *err,
                       size_t nerr) {
    static const double inv_h = (RAPM_FUZZY_N - 1) / 2.0;
    const int stride = RAPM_FUZZY_N + 1;
    double s_n = s * m->inv_s, sdot_n = sdot * m->inv_sdot, x, y, fx, fy, e0, e1, k0, k1;
    const double *t;
    int i, j, b0, b1;
    if (!(-1.0 <= s_n && s_n <= 1.0) && clip_unit(&s_n, "s_n", err, nerr)) return 1;
    if (!(-1.0 <= sdot_n && sdot_n <= 1.0) && clip_unit(&sdot_n, "sdot_n", err, nerr)) return 1;
    x = (s_n + 1.0) * inv_h;
    y = (sdot_n + 1.0) * inv_h;
    i = (int)x;
    j = (int)y;
    fx = x - (double)i;
    fy = y - (double)j;
    b0 = i * stride + j;
    b1 = b0 + stride;
    t = RAPM_FUZZY_EPS;
    e0 = t[b0] + fy * (t[b0 + 1] - t[b0]);
    e1 = t[b1] + fy * (t[b1 + 1] - t[b1]);
    t = RAPM_FUZZY_K;
    k0 = t[b0] + fy * (t[b0 + 1] - t[b0]);
    k1 = t[b1] + fy * (t[b1 + 1] - t[b1]);
    *eps_term = m->eps_scale * (e0 + fx * (e1 - e0));
    *k_term = m->k_scale * (k0 + fx * (k1 - k0));
    return 0;
}

/* RafsmscController._sliding_term: fuzzy (section IV) or eps theta(s) + K s (eq. 23) */
static int sliding_term(const Model *m, int j, double s, double sdot, double *eps_term, double *k_term, char *err,
                        size_t nerr) {
    if (m->fuzzy) return fuzzy_terms(m, s, sdot, eps_term, k_term, err, nerr);
    *eps_term = m->eps[j] * (s / (fabs(s) + m->delta[j]));
    *k_term = m->k[j] * s;
    return 0;
}

/* RafsmscController._step (after check_inputs; no noise): one sample from the memory `mem`,
 * which it advances; torques and the 16 diagnostics (diagnostic_names). 0, or 1 with a message
 * (then `mem` may be partly advanced: the caller works on a copy). */
static int rafsmsc_law(const Model *m, Memory *mem, const double in[10], double tau[3], double diag[16], char *err,
                       size_t nerr) {
    double x = in[0], y = in[1], vx = in[2], vy = in[3], x_d = in[4], y_d = in[5], vx_d = in[6], vy_d = in[7];
    double ax_d = in[8], ay_d = in[9];
    double h = m->h;
    double ex, ey, edx, edy, v2, theta, theta_dot, sn, cs, h11, h12, h22, esx, esy, s2, c2, hd11, hd12, hd22;
    double hdx, hdy, hex_, hey, esdx, esdy, ecx, ecy, ecdx, ecdy, sx, sy, vrx, vry, arx, ary;
    double yx[9], yy[9], yts[9], sum, norm, denom, scale, tex, tey, eps_x, k_x, eps_y, k_y, dist[3];
    TaskSpace st;
    int k;
    if (evaluate(&m->mech, x, y, vx, vy, &st, err, nerr)) return 1;
    ex = x_d - x; /* eq. 9 */
    ey = y_d - y;
    edx = vx_d - vx;
    edy = vy_d - vy;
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
    theta_dot = (vx_d * ay_d - vy_d * ax_d) / v2;
    sn = sin(theta);
    cs = cos(theta);
    h11 = sn * sn;
    h12 = -sn * cs;
    h22 = cs * cs;
    esx = h11 * ex + h12 * ey; /* eq. 10 */
    esy = h12 * ex + h22 * ey;
    diag[0] = ex;
    diag[1] = ey;
    diag[2] = py_hypot(ex, ey);
    diag[3] = esx;
    diag[4] = esy;
    diag[5] = -sin(theta) * ex + cos(theta) * ey;
    /* es' = Hdot e + H edot (contour_matrix_rate, contour_error) */
    s2 = sin(2.0 * theta);
    c2 = cos(2.0 * theta);
    hd11 = theta_dot * s2;
    hd12 = -theta_dot * c2;
    hd22 = -theta_dot * s2;
    hdx = hd11 * ex + hd12 * ey;
    hdy = hd12 * ex + hd22 * ey;
    hex_ = h11 * edx + h12 * edy;
    hey = h12 * edx + h22 * edy;
    esdx = hdx + hex_;
    esdy = hdy + hey;
    ecx = ex + m->R[0] * mem->integral_es[0]; /* eq. 12 */
    ecy = ey + m->R[1] * mem->integral_es[1];
    ecdx = edx + m->R[0] * esx; /* eq. 13 */
    ecdy = edy + m->R[1] * esy;
    sx = ecdx + m->A[0] * ecx; /* eq. 14 */
    sy = ecdy + m->A[1] * ecy;
    vrx = vx_d + m->R[0] * esx + m->A[0] * ecx; /* eq. 15 */
    vry = vy_d + m->R[1] * esy + m->A[1] * ecy;
    arx = ax_d + m->R[0] * esdx + m->A[0] * ecdx;
    ary = ay_d + m->R[1] * esdy + m->A[1] * ecdy;
    regressor(&st, vrx, vry, arx, ary, yx, yy); /* eq. 8 / 17 */
    for (k = 0; k < 9; k++) yts[k] = yx[k] * sx + yy[k] * sy; /* Y^T s */
    /* robust_scale: sqrt(sum(v * v)), CPython 3.11's sum of floats: left to right */
    sum = 0.0;
    for (k = 0; k < 9; k++) sum += yts[k] * yts[k];
    norm = sqrt(sum);
    denom = norm + m->delta_r;
    scale = denom > 0.0 ? m->rho / denom : 0.0;
    tex = 0.0; /* Y (Theta_hat + r), eq. 24 */
    tey = 0.0;
    for (k = 0; k < 9; k++) {
        double q = mem->theta_hat[k] + scale * yts[k];
        tex += yx[k] * q;
        tey += yy[k] * q;
    }
    tex += m->mech.m_payload * arx;
    tey += m->mech.m_payload * ary;
    /* sdot: filtered backward difference (none at the first sample) */
    if (mem->started) {
        double a = h / (m->sdot_filter + h);
        double n0 = mem->sdot[0] + a * ((sx - mem->s_prev[0]) / h - mem->sdot[0]);
        double n1 = mem->sdot[1] + a * ((sy - mem->s_prev[1]) / h - mem->sdot[1]);
        mem->sdot[0] = n0;
        mem->sdot[1] = n1;
    }
    if (sliding_term(m, 0, sx, mem->sdot[0], &eps_x, &k_x, err, nerr)) return 1;
    if (sliding_term(m, 1, sy, mem->sdot[1], &eps_y, &k_y, err, nerr)) return 1;
    tex += eps_x + k_x;
    tey += eps_y + k_y;
    distribute_torque(&st, tex, tey, dist);
    for (k = 0; k < 3; k++) tau[k] = saturate(dist[k], m->tau_max);
    /* advance the internal state to t + h */
    mem->integral_es[0] += h * esx;
    mem->integral_es[1] += h * esy;
    if (m->adapt) {
        for (k = 0; k < 9; k++) { /* Euler step, then projection */
            double q = mem->theta_hat[k] + h * m->gamma * yts[k];
            mem->theta_hat[k] = q < m->lo[k] ? m->lo[k] : (q > m->hi[k] ? m->hi[k] : q);
        }
    }
    mem->s_prev[0] = sx;
    mem->s_prev[1] = sy;
    mem->started = 1;
    diag[6] = sx;
    diag[7] = sy;
    diag[8] = mem->sdot[0];
    diag[9] = mem->sdot[1];
    diag[10] = eps_x;
    diag[11] = eps_y;
    diag[12] = k_x;
    diag[13] = k_y;
    diag[14] = tex;
    diag[15] = tey;
    return 0;
}

/* ------------------------------------------------------------- parameters */

/* check_vector(2 values, non_negative or positive): the value of each FMU parameter in turn */
static int check_vec(const NativeCore *c, int v0, int v1, int positive, char *err, size_t nerr) {
    int vrs[2] = {v0, v1}, k;
    for (k = 0; k < 2; k++) { /* one value at a time, as check_vector */
        double v = c->r[vrs[k]];
        if (!isfinite(v)) return param_error(err, nerr, RAPM_NAMES[vrs[k]], v, "2 finite numbers");
        if (positive && v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vrs[k]], v, "2 numbers > 0");
        if (!positive && v < 0.0) return param_error(err, nerr, RAPM_NAMES[vrs[k]], v, "2 numbers >= 0");
    }
    return 0;
}

/* check_scalar(positive or non_negative, allow_inf as asked) */
static int check_scalar_gain(const NativeCore *c, int vr, int positive, int allow_inf, char *err, size_t nerr) {
    double v = c->r[vr];
    if (isnan(v)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a real number");
    if (isinf(v) && !(allow_inf && v > 0)) return param_error(err, nerr, RAPM_NAMES[vr], v, "a finite number");
    if (positive && v <= 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a number > 0");
    if (!positive && v < 0.0) return param_error(err, nerr, RAPM_NAMES[vr], v, "a number >= 0");
    return 0;
}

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
    if (check_no_noise(c, VR_noise_pos, VR_noise_vel, VR_noise_seed, "RafsmscController.fmu", err, nerr)) return 1;
    /* FuzzyScaling (built first, as the argument of RafsmscGains): 4 finite numbers > 0 */
    {
        static const int scale_vr[4] = {VR_s_scale, VR_sdot_scale, VR_eps_scale, VR_k_scale};
        for (k = 0; k < 4; k++)
            if (check_positive(c, scale_vr[k], err, nerr)) return 1;
    }
    /* RafsmscGains.__post_init__, in its order */
    if (check_vec(c, VR_R_x, VR_R_y, 0, err, nerr) || check_vec(c, VR_A_x, VR_A_y, 1, err, nerr)
        || check_vec(c, VR_delta_x, VR_delta_y, 1, err, nerr) || check_scalar_gain(c, VR_rho, 0, 0, err, nerr)
        || check_scalar_gain(c, VR_delta_r, 0, 0, err, nerr) || check_scalar_gain(c, VR_gamma, 0, 0, err, nerr)
        || check_vec(c, VR_theta_lo, VR_theta_hi, 1, err, nerr))
        return 1;
    if (!(c->r[VR_theta_lo] <= 1.0 && 1.0 <= c->r[VR_theta_hi])) {
        int bad = c->r[VR_theta_lo] <= 1.0 ? VR_theta_hi : VR_theta_lo;
        return param_error(err, nerr, RAPM_NAMES[bad], c->r[bad], "(lo, hi) with 0 < lo <= 1 <= hi");
    }
    if (check_scalar_gain(c, VR_tau_max, 1, 1, err, nerr) || check_scalar_gain(c, VR_sdot_filter, 0, 0, err, nerr)
        || check_vec(c, VR_eps_x, VR_eps_y, 0, err, nerr) || check_vec(c, VR_k_x, VR_k_y, 0, err, nerr))
        return 1;
    mm.R[0] = c->r[VR_R_x];
    mm.R[1] = c->r[VR_R_y];
    mm.A[0] = c->r[VR_A_x];
    mm.A[1] = c->r[VR_A_y];
    mm.delta[0] = c->r[VR_delta_x];
    mm.delta[1] = c->r[VR_delta_y];
    mm.rho = c->r[VR_rho];
    mm.delta_r = c->r[VR_delta_r];
    mm.gamma = c->r[VR_gamma];
    mm.tau_max = c->r[VR_tau_max];
    mm.sdot_filter = c->r[VR_sdot_filter];
    mm.fuzzy = c->iv[VR_fuzzy] ? 1 : 0;
    mm.adapt = c->iv[VR_adapt] ? 1 : 0;
    mm.eps[0] = c->r[VR_eps_x];
    mm.eps[1] = c->r[VR_eps_y];
    mm.k[0] = c->r[VR_k_x];
    mm.k[1] = c->r[VR_k_y];
    mm.inv_s = 1.0 / c->r[VR_s_scale];
    mm.inv_sdot = 1.0 / c->r[VR_sdot_scale];
    mm.eps_scale = c->r[VR_eps_scale];
    mm.k_scale = c->r[VR_k_scale];
    /* RafsmscController.__init__: Theta of the nominal model and its projection box */
    for (k = 0; k < 3; k++) {
        mm.theta_nominal[3 * k] = mm.mech.ch[k].p1;
        mm.theta_nominal[3 * k + 1] = mm.mech.ch[k].p2;
        mm.theta_nominal[3 * k + 2] = mm.mech.ch[k].p3;
    }
    for (k = 0; k < 9; k++) {
        mm.lo[k] = c->r[VR_theta_lo] * mm.theta_nominal[k];
        mm.hi[k] = c->r[VR_theta_hi] * mm.theta_nominal[k];
    }
    /* Controller: h */
    if (check_sample_period(c, VR_h, err, nerr)) return 1;
    mm.h = c->r[VR_h];
    *m = mm;
    return 0;
}

/* ------------------------------------------------------------------- hooks */

/* RafsmscController._reset */
static void memory_reset(const Model *m, Memory *mem) {
    int k;
    memset(mem, 0, sizeof *mem);
    for (k = 0; k < 9; k++) mem->theta_hat[k] = m->theta_nominal[k];
}

/* ControllerComponent.outputs_at_start: build from the parameters (refusing bad ones), reset
 * the controller, the outputs 0 until the first step. Returns 0 or 1 with a message. */
static int outputs_at_start(NativeCore *c, char *err, size_t nerr) {
    Model m;
    int k;
    if (c->dirty) {
        if (build_model(c, &m, err, nerr)) return 1;
        ST(c)->model = m;
        c->built = 1;
        c->dirty = 0;
    }
    memory_reset(&ST(c)->model, &ST(c)->mem);
    for (k = 0; k < RAPM_N_OUTPUTS; k++) c->r[RAPM_OUTPUT_VRS[k]] = 0.0;
    return 0;
}

/* check the generated table against what this file relies on */
static int self_check(char *err, size_t nerr) {
    static const int outs[19] = {VR_tau_a1, VR_tau_a2, VR_tau_a3, VR_e_x, VR_e_y, VR_e_norm, VR_es_x, VR_es_y,
                                 VR_e_contour, VR_s_x, VR_s_y, VR_sdot_x, VR_sdot_y, VR_eps_term_x,
                                 VR_eps_term_y, VR_k_term_x, VR_k_term_y, VR_tau_ex, VR_tau_ey};
    static const int ints[] = {VR_mode_1, VR_mode_2, VR_mode_3, VR_noise_seed};
    static const int bools[] = {VR_fuzzy, VR_adapt};
    return check_controller_table(outs, 19, ints, sizeof ints / sizeof ints[0], bools, sizeof bools / sizeof bools[0],
                                  err, nerr);
}

/* fmi2DoStep: step_problem, then ControllerComponent.step (n samples of the law) */
static fmi2Status do_step(NativeInstance *in, double t, double h) {
    static const int in_vrs[10] = {VR_x, VR_y, VR_vx, VR_vy, VR_x_d, VR_y_d, VR_vx_d, VR_vy_d, VR_ax_d, VR_ay_d};
    double inputs[10], tau[3], diag[16], n;
    NativeCore *core = &in->core;
    fmi2Status refused;
    Memory mem;
    long i;
    int k;
    if (controller_step_start(in, t, h, ST(core)->model.h, in_vrs, inputs, &n, &refused)) return refused;
    /* n samples on the held inputs, the outputs the last one's; on a copy of the memory, kept
     * only when every sample succeeds (a refused step changes nothing) */
    mem = ST(core)->mem;
    for (i = 0; i < (long)n; i++)
        if (rafsmsc_law(&ST(core)->model, &mem, inputs, tau, diag, in->msg, sizeof in->msg))
            return native_refuse_step(in, t, in->msg);
    ST(core)->mem = mem;
    for (k = 0; k < 3; k++) core->r[RAPM_OUTPUT_VRS[k]] = tau[k];
    for (k = 0; k < 16; k++) core->r[RAPM_OUTPUT_VRS[3 + k]] = diag[k];
    core->time = t + h;
    return fmi2OK;
}

/* the FMU's own state in the serialized layout */
static void serialize(NativeCursor *cur, NativeCore *c) {
    Model *m = &ST(c)->model;
    Memory *mem = &ST(c)->mem;
    int k;
    ser_mechanism(cur, &m->mech);
    for (k = 0; k < 9; k++) native_ser_double(cur, &m->theta_nominal[k]);
    for (k = 0; k < 9; k++) native_ser_double(cur, &m->lo[k]);
    for (k = 0; k < 9; k++) native_ser_double(cur, &m->hi[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->R[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->A[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->delta[k]);
    native_ser_double(cur, &m->rho);
    native_ser_double(cur, &m->delta_r);
    native_ser_double(cur, &m->gamma);
    native_ser_double(cur, &m->tau_max);
    native_ser_double(cur, &m->sdot_filter);
    native_ser_int(cur, &m->fuzzy);
    native_ser_int(cur, &m->adapt);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->eps[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &m->k[k]);
    native_ser_double(cur, &m->inv_s);
    native_ser_double(cur, &m->inv_sdot);
    native_ser_double(cur, &m->eps_scale);
    native_ser_double(cur, &m->k_scale);
    native_ser_double(cur, &m->h);
    for (k = 0; k < 2; k++) native_ser_double(cur, &mem->integral_es[k]);
    for (k = 0; k < 9; k++) native_ser_double(cur, &mem->theta_hat[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &mem->s_prev[k]);
    for (k = 0; k < 2; k++) native_ser_double(cur, &mem->sdot[k]);
    native_ser_int(cur, &mem->started);
}

static int state_valid(const NativeCore *c) {
    return !(c->built && !c->dirty && !(NATIVE_STATE(c, const State)->model.h > 0.0));
}

const NativeFmu NATIVE_FMU = {
    RAPM_MODEL_IDENTIFIER, RAPM_GUID, 0x52464e31u /* "RFN1" */, 0x52465331u /* "RFS1" */,
    RAPM_NVARS, RAPM_NAMES, RAPM_TYPES, RAPM_CAUSALITY, RAPM_REAL_START, RAPM_INT_START,
    self_check, outputs_at_start, do_step, serialize, state_valid,
};
