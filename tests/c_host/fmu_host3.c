/* fmu_host3.c: a minimal FMI 3.0 co-simulation host in C, with no Python in the process: the
   FMI 3.0 twin of fmu_host.c (the same SPEC and OUT formats, host_common.h).

   Usage: fmu_host3 BINARY RESOURCE_PATH TOKEN SPEC OUT

   BINARY is an extracted FMU's binaries/x86_64-linux/<modelIdentifier>.so, RESOURCE_PATH its
   resources folder (a path ending in '/', as FMI 3.0 passes it), TOKEN its instantiationToken.
   Exit status: 0 when everything succeeded, 3 when fmi3InstantiateCoSimulation returned NULL,
   4 on an FMI call that failed, 2 on a usage error. The logger prints every message on stderr. */

#define _GNU_SOURCE
#include <string.h>

#include "fmi3Functions.h"

#define HOST_NAME "fmu_host3"
#define HOST_VR fmi3ValueReference
#include "host_common.h"

static struct {
    fmi3InstantiateCoSimulationTYPE *Instantiate;
    fmi3FreeInstanceTYPE *FreeInstance;
    fmi3EnterInitializationModeTYPE *EnterInit;
    fmi3ExitInitializationModeTYPE *ExitInit;
    fmi3TerminateTYPE *Terminate;
    fmi3SetFloat64TYPE *SetReal;
    fmi3GetFloat64TYPE *GetReal;
    fmi3DoStepTYPE *DoStep;
    fmi3GetFMUStateTYPE *GetFMUstate;
    fmi3SetFMUStateTYPE *SetFMUstate;
    fmi3FreeFMUStateTYPE *FreeFMUstate;
    fmi3SerializedFMUStateSizeTYPE *SerializedSize;
    fmi3SerializeFMUStateTYPE *Serialize;
    fmi3DeserializeFMUStateTYPE *DeSerialize;
} F;

static fmi3Instance comps[MAXI];

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    fprintf(stderr, "[%s status=%d %s] %s\n", env ? (const char *)env : "", (int)status, category ? category : "",
            message ? message : "");
}

static int state_round_trip(int i) {
    fmi3Instance c = comps[i];
    fmi3FMUState s = NULL, back = NULL;
    size_t size = 0;
    CHECK(F.GetFMUstate(c, &s), "fmi3GetFMUState");
    CHECK(F.SerializedSize(c, s, &size), "fmi3SerializedFMUStateSize");
    fmi3Byte *bytes = malloc(size ? size : 1);
    CHECK(F.Serialize(c, s, bytes, size), "fmi3SerializeFMUState");
    CHECK(F.DeSerialize(c, bytes, size, &back), "fmi3DeserializeFMUState");
    free(bytes);
    CHECK(F.SetFMUstate(c, back), "fmi3SetFMUState");
    CHECK(F.FreeFMUstate(c, &back), "fmi3FreeFMUState");
    CHECK(F.FreeFMUstate(c, &s), "fmi3FreeFMUState");
    return 0;
}

static int run_instance(int i) {
    fmi3Instance c = comps[i];
    for (int k = 0; k < steps; k++) {
        double t = k * h;
        if (with_state && k == steps / 2 && state_round_trip(i) != 0) return 4;
        fmi3Boolean event = fmi3True, terminate = fmi3True, early = fmi3True; /* the FMU must write them */
        fmi3Float64 last = -1.0;
        if (n_in > 0)
            CHECK(F.SetReal(c, vr_in, (size_t)n_in, inputs + (size_t)k * n_in, (size_t)n_in), "fmi3SetFloat64");
        CHECK(F.GetReal(c, vr_out, (size_t)n_out, outputs + ((size_t)i * steps + k) * n_out, (size_t)n_out),
              "fmi3GetFloat64");
        CHECK(F.DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last), "fmi3DoStep");
        if (event || terminate || early || last != t + h) {
            fprintf(stderr, "fmu_host3: fmi3DoStep(%.17g, %.17g) wrote eventHandlingNeeded=%d terminateSimulation=%d "
                    "earlyReturn=%d lastSuccessfulTime=%.17g (instance %d)\n", t, h, event, terminate, early, last, i);
            return 4;
        }
    }
    return 0;
}

int main(int argc, char **argv) {
    void *lib = open_host(argc, argv, "fmu_host3 BINARY RESOURCE_PATH TOKEN SPEC OUT");
    *(void **)&F.Instantiate = load(lib, "fmi3InstantiateCoSimulation");
    *(void **)&F.FreeInstance = load(lib, "fmi3FreeInstance");
    *(void **)&F.EnterInit = load(lib, "fmi3EnterInitializationMode");
    *(void **)&F.ExitInit = load(lib, "fmi3ExitInitializationMode");
    *(void **)&F.Terminate = load(lib, "fmi3Terminate");
    *(void **)&F.SetReal = load(lib, "fmi3SetFloat64");
    *(void **)&F.GetReal = load(lib, "fmi3GetFloat64");
    *(void **)&F.DoStep = load(lib, "fmi3DoStep");
    *(void **)&F.GetFMUstate = load(lib, "fmi3GetFMUState");
    *(void **)&F.SetFMUstate = load(lib, "fmi3SetFMUState");
    *(void **)&F.FreeFMUstate = load(lib, "fmi3FreeFMUState");
    *(void **)&F.SerializedSize = load(lib, "fmi3SerializedFMUStateSize");
    *(void **)&F.Serialize = load(lib, "fmi3SerializeFMUState");
    *(void **)&F.DeSerialize = load(lib, "fmi3DeserializeFMUState");

    static char names[MAXI][32];
    for (int i = 0; i < n_inst; i++) {
        snprintf(names[i], sizeof names[i], "inst%d", i);
        comps[i] = F.Instantiate(names[i], argv[3], argv[2], fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                                 names[i], logger, NULL);
        if (comps[i] == NULL) {
            fprintf(stderr, "fmu_host3: fmi3InstantiateCoSimulation returned NULL\n");
            return 3;
        }
        fmi3Instance c = comps[i];
        CHECK(F.EnterInit(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode");
        CHECK(F.ExitInit(c), "fmi3ExitInitializationMode");
    }
    int status = run_instances();
    if (status == 0) status = write_outputs(argv[5]);
    if (status != 0) return status;
    for (int i = 0; i < n_inst; i++) CHECK(F.Terminate(comps[i]), "fmi3Terminate");
    if (do_free)
        for (int i = 0; i < n_inst; i++) F.FreeInstance(comps[i]);
    return 0;
}
