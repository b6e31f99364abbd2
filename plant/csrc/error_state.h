/* The Lie-algebra error state of the kernels that linearise the model core's step (the EKF of
 * observer/csrc, the trajectory planner of controller/csrc): a vector holding a rotation R (9,
 * row-major) and vector blocks has the error coordinates
 *
 *   delta = (theta, the differences of the blocks in their order),  R = exp(theta~) R^  (inertial),
 *
 * with the retraction x (+) delta, the difference a (-) b = (log(R_a R_b^T), the blocks' differences)
 * and the central-difference Jacobian column of the step in these coordinates. */
#ifndef BALLBOT_ERROR_STATE_H
#define BALLBOT_ERROR_STATE_H

#include "ballbot.h"

#define BB_ES_MAX_BLOCKS 3

/* where R and the vector blocks stand in a vector (a model-core state, a planned sample) */
typedef struct {
    int rot;                      /* offset of R */
    int n_blocks;                 /* vector blocks after theta, at most BB_ES_MAX_BLOCKS */
    int off[BB_ES_MAX_BLOCKS];    /* offset of each block */
    int len[BB_ES_MAX_BLOCKS];    /* and its length */
} bb_es_layout;

/* the model core's step over one sample: h in internal steps of at most h_int, max_substeps of them */
typedef struct {
    double h, h_int;
    long max_substeps;
} bb_es_step;

/* the dimension of the error state: 3 + the blocks' lengths */
int bb_es_dim(const bb_es_layout *L);
/* d = a (-) b */
void bb_es_difference(const bb_es_layout *L, const double *a, const double *b, double *d);
/* out = x (+) s d for a vector x of nx values: R <- exp(s theta~) R, every block shifted by s d */
void bb_es_retract(const bb_es_layout *L, const double *x, int nx, const double *d, double s, double *out);
/* out = x (+) s e_j: R <- exp(s e_j~) R for j < 3, else the one value of the error state's entry j shifted */
void bb_es_retract_axis(const bb_es_layout *L, const double *x, int nx, int j, double s, double *out);
/* Column j (of n) of the central-difference Jacobian of the step in the error state of L (a layout of
 * the model core's state): J[., j] = (f(xp, taup, tdp) (-) f(xm, taum, tdm)) / (2 eps), xp and xm the
 * perturbed starts (stepped in place), tau the wheel torques and td the body torques of each; the
 * status bits of both steps (bb_advance) */
int bb_es_jacobian_column(const bb_model *m, const bb_es_layout *L, const bb_es_step *st, double *xp, double *xm,
                          const double *taup, const double *taum, const double tdp[3], const double tdm[3], double eps,
                          int j, int n, double *J);

#endif
