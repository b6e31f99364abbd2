/* Error-state EKF of the ballbot; see ekf.h and docs/observer.md ("Minimum-variance observer"). */
#include "ekf.h"

#include <math.h>
#include <string.h>

#include "error_state.h"
#include "matn.h"
#include "vec3.h"

#define N BB_EKF_N
#define NX BB_NX(3)
#define MAX_M 12 /* measurement rows: gyro, acc, mag, enc */
#define DIST_STEP 1e-3 /* N.m, step of the central difference in the body torque (f is nearly affine in it) */

/* G (n x n) = X diag(d) X^T for X n x k (tx: X is stored transposed, k x n) */
static void weighted_gram(const double *X, int tx, const double *d, int n, int k, double *G)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int l = 0; l < k; l++) {
                double xi = tx ? X[l * n + i] : X[i * k + l], xj = tx ? X[l * n + j] : X[j * k + l];
                s += xi * d[l] * xj;
            }
            G[i * n + j] = s;
        }
}

/* the filter's error state (ekf.h): theta_b, then omega_b, omega_s and the wheel angles */
static const bb_es_layout ERR = {BB_X_RB, 3, {BB_X_WB, BB_X_WS, BB_X_PHI}, {3, 3, 3}};

int bb_ekf_predict(const bb_model *m, const bb_ekf_params *e, double *x, double P[N * N], const double tau[3],
                   const double tau_dist[3], double h, double h_int, long max_substeps)
{
    /* x^- = f(x^+, tau, tau_dist, h): the model core's step; F = df/d(delta) and G = df/d(tau_dist)
     * by central differences of f; P^- = F P F^T + G diag(var_dist) G^T + Q,
     * Q = h/2 (F Qc F^T + Qc) (trapezoid of the integral of F Qc F^T), Qc = diag(0, q_b I, q_s I, 0) */
    double xn[NX], xp[NX], xm[NX], F[N * N], Gd[N * 3], d[N], FP[N * N], Q[N * N], Qd[N * N], Qc[N] = {0};
    const bb_es_step st = {h, h_int, max_substeps};
    int status;
    memcpy(xn, x, sizeof xn);
    status = bb_advance(m, xn, tau, tau_dist, h, h_int, max_substeps);
    for (int j = 0; j < N && !(status & ~BB_ST_SATURATED); j++) {
        memset(d, 0, sizeof d);
        d[j] = 1.0;
        bb_es_retract(&ERR, x, NX, d, e->eps, xp);
        bb_es_retract(&ERR, x, NX, d, -e->eps, xm);
        status |= bb_es_jacobian_column(m, &ERR, &st, xp, xm, tau, tau, tau_dist, tau_dist, e->eps, j, N, F);
    }
    for (int j = 0; j < 3 && !(status & ~BB_ST_SATURATED); j++) {
        double tp[3], tm[3];
        memcpy(tp, tau_dist, sizeof tp);
        memcpy(tm, tau_dist, sizeof tm);
        tp[j] += DIST_STEP, tm[j] -= DIST_STEP;
        memcpy(xp, x, sizeof xp);
        memcpy(xm, x, sizeof xm);
        status |= bb_es_jacobian_column(m, &ERR, &st, xp, xm, tau, tau, tp, tm, DIST_STEP, j, 3, Gd);
    }
    if (status & ~BB_ST_SATURATED) return status;
    for (int i = 0; i < 3; i++) Qc[3 + i] = e->q_omega_b, Qc[6 + i] = e->q_omega_s;
    mul(F, 0, P, 0, N, N, N, FP);
    mul(FP, 0, F, 1, N, N, N, P);
    weighted_gram(F, 0, Qc, N, N, Q);
    weighted_gram(Gd, 0, e->var_dist, N, 3, Qd);
    for (int i = 0; i < N * N; i++) P[i] += 0.5 * h * (Q[i] + (i % (N + 1) == 0 ? Qc[i / (N + 1)] : 0.0)) + Qd[i];
    symmetrize(P, N);
    memcpy(x, xn, sizeof xn);
    return status;
}

/* the measurement rows: their innovations nu = y - h(x^), Jacobians H = dh/d(delta) and variances.
 * h(x) = (R^T omega_b, R^T v_acc, R^T v_mag, phi): with R = exp(theta~) R^, R^T u = R^T u + R^T u~ theta
 * to first order (the gyroscope (6-3), the normalised accelerometer (6-5) and magnetometer (6-6)).
 * Rounded encoders (quantum q > 0) give a row when their count n = enc/q changed since the last
 * sample: the wheel then crossed the cell boundary beta = enc - s q/2 (s the sign of the change)
 * within the last period, so beta = phi - s u, u uniform on [0, d]: d = |phi_dot| h below q, and q once
 * the wheel turns a cell a sample or the count moved by two or more. The row is
 * beta = phi - s d(x)/2 + noise of variance d^2/12 + var_enc; while d < q it depends on the rates
 * through phi_dot = A (omega_s - omega_b), A = (r_s/r_w) W^T R^T, whose rotation R^T = R^^T exp(-theta~)
 * gives d phi_dot/d theta = A w~, w = omega_s - omega_b. Between changes the reading is the same cell
 * again (its error a constant or a sawtooth, not new noise) and gives no row; with enc_prev NULL (the
 * first sample) each encoder gives its cell, enc with variance q^2/12 + var_enc. */
static int rows(const bb_model *mdl, const bb_ekf_params *e, const double *x, const double gyro[3], const double acc[3],
                const double mag[3], const double enc[3], const double *enc_prev, double h, double *nu, double *H,
                double *var, int *status)
{
    const double *R = x + BB_X_RB;
    const double *u[3] = {x + BB_X_WB, e->v_acc, e->v_mag}, *y[3] = {gyro, acc, mag};
    const double vars[3] = {e->var_gyro, e->var_acc, e->var_mag};
    const double q = e->enc_quantum;
    int m = 0;
    for (int s = 0; s < 3; s++) {
        double ny = s == 0 ? 1.0 : norm(y[s]); /* acc and mag are directions */
        if (!(ny > 0.0)) {
            *status |= s == 1 ? BB_EKF_NO_ACC : BB_EKF_NO_MAG;
            continue;
        }
        double Uh[9], RtU[9], p[3];
        hat(u[s], Uh);
        mat_t_vec(R, u[s], p);
        mul3t(R, 1, Uh, 0, RtU);
        for (int i = 0; i < 3; i++, m++) {
            double *Hr = H + m * N;
            memset(Hr, 0, sizeof(double) * N);
            for (int j = 0; j < 3; j++) {
                Hr[j] = RtU[3 * i + j];
                if (s == 0) Hr[3 + j] = R[3 * j + i]; /* d(R^T omega_b)/d omega_b = R^T */
            }
            nu[m] = y[s][i] / ny - p[i];
            var[m] = vars[s];
        }
    }
    const int counts = q > 0.0 && enc_prev != NULL; /* rows at count changes (else every reading, or the cells) */
    double rate[3], A[9], Aw[9];
    if (counts) {
        double w[3], W[9];
        for (int i = 0; i < 3; i++) w[i] = x[BB_X_WS + i] - x[BB_X_WB + i];
        for (int j = 0; j < 3; j++) { /* A e_j: the rates are linear in omega_s - omega_b */
            double ej[3] = {j == 0, j == 1, j == 2}, zero[3] = {0.0, 0.0, 0.0}, col[3];
            bb_encoder_rates(mdl, R, ej, zero, col);
            for (int i = 0; i < 3; i++) A[3 * i + j] = col[i];
        }
        hat(w, W);
        mul3(A, W, Aw);
        mat_vec(A, w, rate);
    }
    for (int i = 0; i < 3; i++) {
        double *Hr = H + m * N, v = e->var_enc, z = enc[i], dn = 0.0, s = 0.0, d = q;
        if (counts) {
            dn = nearbyint(enc[i] / q) - nearbyint(enc_prev[i] / q);
            if (dn == 0.0) continue;
            s = dn > 0.0 ? 1.0 : -1.0;
            d = fabs(dn) >= 2.0 ? q : fmin(q, fabs(rate[i]) * h);
            z = enc[i] - 0.5 * s * (q - d); /* the reading beta + s d/2 */
        }
        memset(Hr, 0, sizeof(double) * N);
        Hr[9 + i] = 1.0;
        if (counts && d < q) { /* d(-s |phi_dot| h/2)/d(delta) */
            double k = -0.5 * s * h * (rate[i] < 0.0 ? -1.0 : 1.0);
            for (int j = 0; j < 3; j++) {
                Hr[j] = k * Aw[3 * i + j];
                Hr[3 + j] = -k * A[3 * i + j];
                Hr[6 + j] = k * A[3 * i + j];
            }
        }
        nu[m] = z - x[BB_X_PHI + i];
        var[m] = v + (q > 0.0 ? d * d / 12.0 : 0.0);
        m++;
    }
    return m;
}

int bb_ekf_correct(const bb_model *mdl, const bb_ekf_params *e, double *x, double P[N * N], const double gyro[3],
                   const double acc[3], const double mag[3], const double enc[3], const double *enc_prev, double h,
                   double *nis, int *nis_dof)
{
    /* S = H P H^T + Rv, K = P H^T S^-1, delta = K nu, x <- x (+) delta,
     * P <- J ((I - K H) P (I - K H)^T + K Rv K^T) J^T  (Joseph form), J = I + theta~/2 on the
     * attitude block (the reset of the error to the new estimate), NIS = nu^T S^-1 nu; its degrees of
     * freedom are the rows less one per direction (acc, mag): a normalised reading has no noise along itself */
    double nu[MAX_M], H[MAX_M * N], var[MAX_M], PHt[N * MAX_M], S[MAX_M * MAX_M], L[MAX_M * MAX_M];
    double Kt[MAX_M * N], delta[N], A[N * N], AP[N * N], Pn[N * N], w[MAX_M], J[N * N], th[9];
    int status = 0;
    int m = rows(mdl, e, x, gyro, acc, mag, enc, enc_prev, h, nu, H, var, &status);
    *nis_dof = m - !(status & BB_EKF_NO_ACC) - !(status & BB_EKF_NO_MAG);
    mul(P, 0, H, 1, N, N, m, PHt);
    mul(H, 0, PHt, 0, m, N, m, S);
    for (int i = 0; i < m; i++) S[i * m + i] += var[i];
    if (!cholesky(S, m, L)) return status | BB_EKF_NOT_PD;
    for (int i = 0; i < m; i++)
        for (int j = 0; j < N; j++) Kt[i * N + j] = PHt[j * m + i];
    chol_solve(L, m, Kt, N); /* K^T = S^-1 (P H^T)^T */
    memcpy(w, nu, sizeof(double) * (size_t)m);
    chol_solve(L, m, w, 1);
    *nis = 0.0;
    for (int i = 0; i < m; i++) *nis += nu[i] * w[i];
    mul(Kt, 1, nu, 0, N, m, 1, delta);
    mul(Kt, 1, H, 0, N, m, N, A);
    for (int i = 0; i < N * N; i++) A[i] = (i % (N + 1) == 0 ? 1.0 : 0.0) - A[i];
    mul(A, 0, P, 0, N, N, N, AP);
    mul(AP, 0, A, 1, N, N, N, Pn);
    weighted_gram(Kt, 1, var, N, m, J); /* K Rv K^T */
    for (int i = 0; i < N * N; i++) Pn[i] += J[i];
    memset(J, 0, sizeof J);
    for (int i = 0; i < N; i++) J[i * N + i] = 1.0;
    hat(delta, th);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) J[i * N + j] += 0.5 * th[3 * i + j];
    mul(J, 0, Pn, 0, N, N, N, AP);
    mul(AP, 0, J, 1, N, N, N, Pn);
    symmetrize(Pn, N);
    if (!cholesky(Pn, N, AP)) return status | BB_EKF_NOT_PD;
    memcpy(P, Pn, sizeof Pn);
    double xn[NX];
    bb_es_retract(&ERR, x, NX, delta, 1.0, xn);
    memcpy(x, xn, sizeof xn);
    return status;
}

void bb_ekf_error(const double *x_hat, const double Rb[9], const double wb[3], const double ws[3], double err[9])
{
    /* the true state minus the estimate in the filter's error coordinates: log(R_b R^_b^T), then the rates */
    double xt[NX], d[N];
    memcpy(xt, x_hat, sizeof xt);
    memcpy(xt + BB_X_RB, Rb, 9 * sizeof(double));
    memcpy(xt + BB_X_WB, wb, 3 * sizeof(double));
    memcpy(xt + BB_X_WS, ws, 3 * sizeof(double));
    bb_es_difference(&ERR, xt, x_hat, d);
    memcpy(err, d, 9 * sizeof(double));
}
