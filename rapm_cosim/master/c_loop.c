/* The master's stepping loop (rapm_cosim.master.cosim._loop) over one block of steps, in C.
 *
 * rapm_cosim.master.c_loop compiles this file once per user (a cached shared library) and
 * hands it the plan of a run whose components are all FMI 2.0 or FMI 3.0 FMUs exchanging Real
 * (Float64) values only: the FMUs' own fmi2SetReal, fmi2DoStep and fmi2GetReal (fmi3SetFloat64,
 * fmi3DoStep and fmi3GetFloat64), called in the plan's order
 * with the plan's connections, exactly as the Python loop calls them (same calls, same order,
 * same arithmetic: a converted input is factor * value + offset, compiled without contraction),
 * so the results are the same to the bit. It knows nothing of what the FMUs model.
 *
 * A call that returns a status above fmi2Warning ends the block: the step, the component, the
 * call and the status are returned, the values and the row of that step left as the Python loop
 * leaves them, and the master raises what the Python loop raises.
 */

#include <stdbool.h>
#include <stddef.h>
#include <string.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*set_float64_fn)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*get_float64_fn)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* one component, in the step order; the layout of rapm_cosim.master.c_loop._Component */
typedef struct {
    void *component;
    void *set_real;           /* fmi2SetReal, or fmi3SetFloat64 */
    void *get_real;           /* fmi2GetReal, or fmi3GetFloat64 */
    void *do_step;            /* fmi2DoStep, or fmi3DoStep */
    long fmi3;                /* 0: FMI 2.0, 1: FMI 3.0 */
    bool *event;              /* FMI 3.0: fmi3DoStep's flags and lastSuccessfulTime, the instance's own */
    bool *terminate;
    bool *early;
    double *last;
    long n_in;
    const unsigned int *in_vr;
    const long *in_src;       /* position in values of each input's source */
    const double *in_factor;  /* NULL: no conversion */
    const double *in_offset;
    long n_out;
    const unsigned int *out_vr;
    const long *out_slot;     /* position in values of each output */
    double *in_buf;           /* n_in values */
    double *out_buf;          /* n_out values */
} Component;

/* the call that failed (rapm_cosim.master.c_loop.CALLS: set, step, get) */
enum { CALL_NONE = 0, CALL_SET = 1, CALL_STEP = 2, CALL_GET = 3 };

typedef struct {
    long step;       /* the step k that failed */
    long component;  /* its position in the step order */
    long call;       /* CALL_* */
    long status;     /* the fmi2Status returned */
} Failure;

static int set_inputs(const Component *c, const double *values) {
    long j;
    if (c->n_in == 0) return 0;
    if (c->in_factor != NULL)
        for (j = 0; j < c->n_in; j++) c->in_buf[j] = c->in_factor[j] * values[c->in_src[j]] + c->in_offset[j];
    else
        for (j = 0; j < c->n_in; j++) c->in_buf[j] = values[c->in_src[j]];
    if (c->fmi3)
        return ((set_float64_fn)c->set_real)(c->component, c->in_vr, (size_t)c->n_in, c->in_buf, (size_t)c->n_in);
    return ((set_real_fn)c->set_real)(c->component, c->in_vr, (size_t)c->n_in, c->in_buf);
}

static int get_outputs(const Component *c, double *values) {
    long j;
    int status;
    if (c->n_out == 0) return 0;
    if (c->fmi3)
        status = ((get_float64_fn)c->get_real)(c->component, c->out_vr, (size_t)c->n_out, c->out_buf,
                                               (size_t)c->n_out);
    else
        status = ((get_real_fn)c->get_real)(c->component, c->out_vr, (size_t)c->n_out, c->out_buf);
    if (status > 1) return status;
    for (j = 0; j < c->n_out; j++) values[c->out_slot[j]] = c->out_buf[j];
    return status;
}

/* the step; FMI 3.0: a step that sets terminateSimulation ends the block as a failure of
 * fmi3DoStep with its status (the master then asks whether it is a terminate request) */
static int do_step(const Component *c, double t, double h, int *stop) {
    int status;
    *stop = 0;
    if (!c->fmi3) return ((do_step_fn)c->do_step)(c->component, t, h, 1);
    status = ((do_step3_fn)c->do_step)(c->component, t, h, true, c->event, c->terminate, c->early, c->last);
    if (status <= 1 && *c->terminate) *stop = 1;
    return status;
}

#define FAIL(k_, i_, call_, status_)                                                                    \
    do {                                                                                                \
        failure->step = (k_);                                                                           \
        failure->component = (i_);                                                                      \
        failure->call = (call_);                                                                        \
        failure->status = (status_);                                                                    \
        return (k_) - k0;                                                                               \
    } while (0)

/* Steps k0 .. k1 - 1 of a run from t0 with step h. `values` (n_values) holds the values at
 * t_k0 and is updated in place; `rows` receives one row (1 + n_values: t_k, then the values at
 * t_k, the `after` positions overwritten by their values after the step, Gauss-Seidel only) per
 * completed step, and the row of a failed step as far as it was made. Returns the number of
 * completed steps; failure->call is CALL_NONE when all completed, or when `*stop_request` became
 * non-zero (a stop request: a signal) after at least one step, which ends the block early. */
long rapm_cosim_loop(const Component *comps, long n_comps, int gauss_seidel, double t0, double h, long k0,
                     long k1, double *values, long n_values, double *rows, const long *after, long n_after,
                     Failure *failure, const volatile int *stop_request) {
    long k, i, j, w = 1 + n_values;
    int status, stop;
    failure->call = CALL_NONE;
    for (k = k0; k < k1; k++) {
        double t = t0 + (double)k * h;
        double *row = rows + (k - k0) * w;
        row[0] = t;
        memcpy(row + 1, values, (size_t)n_values * sizeof(double));
        if (gauss_seidel) {
            for (i = 0; i < n_comps; i++) {
                const Component *c = &comps[i];
                if ((status = set_inputs(c, values)) > 1) FAIL(k, i, CALL_SET, status);
                if ((status = do_step(c, t, h, &stop)) > 1 || stop) FAIL(k, i, CALL_STEP, status);
                if ((status = get_outputs(c, values)) > 1) FAIL(k, i, CALL_GET, status);
            }
            for (j = 0; j < n_after; j++) row[after[j] + 1] = values[after[j]];
        } else {
            for (i = 0; i < n_comps; i++)
                if ((status = set_inputs(&comps[i], values)) > 1) FAIL(k, i, CALL_SET, status);
            for (i = 0; i < n_comps; i++)
                if ((status = do_step(&comps[i], t, h, &stop)) > 1 || stop) FAIL(k, i, CALL_STEP, status);
            for (i = 0; i < n_comps; i++)
                if ((status = get_outputs(&comps[i], values)) > 1) FAIL(k, i, CALL_GET, status);
        }
        if (*stop_request) return k + 1 - k0;
    }
    (void)j;
    return k1 - k0;
}
