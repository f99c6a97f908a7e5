/* fmu_host.c: a minimal FMI 2.0 co-simulation host in C, with no Python in the process.

   Usage: fmu_host BINARY RESOURCE_URI GUID SPEC OUT

   BINARY is an extracted FMU's binaries/linux64/<modelIdentifier>.so, RESOURCE_URI its
   resources folder as a file:// URI. SPEC is a text file:

       instances N      number of instances (named inst0 .. inst<N-1>)
       free F           1: fmi2FreeInstance every instance at the end, 0: never
       threads T        1: each instance is stepped by its own thread, 0: all by the main one
       state S          1: halfway, get/serialize/deserialize/set/free the FMU state
       steps K
       step H
       inputs n vr_1 .. vr_n
       outputs m vr_1 .. vr_m
       K lines of n input values

   For each instance and step k (t_k = k H): set the inputs of line k, get the outputs,
   fmi2DoStep(t_k, H). OUT gets one line per instance and step, "i k y_1 .. y_m" with %.17g.
   Exit status: 0 when everything succeeded, 3 when fmi2Instantiate returned NULL, 4 on an
   FMI call that failed, 2 on a usage error. The logger prints every message on stderr. */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAXV 64
#define MAXI 16

static struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInit;
    fmi2ExitInitializationModeTYPE *ExitInit;
    fmi2TerminateTYPE *Terminate;
    fmi2SetRealTYPE *SetReal;
    fmi2GetRealTYPE *GetReal;
    fmi2DoStepTYPE *DoStep;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedSize;
    fmi2SerializeFMUstateTYPE *Serialize;
    fmi2DeSerializeFMUstateTYPE *DeSerialize;
} F;

static int n_inst = 1, do_free = 1, threads = 0, with_state = 0, steps = 0, n_in = 0, n_out = 0;
static double h = 1e-3;
static fmi2ValueReference vr_in[MAXV], vr_out[MAXV];
static double *inputs;        /* steps x n_in */
static double *outputs;       /* n_inst x steps x n_out */
static fmi2Component comps[MAXI];
static int failed[MAXI];

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s status=%d %s] ", name ? name : "", (int)status, category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void *load(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, "fmu_host: %s not found: %s\n", name, dlerror());
        exit(2);
    }
    return p;
}

#define CHECK(call, what)                                                              \
    do {                                                                               \
        fmi2Status s_ = (call);                                                        \
        if (s_ > fmi2Warning) {                                                        \
            fprintf(stderr, "fmu_host: %s returned status %d (instance %d)\n", what,   \
                    (int)s_, i);                                                       \
            return 4;                                                                  \
        }                                                                              \
    } while (0)

static int state_round_trip(int i) {
    fmi2Component c = comps[i];
    fmi2FMUstate s = NULL, back = NULL;
    size_t size = 0;
    CHECK(F.GetFMUstate(c, &s), "fmi2GetFMUstate");
    CHECK(F.SerializedSize(c, s, &size), "fmi2SerializedFMUstateSize");
    fmi2Byte *bytes = malloc(size ? size : 1);
    CHECK(F.Serialize(c, s, bytes, size), "fmi2SerializeFMUstate");
    CHECK(F.DeSerialize(c, bytes, size, &back), "fmi2DeSerializeFMUstate");
    free(bytes);
    CHECK(F.SetFMUstate(c, back), "fmi2SetFMUstate");
    CHECK(F.FreeFMUstate(c, &back), "fmi2FreeFMUstate");
    CHECK(F.FreeFMUstate(c, &s), "fmi2FreeFMUstate");
    return 0;
}

static int run_instance(int i) {
    fmi2Component c = comps[i];
    for (int k = 0; k < steps; k++) {
        double t = k * h;
        if (with_state && k == steps / 2 && state_round_trip(i) != 0) return 4;
        if (n_in > 0) CHECK(F.SetReal(c, vr_in, (size_t)n_in, inputs + (size_t)k * n_in), "fmi2SetReal");
        CHECK(F.GetReal(c, vr_out, (size_t)n_out, outputs + ((size_t)i * steps + k) * n_out), "fmi2GetReal");
        CHECK(F.DoStep(c, t, h, fmi2True), "fmi2DoStep");
    }
    return 0;
}

static void *thread_main(void *arg) {
    int i = (int)(long)arg;
    failed[i] = run_instance(i);
    return NULL;
}

static int read_spec(const char *path) {
    FILE *f = fopen(path, "r");
    if (f == NULL) return 0;
    int ok = fscanf(f, " instances %d free %d threads %d state %d steps %d step %lf inputs %d", &n_inst, &do_free,
                    &threads, &with_state, &steps, &h, &n_in) == 7;
    ok = ok && n_inst > 0 && n_inst <= MAXI && n_in >= 0 && n_in <= MAXV && steps > 0;
    for (int j = 0; ok && j < n_in; j++) ok = fscanf(f, "%u", &vr_in[j]) == 1;
    ok = ok && fscanf(f, " outputs %d", &n_out) == 1 && n_out > 0 && n_out <= MAXV;
    for (int j = 0; ok && j < n_out; j++) ok = fscanf(f, "%u", &vr_out[j]) == 1;
    if (ok) {
        inputs = calloc((size_t)steps * (n_in ? n_in : 1), sizeof(double));
        outputs = calloc((size_t)n_inst * steps * n_out, sizeof(double));
        for (int j = 0; ok && j < steps * n_in; j++) ok = fscanf(f, "%lf", &inputs[j]) == 1;
    }
    fclose(f);
    return ok;
}

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: fmu_host BINARY RESOURCE_URI GUID SPEC OUT\n");
        return 2;
    }
    if (!read_spec(argv[4])) {
        fprintf(stderr, "fmu_host: cannot read the spec %s\n", argv[4]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmu_host: dlopen failed: %s\n", dlerror());
        return 2;
    }
    *(void **)&F.Instantiate = load(lib, "fmi2Instantiate");
    *(void **)&F.FreeInstance = load(lib, "fmi2FreeInstance");
    *(void **)&F.SetupExperiment = load(lib, "fmi2SetupExperiment");
    *(void **)&F.EnterInit = load(lib, "fmi2EnterInitializationMode");
    *(void **)&F.ExitInit = load(lib, "fmi2ExitInitializationMode");
    *(void **)&F.Terminate = load(lib, "fmi2Terminate");
    *(void **)&F.SetReal = load(lib, "fmi2SetReal");
    *(void **)&F.GetReal = load(lib, "fmi2GetReal");
    *(void **)&F.DoStep = load(lib, "fmi2DoStep");
    *(void **)&F.GetFMUstate = load(lib, "fmi2GetFMUstate");
    *(void **)&F.SetFMUstate = load(lib, "fmi2SetFMUstate");
    *(void **)&F.FreeFMUstate = load(lib, "fmi2FreeFMUstate");
    *(void **)&F.SerializedSize = load(lib, "fmi2SerializedFMUstateSize");
    *(void **)&F.Serialize = load(lib, "fmi2SerializeFMUstate");
    *(void **)&F.DeSerialize = load(lib, "fmi2DeSerializeFMUstate");

    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int i = 0; i < n_inst; i++) {
        char name[32];
        snprintf(name, sizeof name, "inst%d", i);
        comps[i] = F.Instantiate(name, fmi2CoSimulation, argv[3], argv[2], &cb, fmi2False, fmi2True);
        if (comps[i] == NULL) {
            fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
            return 3;
        }
        fmi2Component c = comps[i];
        CHECK(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
        CHECK(F.EnterInit(c), "fmi2EnterInitializationMode");
        CHECK(F.ExitInit(c), "fmi2ExitInitializationMode");
    }
    if (threads) {
        pthread_t tid[MAXI];
        for (int i = 0; i < n_inst; i++) pthread_create(&tid[i], NULL, thread_main, (void *)(long)i);
        for (int i = 0; i < n_inst; i++) pthread_join(tid[i], NULL);
    } else {
        for (int i = 0; i < n_inst; i++) failed[i] = run_instance(i);
    }
    for (int i = 0; i < n_inst; i++)
        if (failed[i]) return failed[i];
    FILE *out = fopen(argv[5], "w");
    if (out == NULL) return 2;
    for (int i = 0; i < n_inst; i++)
        for (int k = 0; k < steps; k++) {
            fprintf(out, "%d %d", i, k);
            for (int j = 0; j < n_out; j++) fprintf(out, " %.17g", outputs[((size_t)i * steps + k) * n_out + j]);
            fputc('\n', out);
        }
    fclose(out);
    for (int i = 0; i < n_inst; i++) CHECK(F.Terminate(comps[i]), "fmi2Terminate");
    if (do_free)
        for (int i = 0; i < n_inst; i++) F.FreeInstance(comps[i]);
    return 0;
}
