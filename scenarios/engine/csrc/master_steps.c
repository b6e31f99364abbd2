/* The inner loop of the fixed-step master (scenarios/engine/master.py): for a run of steps, each
 * component's inputs copied from the outputs it is connected to and set, its doStep, its outputs
 * read, in Gauss-Seidel order (or Jacobi: every input written before any step), each component
 * at its own period; through the FMUs' own fmi2 functions, so that no Python runs per call.
 * The master keeps the recording, stop conditions, progress and signals between calls. */
#include <stddef.h>
#include <stdint.h>

#include "ballbot.h"

typedef int (*get_real_fn)(void *, const uint32_t *, size_t, double *);
typedef int (*set_real_fn)(void *, const uint32_t *, size_t, const double *);
typedef int (*get_bool_fn)(void *, const uint32_t *, size_t, int32_t *);
typedef int (*set_bool_fn)(void *, const uint32_t *, size_t, const int32_t *);
typedef int (*do_step_fn)(void *, double, double, int32_t);

/* one component: its instance, fmi2 functions, exchanged buffers (the master's ctypes arrays) and
 * its input plan: n_copies (dst kind, dst index, src component, src kind, src index), kind 0 a
 * Real, 1 a Boolean */
typedef struct {
    void *c;
    get_real_fn get_real;
    get_bool_fn get_bool;
    set_real_fn set_real;
    set_bool_fn set_bool;
    do_step_fn do_step;
    const uint32_t *out_rvr, *out_bvr, *in_rvr, *in_bvr;
    double *out_r, *in_r;
    int32_t *out_b, *in_b;
    int32_t n_out_r, n_out_b, n_in_r, n_in_b;
    const int32_t *copies;
    int32_t n_copies, period;
} bb_stepper;

/* what failed: the component, the call (0 fmi2SetReal, 1 fmi2SetBoolean, 2 fmi2DoStep,
 * 3 fmi2GetReal, 4 fmi2GetBoolean) and its status */
typedef struct {
    int32_t component, call, status;
} bb_step_failure;

enum { BB_STEPS_DONE = 0, BB_STEPS_FAILED = 1, BB_STEPS_STOPPED = 2 };

static int write_inputs(bb_stepper *all, bb_stepper *s)
{
    for (int32_t j = 0; j < s->n_copies; j++) {
        const int32_t *c = s->copies + 5 * j;
        const bb_stepper *src = &all[c[2]];
        double x = c[3] == 0 ? src->out_r[c[4]] : (double)src->out_b[c[4]];
        if (c[0] == 0)
            s->in_r[c[1]] = x;
        else
            s->in_b[c[1]] = (int32_t)x;
    }
    if (s->n_in_r) {
        int st = s->set_real(s->c, s->in_rvr, (size_t)s->n_in_r, s->in_r);
        if (st > 1) return (st << 3) | 0;
    }
    if (s->n_in_b) {
        int st = s->set_bool(s->c, s->in_bvr, (size_t)s->n_in_b, s->in_b);
        if (st > 1) return (st << 3) | 1;
    }
    return 0;
}

static int read_outputs(bb_stepper *s)
{
    int st;
    if (s->n_out_r && (st = s->get_real(s->c, s->out_rvr, (size_t)s->n_out_r, s->out_r)) > 1) return (st << 3) | 3;
    if (s->n_out_b && (st = s->get_bool(s->c, s->out_bvr, (size_t)s->n_out_b, s->out_b)) > 1) return (st << 3) | 4;
    return 0;
}

static int step_and_read(bb_stepper *s, double t, double h)
{
    int st = s->do_step(s->c, t, s->period * h, 1);
    return st > 1 ? (st << 3) | 2 : read_outputs(s);
}

/* before the first step: every component's outputs read (write = 0: the values after
 * initialisation), or every component's inputs written from them (write = 1) */
BB_API int bb_master_exchange(bb_stepper *st, int32_t n, int32_t write, bb_step_failure *failure)
{
    for (int32_t i = 0; i < n; i++) {
        int r = write ? write_inputs(st, &st[i]) : read_outputs(&st[i]);
        if (r) return *failure = (bb_step_failure){i, r & 7, r >> 3}, BB_STEPS_FAILED;
    }
    return BB_STEPS_DONE;
}

/* steps k0 .. k0 + count - 1 (t_k = start + k h); before each, the n_pre values at pre_src
 * (kind 0 double, 1 int32) are copied into pre (the continuous outputs at t_k, for the record);
 * after each, a stop flag (stop_kind 0 double, 1 int32; NULL: none) that is non-zero ends the run.
 * Returns BB_STEPS_*, the steps completed in *done and, on failure, what failed. */
BB_API int bb_master_steps(bb_stepper *st, int32_t n, int32_t gauss_seidel, int64_t k0, int64_t count, double start,
                           double h, void *const *pre_src, const int32_t *pre_kind, int32_t n_pre, double *pre,
                           const void *stop, int32_t stop_kind, int64_t *done, bb_step_failure *failure)
{
    *done = 0;
    for (int64_t k = k0; k < k0 + count; k++) {
        double t = start + (double)k * h;
        for (int32_t j = 0; j < n_pre; j++)
            pre[j] = pre_kind[j] == 0 ? *(const double *)pre_src[j] : (double)*(const int32_t *)pre_src[j];
        if (!gauss_seidel)
            for (int32_t i = 0; i < n; i++) {
                if (k % st[i].period) continue;
                int r = write_inputs(st, &st[i]);
                if (r) return *failure = (bb_step_failure){i, r & 7, r >> 3}, BB_STEPS_FAILED;
            }
        for (int32_t i = 0; i < n; i++) {
            if (k % st[i].period) continue;
            int r = gauss_seidel ? write_inputs(st, &st[i]) : 0;
            if (!r) r = step_and_read(&st[i], t, h);
            if (r) return *failure = (bb_step_failure){i, r & 7, r >> 3}, BB_STEPS_FAILED;
        }
        *done += 1;
        if (stop && (stop_kind == 0 ? *(const double *)stop != 0.0 : *(const int32_t *)stop != 0))
            return BB_STEPS_STOPPED;
    }
    return BB_STEPS_DONE;
}
