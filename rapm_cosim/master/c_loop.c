/* The master's stepping loop (rapm_cosim.master.cosim._loop) over one block of steps, in C.
 *
 * rapm_cosim.master.c_loop compiles this file once per user (a cached shared library) and
 * hands it the plan of a run whose components are all FMI 2.0 FMUs exchanging Real values
 * only: the FMUs' own fmi2SetReal, fmi2DoStep and fmi2GetReal, called in the plan's order
 * with the plan's connections, exactly as the Python loop calls them (same calls, same order,
 * same arithmetic: a converted input is factor * value + offset, compiled without contraction),
 * so the results are the same to the bit. It knows nothing of what the FMUs model.
 *
 * A call that returns a status above fmi2Warning ends the block: the step, the component, the
 * call and the status are returned, the values and the row of that step left as the Python loop
 * leaves them, and the master raises what the Python loop raises.
 */

#include <stddef.h>
#include <string.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*do_step_fn)(void *, double, double, int);

/* one component, in the step order; the layout of rapm_cosim.master.c_loop._Component */
typedef struct {
    void *component;
    set_real_fn set_real;
    get_real_fn get_real;
    do_step_fn do_step;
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

/* the call that failed (rapm_cosim.master.c_loop.CALLS) */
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
    return c->set_real(c->component, c->in_vr, (size_t)c->n_in, c->in_buf);
}

static int get_outputs(const Component *c, double *values) {
    long j;
    int status;
    if (c->n_out == 0) return 0;
    status = c->get_real(c->component, c->out_vr, (size_t)c->n_out, c->out_buf);
    if (status > 1) return status;
    for (j = 0; j < c->n_out; j++) values[c->out_slot[j]] = c->out_buf[j];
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
 * completed steps; failure->call is CALL_NONE when all completed. */
long rapm_cosim_loop(const Component *comps, long n_comps, int gauss_seidel, double t0, double h, long k0,
                     long k1, double *values, long n_values, double *rows, const long *after, long n_after,
                     Failure *failure) {
    long k, i, j, w = 1 + n_values;
    int status;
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
                if ((status = c->do_step(c->component, t, h, 1)) > 1) FAIL(k, i, CALL_STEP, status);
                if ((status = get_outputs(c, values)) > 1) FAIL(k, i, CALL_GET, status);
            }
            for (j = 0; j < n_after; j++) row[after[j] + 1] = values[after[j]];
        } else {
            for (i = 0; i < n_comps; i++)
                if ((status = set_inputs(&comps[i], values)) > 1) FAIL(k, i, CALL_SET, status);
            for (i = 0; i < n_comps; i++)
                if ((status = comps[i].do_step(comps[i].component, t, h, 1)) > 1) FAIL(k, i, CALL_STEP, status);
            for (i = 0; i < n_comps; i++)
                if ((status = get_outputs(&comps[i], values)) > 1) FAIL(k, i, CALL_GET, status);
        }
    }
    (void)j;
    return k1 - k0;
}
