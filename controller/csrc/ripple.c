/* The omni-wheel ripple canceller: the formulation is in ripple.h, the derivation and the
 * choices in docs/ripple.md. */
#include "ripple.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "matn.h"

static int fail(char *msg, size_t len, const char *name, const char *rule, double v)
{
    if (msg && len) snprintf(msg, len, "parameter '%s' must be %s, got %.17g", name, rule, v);
    return 0;
}

int bb_ripple_check(const bb_ripple_params *p, char *msg, size_t len)
{
    struct { const char *name; double v; } pos[] = {
        {"switches", p->switches},         {"amplitude_prior", p->amplitude_prior}, {"memory", p->memory},
        {"highpass", p->highpass},
        {"residual_noise", p->residual_noise}};
    for (size_t k = 0; k < sizeof pos / sizeof pos[0]; k++)
        if (!(pos[k].v > 0.0) || !isfinite(pos[k].v)) return fail(msg, len, pos[k].name, "> 0 and finite", pos[k].v);
    if (!(p->tau_max >= 0.0) || !isfinite(p->tau_max)) return fail(msg, len, "tau_max", ">= 0 and finite", p->tau_max);
    if (p->harmonics < 1 || p->harmonics > BB_RIP_MAX_HARMONICS)
        return fail(msg, len, "harmonics", "1 or 2", p->harmonics);
    if (p->span < 1 || p->span > BB_RIP_MAX_SPAN) return fail(msg, len, "span", "an integer in [1, 16]", p->span);
    return 1;
}

int bb_ripple_coefficients(const bb_ripple_params *p, int n) { return 2 * n * p->harmonics; }

/* the state: [0] samples seen (up to 2 span + 1), then the encoder history and the torque applied
 * after each reading (2 span + 1 rows of n, oldest first), theta, its covariance P, the low-passed
 * measurement matrix and measurement (n x nc, n) whose differences are the high-passed ones */
static int u_offset(const bb_ripple_params *p, int n) { return 1 + (2 * p->span + 1) * n; }
static int theta_offset(const bb_ripple_params *p, int n) { return 1 + 2 * (2 * p->span + 1) * n; }

size_t bb_ripple_state_size(const bb_ripple_params *p, int n)
{
    int nc = bb_ripple_coefficients(p, n);
    return (size_t)(1 + 2 * (2 * p->span + 1) * n + nc + nc * nc + n * nc + n);
}

/* the decay of each coefficient over one sample h: they revert to zero (Ornstein-Uhlenbeck,
 * stationary variance amplitude_prior^2, time memory), so that without excitation they return to
 * the prior rather than wind up */
static double decay(const bb_ripple_params *p, double h) { return exp(-h / p->memory); }

void bb_ripple_reset(const bb_ripple_params *p, int n, double *s)
{
    int nc = bb_ripple_coefficients(p, n);
    memset(s, 0, sizeof(double) * bb_ripple_state_size(p, n));
    double *P = s + theta_offset(p, n) + nc;
    for (int c = 0; c < nc; c++) P[c * nc + c] = p->amplitude_prior * p->amplitude_prior;
}

/* phi_dd = k W^T [R_b^T (a_s - a_b) - Omega x R_b^T (w_s - w_b)], Omega = R_b^T w_b: the wheel
 * accelerations of the reduced velocities (w_s, w_b) and their rates (a_s, a_b), inertial */
static void wheel_accelerations(const bb_model *m, const double R[9], const double w_b[3], const double w_s[3],
                                const double a_s[3], const double a_b[3], int transport, double *out)
{
    static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    double d[3], db[3], Om[3], c[3], z[3] = {0.0, 0.0, 0.0}, tr[BB_MAX_WHEELS];
    bb_encoder_rates(m, R, a_s, a_b, out);
    if (!transport) return;
    for (int i = 0; i < 3; i++) d[i] = w_s[i] - w_b[i];
    for (int i = 0; i < 3; i++) {
        db[i] = R[i] * d[0] + R[3 + i] * d[1] + R[6 + i] * d[2];          /* R_b^T (w_s - w_b) */
        Om[i] = R[i] * w_b[0] + R[3 + i] * w_b[1] + R[6 + i] * w_b[2];    /* R_b^T w_b */
    }
    c[0] = Om[1] * db[2] - Om[2] * db[1];
    c[1] = Om[2] * db[0] - Om[0] * db[2];
    c[2] = Om[0] * db[1] - Om[1] * db[0];
    bb_encoder_rates(m, I, c, z, tr);                                    /* k W^T (Omega x db) */
    for (int j = 0; j < m->n_wheels; j++) out[j] -= tr[j];
}

/* the regressors of wheel angle phi: sin(h n phi), cos(h n phi) for each harmonic h */
static void regressors(const bb_ripple_params *p, double phi, double *r)
{
    for (int h = 0; h < p->harmonics; h++) {
        r[2 * h] = sin((h + 1) * p->switches * phi);
        r[2 * h + 1] = cos((h + 1) * p->switches * phi);
    }
}

static double clip(double v, double limit) { return limit > 0.0 ? fmin(limit, fmax(-limit, v)) : v; }

int bb_ripple_update(const bb_model *m, const bb_ripple_params *p, double *s, const double *tau_cmd,
                     const double *enc, const double R_b[9], const double w_b[3], const double w_s[3], double h,
                     double *tau, double *out)
{
    int n = m->n_wheels, nb = 2 * p->harmonics, nc = n * nb, span = p->span, rows = 2 * span + 1;
    for (int j = 0; j < n; j++)
        if (!isfinite(tau_cmd[j]) || !isfinite(enc[j])) return BB_RIP_INPUT_NONFINITE;
    for (int i = 0; i < 9; i++)
        if (!isfinite(R_b[i])) return BB_RIP_INPUT_NONFINITE;
    for (int i = 0; i < 3; i++)
        if (!isfinite(w_b[i]) || !isfinite(w_s[i])) return BB_RIP_INPUT_NONFINITE;
    if (bb_rotation_problem(R_b)) return BB_RIP_NOT_ROTATION;

    double *E = s + 1, *U = s + u_offset(p, n), *th = s + theta_offset(p, n), *P = th + nc;
    double th1[BB_RIP_MAX_COEF], P1[BB_RIP_MAX_COEF * BB_RIP_MAX_COEF];
    memcpy(th1, th, sizeof(double) * (size_t)nc);
    memcpy(P1, P, sizeof(double) * (size_t)(nc * nc));
    int seen = (int)s[0];

    /* the coefficients drift: theta <- lambda theta, P <- lambda^2 P + (1 - lambda^2) prior^2 */
    double lam = decay(p, h);
    for (int c = 0; c < nc; c++) th1[c] *= lam;
    for (int k = 0; k < nc * nc; k++) P1[k] *= lam * lam;
    for (int c = 0; c < nc; c++) P1[c * nc + c] += (1.0 - lam * lam) * p->amplitude_prior * p->amplitude_prior;

    /* the measurement once 2 span + 1 readings are known (the oldest row drops out first) */
    double Erow[BB_RIP_MAX_SPAN * 2 + 1][BB_MAX_WHEELS];
    int have = seen < rows ? seen : rows - 1;           /* rows kept from before */
    for (int r = 0; r < have; r++) memcpy(Erow[r], E + (seen < rows ? r : r + 1) * n, sizeof(double) * (size_t)n);
    memcpy(Erow[have], enc, sizeof(double) * (size_t)n);
    if (have + 1 == rows) {
        const double *Ur = U + (seen < rows ? 0 : n);   /* the torque after each of the rows 0 .. 2 span - 1 */
        double ubar[BB_MAX_WHEELS] = {0.0}, Phi[BB_MAX_WHEELS][2 * BB_RIP_MAX_HARMONICS], reg[4];
        memset(Phi, 0, sizeof Phi);
        for (int i = 0; i < 2 * span; i++) {
            double w = (span - fabs(i - span + 0.5)) / ((double)span * span);   /* triangle weights, sum 1 */
            for (int j = 0; j < n; j++) {
                ubar[j] += w * Ur[i * n + j];
                regressors(p, 0.5 * (Erow[i][j] + Erow[i + 1][j]), reg);
                for (int k = 0; k < nb; k++) Phi[j][k] += w * reg[k];
            }
        }
        /* the model's wheel accelerations phi_dd0 + G u from the partition (5-6) of its dynamics,
         * omega_s_dot = f1 + g1 u, omega_b_dot = f2 + g2 u (friction only with use_friction) */
        double f1[3], f2[3], g1[3 * BB_MAX_WHEELS], g2[3 * BB_MAX_WHEELS], f0[BB_MAX_WHEELS],
               G[BB_MAX_WHEELS * BB_MAX_WHEELS], fj[BB_MAX_WHEELS], y[BB_MAX_WHEELS];
        bb_partition(m, R_b, w_s, w_b, p->use_friction, f1, f2, g1, g2);
        wheel_accelerations(m, R_b, w_b, w_s, f1, f2, 1, f0);
        for (int j = 0; j < n; j++) {
            double b_s[3] = {g1[j], g1[n + j], g1[2 * n + j]}, b_b[3] = {g2[j], g2[n + j], g2[2 * n + j]};
            wheel_accelerations(m, R_b, w_b, w_s, b_s, b_b, 0, fj);
            for (int r = 0; r < n; r++) G[r * n + j] = fj[r];
        }
        double mh2 = (span * h) * (span * h);
        for (int r = 0; r < n; r++) {
            y[r] = (Erow[2 * span][r] - 2.0 * Erow[span][r] + Erow[0][r]) / mh2 - f0[r];   /* D2_m / (m h)^2 - phi_dd0 */
            for (int j = 0; j < n; j++) y[r] -= G[r * n + j] * ubar[j];
        }
        /* H = G Phi_bar (n x nc), S = H P H^T + sigma^2 I, K = P H^T S^-1 */
        double H[BB_MAX_WHEELS * BB_RIP_MAX_COEF], PHt[BB_RIP_MAX_COEF * BB_MAX_WHEELS],
               S[BB_MAX_WHEELS * BB_MAX_WHEELS], L[BB_MAX_WHEELS * BB_MAX_WHEELS], X[BB_MAX_WHEELS * BB_RIP_MAX_COEF];
        for (int r = 0; r < n; r++)
            for (int c = 0; c < nc; c++) H[r * nc + c] = G[r * n + c / nb] * Phi[c / nb][c % nb];
        /* high-pass y and H alike (y - y_lp = (H - H_lp) theta for constant theta): what varies
         * slowly (the model's error, a wheel at rest) carries no information on theta */
        double *Hlp = P + nc * nc, *ylp = Hlp + n * nc, a = exp(-h / p->highpass);
        if (seen < rows) {                              /* the first measurement: nothing high-passed yet */
            memcpy(Hlp, H, sizeof(double) * (size_t)(n * nc));
            memcpy(ylp, y, sizeof(double) * (size_t)n);
        }
        for (int k = 0; k < n * nc; k++) {
            Hlp[k] = a * Hlp[k] + (1.0 - a) * H[k];
            H[k] -= Hlp[k];
        }
        for (int r = 0; r < n; r++) {
            ylp[r] = a * ylp[r] + (1.0 - a) * y[r];
            y[r] -= ylp[r];
        }
        mul(P1, 0, H, 1, nc, nc, n, PHt);
        mul(H, 0, PHt, 0, n, nc, n, S);
        for (int r = 0; r < n; r++) S[r * n + r] += p->residual_noise * p->residual_noise;
        if (!cholesky(S, n, L)) return BB_RIP_NONFINITE;
        for (int r = 0; r < n; r++) {                   /* innovation y - H theta */
            for (int c = 0; c < nc; c++) y[r] -= H[r * nc + c] * th1[c];
        }
        for (int r = 0; r < n; r++)                     /* X = S^-1 (P H^T)^T (n x nc) */
            for (int c = 0; c < nc; c++) X[r * nc + c] = PHt[c * n + r];
        chol_solve(L, n, X, nc);
        for (int c = 0; c < nc; c++)
            for (int r = 0; r < n; r++) th1[c] += X[r * nc + c] * y[r];
        for (int a = 0; a < nc; a++)                    /* P <- P - P H^T S^-1 H P */
            for (int b = 0; b < nc; b++) {
                double v = 0.0;
                for (int r = 0; r < n; r++) v += PHt[a * n + r] * X[r * nc + b];
                P1[a * nc + b] -= v;
            }
        symmetrize(P1, nc);
    }
    for (int c = 0; c < nc; c++)
        if (!isfinite(th1[c])) return BB_RIP_NONFINITE;

    /* the feedforward at the wheel angle in the middle of the next sample */
    double out_tau[BB_MAX_WHEELS];
    for (int j = 0; j < n; j++) {
        double phi = have > 0 ? enc[j] + 0.5 * (enc[j] - Erow[have - 1][j]) : enc[j], reg[4], r = 0.0;
        regressors(p, phi, reg);
        for (int k = 0; k < nb; k++) r += th1[j * nb + k] * reg[k];
        out_tau[j] = p->cancel ? tau_cmd[j] - r : tau_cmd[j];
        out[j] = r;
        for (int hm = 0; hm < BB_RIP_MAX_HARMONICS; hm++) {
            double a = hm < p->harmonics ? th1[j * nb + 2 * hm] : 0.0, b = hm < p->harmonics ? th1[j * nb + 2 * hm + 1] : 0.0;
            out[(1 + 2 * hm) * n + j] = hypot(a, b);                            /* A_h */
            out[(2 + 2 * hm) * n + j] = atan2(b, a);                            /* psi_h */
        }
    }

    /* commit: the history (oldest row dropped once full), theta, P */
    for (int r = 0; r <= have; r++) memcpy(E + r * n, Erow[r], sizeof(double) * (size_t)n);
    if (seen >= rows) memmove(U, U + n, sizeof(double) * (size_t)((rows - 1) * n));
    for (int j = 0; j < n; j++) U[have * n + j] = clip(out_tau[j], p->tau_max);
    memcpy(th, th1, sizeof(double) * (size_t)nc);
    memcpy(P, P1, sizeof(double) * (size_t)(nc * nc));
    s[0] = have + 1;
    memcpy(tau, out_tau, sizeof(double) * (size_t)n);
    return 0;
}
