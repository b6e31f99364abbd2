/* Attitude from acc/mag and the geometric observers' correction; see geometric_observer.h. */
#include "geometric_observer.h"

#include <math.h>
#include <string.h>

#include "vec3.h"

static const double EYE[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

int bb_triad(const double v_a[3], const double v_m[3], double M[9])
{
    /* a1 = v_a/|v_a|, a2 = v_a x v_m/|.|, a3 = a1 x a2/|.|, M = [a1 a2 a3] (6-12)-(6-15);
     * returns 0 (and M = I, not to be used) for a zero, non-finite or parallel pair */
    double na = norm(v_a), nm = norm(v_m), a1[3], a2[3], a3[3], c[3];
    memcpy(M, EYE, sizeof EYE);
    if (!(na > 0.0 && nm > 0.0) || !(isfinite(na) && isfinite(nm))) return 0;
    for (int i = 0; i < 3; i++) a1[i] = v_a[i] / na;
    cross(v_a, v_m, c);
    double nc = norm(c);
    if (nc < BB_PARALLEL_TOL * na * nm) return 0;
    for (int i = 0; i < 3; i++) a2[i] = c[i] / nc;
    cross(a1, a2, a3);
    double n3 = norm(a3);
    for (int i = 0; i < 3; i++) {
        M[3 * i] = a1[i];
        M[3 * i + 1] = a2[i];
        M[3 * i + 2] = a3[i] / n3;
    }
    return 1;
}

int bb_measured_attitude(const double M0[9], const double acc[3], const double mag[3], double R_y[9])
{
    /* R_y = M(0) M(t)^T (errata to (6-16)); 0 (and R_y = I) when the readings give no triad */
    double M[9];
    memcpy(R_y, EYE, sizeof EYE);
    if (!bb_triad(acc, mag, M)) return 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            R_y[3 * i + j] = M0[3 * i] * M[3 * j] + M0[3 * i + 1] * M[3 * j + 1] + M0[3 * i + 2] * M[3 * j + 2];
    return 1;
}

void bb_observer_correct(const bb_observer_params *g, double *x, const double R_y[9], const double gyro[3],
                         const double enc[3], double h, double diag[BB_OBS_DIAG])
{
    /* one correction over the sample period h (Lie-Trotter splitting after the prediction):
     *   R^  <- exp(-h alpha L2 (R e_R)~) R^                      (R_y in place of R^ when printed)
     *   w_b <- w_b - h (L1 e_w + alpha R^ e_R)        derived;  - h (L1 R^T e_w + e_R) (6-50);  - h L1 e_w (6-25)
     *   w_s <- w_s - h L3 R^ C^-1 L4 e_phi,  phi <- phi - h L4 e_phi (+ h C R^T w_b when printed)   ballbot
     * with e_R of R_e = R_y^T R^, e_w = w_b^ - R_y gyro (6-17), e_phi = phi^ - enc */
    double R[9], w_y[3], e_R[3], e_w[3], e_phi[3] = {0.0, 0.0, 0.0}, Re_R[3], th[3], E[9], t[3], u[3];
    int ballbot = g->kind == 0, printed = g->form == 1;
    double *Rb = x + BB_X_RB, *wb = x + BB_X_WB, *ws = x + BB_X_WS, *phi = x + BB_X_PHI, a = g->alpha;
    memcpy(R, Rb, sizeof R);
    mat_vec(R_y, gyro, w_y);                                           /* (6-17) */
    double phi_R;
    bb_so3_errors(R, R_y, &phi_R, e_R);                                /* R_e = R_y^T R^ (3-34)-(3-36) */
    for (int i = 0; i < 3; i++) {
        e_w[i] = wb[i] - w_y[i];
        if (ballbot) e_phi[i] = phi[i] - enc[i];
    }
    mat_vec(printed ? R_y : R, e_R, Re_R);
    for (int i = 0; i < 3; i++) th[i] = -h * a * g->L2[i] * Re_R[i];
    bb_exp_so3(th, E);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Rb[3 * i + j] = E[3 * i] * R[j] + E[3 * i + 1] * R[3 + j] + E[3 * i + 2] * R[6 + j];
    if (printed && ballbot) {
        mat_t_vec(R, e_w, t);
        for (int i = 0; i < 3; i++) wb[i] -= h * (g->L1[i] * t[i] + e_R[i]);              /* (6-50) */
    } else if (printed) {
        for (int i = 0; i < 3; i++) wb[i] -= h * g->L1[i] * e_w[i];                       /* (6-25) */
    } else {
        mat_vec(R, e_R, t);
        for (int i = 0; i < 3; i++) wb[i] -= h * (g->L1[i] * e_w[i] + a * t[i]);          /* derived */
    }
    if (ballbot) {
        for (int i = 0; i < 3; i++) u[i] = g->L4[i] * e_phi[i];
        mat_vec(g->C_inv, u, t);
        mat_vec(R, t, u);
        for (int i = 0; i < 3; i++) {
            ws[i] -= h * g->L3[i] * u[i];                                                 /* (6-50) */
            phi[i] -= h * g->L4[i] * e_phi[i];
        }
        if (printed) {              /* (6-50) integrates C R^T w_s, without the body's -w_b */
            mat_t_vec(R, wb, t);
            mat_vec(g->C, t, u);
            for (int i = 0; i < 3; i++) phi[i] += h * u[i];
        }
    }
    memcpy(diag, e_R, sizeof e_R);
    memcpy(diag + 3, e_w, sizeof e_w);
    memcpy(diag + 6, e_phi, sizeof e_phi);
    diag[9] = a * phi_R + 0.5 * (e_w[0] * e_w[0] + e_w[1] * e_w[1] + e_w[2] * e_w[2]) +
              0.5 * (e_phi[0] * e_phi[0] + e_phi[1] * e_phi[1] + e_phi[2] * e_phi[2]);
    diag[10] = atan2(norm(e_R), 1.0 - phi_R);          /* angle of R_e: sin and cos from e_R and phi */
}

static int inverse3(const double A[9], double out[9])
{
    /* columns of A^-1 by solving A x = e_j */
    double x[3];
    for (int j = 0; j < 3; j++) {
        double e[3] = {j == 0, j == 1, j == 2};
        if (!bb_solve3(A, e, x)) return 0;
        for (int i = 0; i < 3; i++) out[3 * i + j] = x[i];
    }
    for (int i = 0; i < 9; i++)
        if (!isfinite(out[i])) return 0;
    return 1;
}

int bb_observer_setup(const bb_model *m, const double acc_cal[3], const double mag_cal[3], bb_observer_params *g)
{
    double k = m->r_s / m->r_w;
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) g->C[3 * j + i] = k * m->W[3 * i + j]; /* C = (r_s/r_w) W^T (errata to 6-9) */
    if (!bb_triad(acc_cal, mag_cal, g->M0)) return -1; /* M(0) of (6-16) */
    return inverse3(g->C, g->C_inv);
}

void bb_observer_reset(const double theta_hat0[3], double *x, double R_y[9], int32_t flags[BB_OBS_NFLAGS])
{
    memset(x, 0, BB_NX(3) * sizeof(double));
    memcpy(x + BB_X_RS, EYE, sizeof EYE);
    bb_rot_from_theta(theta_hat0, x + BB_X_RB);
    memcpy(R_y, EYE, sizeof EYE);
    for (int i = 0; i < BB_OBS_NFLAGS; i++) flags[i] = 0;
}

int bb_observer_update(const bb_model *m, const bb_observer_params *g, double *x, double R_y[9],
                       int32_t flags[BB_OBS_NFLAGS], const double gyro[3], const double acc[3], const double mag[3],
                       const double enc[3], const double tau[3], const double tau_dist[3], double h,
                       double diag[BB_OBS_DIAG])
{
    if (flags[BB_OBS_STARTED]) { /* prediction with the observer's model */
        int st = bb_advance(m, x, tau, tau_dist, h, g->h_int, g->max_substeps);
        if (st & (BB_ST_TAU_NONFINITE | BB_ST_DIST_NONFINITE | BB_ST_STATE_NONFINITE | BB_ST_TOO_MANY_SUBSTEPS))
            return st;
    }
    flags[BB_OBS_STARTED] = 1;
    double R[9];
    int ok = bb_measured_attitude(g->M0, acc, mag, R), first = !flags[BB_OBS_CORRECTING];
    flags[BB_OBS_CORRECTING] = 1;
    flags[BB_OBS_FALLBACK] = !ok;
    if (ok) {
        memcpy(R_y, R, sizeof R);
        if (first && g->init_from_measurement) {
            memcpy(x + BB_X_RB, R, sizeof R);
            mat_vec(R, gyro, x + BB_X_WB); /* (6-17) */
            if (g->kind == 0) memcpy(x + BB_X_PHI, enc, 3 * sizeof(double));
        }
    }
    bb_observer_correct(g, x, R_y, gyro, enc, h, diag);
    return 0;
}
