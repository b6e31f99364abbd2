/* The error-state helpers shared by the EKF (observer/csrc/ekf.c) and the trajectory planner
 * (controller/csrc/trajectory.c): retraction, difference and the central-difference Jacobian
 * column of the model core's step; see error_state.h. */
#include "error_state.h"

#include <string.h>

#include "matn.h"

#define ES_MAX (3 + BB_ES_MAX_BLOCKS * BB_MAX_WHEELS)   /* error-state dimension at most */

int bb_es_dim(const bb_es_layout *L)
{
    int n = 3;
    for (int b = 0; b < L->n_blocks; b++) n += L->len[b];
    return n;
}

void bb_es_difference(const bb_es_layout *L, const double *a, const double *b, double *d)
{
    double E[9];
    mul3t(a + L->rot, 0, b + L->rot, 1, E);   /* R_a R_b^T */
    bb_log_so3(E, d);
    int k = 3;
    for (int blk = 0; blk < L->n_blocks; blk++)
        for (int i = 0; i < L->len[blk]; i++, k++) d[k] = a[L->off[blk] + i] - b[L->off[blk] + i];
}

/* R of out <- exp(w~) R of x */
static void rotate(const bb_es_layout *L, const double *x, const double w[3], double *out)
{
    double E[9];
    bb_exp_so3(w, E);
    mul3(E, x + L->rot, out + L->rot);
}

void bb_es_retract(const bb_es_layout *L, const double *x, int nx, const double *d, double s, double *out)
{
    double w[3] = {s * d[0], s * d[1], s * d[2]};
    memcpy(out, x, (size_t)nx * sizeof(double));
    rotate(L, x, w, out);
    int k = 3;
    for (int blk = 0; blk < L->n_blocks; blk++)
        for (int i = 0; i < L->len[blk]; i++, k++) out[L->off[blk] + i] += s * d[k];
}

void bb_es_retract_axis(const bb_es_layout *L, const double *x, int nx, int j, double s, double *out)
{
    memcpy(out, x, (size_t)nx * sizeof(double));
    if (j < 3) {
        double w[3] = {0.0, 0.0, 0.0};
        w[j] = s;
        rotate(L, x, w, out);
        return;
    }
    int blk = 0;
    for (j -= 3; j >= L->len[blk]; blk++) j -= L->len[blk];
    out[L->off[blk] + j] += s;
}

int bb_es_jacobian_column(const bb_model *m, const bb_es_layout *L, const bb_es_step *st, double *xp, double *xm,
                          const double *taup, const double *taum, const double tdp[3], const double tdm[3], double eps,
                          int j, int n, double *J)
{
    double d[ES_MAX];
    int status = bb_advance(m, xp, taup, tdp, st->h, st->h_int, st->max_substeps) |
                 bb_advance(m, xm, taum, tdm, st->h, st->h_int, st->max_substeps);
    bb_es_difference(L, xp, xm, d);
    for (int i = 0, nd = bb_es_dim(L); i < nd; i++) J[i * n + j] = d[i] / (2.0 * eps);
    return status;
}
