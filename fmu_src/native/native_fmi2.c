/*
 * native_fmi2.c: the FMI 2.0 co-simulation glue shared by the native FMUs (RapmPlantNative,
 * RoseTrajectoryNative, CtcControllerNative, RafsmscControllerNative): instantiation, the state
 * machine and its checks, logging, Get/Set by value reference (Real, Integer, Boolean),
 * FMU state get/set/free and serialization, the status functions; everything that is not the
 * FMU's own model. Each FMU's own source defines NATIVE_FMU (native_fmi2.h): its variable
 * table (from its generated header), and the hooks it runs at the points where FMUs differ
 * (building from the parameters and the initial outputs, the step, the serialization of its
 * own state).
 *
 * Every exported FMI function is defined through the declarations of fmi2Functions.h, so
 * that FMI2_FUNCTION_PREFIX prefixes them all as it prefixes the FMU's own.
 */

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native_fmi2.h"

#define FREED_MAGIC 0xdeadbeefu

/* ------------------------------------------------------------------ messages */

/* Shortest "%.Ng" that reads back as the same double, like Python's repr. */
void native_fmt_double(char *buf, size_t n, double v) {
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
void native_fmt_g(char *buf, size_t n, const char *spec, double v) {
    if (isnan(v)) snprintf(buf, n, "nan");
    else if (isinf(v)) snprintf(buf, n, v > 0 ? "inf" : "-inf");
    else snprintf(buf, n, spec, v);
}

/* Pass `text` to the printf-like logger callback with every '%' doubled. */
static void emit(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, fmi2Status status,
                 const char *category, const char *text) {
    char escaped[2 * NATIVE_MSG_LEN];
    size_t i, j;
    if (logger == NULL) return;
    for (i = 0, j = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    logger(env, name, status, category, escaped);
}

void native_log(NativeInstance *in, fmi2Status status, const char *category, const char *fmt, ...) {
    char text[NATIVE_MSG_LEN];
    va_list ap;
    if (in == NULL || in->logger == NULL) return;
    if (status == fmi2OK && !(in->logging_on && in->log_calls)) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(in->logger, in->env, in->name, status, category, text);
}


const char *native_mode_name(int mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INIT: return "initialization mode";
    case MODE_STEP: return "step complete";
    case MODE_TERMINATED: return "terminated";
    case MODE_ERROR: return "error";
    default: return "unknown";
    }
}

static void core_defaults(NativeCore *c) {
    int v;
    memset(c, 0, sizeof *c);
    c->mode = MODE_INSTANTIATED;
    c->dirty = 1;
    for (v = 0; v < NATIVE_FMU.nvars; v++) {
        c->r[v] = NATIVE_FMU.real_start[v];
        c->iv[v] = NATIVE_FMU.int_start[v];
    }
}

/* ------------------------------------------------------------ instance */

static NativeInstance *as_instance(fmi2Component comp) {
    NativeInstance *in = (NativeInstance *)comp;
    if (in == NULL || in->magic != NATIVE_FMU.instance_magic) return NULL;
    return in;
}

#define GET_INSTANCE(fname)                                                                   \
    NativeInstance *in = as_instance(c);                                                             \
    if (in == NULL) return fmi2Error;                                                          \
    LOG_CALL(in, "%s", fname)

static int allowed(NativeInstance *in, const char *fname, int mask) {
    if (mask & (1 << in->core.mode)) return 1;
    LOG_ERROR(in, "%s: %s is not allowed in state '%s'", NATIVE_FMU.model_identifier, fname, native_mode_name(in->core.mode));
    return 0;
}

#define M_INST (1 << MODE_INSTANTIATED)
#define M_INIT (1 << MODE_INIT)
#define M_STEP (1 << MODE_STEP)
#define M_TERM (1 << MODE_TERMINATED)
#define M_ERR (1 << MODE_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)


/* ------------------------------------------------------------ step helpers */

/* TIME_TOLERANCE of rapm_cosim.fmu.components */
#define TIME_TOLERANCE 1e-9

int native_step_problem(NativeInstance *in, double t, double h) {
    char ts[40], hs[40], own[40], problem[NATIVE_MSG_LEN / 2];
    NativeCore *core = &in->core;
    /* rapm_cosim.fmu.components.step_problem, its checks and words; the numbers are formatted
     * only for a message: formatting them at every step was half of the FMUs' instructions
     * (callgrind of benchmarks/c_loop_host.c on rose-ctc-native: 374 million, 49 % in snprintf) */
    if (isfinite(h) && h > 0.0 && isfinite(t)
        && !(fabs(t - core->time) > TIME_TOLERANCE * (fabs(core->time) > 1.0 ? fabs(core->time) : 1.0)))
        return 0;
    native_fmt_double(ts, sizeof ts, t);
    native_fmt_double(hs, sizeof hs, h);
    native_fmt_double(own, sizeof own, core->time);
    if (!(isfinite(h) && h > 0.0))
        snprintf(problem, sizeof problem, "the communication step size %s s must be finite and > 0", hs);
    else if (!isfinite(t))
        snprintf(problem, sizeof problem, "the communication point %s s is not finite", ts);
    else
        snprintf(problem, sizeof problem, "the communication point t = %s s is not the FMU's time %s s (the end "
                 "of its last step; tolerance 1e-09 relative to max(1 s, |t|)): this FMU cannot go back or skip "
                 "time", ts, own);
    /* as the Python FMU: discarded, the instance unchanged and usable */
    LOG_ERROR(in, "%s: fmi2DoStep(currentCommunicationPoint=%s, communicationStepSize=%s): %s; refused",
              NATIVE_FMU.model_identifier, ts, hs, problem);
    return 1;
}

fmi2Status native_refuse_step(NativeInstance *in, double t, const char *msg) {
    char ts[40];
    native_fmt_double(ts, sizeof ts, t);
    LOG_ERROR(in, "%s at t = %s s: %s", NATIVE_FMU.model_identifier, ts, msg);
    return fmi2Discard;
}

int native_ensure_built(NativeInstance *in, double t) {
    NativeCore *core = &in->core;
    char ts[40];
    if (!(core->dirty || !core->built)) return 0; /* only after fmi2SetFMUstate of an unusual state */
    if (NATIVE_FMU.outputs_at_start(core, in->msg, sizeof in->msg)) {
        native_fmt_double(ts, sizeof ts, t);
        LOG_ERROR(in, "%s at t = %s s: %s", NATIVE_FMU.model_identifier, ts, in->msg);
        core->mode = MODE_ERROR;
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
    NativeInstance *in;
    char err[NATIVE_MSG_LEN], why[NATIVE_MSG_LEN / 2];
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
        INST_FAIL("%s: fmi2Instantiate: instanceName is NULL or empty", NATIVE_FMU.model_identifier);
    if (fmuType != fmi2CoSimulation)
        INST_FAIL("%s: fmi2Instantiate: this FMU implements co-simulation only (fmuType = %d, expected "
                  "fmi2CoSimulation = %d)", NATIVE_FMU.model_identifier, (int)fmuType, (int)fmi2CoSimulation);
    if (fmuGUID == NULL || strcmp(fmuGUID, NATIVE_FMU.guid) != 0)
        INST_FAIL("%s: fmi2Instantiate: GUID %s does not match this binary's %s", NATIVE_FMU.model_identifier,
                  fmuGUID != NULL ? fmuGUID : "(NULL)", NATIVE_FMU.guid);
    if (NATIVE_FMU.self_check(why, sizeof why)) INST_FAIL("%s: fmi2Instantiate: %s", NATIVE_FMU.model_identifier, why);
    in = (NativeInstance *)calloc(1, sizeof *in);
    if (in == NULL) INST_FAIL("%s: fmi2Instantiate: out of memory", NATIVE_FMU.model_identifier);
    in->name = (char *)malloc(strlen(instanceName) + 1);
    if (in->name == NULL) {
        free(in);
        INST_FAIL("%s: fmi2Instantiate: out of memory", NATIVE_FMU.model_identifier);
    }
#undef INST_FAIL
    strcpy(in->name, instanceName);
    in->magic = NATIVE_FMU.instance_magic;
    in->logger = logger;
    in->env = env;
    in->logging_on = loggingOn ? 1 : 0;
    in->log_calls = 0; /* call tracing only through fmi2SetDebugLogging (category logCalls) */
    core_defaults(&in->core);
    LOG_CALL(in, "fmi2Instantiate: %s, GUID %s", NATIVE_FMU.model_identifier, NATIVE_FMU.guid);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    NativeInstance *in = as_instance(c);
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
        LOG_ERROR(in, "%s: fmi2SetupExperiment: invalid times (startTime %g, stopTime %g)", NATIVE_FMU.model_identifier,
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
    if (NATIVE_FMU.outputs_at_start(&in->core, in->msg, sizeof in->msg)) {
        LOG_WARNING(in, "%s: %s (fmi2ExitInitializationMode will fail unless it is corrected)",
                    NATIVE_FMU.model_identifier, in->msg);
        return fmi2Warning;
    }
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GET_INSTANCE("fmi2ExitInitializationMode");
    if (!allowed(in, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    if (in->core.dirty || !in->core.built) {
        if (NATIVE_FMU.outputs_at_start(&in->core, in->msg, sizeof in->msg)) {
            LOG_ERROR(in, "%s: %s", NATIVE_FMU.model_identifier, in->msg);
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

static int check_vr_args(NativeInstance *in, const char *fname, const fmi2ValueReference vr[], size_t nvr,
                         const void *value) {
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(in, "%s: %s: vr or value is NULL (nvr = %lu)", NATIVE_FMU.model_identifier, fname, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

static int check_vr(NativeInstance *in, const char *fname, fmi2ValueReference v, int type) {
    if (v >= (fmi2ValueReference)NATIVE_FMU.nvars) {
        LOG_ERROR(in, "%s: %s: no variable with value reference %u", NATIVE_FMU.model_identifier, fname, v);
        return 0;
    }
    if (NATIVE_FMU.types[v] != type) {
        LOG_ERROR(in, "%s: %s: %s (value reference %u) is not %s variable", NATIVE_FMU.model_identifier, fname,
                  NATIVE_FMU.names[v], v, type == NATIVE_REAL ? "a Real" : (type == NATIVE_INTEGER ? "an Integer" : "a Boolean"));
        return 0;
    }
    return 1;
}

/* In initialization mode the outputs follow the parameters set so far. */
static fmi2Status refresh_initial_outputs(NativeInstance *in) {
    if (in->core.mode == MODE_INIT && in->core.dirty) {
        if (NATIVE_FMU.outputs_at_start(&in->core, in->msg, sizeof in->msg)) {
            LOG_WARNING(in, "%s: the outputs cannot be computed from the parameters: %s", NATIVE_FMU.model_identifier,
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
        if (!check_vr(in, "fmi2GetReal", vr[k], NATIVE_REAL)) return fmi2Error;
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
        if (!check_vr(in, "fmi2GetInteger", vr[k], NATIVE_INTEGER)) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = in->core.iv[vr[k]];
    return fmi2OK;
}

static fmi2Status no_such_type(NativeInstance *in, const char *fname, const char *type, const fmi2ValueReference vr[],
                               size_t nvr, const void *value, int mask) {
    if (!allowed(in, fname, mask)) return fmi2Error;
    if (!check_vr_args(in, fname, vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR(in, "%s: %s: value reference %u: this FMU has no %s variables", NATIVE_FMU.model_identifier, fname,
                  vr[0], type);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    size_t k;
    GET_INSTANCE("fmi2GetBoolean");
    if (!allowed(in, "fmi2GetBoolean", M_INIT | M_STEP | M_TERM | M_ERR)) return fmi2Error;
    if (!check_vr_args(in, "fmi2GetBoolean", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2GetBoolean", vr[k], NATIVE_BOOLEAN)) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = in->core.iv[vr[k]] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GET_INSTANCE("fmi2GetString");
    return no_such_type(in, "fmi2GetString", "String", vr, nvr, value, M_INIT | M_STEP | M_TERM | M_ERR);
}

/* Inputs can be set before, during and after initialization; parameters (variability
 * fixed) only before fmi2ExitInitializationMode; outputs never. */
static int check_settable(NativeInstance *in, const char *fname, fmi2ValueReference v) {
    int caus = NATIVE_FMU.causality[v];
    if (caus == NATIVE_OUTPUT) {
        LOG_ERROR(in, "%s: %s: %s is an output and cannot be set", NATIVE_FMU.model_identifier, fname, NATIVE_FMU.names[v]);
        return 0;
    }
    if (caus == NATIVE_PARAMETER && in->core.mode == MODE_STEP) {
        LOG_ERROR(in, "%s: %s: parameter %s is fixed: it can be set only before fmi2ExitInitializationMode",
                  NATIVE_FMU.model_identifier, fname, NATIVE_FMU.names[v]);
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
        if (!check_vr(in, "fmi2SetReal", vr[k], NATIVE_REAL) || !check_settable(in, "fmi2SetReal", vr[k]))
            return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->core.r[vr[k]] = value[k];
        if (NATIVE_FMU.causality[vr[k]] == NATIVE_PARAMETER) in->core.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t k;
    GET_INSTANCE("fmi2SetInteger");
    if (!allowed(in, "fmi2SetInteger", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (!check_vr_args(in, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2SetInteger", vr[k], NATIVE_INTEGER) || !check_settable(in, "fmi2SetInteger", vr[k]))
            return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->core.iv[vr[k]] = value[k];
        if (NATIVE_FMU.causality[vr[k]] == NATIVE_PARAMETER) in->core.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    size_t k;
    GET_INSTANCE("fmi2SetBoolean");
    if (!allowed(in, "fmi2SetBoolean", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (!check_vr_args(in, "fmi2SetBoolean", vr, nvr, value)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!check_vr(in, "fmi2SetBoolean", vr[k], NATIVE_BOOLEAN) || !check_settable(in, "fmi2SetBoolean", vr[k]))
            return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->core.iv[vr[k]] = value[k] ? 1 : 0;
        if (NATIVE_FMU.causality[vr[k]] == NATIVE_PARAMETER) in->core.dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    GET_INSTANCE("fmi2SetString");
    return no_such_type(in, "fmi2SetString", "String", vr, nvr, value, M_INST | M_INIT | M_STEP);
}

/* ---- FMU state */

static NativeSnapshot *as_snapshot(fmi2FMUstate s) {
    NativeSnapshot *snap = (NativeSnapshot *)s;
    if (snap == NULL || snap->magic != NATIVE_FMU.snapshot_magic) return NULL;
    return snap;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    NativeSnapshot *snap;
    GET_INSTANCE("fmi2GetFMUstate");
    if (!allowed(in, "fmi2GetFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL) {
        LOG_ERROR(in, "%s: fmi2GetFMUstate: FMUstate is NULL", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        snap = as_snapshot(*FMUstate);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2GetFMUstate: *FMUstate is neither NULL nor a state of this FMU",
                      NATIVE_FMU.model_identifier);
            return fmi2Error;
        }
    } else {
        snap = (NativeSnapshot *)calloc(1, sizeof *snap);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2GetFMUstate: out of memory", NATIVE_FMU.model_identifier);
            return fmi2Error;
        }
        snap->magic = NATIVE_FMU.snapshot_magic;
    }
    snap->core = in->core;
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    NativeSnapshot *snap;
    GET_INSTANCE("fmi2SetFMUstate");
    if (!allowed(in, "fmi2SetFMUstate", M_ANY)) return fmi2Error;
    snap = as_snapshot(FMUstate);
    if (snap == NULL) {
        LOG_ERROR(in, "%s: fmi2SetFMUstate: not a state of this FMU (NULL or freed)", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    in->core = snap->core;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    NativeSnapshot *snap;
    GET_INSTANCE("fmi2FreeFMUstate");
    if (FMUstate == NULL) {
        LOG_ERROR(in, "%s: fmi2FreeFMUstate: FMUstate is NULL", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    if (*FMUstate == NULL) return fmi2OK;
    snap = as_snapshot(*FMUstate);
    if (snap == NULL) {
        LOG_ERROR(in, "%s: fmi2FreeFMUstate: not a state of this FMU (already freed?)", NATIVE_FMU.model_identifier);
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


void native_ser_bytes(NativeCursor *cur, void *p, size_t n) {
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

void native_ser_int(NativeCursor *cur, int *v) {
    int32_t x = (int32_t)*v; /* fixed width */
    native_ser_bytes(cur, &x, sizeof x);
    *v = (int)x;
}

void native_ser_double(NativeCursor *cur, double *v) { native_ser_bytes(cur, v, sizeof *v); }

static void ser_core(NativeCursor *cur, NativeCore *c) {
    char magic[8];
    char guid[SER_GUID_LEN];
    int version = (int)SER_VERSION, nvars = NATIVE_FMU.nvars, k;
    memcpy(magic, SER_MAGIC, 8);
    memset(guid, 0, sizeof guid);
    strncpy(guid, NATIVE_FMU.guid, sizeof guid - 1);
    native_ser_bytes(cur, magic, 8);
    if (!cur->writing && cur->ok && memcmp(magic, SER_MAGIC, 8) != 0) cur->ok = 0;
    native_ser_int(cur, &version);
    if (!cur->writing && cur->ok && version != (int)SER_VERSION) cur->ok = 0;
    native_ser_bytes(cur, guid, sizeof guid);
    if (!cur->writing && cur->ok && (guid[sizeof guid - 1] != '\0' || strcmp(guid, NATIVE_FMU.guid) != 0)) cur->ok = 0;
    native_ser_int(cur, &nvars);
    if (!cur->writing && cur->ok && nvars != NATIVE_FMU.nvars) cur->ok = 0;
    if (!cur->ok) return;
    native_ser_int(cur, &c->mode);
    native_ser_int(cur, &c->dirty);
    native_ser_int(cur, &c->built);
    native_ser_int(cur, &c->stop_defined);
    native_ser_double(cur, &c->time);
    native_ser_double(cur, &c->start_time);
    native_ser_double(cur, &c->stop_time);
    for (k = 0; k < NATIVE_FMU.nvars; k++) native_ser_double(cur, &c->r[k]);
    for (k = 0; k < NATIVE_FMU.nvars; k++) native_ser_int(cur, &c->iv[k]);
    NATIVE_FMU.serialize(cur, c); /* the FMU's own state */
}

static size_t serialized_size(void) {
    NativeCursor cur;
    NativeCore dummy;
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
                  NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    NativeSnapshot *snap;
    NativeCore copy;
    NativeCursor cur;
    size_t need = serialized_size();
    GET_INSTANCE("fmi2SerializeFMUstate");
    if (!allowed(in, "fmi2SerializeFMUstate", M_ANY)) return fmi2Error;
    snap = as_snapshot(FMUstate);
    if (snap == NULL || serializedState == NULL || size < need) {
        LOG_ERROR(in, "%s: fmi2SerializeFMUstate: invalid state, NULL buffer or buffer too small (%lu < %lu bytes)",
                  NATIVE_FMU.model_identifier, (unsigned long)size, (unsigned long)need);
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
        LOG_ERROR(in, "%s: fmi2SerializeFMUstate: buffer too small", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    NativeSnapshot *snap;
    NativeCore core;
    NativeCursor cur;
    GET_INSTANCE("fmi2DeSerializeFMUstate");
    if (!allowed(in, "fmi2DeSerializeFMUstate", M_ANY)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL) {
        LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: serializedState or FMUstate is NULL", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    if (size != serialized_size()) {
        LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: %lu bytes, expected %lu", NATIVE_FMU.model_identifier,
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
        || (NATIVE_FMU.state_valid != NULL && !NATIVE_FMU.state_valid(&core))) {
        LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: not a serialized state of this FMU (wrong magic, GUID, layout "
                      "or content)", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        snap = as_snapshot(*FMUstate);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a state of this FMU",
                      NATIVE_FMU.model_identifier);
            return fmi2Error;
        }
    } else {
        snap = (NativeSnapshot *)calloc(1, sizeof *snap);
        if (snap == NULL) {
            LOG_ERROR(in, "%s: fmi2DeSerializeFMUstate: out of memory", NATIVE_FMU.model_identifier);
            return fmi2Error;
        }
        snap->magic = NATIVE_FMU.snapshot_magic;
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
              NATIVE_FMU.model_identifier);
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
                  "(canInterpolateInputs=false)", NATIVE_FMU.model_identifier);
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
              NATIVE_FMU.model_identifier);
    return fmi2Error;
}

/* The FMU's step (NATIVE_FMU.do_step) after the state machine's check. */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    GET_INSTANCE("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(in, "fmi2DoStep", M_STEP)) return fmi2Error;
    return NATIVE_FMU.do_step(in, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    GET_INSTANCE("fmi2CancelStep");
    LOG_ERROR(in, "%s: fmi2CancelStep: there is no asynchronous step to cancel (fmi2DoStep never returns "
                  "fmi2Pending)", NATIVE_FMU.model_identifier);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    GET_INSTANCE("fmi2GetStatus");
    (void)s;
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetStatus: value is NULL", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    /* fmi2DoStepStatus only makes sense after fmi2Pending, which this FMU never returns */
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    GET_INSTANCE("fmi2GetRealStatus");
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetRealStatus: value is NULL", NATIVE_FMU.model_identifier);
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
        LOG_ERROR(in, "%s: fmi2GetIntegerStatus: value is NULL", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    GET_INSTANCE("fmi2GetBooleanStatus");
    if (value == NULL) {
        LOG_ERROR(in, "%s: fmi2GetBooleanStatus: value is NULL", NATIVE_FMU.model_identifier);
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
        LOG_ERROR(in, "%s: fmi2GetStringStatus: value is NULL", NATIVE_FMU.model_identifier);
        return fmi2Error;
    }
    return fmi2Discard;
}
