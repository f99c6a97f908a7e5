/* pythonfmu_loader.c: the binaries/linux64/<modelIdentifier>.so of rapm-cosim's Python FMUs.

   pythonfmu 0.7.0's export library (kept beside this file as RAPM_REAL_LIBRARY) leaves the
   Python C API unresolved, so on its own it only loads into a process that already has
   libpython, and at process exit its ELF destructor releases a std::shared_ptr that the C++
   static destructors have already destroyed (a use-after-free that corrupts the heap).
   This loader, built by rapm_cosim.python_loader at FMU build time:

   * at the first fmi2Instantiate, when the process has no Python (no Py_IsInitialized in
     the global scope), dlopens the libpython recorded at build time with RTLD_GLOBAL,
     initialises it (isolated PyConfig, argv[0] = the recorded python executable, so that
     the build venv's pyvenv.cfg and site-packages are used) and releases the GIL, under
     stderr's stdio lock so that two FMUs instantiated at once cannot both start it;
     RAPM_COSIM_PYTHON (a python executable) and RAPM_COSIM_LIBPYTHON (its libpython, asked
     from that python when not given) override the recorded interpreter; when neither
     RAPM_COSIM_PYTHON nor the recorded interpreter exists (an FMU copied to another machine,
     its build venv deleted), the first python3 on PATH of a supported version that imports
     numpy is used (relative PATH entries ignored; a python that does not answer the probe
     within PROBE_TIMEOUT_S is killed); the FMU log says which one runs and what was tried
     before it (a warning when one before it did not fit), and when none fits
     fmi2Instantiate fails naming every one tried and how to fix it;
   * checks that numpy imports and otherwise returns NULL after logging what is missing;
   * dlopens the real library and forwards every FMI 2.0 function to it (pythonfmu takes
     the GIL with PyGILState_Ensure in every call, so the host may use any thread);
   * registers an atexit handler, after the real library's static destructors were
     registered, that calls the real library's finalizePythonInterpreter() while its state
     is still alive; the later ELF destructor then finds a null pointer and does nothing.
     An interpreter started here is deliberately left alive at exit (never finalised).

   The configuration header (RAPM_LOADER_CONFIG, generated at build time) defines
   RAPM_MODEL_IDENTIFIER, RAPM_REAL_LIBRARY, RAPM_PY_EXECUTABLE, RAPM_PY_LIBRARY,
   RAPM_PY_VERSION, RAPM_PY_SUPPORTED (the supported versions, in words), RAPM_LIBPYTHON_QUERY
   and RAPM_PATH_PROBE.

   pythonfmu3_loader.c (the FMI 3.0 builds, over pythonfmu3's export library) includes this file
   with RAPM_LOADER_FMI3 defined: it keeps the Python start-up, the numpy and resource checks and
   the exit fix, and replaces the FMI 2.0 parts (marked "FMI 2.0 only") by its own. */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#ifndef RAPM_LOADER_FMI3 /* FMI 2.0 only */
#include "fmi2Functions.h"
#endif
#include RAPM_LOADER_CONFIG

#define ENV_PYTHON "RAPM_COSIM_PYTHON"
#define ENV_LIBPYTHON "RAPM_COSIM_LIBPYTHON"
#define MSG_SIZE 8192
#define PATH_SIZE 4096
/* the longest a python asked for its libpython or probed on PATH may take to answer [s]: then it
   is killed (with its process group) and counts as not working */
#define PROBE_TIMEOUT_S 10

extern char **environ;

/* ------------------------------------------------------------------ Python C API, by dlsym */

typedef struct {            /* PyStatus, identical from Python 3.8 to 3.13 */
    int type;
    const char *func;
    const char *err_msg;
    int exitcode;
} PyStatusLike;

typedef void *PyObj;

static struct {
    int (*IsInitialized)(void);
    void (*ConfigInitIsolated)(void *);
    PyStatusLike (*ConfigSetBytesArgv)(void *, long, char *const *);
    PyStatusLike (*InitializeFromConfig)(const void *);
    void (*ConfigClear)(void *);
    int (*StatusException)(PyStatusLike);
    void *(*SaveThread)(void);
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    PyObj (*ImportModule)(const char *);
    void (*ErrFetch)(PyObj *, PyObj *, PyObj *);
    PyObj (*ObjectStr)(PyObj);
    const char *(*UnicodeAsUTF8)(PyObj);
    void (*DecRef)(PyObj);
    const char *(*GetVersion)(void);
} py;

/* ------------------------------------------------------------------ the real library */

static struct {
    void *handle;
#ifdef RAPM_LOADER_FMI3
    RAPM_FMI3_REAL_FIELDS
#else /* FMI 2.0 only */
    fmi2InstantiateTYPE *Instantiate;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
#endif
    void (*Finalize)(void);
} real;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int python_ready = 0;     /* a usable, initialised interpreter is in the process */
static int python_started = 0;   /* ... and this loader started it */
static char python_failure[MSG_SIZE];  /* set once initialising failed: never retried */
static char python_used[PATH_SIZE];    /* the executable the interpreter was started for */
static char python_origin[256];        /* where it came from (ENV_PYTHON, recorded, PATH) */
static char python_tried[MSG_SIZE];    /* the ones tried before it, and why they did not fit */
static int python_rejected;            /* a candidate was tried and did not fit (logged as a warning) */

/* --------------------------------------------------------------------------- logging */
#ifndef RAPM_LOADER_FMI3 /* FMI 2.0 only */
static void vsay(const fmi2CallbackFunctions *f, fmi2String instance, fmi2Status status,
                 const char *category, const char *fmt, va_list ap) {
    char text[MSG_SIZE], escaped[2 * MSG_SIZE];
    vsnprintf(text, sizeof text, fmt, ap);
    /* the logger's message is a printf format (FMI 2.0, 2.1.5): escape '%' */
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    if (f != NULL && f->logger != NULL)
        f->logger(f->componentEnvironment, instance ? instance : "", status, category, escaped);
    else
        fprintf(stderr, "%s: %s\n", instance ? instance : RAPM_MODEL_IDENTIFIER, text);
}

static void say(const fmi2CallbackFunctions *f, fmi2String instance, fmi2Status status,
                const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsay(f, instance, status, "logStatusError", fmt, ap);
    va_end(ap);
}

static void say_as(const fmi2CallbackFunctions *f, fmi2String instance, fmi2Status status,
                   const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsay(f, instance, status, category, fmt, ap);
    va_end(ap);
}
#endif

/* --------------------------------------------------------------------- finding Python */

static int is_executable_file(const char *path) {
    struct stat st;
    return path[0] != '\0' && stat(path, &st) == 0 && S_ISREG(st.st_mode) && access(path, X_OK) == 0;
}

static double monotonic_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Run `exe -I -c code` (in a process group of its own) and read its standard output into `out`
   (trailing newlines stripped); 1 when it could be run and answered within PROBE_TIMEOUT_S (its
   exit status in *status, -1 if killed by a signal), else 0 with `err` (not run, or killed with
   its process group when it did not answer in time). */
static int run_python(const char *exe, const char *code, char *out, size_t size, int *status,
                      char *err, size_t errsize) {
    int fds[2];
    if (pipe(fds) != 0) {
        snprintf(err, errsize, "cannot create a pipe to run %s: %s", exe, strerror(errno));
        return 0;
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fds[1], 1);
    posix_spawn_file_actions_addclose(&fa, fds[0]);
    posix_spawn_file_actions_addclose(&fa, fds[1]);
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP);
    posix_spawnattr_setpgroup(&attr, 0);
    char *argv[] = {(char *)exe, "-I", "-c", (char *)code, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &fa, &attr, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&attr);
    close(fds[1]);
    if (rc != 0) {
        close(fds[0]);
        snprintf(err, errsize, "cannot run %s: %s", exe, strerror(rc));
        return 0;
    }
    size_t n = 0;
    ssize_t got = 1;
    int timed_out = 0;
    double deadline = monotonic_s() + PROBE_TIMEOUT_S;
    while (n + 1 < size && got != 0) {
        double left = deadline - monotonic_s();
        struct pollfd pfd = {fds[0], POLLIN, 0};
        int ready = left > 0 ? poll(&pfd, 1, (int)(left * 1000.0) + 1) : 0;
        if (ready < 0 && errno == EINTR) continue;
        if (ready <= 0) {
            timed_out = ready == 0;
            break;
        }
        got = read(fds[0], out + n, size - 1 - n);
        if (got < 0 && errno == EINTR) continue;
        if (got < 0) break;
        n += (size_t)got;
    }
    close(fds[0]);
    out[n] = '\0';
    int st = 0;
    if (timed_out) {
        kill(-pid, SIGKILL);
        kill(pid, SIGKILL);
    }
    while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {}
    if (timed_out) {
        snprintf(err, errsize, "%s did not answer within %d s (killed)", exe, PROBE_TIMEOUT_S);
        return 0;
    }
    while (n > 0 && (out[n - 1] == '\n' || out[n - 1] == '\r')) out[--n] = '\0';
    *status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return 1;
}

/* Ask `exe` for its libpython (RAPM_LIBPYTHON_QUERY prints the path); 1 on success. */
static int query_libpython(const char *exe, char *out, size_t size, char *err, size_t errsize) {
    int status = 0;
    if (!run_python(exe, RAPM_LIBPYTHON_QUERY, out, size, &status, err, errsize)) return 0;
    if (status != 0 || out[0] == '\0') {
        snprintf(err, errsize, "%s did not name its libpython (exit status %d): it is not a Python built "
                 "with a shared libpython; set " ENV_LIBPYTHON " to the libpython of that Python",
                 exe, status);
        return 0;
    }
    return 1;
}

/* Probe a python3 found on PATH (RAPM_PATH_PROBE: prints sys.executable, the version and
   the libpython; exit 3: unsupported version, 4: no numpy, 1: no shared libpython).
   1 when it fits (its sys.executable in `exe_out`, its libpython in `lib_out`), else 0 with
   why not in `why`. */
static int probe_path_python(const char *exe, char *exe_out, char *lib_out, char *version, size_t size,
                             char *why, size_t whysize) {
    char out[3 * PATH_SIZE], err[MSG_SIZE];
    int status = 0;
    if (!run_python(exe, RAPM_PATH_PROBE, out, sizeof out, &status, err, sizeof err)) {
        snprintf(why, whysize, "%s", err);
        return 0;
    }
    char *lines[4] = {out, NULL, NULL, NULL};
    for (int i = 1; i < 4; i++) {
        char *nl = lines[i - 1] != NULL ? strchr(lines[i - 1], '\n') : NULL;
        if (nl == NULL) break;
        *nl = '\0';
        lines[i] = nl + 1;
    }
    snprintf(version, size, "%s", lines[1] != NULL ? lines[1] : "?");
    if (status == 3) {
        snprintf(why, whysize, "Python %s, not a supported version (" RAPM_PY_SUPPORTED ")", version);
    } else if (status == 4) {
        snprintf(why, whysize, "Python %s cannot import numpy (%s)", version, lines[2] ? lines[2] : "?");
    } else if (status == 1 && lines[1] != NULL) {
        snprintf(why, whysize, "Python %s has no shared libpython", version);
    } else if (status != 0 || lines[2] == NULL || lines[2][0] == '\0') {
        snprintf(why, whysize, "it did not answer the probe (exit status %d): not a working Python", status);
    } else {
        snprintf(exe_out, size, "%s", lines[0][0] ? lines[0] : exe);
        snprintf(lib_out, size, "%s", lines[2]);
        return 1;
    }
    return 0;
}

/* The first python3 on PATH that fits (probe_path_python); 1 if found. Every one tried is
   appended to `tried`. */
static int python_on_path(char *exe_out, char *lib_out, char *version, size_t size, char *tried,
                          size_t triedsize) {
    const char *path = getenv("PATH");
    size_t used = strlen(tried);
    if (path == NULL || path[0] == '\0') {
        snprintf(tried + used, triedsize - used, "; no python3 on PATH (PATH is not set)");
        return 0;
    }
    int seen = 0;
    const char *p = path;
    while (*p && seen < 8) {
        const char *colon = strchr(p, ':');
        size_t len = colon ? (size_t)(colon - p) : strlen(p);
        if (len > 0 && p[0] != '/') { /* a relative entry ("." or "bin") names a file wherever the host runs */
            used = strlen(tried);
            python_rejected = 1;
            snprintf(tried + used, triedsize - used, "; PATH entry %.*s: ignored (not an absolute path)",
                     (int)(len < 256 ? len : 256), p);
        } else if (len > 0 && len + 9 < PATH_SIZE) {
            char cand[PATH_SIZE], why[MSG_SIZE];
            snprintf(cand, sizeof cand, "%.*s/python3", (int)len, p);
            if (is_executable_file(cand)) {
                seen++;
                if (probe_path_python(cand, exe_out, lib_out, version, size, why, sizeof why)) return 1;
                used = strlen(tried);
                python_rejected = 1;
                snprintf(tried + used, triedsize - used, "; python3 on PATH %s: %s", cand, why);
            }
        }
        if (colon == NULL) break;
        p = colon + 1;
    }
    if (seen == 0) {
        used = strlen(tried);
        snprintf(tried + used, triedsize - used, "; no python3 on PATH");
    }
    return 0;
}

#define BIND(lib, field, name)                                                  \
    do {                                                                        \
        *(void **)(&py.field) = dlsym(lib, name);                               \
        if (py.field == NULL) {                                                 \
            snprintf(err, errsize, "%s has no %s (Python 3.8 or later needed)", \
                     where, name);                                              \
            return 0;                                                           \
        }                                                                       \
    } while (0)

static int bind_runtime(void *lib, const char *where, char *err, size_t errsize) {
    BIND(lib, IsInitialized, "Py_IsInitialized");
    BIND(lib, GILEnsure, "PyGILState_Ensure");
    BIND(lib, GILRelease, "PyGILState_Release");
    BIND(lib, ImportModule, "PyImport_ImportModule");
    BIND(lib, ErrFetch, "PyErr_Fetch");
    BIND(lib, ObjectStr, "PyObject_Str");
    BIND(lib, UnicodeAsUTF8, "PyUnicode_AsUTF8");
    BIND(lib, DecRef, "Py_DecRef");
    BIND(lib, GetVersion, "Py_GetVersion");
    return 1;
}

static int bind_init(void *lib, const char *where, char *err, size_t errsize) {
    BIND(lib, ConfigInitIsolated, "PyConfig_InitIsolatedConfig");
    BIND(lib, ConfigSetBytesArgv, "PyConfig_SetBytesArgv");
    BIND(lib, InitializeFromConfig, "Py_InitializeFromConfig");
    BIND(lib, ConfigClear, "PyConfig_Clear");
    BIND(lib, StatusException, "PyStatus_Exception");
    BIND(lib, SaveThread, "PyEval_SaveThread");
    return 1;
}

static const char *how_to_override(void) {
    return "point the FMU at a Python " RAPM_PY_SUPPORTED " with numpy with the environment variable "
           ENV_PYTHON "=/path/to/python (its libpython is asked from it, or set " ENV_LIBPYTHON
           "=/path/to/libpython3.X.so.1.0), or put such a python3 first on PATH";
}

/* Make sure an initialised interpreter is in the process; 1 if so, else 0 with `err`. */
static int ensure_python(char *err, size_t errsize) {
    if (python_ready) return 1;
    if (python_failure[0]) {
        snprintf(err, errsize, "%s", python_failure);
        return 0;
    }
    void *global_init = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (global_init != NULL && ((int (*)(void))global_init)()) {
        /* a Python host (or an FMU loaded before): use its interpreter as it is */
        if (!bind_runtime(RTLD_DEFAULT, "the process's Python", err, errsize)) return 0;
        python_ready = 1;
        return 1;
    }
    /* which Python: RAPM_COSIM_PYTHON, else the one recorded at build time, else the first
       python3 on PATH of a supported version that imports numpy */
    static char exe_buf[PATH_SIZE], lib_buf[PATH_SIZE], version[PATH_SIZE];
    char tried[MSG_SIZE] = "";
    const char *exe = NULL, *lib = NULL, *origin = NULL;
    const char *env_exe = getenv(ENV_PYTHON);
    const char *env_lib = getenv(ENV_LIBPYTHON);
    if (env_exe != NULL && env_exe[0] != '\0') {
        if (is_executable_file(env_exe)) {
            exe = env_exe;
            origin = "set by " ENV_PYTHON;
            lib = env_lib != NULL && env_lib[0] != '\0' ? env_lib : NULL;
        } else {
            python_rejected = 1;
            snprintf(tried, sizeof tried, "; " ENV_PYTHON "=%s: it does not exist or is not executable", env_exe);
        }
    } else {
        snprintf(tried, sizeof tried, "; " ENV_PYTHON " is not set");
    }
    if (exe == NULL) {
        size_t used = strlen(tried);
        if (is_executable_file(RAPM_PY_EXECUTABLE)) {
            exe = RAPM_PY_EXECUTABLE;
            origin = "recorded at build time";
            lib = env_lib != NULL && env_lib[0] != '\0' ? env_lib : RAPM_PY_LIBRARY;
        } else {
            python_rejected = 1;
            snprintf(tried + used, sizeof tried - used, "; the Python recorded at build time, %s: it does not "
                     "exist or is not executable", RAPM_PY_EXECUTABLE);
        }
    }
    if (exe == NULL && python_on_path(exe_buf, lib_buf, version, sizeof exe_buf, tried, sizeof tried)) {
        exe = exe_buf;
        lib = env_lib != NULL && env_lib[0] != '\0' ? env_lib : lib_buf;
        origin = "the first python3 on PATH of a supported version that imports numpy";
    }
    if (exe == NULL) {
        snprintf(python_failure, sizeof python_failure,
                 "no Python to run this Python FMU in a process without Python; tried: %s; %s",
                 tried + 2, how_to_override());
        snprintf(err, errsize, "%s", python_failure);
        return 0;
    }
    snprintf(python_tried, sizeof python_tried, "%s", tried[0] ? tried + 2 : "");
    char asked[PATH_SIZE];
    if (lib == NULL || lib[0] == '\0') {
        if (!query_libpython(exe, asked, sizeof asked, python_failure, sizeof python_failure)) {
            snprintf(err, errsize, "%s; %s", python_failure, how_to_override());
            snprintf(python_failure, sizeof python_failure, "%s", err);
            return 0;
        }
        lib = asked;
    }
    /* libpython already in the process but not initialised (a host linked with it): use it */
    void *handle = RTLD_DEFAULT;  /* (a null pointer in glibc) */
    if (global_init == NULL && (handle = dlopen(lib, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE)) == NULL) {
        snprintf(python_failure, sizeof python_failure,
                 "cannot load libpython %s for the Python interpreter %s (%s): %s; %s", lib, exe, origin,
                 dlerror(), how_to_override());
        snprintf(err, errsize, "%s", python_failure);
        return 0;
    }
    const char *where = global_init != NULL ? "the process's libpython" : lib;
    if (!bind_runtime(handle, where, python_failure, sizeof python_failure) ||
        !bind_init(handle, where, python_failure, sizeof python_failure)) {
        snprintf(err, errsize, "%s; %s", python_failure, how_to_override());
        return 0;
    }
    /* PyConfig is opaque here (its layout changes between versions): a generous, aligned
       buffer; the program name comes from argv[0], so no field is addressed directly */
    static _Alignas(64) unsigned char config[1 << 16];
    char *argv[] = {(char *)exe, NULL};
    py.ConfigInitIsolated(config);
    PyStatusLike st = py.ConfigSetBytesArgv(config, 1, argv);
    if (!py.StatusException(st)) st = py.InitializeFromConfig(config);
    py.ConfigClear(config);
    if (py.StatusException(st)) {
        snprintf(python_failure, sizeof python_failure,
                 "initialising Python %s (%s, libpython %s) failed: %s%s%s; %s", exe, origin, lib,
                 st.func ? st.func : "", st.func ? ": " : "", st.err_msg ? st.err_msg : "(no message)",
                 how_to_override());
        snprintf(err, errsize, "%s", python_failure);
        return 0;
    }
    py.SaveThread();  /* release the GIL: every later call takes it with PyGILState_Ensure */
    snprintf(python_used, sizeof python_used, "%s", exe);
    snprintf(python_origin, sizeof python_origin, "%s", origin);
    python_started = 1;
    python_ready = 1;
    return 1;
}

/* numpy must import (the slaves need it); 1 if so, else 0 with `err`. */
static int check_numpy(char *err, size_t errsize) {
    int gil = py.GILEnsure();
    PyObj mod = py.ImportModule("numpy");
    int ok = mod != NULL;
    if (ok) {
        py.DecRef(mod);
    } else {
        PyObj type = NULL, value = NULL, tb = NULL;
        py.ErrFetch(&type, &value, &tb);
        const char *why = "(no exception)";
        PyObj text = value != NULL ? py.ObjectStr(value) : NULL;
        if (text != NULL) why = py.UnicodeAsUTF8(text);
        snprintf(err, errsize, "numpy cannot be imported by the Python %s: %s; %s",
                 python_started ? python_used : "of this process", why ? why : "?",
                 python_started ? how_to_override() : "install numpy in it");
        if (text != NULL) py.DecRef(text);
        if (type != NULL) py.DecRef(type);
        if (value != NULL) py.DecRef(value);
        if (tb != NULL) py.DecRef(tb);
    }
    py.GILRelease(gil);
    return ok;
}

/* ------------------------------------------------------------------ the real library */

static void reset_pythonfmu_state(void) {
    /* runs before the real library's C++ static destructors (registered earlier, so run
       later): pythonfmu's global shared_ptr<PyState> is reset while it is still alive, and
       its ELF destructor finalizePythonInterpreter() then has nothing left to release */
    if (real.Finalize != NULL) real.Finalize();
}

#define REAL(field, name)                                                       \
    do {                                                                        \
        *(void **)(&real.field) = dlsym(h, name);                               \
        if (real.field == NULL) {                                               \
            snprintf(err, errsize, "%s has no %s", path, name);                 \
            return 0;                                                           \
        }                                                                       \
    } while (0)

static int ensure_real(char *err, size_t errsize) {
    if (real.handle != NULL) return 1;
    Dl_info info;
    char path[PATH_SIZE];
    if (dladdr((void *)&ensure_real, &info) == 0 || info.dli_fname == NULL) {
        snprintf(err, errsize, "cannot find where the FMU's loader library is (dladdr failed)");
        return 0;
    }
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    size_t dir = slash != NULL ? (size_t)(slash - path + 1) : 0;
    snprintf(path + dir, sizeof path - dir, "%s", RAPM_REAL_LIBRARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (h == NULL) {
        snprintf(err, errsize, "cannot load pythonfmu's export library %s: %s", path, dlerror());
        return 0;
    }
#ifdef RAPM_LOADER_FMI3
    RAPM_FMI3_BIND_REAL
#else /* FMI 2.0 only */
    REAL(Instantiate, "fmi2Instantiate");
    REAL(SetDebugLogging, "fmi2SetDebugLogging");
    REAL(FreeInstance, "fmi2FreeInstance");
    REAL(SetupExperiment, "fmi2SetupExperiment");
    REAL(EnterInitializationMode, "fmi2EnterInitializationMode");
    REAL(ExitInitializationMode, "fmi2ExitInitializationMode");
    REAL(Terminate, "fmi2Terminate");
    REAL(Reset, "fmi2Reset");
    REAL(GetReal, "fmi2GetReal");
    REAL(GetInteger, "fmi2GetInteger");
    REAL(GetBoolean, "fmi2GetBoolean");
    REAL(GetString, "fmi2GetString");
    REAL(SetReal, "fmi2SetReal");
    REAL(SetInteger, "fmi2SetInteger");
    REAL(SetBoolean, "fmi2SetBoolean");
    REAL(SetString, "fmi2SetString");
    REAL(GetFMUstate, "fmi2GetFMUstate");
    REAL(SetFMUstate, "fmi2SetFMUstate");
    REAL(FreeFMUstate, "fmi2FreeFMUstate");
    REAL(SerializedFMUstateSize, "fmi2SerializedFMUstateSize");
    REAL(SerializeFMUstate, "fmi2SerializeFMUstate");
    REAL(DeSerializeFMUstate, "fmi2DeSerializeFMUstate");
    REAL(GetDirectionalDerivative, "fmi2GetDirectionalDerivative");
    REAL(SetRealInputDerivatives, "fmi2SetRealInputDerivatives");
    REAL(GetRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
    REAL(DoStep, "fmi2DoStep");
    REAL(CancelStep, "fmi2CancelStep");
    REAL(GetStatus, "fmi2GetStatus");
    REAL(GetRealStatus, "fmi2GetRealStatus");
    REAL(GetIntegerStatus, "fmi2GetIntegerStatus");
    REAL(GetBooleanStatus, "fmi2GetBooleanStatus");
    REAL(GetStringStatus, "fmi2GetStringStatus");
#endif
    REAL(Finalize, "finalizePythonInterpreter");
    /* registered after the real library's static destructors: runs before them, at exit or
       when this loader is unloaded (glibc runs a shared object's atexit handlers at dlclose) */
    atexit(reset_pythonfmu_state);
    real.handle = h;
    return 1;
}

/* ------------------------------------------------------------------------- inputs */

#ifndef RAPM_LOADER_FMI3 /* FMI 2.0 only (FMI 3.0 passes a path) */
/* The folder of a file: URI (file:///p, file://localhost/p, file:/p; %XX decoded) into
   out; 0 if it is not one. */
static int resource_folder(const char *uri, char *out, size_t n) {
    const char *p;
    size_t k = 0;
    if (uri == NULL || strncmp(uri, "file:", 5) != 0) return 0;
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//", 2) == 0) return 0; /* another host */
    while (*p && k + 1 < n) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end != 0 || v <= 0) return 0;
            out[k++] = (char)v;
            p += 3;
        } else {
            out[k++] = *p++;
        }
    }
    if (*p) return 0; /* too long */
    out[k] = 0;
    return 1;
}
#endif

/* pythonfmu's library reads resources/slavemodule.txt and imports that module from the
   resources folder, and crashes (SIGSEGV) when either is missing: check both first. */
static int check_resource_folder(const char *dir, char *err, size_t nerr) {
    char path[4200], module[256];
    struct stat st;
    FILE *f;
    size_t len;
    if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(err, nerr, "the FMU has no resources folder: it is damaged; rebuild it");
        return 0;
    }
    snprintf(path, sizeof path, "%s/slavemodule.txt", dir);
    if (stat(path, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size <= 0 || st.st_size >= (off_t)sizeof module
        || (f = fopen(path, "r")) == NULL) {
        snprintf(err, nerr, "the FMU has no readable resources/slavemodule.txt (the Python module of the "
                            "slave): it is damaged; rebuild it");
        return 0;
    }
    len = fread(module, 1, sizeof module - 1, f);
    fclose(f);
    module[len] = 0;
    while (len > 0 && (module[len - 1] == '\n' || module[len - 1] == '\r' || module[len - 1] == ' ')) module[--len] = 0;
    if (len == 0 || strchr(module, '/') != NULL) {
        snprintf(err, nerr, "resources/slavemodule.txt does not name a Python module: the FMU is damaged");
        return 0;
    }
    snprintf(path, sizeof path, "%s/%s.py", dir, module);
    if (stat(path, &st) != 0 || !S_ISREG(st.st_mode)) {
        snprintf(err, nerr, "the FMU has no resources/%s.py (its slave, named by resources/slavemodule.txt): it "
                            "is damaged; rebuild it", module);
        return 0;
    }
    return 1;
}

#ifndef RAPM_LOADER_FMI3 /* FMI 2.0 only */
/* check_resource_folder of a file: URI (FMI 2.0's fmuResourceLocation) */
static int check_resources(const char *uri, char *err, size_t nerr) {
    char dir[4096];
    if (!resource_folder(uri, dir, sizeof dir)) {
        snprintf(err, nerr, "the resource location %s is not a local file: URI", uri ? uri : "(null)");
        return 0;
    }
    return check_resource_folder(dir, err, nerr);
}
#endif

/* ------------------------------------------------------------------------- FMI 2.0 API */
#ifndef RAPM_LOADER_FMI3 /* FMI 2.0 only: to the end of the file */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char err[MSG_SIZE];
    if (functions == NULL || functions->logger == NULL) { /* FMI 2.0: both are required */
        say(functions, instanceName, fmi2Error, "%s: fmi2Instantiate: no callback functions or no logger given",
            RAPM_MODEL_IDENTIFIER);
        return NULL;
    }
    if (!check_resources(fmuResourceLocation, err, sizeof err)) {
        say(functions, instanceName, fmi2Error, "%s: fmi2Instantiate failed: %s", RAPM_MODEL_IDENTIFIER, err);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    /* load_lock is this FMU's; two FMUs instantiated at once from two threads in a process
       without Python must not both start it: stderr's stdio lock is one per process (one
       libc), recursive, and nothing in Python's start-up waits for another thread */
    flockfile(stderr);
    int ok = ensure_python(err, sizeof err);
    funlockfile(stderr);
    ok = ok && ensure_real(err, sizeof err);
    pthread_mutex_unlock(&load_lock);
    if (!ok) {
        say(functions, instanceName, fmi2Fatal, "%s: fmi2Instantiate failed: %s", RAPM_MODEL_IDENTIFIER, err);
        return NULL;
    }
    if (!check_numpy(err, sizeof err)) {
        say(functions, instanceName, fmi2Fatal, "%s: fmi2Instantiate failed: %s", RAPM_MODEL_IDENTIFIER, err);
        return NULL;
    }
    if (python_started) /* a warning when a candidate before it did not fit: each one tried, and why */
        say_as(functions, instanceName, python_rejected ? fmi2Warning : fmi2OK,
               python_rejected ? "logStatusWarning" : "logAll", "%s: runs in the Python %s (%s)%s%s",
               RAPM_MODEL_IDENTIFIER, python_used, python_origin, python_tried[0] ? "; not used: " : "",
               python_tried);
    fmi2Component c = real.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions,
                                       visible, loggingOn);
    if (c == NULL && python_started)
        say(functions, instanceName, fmi2Fatal,
            "%s: fmi2Instantiate failed in the Python %s started for this process (see the message "
            "before); if a package is missing, %s", RAPM_MODEL_IDENTIFIER, python_used, how_to_override());
    return c;
}

/* pythonfmu returns fmi2Fatal for every exception escaping a slave method: the only non-OK
   status it offers outside fmi2DoStep. Our slaves (rapm_cosim.fmu.slave.ComponentSlave, the
   only ones this loader is installed in) keep the instance intact after such an exception
   (docs/cosimulation.md), which is what fmi2Error means: the call failed, the instance may
   still be freed (or reset). Returning fmi2Error lets a master that follows FMI 2.0 free the
   instance instead of leaking it as it must after fmi2Fatal. */
static fmi2Status as_error(fmi2Status s) { return s == fmi2Fatal ? fmi2Error : s; }

#define FORWARD(field, ...) return real.field != NULL ? as_error(real.field(__VA_ARGS__)) : fmi2Error

void fmi2FreeInstance(fmi2Component c) {
    if (c != NULL && real.FreeInstance != NULL) real.FreeInstance(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    FORWARD(SetDebugLogging, c, on, n, cats);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    FORWARD(SetupExperiment, c, tolDefined, tol, start, stopDefined, stop);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(EnterInitializationMode, c); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(ExitInitializationMode, c); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(Terminate, c); }
fmi2Status fmi2Reset(fmi2Component c) { FORWARD(Reset, c); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    FORWARD(GetReal, c, vr, n, v);
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    FORWARD(GetInteger, c, vr, n, v);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    FORWARD(GetBoolean, c, vr, n, v);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    FORWARD(GetString, c, vr, n, v);
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    FORWARD(SetReal, c, vr, n, v);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    FORWARD(SetInteger, c, vr, n, v);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    FORWARD(SetBoolean, c, vr, n, v);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    FORWARD(SetString, c, vr, n, v);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { FORWARD(GetFMUstate, c, s); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { FORWARD(SetFMUstate, c, s); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { FORWARD(FreeFMUstate, c, s); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    FORWARD(SerializedFMUstateSize, c, s, size);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size) {
    FORWARD(SerializeFMUstate, c, s, bytes, size);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s) {
    FORWARD(DeSerializeFMUstate, c, bytes, size, s);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    FORWARD(GetDirectionalDerivative, c, u, nu, z, nz, dv, dz);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    FORWARD(SetRealInputDerivatives, c, vr, n, order, v);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    FORWARD(GetRealOutputDerivatives, c, vr, n, order, v);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    FORWARD(DoStep, c, t, h, noSetPrior);
}
fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(CancelStep, c); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { FORWARD(GetStatus, c, k, v); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    FORWARD(GetRealStatus, c, k, v);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    FORWARD(GetIntegerStatus, c, k, v);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    FORWARD(GetBooleanStatus, c, k, v);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    FORWARD(GetStringStatus, c, k, v);
}
#endif /* RAPM_LOADER_FMI3 */
