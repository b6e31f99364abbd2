/* The inner loop of the fixed-step master (scenarios/engine/master.py): for a run of steps, each
 * component's inputs copied from the outputs it is connected to and set, its doStep, its outputs
 * read, in Gauss-Seidel order (or Jacobi: every input written before any step), each component
 * at its own period; through the FMUs' own fmi2 functions, so that no Python runs per call; the
 * stop condition checked and the recorded rows written into the master's arrays. The master keeps
 * progress and signals between calls. */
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

enum { BB_STEPS_DONE = 0, BB_STEPS_FAILED = 1, BB_STEPS_STOPPED = 2, BB_STEPS_FULL = 3 };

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

/* what a run watches and records between steps: before each step the n_pre continuous outputs at
 * pre_src (kind 0 double, 1 int32) copied into pre (their values at t_k); after it the stop flag
 * (stop_kind as pre_kind; NULL: none); every `every` steps a row of rows (n_cols values, max_rows
 * rows) at t_k in times: the continuous outputs before the step (pre, into columns pre_col), the
 * n_samp sampled ones after it (samp_src, samp_kind, into columns samp_col); row counts the rows */
typedef struct {
    void *const *pre_src;
    const int32_t *pre_kind, *pre_col;
    int32_t n_pre;
    double *pre;
    const void *stop;
    int32_t stop_kind;
    void *const *samp_src;
    const int32_t *samp_kind, *samp_col;
    int32_t n_samp, n_cols;
    int64_t every, row, max_rows;
    double *rows, *times;
} bb_watch;

static double value_at(const void *src, int32_t kind)
{
    return kind == 0 ? *(const double *)src : (double)*(const int32_t *)src;
}

/* the row of step k (t): the continuous outputs captured before it, the sampled ones now */
static void record_row(bb_watch *w, double t)
{
    double *row = w->rows + w->row * w->n_cols;
    for (int32_t j = 0; j < w->n_pre; j++) row[w->pre_col[j]] = w->pre[j];
    for (int32_t j = 0; j < w->n_samp; j++) row[w->samp_col[j]] = value_at(w->samp_src[j], w->samp_kind[j]);
    w->times[w->row++] = t;
}

/* one macro step k at t: inputs written (Jacobi: all first), each due component stepped and read;
 * 0, or the failure code (st << 3 | call) with *who the component */
static int macro_step(bb_stepper *st, int32_t n, int32_t gauss_seidel, int64_t k, double t, double h, int32_t *who)
{
    for (int32_t i = 0; i < n && !gauss_seidel; i++) {
        int r = k % st[i].period ? 0 : write_inputs(st, &st[i]);
        if (r) return *who = i, r;
    }
    for (int32_t i = 0; i < n; i++) {
        if (k % st[i].period) continue;
        int r = gauss_seidel ? write_inputs(st, &st[i]) : 0;
        if (!r) r = step_and_read(&st[i], t, h);
        if (r) return *who = i, r;
    }
    return 0;
}

/* steps k0 .. k0 + count - 1 (t_k = start + k h), watched and recorded as `w` says. Returns
 * BB_STEPS_*, the steps completed in *done and, on failure, what failed (the continuous outputs at
 * the failing step's start then in w->pre); BB_STEPS_FULL if a row would not fit. */
BB_API int bb_master_steps(bb_stepper *st, int32_t n, int32_t gauss_seidel, int64_t k0, int64_t count, double start,
                           double h, bb_watch *w, int64_t *done, bb_step_failure *failure)
{
    *done = 0;
    for (int64_t k = k0; k < k0 + count; k++) {
        double t = start + (double)k * h;
        for (int32_t j = 0; j < w->n_pre; j++) w->pre[j] = value_at(w->pre_src[j], w->pre_kind[j]);
        int32_t who = 0;
        int r = macro_step(st, n, gauss_seidel, k, t, h, &who);
        if (r) return *failure = (bb_step_failure){who, r & 7, r >> 3}, BB_STEPS_FAILED;
        if (k % w->every == 0) {
            if (w->row >= w->max_rows) return BB_STEPS_FULL;
            record_row(w, t);
        }
        *done += 1;
        if (w->stop && value_at(w->stop, w->stop_kind) != 0.0) return BB_STEPS_STOPPED;
    }
    return BB_STEPS_DONE;
}
