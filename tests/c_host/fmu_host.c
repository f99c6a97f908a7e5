/* fmu_host.c: a minimal FMI 2.0 co-simulation host in C, with no Python in the process.

   Usage: fmu_host BINARY RESOURCE_URI GUID SPEC OUT

   BINARY is an extracted FMU's binaries/linux64/<modelIdentifier>.so, RESOURCE_URI its
   resources folder as a file:// URI. SPEC and OUT: host_common.h (shared with fmu_host3.c).
   Exit status: 0 when everything succeeded, 3 when fmi2Instantiate returned NULL, 4 on an
   FMI call that failed, 2 on a usage error. The logger prints every message on stderr. */

#define _GNU_SOURCE
#include <stdarg.h>
#include <string.h>

#include "fmi2Functions.h"

#define HOST_NAME "fmu_host"
#define HOST_VR fmi2ValueReference
#include "host_common.h"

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

static fmi2Component comps[MAXI];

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

int main(int argc, char **argv) {
    void *lib = open_host(argc, argv, "fmu_host BINARY RESOURCE_URI GUID SPEC OUT");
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
    int status = run_instances();
    if (status == 0) status = write_outputs(argv[5]);
    if (status != 0) return status;
    for (int i = 0; i < n_inst; i++) CHECK(F.Terminate(comps[i]), "fmi2Terminate");
    if (do_free)
        for (int i = 0; i < n_inst; i++) F.FreeInstance(comps[i]);
    return 0;
}
