/* host_common.h: what fmu_host.c (FMI 2.0) and fmu_host3.c (FMI 3.0) share, apart from the FMI
   calls: the SPEC file, the instances' inputs and outputs, the threads, the OUT file, the FMU
   binary opened with dlopen and its functions found with dlsym.

   The including file defines HOST_NAME (its name in messages, a string) and HOST_VR (the value
   reference type, an unsigned 32-bit integer in both FMI versions) before including this, and
   defines run_instance(i) (steps instance i, 0 on success, 4 on a failed FMI call).

   SPEC is a text file:

       instances N      number of instances (named inst0 .. inst<N-1>)
       free F           1: free every instance at the end, 0: never
       threads T        1: each instance is stepped by its own thread, 0: all by the main one
       state S          1: halfway, get/serialize/deserialize/set/free the FMU state
       steps K
       step H
       inputs n vr_1 .. vr_n
       outputs m vr_1 .. vr_m
       K lines of n input values

   For each instance and step k (t_k = k H): set the inputs of line k, get the outputs,
   do the step (t_k, H). OUT gets one line per instance and step, "i k y_1 .. y_m" with %.17g. */

#ifndef HOST_COMMON_H
#define HOST_COMMON_H

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>

#define MAXV 64
#define MAXI 16

static int n_inst = 1, do_free = 1, threads = 0, with_state = 0, steps = 0, n_in = 0, n_out = 0;
static double h = 1e-3;
static HOST_VR vr_in[MAXV], vr_out[MAXV];
static double *inputs;        /* steps x n_in */
static double *outputs;       /* n_inst x steps x n_out */
static int failed[MAXI];

static int run_instance(int i);

/* return 4 from the calling function when an FMI call's status is above Warning (1 in FMI 2.0
   and 3.0); ``i`` is the instance */
#define CHECK(call, what)                                                              \
    do {                                                                               \
        int s_ = (int)(call);                                                          \
        if (s_ > 1) {                                                                  \
            fprintf(stderr, HOST_NAME ": %s returned status %d (instance %d)\n", what, \
                    s_, i);                                                            \
            return 4;                                                                  \
        }                                                                              \
    } while (0)

/* the function ``name`` of the FMU binary, or exit 2 */
static void *load(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, HOST_NAME ": %s not found: %s\n", name, dlerror());
        exit(2);
    }
    return p;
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

/* the command line checked (``usage`` on a wrong count), the SPEC (argv[4]) read and the FMU
   binary (argv[1]) opened; exit 2 on any of them failing */
static void *open_host(int argc, char **argv, const char *usage) {
    if (argc != 6) {
        fprintf(stderr, "usage: %s\n", usage);
        exit(2);
    }
    if (!read_spec(argv[4])) {
        fprintf(stderr, HOST_NAME ": cannot read the spec %s\n", argv[4]);
        exit(2);
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, HOST_NAME ": dlopen failed: %s\n", dlerror());
        exit(2);
    }
    return lib;
}

static void *thread_main(void *arg) {
    int i = (int)(long)arg;
    failed[i] = run_instance(i);
    return NULL;
}

/* step every instance (each by its own thread with ``threads``); the first failure's status, or 0 */
static int run_instances(void) {
    if (threads) {
        pthread_t tid[MAXI];
        for (int i = 0; i < n_inst; i++) pthread_create(&tid[i], NULL, thread_main, (void *)(long)i);
        for (int i = 0; i < n_inst; i++) pthread_join(tid[i], NULL);
    } else {
        for (int i = 0; i < n_inst; i++) failed[i] = run_instance(i);
    }
    for (int i = 0; i < n_inst; i++)
        if (failed[i]) return failed[i];
    return 0;
}

/* the outputs of every instance and step into ``path``; 0 on success, 2 if it cannot be written */
static int write_outputs(const char *path) {
    FILE *out = fopen(path, "w");
    if (out == NULL) return 2;
    for (int i = 0; i < n_inst; i++)
        for (int k = 0; k < steps; k++) {
            fprintf(out, "%d %d", i, k);
            for (int j = 0; j < n_out; j++) fprintf(out, " %.17g", outputs[((size_t)i * steps + k) * n_out + j]);
            fputc('\n', out);
        }
    fclose(out);
    return 0;
}

#endif
