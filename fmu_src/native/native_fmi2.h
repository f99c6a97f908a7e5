/*
 * native_fmi2.h: the interface between the FMI 2.0 glue shared by the native FMUs
 * (native_fmi2.c) and each FMU's own source (rapm_plant_native.c, rose_trajectory_native.c,
 * ctc_controller_native.c, rafsmsc_controller_native.c).
 *
 * The glue keeps the FMU state (NativeCore: the state machine, the time, every variable's value
 * by value reference, and a block for the FMU's own state), runs the FMI calls and their checks,
 * and calls the FMU through the table NATIVE_FMU that each FMU's source defines: its variable
 * table (the generated <name>_vars.h) and hooks for what differs between FMUs.
 */

#ifndef NATIVE_FMI2_H
#define NATIVE_FMI2_H

#include <stddef.h>

#include "fmi2Functions.h"

/* With FMI2_FUNCTION_PREFIX (several FMUs linked into one program) the glue's own global
 * names get the prefix too, as the FMI functions do: no two FMUs' symbols collide. */
#ifdef FMI2_FUNCTION_PREFIX
#define NATIVE_PASTE(a, b) a##b
#define NATIVE_PASTE2(a, b) NATIVE_PASTE(a, b)
#define NATIVE_NAME(name) NATIVE_PASTE2(FMI2_FUNCTION_PREFIX, name)
#else
#define NATIVE_NAME(name) name
#endif
#define NATIVE_FMU NATIVE_NAME(NATIVE_FMU)
#define native_ser_bytes NATIVE_NAME(native_ser_bytes)
#define native_ser_int NATIVE_NAME(native_ser_int)
#define native_ser_double NATIVE_NAME(native_ser_double)
#define native_fmt_double NATIVE_NAME(native_fmt_double)
#define native_fmt_g NATIVE_NAME(native_fmt_g)
#define native_log NATIVE_NAME(native_log)
#define native_mode_name NATIVE_NAME(native_mode_name)
#define native_step_problem NATIVE_NAME(native_step_problem)
#define native_refuse_step NATIVE_NAME(native_refuse_step)
#define native_ensure_built NATIVE_NAME(native_ensure_built)

#define NATIVE_MSG_LEN 1024
/* the largest variable table and FMU-own state the glue holds (checked by NATIVE_CHECK_FMU) */
#define NATIVE_MAX_VARS 128
#define NATIVE_STATE_BYTES 2048

/* the variable types and causalities (the RAPM_* values of the generated headers) */
enum { NATIVE_REAL = 0, NATIVE_INTEGER = 1, NATIVE_BOOLEAN = 2 };
enum { NATIVE_INPUT = 0, NATIVE_OUTPUT = 1, NATIVE_PARAMETER = 2 };

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,
    MODE_STEP = 3, /* step complete: ready for fmi2DoStep */
    MODE_TERMINATED = 4,
    MODE_ERROR = 5
} NativeMode;

/* Everything that shapes what the instance does next: the FMU state. */
typedef struct {
    int mode;          /* NativeMode */
    int dirty;         /* a parameter changed since the FMU's state was built */
    int built;         /* the FMU's state is valid */
    int stop_defined;
    double time;       /* last communication point reached */
    double start_time;
    double stop_time;
    double r[NATIVE_MAX_VARS]; /* Real values by value reference */
    int iv[NATIVE_MAX_VARS];   /* Integer and Boolean values by value reference */
    union {
        double align;
        unsigned char bytes[NATIVE_STATE_BYTES];
    } state; /* the FMU's own state (its model, its memory): NATIVE_STATE(core, Type) */
} NativeCore;

#define NATIVE_STATE(core, Type) ((Type *)(void *)(core)->state.bytes)

typedef struct {
    unsigned magic;
    NativeCore core;
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
    int log_calls; /* category logCalls enabled */
    char msg[NATIVE_MSG_LEN];
} NativeInstance;

typedef struct {
    unsigned magic;
    NativeCore core;
} NativeSnapshot;

/* Serialization: one visitor writes and reads (or, with buf NULL, measures) a fixed layout. */
typedef struct {
    unsigned char *buf;
    size_t pos, size;
    int writing;
    int ok;
} NativeCursor;

void native_ser_bytes(NativeCursor *cur, void *p, size_t n);
void native_ser_int(NativeCursor *cur, int *v);       /* as int32 */
void native_ser_double(NativeCursor *cur, double *v);

/* What each FMU's source defines (one NATIVE_FMU per FMU). */
typedef struct {
    const char *model_identifier;
    const char *guid;
    unsigned instance_magic, snapshot_magic;
    int nvars;
    const char *const *names;
    const int *types;     /* NATIVE_REAL, NATIVE_INTEGER, NATIVE_BOOLEAN */
    const int *causality; /* NATIVE_INPUT, NATIVE_OUTPUT, NATIVE_PARAMETER */
    const double *real_start;
    const int *int_start;
    /* the generated table is what the FMU's source relies on: 0, or 1 with a message */
    int (*self_check)(char *err, size_t nerr);
    /* build the FMU's state from the parameters when core->dirty (then dirty = 0, built = 1),
     * reset it and value the outputs at the start time: 0, or 1 with a message */
    int (*outputs_at_start)(NativeCore *core, char *err, size_t nerr);
    /* fmi2DoStep once the state machine allows it: the FMU's checks and its step */
    fmi2Status (*do_step)(NativeInstance *in, double t, double h);
    /* visit the FMU's own state (after the glue's part of the serialized layout) */
    void (*serialize)(NativeCursor *cur, NativeCore *core);
    /* a deserialized core is usable (NULL: any) */
    int (*state_valid)(const NativeCore *core);
} NativeFmu;

extern const NativeFmu NATIVE_FMU;

/* In an FMU's source, after its generated header: the table fits the glue (a compile error if not). */
#define NATIVE_CHECK_FMU(StateType)                                                                         \
    typedef char native_check_vars[(RAPM_NVARS <= NATIVE_MAX_VARS && (int)RAPM_REAL == (int)NATIVE_REAL     \
                                    && (int)RAPM_INTEGER == (int)NATIVE_INTEGER                             \
                                    && (int)RAPM_BOOLEAN == (int)NATIVE_BOOLEAN                             \
                                    && (int)RAPM_INPUT == (int)NATIVE_INPUT                                 \
                                    && (int)RAPM_OUTPUT == (int)NATIVE_OUTPUT                               \
                                    && (int)RAPM_PARAMETER == (int)NATIVE_PARAMETER)                        \
                                       ? 1 : -1];                                                           \
    typedef char native_check_state[sizeof(StateType) <= NATIVE_STATE_BYTES ? 1 : -1]

/* messages */
void native_fmt_double(char *buf, size_t n, double v); /* shortest repr, like Python's */
void native_fmt_g(char *buf, size_t n, const char *spec, double v); /* %g, nan/inf as Python's :g */
void native_log(NativeInstance *in, fmi2Status status, const char *category, const char *fmt, ...);
const char *native_mode_name(int mode);

#define LOG_ERROR(in, ...) native_log((in), fmi2Error, "logStatusError", __VA_ARGS__)
#define LOG_WARNING(in, ...) native_log((in), fmi2Warning, "logStatusWarning", __VA_ARGS__)
#define LOG_CALL(in, ...) native_log((in), fmi2OK, "logCalls", __VA_ARGS__)

/* step helpers for the FMUs' do_step */
/* rapm_cosim.fmu.components.step_problem: 1 (logged, "; refused": return fmi2Discard) or 0 */
int native_step_problem(NativeInstance *in, double t, double h);
/* the Python FMU's refusal of a step: "<model> at t = <ts> s: <msg>" logged, fmi2Discard */
fmi2Status native_refuse_step(NativeInstance *in, double t, const char *msg);
/* build a dirty or unbuilt state (after fmi2SetFMUstate of an unusual one): 0, or 1 (logged,
 * the instance in MODE_ERROR: return fmi2Error) */
int native_ensure_built(NativeInstance *in, double t);

#endif
