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
 * rapm_cosim/build/native.py (one source of truth). The FMI state machine, logging, FMU
 * state and serialization are those of fmu_src/native/rapm_plant_native.c.
 */

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "rose_trajectory_native_vars.h"

#define INSTANCE_MAGIC 0x52544e31u /* "RTN1" */
#define SNAPSHOT_MAGIC 0x52545331u /* "RTS1" */
#define FREED_MAGIC 0xdeadbeefu
#define MSG_LEN 1024


/* ------------------------------------------------------------------------ types */

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,
    MODE_STEP = 3, /* step complete: ready for fmi2DoStep */
    MODE_TERMINATED = 4,
    MODE_ERROR = 5
} Mode;

typedef struct {
    double center_x, center_y, amplitude, petal_factor, omega;
} Model;

/* Everything that shapes what the instance does next: the FMU state. */
typedef struct {
    int mode;          /* Mode */
    int dirty;         /* a parameter changed since `model` was built */
    int built;         /* `model` is valid */
    int stop_defined;
    double time;       /* last communication point reached */
    double start_time;
    double stop_time;
    double r[RAPM_NVARS]; /* Real values by value reference */
    int iv[RAPM_NVARS];   /* Integer values by value reference (none) */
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
    fmt_double(v, sizeof v, value);
    snprintf(err, nerr, "parameter %s = %s is invalid: expected %s", name, v, allowed);
    return 1;
}

/* RoseCurve.__post_init__: finite, and > 0 where asked, in its order. */
static int build_model(const Core *c, Model *m, char *err, size_t nerr) {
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

static void write_outputs(Core *c, double t) {
    static const int out_vrs[6] = {VR_x_d, VR_y_d, VR_vx_d, VR_vy_d, VR_ax_d, VR_ay_d};
    double ref[6];
    int j;
    rose_evaluate(&c->model, t, ref);
    for (j = 0; j < 6; j++) c->r[out_vrs[j]] = ref[j];
}

/* TrajectoryComponent.outputs_at_start: build from the parameters, write the outputs at the
 * start time. Returns 0 or 1 with a message. */
static int outputs_at_start(Core *c, char *err, size_t nerr) {
    Model m;
    if (c->dirty) {
        if (build_model(c, &m, err, nerr)) return 1;
        c->model = m;
        c->built = 1;
        c->dirty = 0;
    }
    write_outputs(c, c->start_time);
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
    ser_double(cur, &c->model.center_x);
    ser_double(cur, &c->model.center_y);
    ser_double(cur, &c->model.amplitude);
    ser_double(cur, &c->model.petal_factor);
    ser_double(cur, &c->model.omega);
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
    if (!cur.ok || core.mode < MODE_INSTANTIATED || core.mode > MODE_ERROR) {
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

/* TIME_TOLERANCE of rapm_cosim.fmu.components */
#define TIME_TOLERANCE 1e-9

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double t = currentCommunicationPoint, h = communicationStepSize;
    char ts[40], hs[40], own[40], problem[MSG_LEN / 2];
    Core *core;
    GET_INSTANCE("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(in, "fmi2DoStep", M_STEP)) return fmi2Error;
    core = &in->core;
    fmt_double(ts, sizeof ts, t);
    fmt_double(hs, sizeof hs, h);
    fmt_double(own, sizeof own, core->time);
    problem[0] = '\0';
    /* rapm_cosim.fmu.components.step_problem, its checks and words */
    if (!(isfinite(h) && h > 0.0))
        snprintf(problem, sizeof problem, "the communication step size %s s must be finite and > 0", hs);
    else if (!isfinite(t))
        snprintf(problem, sizeof problem, "the communication point %s s is not finite", ts);
    else if (fabs(t - core->time) > TIME_TOLERANCE * (fabs(core->time) > 1.0 ? fabs(core->time) : 1.0))
        snprintf(problem, sizeof problem, "the communication point t = %s s is not the FMU's time %s s (the end "
                 "of its last step; tolerance 1e-09 relative to max(1 s, |t|)): this FMU cannot go back or skip "
                 "time", ts, own);
    if (problem[0] != '\0') {
        /* as the Python FMU: discarded, the instance unchanged and usable */
        LOG_ERROR(in, "%s: fmi2DoStep(currentCommunicationPoint=%s, communicationStepSize=%s): %s; refused",
                  RAPM_MODEL_IDENTIFIER, ts, hs, problem);
        return fmi2Discard;
    }
    if (core->dirty || !core->built) { /* only after fmi2SetFMUstate of an unusual state */
        if (outputs_at_start(core, in->msg, sizeof in->msg)) {
            LOG_ERROR(in, "%s at t = %s s: %s", RAPM_MODEL_IDENTIFIER, ts, in->msg);
            core->mode = MODE_ERROR;
            return fmi2Error;
        }
    }
    write_outputs(core, t + h);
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
