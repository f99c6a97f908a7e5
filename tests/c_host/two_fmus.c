/* two_fmus.c: instantiate two FMUs (two binaries) at the same moment from two threads in a
   process without Python, then step each 10 times. Usage:
   two_fmus BINARY1 RESOURCE_URI1 GUID1 BINARY2 RESOURCE_URI2 GUID2
   Exit status 0 when both instantiated and stepped, 3 when an instantiation returned NULL, 4 on
   a failed call, 2 on a usage error. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static pthread_barrier_t barrier;

struct job {
    const char *binary, *uri, *guid;
    int result;
};

static void log_all(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...) {
    (void)env; (void)category;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s status=%d] ", name, (int)status);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void *run(void *arg) {
    struct job *j = arg;
    void *lib = dlopen(j->binary, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) { fprintf(stderr, "%s\n", dlerror()); j->result = 2; return NULL; }
    fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave = (fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode");
    fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
    static fmi2CallbackFunctions cb = {log_all, calloc, free, NULL, NULL};
    pthread_barrier_wait(&barrier);  /* both threads instantiate now */
    fmi2Component c = inst("inst", fmi2CoSimulation, j->guid, j->uri, &cb, fmi2False, fmi2True);
    if (c == NULL) { j->result = 3; return NULL; }
    if (setup(c, fmi2False, 0, 0, fmi2False, 0) > fmi2Warning || enter(c) > fmi2Warning || leave(c) > fmi2Warning) {
        j->result = 4; return NULL;
    }
    for (int k = 0; k < 10; k++)
        if (step(c, k * 1e-3, 1e-3, fmi2True) > fmi2Warning) { j->result = 4; return NULL; }
    j->result = 0;
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 7) { fprintf(stderr, "usage: two_fmus B1 URI1 GUID1 B2 URI2 GUID2\n"); return 2; }
    struct job jobs[2] = {{argv[1], argv[2], argv[3], -1}, {argv[4], argv[5], argv[6], -1}};
    pthread_t t[2];
    pthread_barrier_init(&barrier, NULL, 2);
    for (int i = 0; i < 2; i++) pthread_create(&t[i], NULL, run, &jobs[i]);
    for (int i = 0; i < 2; i++) pthread_join(t[i], NULL);
    return jobs[0].result != 0 ? jobs[0].result : jobs[1].result;
}
