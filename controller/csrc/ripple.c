/* The omni-wheel ripple canceller: the formulation is in ripple.h, the derivation and the
 * choices in docs/ripple.md. */
#include "ripple.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "matn.h"
#include "vec3.h"

static int fail(char *msg, size_t len, const char *name, const char *rule, double v)
{
    if (msg && len) snprintf(msg, len, "parameter '%s' must be %s, got %.17g", name, rule, v);
    return 0;
}

const int bb_ripple_max_harmonics = BB_RIP_MAX_HARMONICS;
const int bb_ripple_max_span = BB_RIP_MAX_SPAN;

int bb_ripple_check(const bb_ripple_params *p, char *msg, size_t len)
{
    struct {
        const char *name;
        double v;
    } pos[] = {{"switches", p->switches},
               {"amplitude_prior", p->amplitude_prior},
               {"memory", p->memory},
               {"highpass", p->highpass},
               {"residual_noise", p->residual_noise}};
    for (size_t k = 0; k < sizeof pos / sizeof pos[0]; k++)
        if (!(pos[k].v > 0.0) || !isfinite(pos[k].v)) return fail(msg, len, pos[k].name, "> 0 and finite", pos[k].v);
    if (!(p->tau_max >= 0.0) || !isfinite(p->tau_max)) return fail(msg, len, "tau_max", ">= 0 and finite", p->tau_max);
    if (!(p->threshold >= 0.0) || !isfinite(p->threshold))
        return fail(msg, len, "threshold", ">= 0 and finite", p->threshold);
    char rule[32];
    if (p->harmonics < 1 || p->harmonics > BB_RIP_MAX_HARMONICS) {
        snprintf(rule, sizeof rule, "1 or %d", BB_RIP_MAX_HARMONICS);   /* the two there are */
        return fail(msg, len, "harmonics", rule, p->harmonics);
    }
    if (p->span < 1 || p->span > BB_RIP_MAX_SPAN) {
        snprintf(rule, sizeof rule, "an integer in [1, %d]", BB_RIP_MAX_SPAN);
        return fail(msg, len, "span", rule, p->span);
    }
    return 1;
}

int bb_ripple_coefficients(const bb_ripple_params *p, int n) { return 2 * n * p->harmonics; }

/* the ripple's coefficients and, after them, the friction's the model does not know: per inertial
 * axis i, D_c1 sat(w_s - w_b)_i, D_v1 (w_s - w_b)_i, D_c2 sat(w_s)_i, D_v2 w_s_i (4-53, errata) */
#define N_FRICTION 12
static int n_theta(const bb_ripple_params *p, int n) { return bb_ripple_coefficients(p, n) + N_FRICTION; }

/* the state: [0] samples seen (up to 2 span + 1); the readings (encoders, gyro, the observer's
 * body rate: n + 6 a row) and the torque applied after each (n a row), 2 span + 1 rows each,
 * oldest first; theta, its covariance P; the low-passed measurement matrix and measurement
 * (3 x nc, 3) whose differences are the high-passed ones */
static int u_offset(const bb_ripple_params *p, int n) { return 1 + (2 * p->span + 1) * (n + 6); }
static int theta_offset(const bb_ripple_params *p, int n) { return u_offset(p, n) + (2 * p->span + 1) * n; }

size_t bb_ripple_state_size(const bb_ripple_params *p, int n)
{
    int nt = n_theta(p, n);
    return (size_t)(theta_offset(p, n) + nt + nt * nt + 3 * nt + 3);
}

/* the decay of each coefficient over one sample h: they revert to zero (Ornstein-Uhlenbeck,
 * stationary variance amplitude_prior^2, time memory), so that without excitation they return to
 * the prior rather than wind up */
static double decay(const bb_ripple_params *p, double h) { return exp(-h / p->memory); }

void bb_ripple_reset(const bb_ripple_params *p, int n, double *s)
{
    int nt = n_theta(p, n);
    memset(s, 0, sizeof(double) * bb_ripple_state_size(p, n));
    double *P = s + theta_offset(p, n) + nt;
    for (int c = 0; c < nt; c++) P[c * nt + c] = p->amplitude_prior * p->amplitude_prior;
}

/* v = C^+ x, the body-frame rate whose wheel rates are x, C = (r_s / r_w) W^T (least squares for
 * more than three wheels: (1/k) (W W^T)^-1 W x) */
static void from_wheel_rates(const bb_model *m, const double *x, double v[3])
{
    int n = m->n_wheels;
    double WWt[9] = {0.0}, Wx[3] = {0.0, 0.0, 0.0}, k = m->r_s / m->r_w;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < n; j++) {
            Wx[i] += m->W[i * n + j] * x[j] / k;
            for (int q = 0; q < 3; q++) WWt[3 * i + q] += m->W[i * n + j] * m->W[q * n + j];
        }
    bb_solve3(WWt, Wx, v);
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

/* the residual of the sphere's equation of (4-55) at the middle of the window X (2 span + 1
 * readings: encoders, gyro, the observer's body rate) and what explains it, the measurement
 * y = H theta (3 x nc):
 *   rho = M11 a_s + M12 a_b + h1 [+ D_s] - B_s u_bar = B_s r_bar,   B_s = (r_s / r_w) R_b W (4-48),
 * the rates a_b = R_b Omega_dot, a_s = R_b [Omega_dot + Omega x C^+ phi_dot + C^+ phi_dd] as the
 * window's triangle-weighted means (the second difference of the encoders, the difference of the
 * gyro's half-window means; Omega itself the observer's, free of the gyro's bias), u_bar and r_bar
 * the same triangle's means of the applied torque and of the ripple, D_s the friction the model does not know (with its coefficients in theta); the
 * body's equation, with gravity and the disturbance, is not used */
static void measurement(const bb_model *m, const bb_ripple_params *p, const double *X, const double *Ur,
                        const double R_b[9], double h, double y[3], double *H)
{
    int n = m->n_wheels, w = n + 6, span = p->span, nb = 2 * p->harmonics, nc = n * nb, nt = nc + N_FRICTION;
    const double *mid = X + span * w, *last = X + 2 * span * w;
    double ubar[BB_MAX_WHEELS] = {0.0}, Phi[BB_MAX_WHEELS][2 * BB_RIP_MAX_HARMONICS] = {{0.0}}, reg[4];
    for (int i = 0; i < 2 * span; i++) {
        double wt = (span - fabs(i - span + 0.5)) / ((double)span * span);   /* triangle weights, sum 1 */
        for (int j = 0; j < n; j++) {
            ubar[j] += wt * Ur[i * n + j];
            regressors(p, 0.5 * (X[i * w + j] + X[(i + 1) * w + j]), reg);
            for (int k = 0; k < nb; k++) Phi[j][k] += wt * reg[k];
        }
    }
    double T = span * h, phi_d[BB_MAX_WHEELS], phi_dd[BB_MAX_WHEELS], Om_d[3], Om[3];
    for (int j = 0; j < n; j++) {
        phi_d[j] = (last[j] - X[j]) / (2.0 * T);
        phi_dd[j] = (last[j] - 2.0 * mid[j] + X[j]) / (T * T);
    }
    for (int i = 0; i < 3; i++) {
        double before = 0.0, after = 0.0;                 /* trapezoidal means over each half window */
        for (int q = 0; q <= span; q++) {
            double wq = (q == 0 || q == span) ? 0.5 : 1.0;
            before += wq * X[q * w + n + i];
            after += wq * X[(span + q) * w + n + i];
        }
        Om[i] = mid[n + 3 + i];                        /* the observer's: a gyro bias would enter h1 */
        Om_d[i] = (after - before) / (span * T);
    }
    double v[3], vd[3], body_s[3], a_s[3], a_b[3], w_b[3], w_s[3], rel[3];
    from_wheel_rates(m, phi_d, v);
    from_wheel_rates(m, phi_dd, vd);
    cross(Om, v, body_s);
    for (int i = 0; i < 3; i++) body_s[i] += Om_d[i] + vd[i];            /* Omega_dot + Omega x v + vd */
    mat_vec(R_b, body_s, a_s);
    mat_vec(R_b, Om_d, a_b);
    mat_vec(R_b, Om, w_b);
    mat_vec(R_b, v, rel);
    for (int i = 0; i < 3; i++) w_s[i] = w_b[i] + rel[i];
    double m11[3], M12[9], M21[9], M22[9], h1[3], h2[3], Ds[3] = {0.0, 0.0, 0.0}, Db[3], B[6 * BB_MAX_WHEELS];
    bb_mass_blocks(m, R_b, m11, M12, M21, M22);
    bb_bias(m, R_b, w_s, w_b, h1, h2);
    if (p->use_friction) bb_friction(m, w_s, w_b, Ds, Db);
    bb_input_matrix(m, R_b, B);                           /* its first three rows: B_s */
    for (int r = 0; r < 3; r++) {
        y[r] =
            m11[r] * a_s[r] + M12[3 * r] * a_b[0] + M12[3 * r + 1] * a_b[1] + M12[3 * r + 2] * a_b[2] + h1[r] + Ds[r];
        for (int j = 0; j < n; j++) y[r] -= B[r * n + j] * ubar[j];
        for (int c = 0; c < nc; c++) H[r * nt + c] = B[r * n + c / nb] * Phi[c / nb][c % nb];
        double rel_r = w_s[r] - w_b[r], cw = m->coulomb_width, *f = H + r * nt + nc;
        memset(f, 0, N_FRICTION * sizeof(double));
        f[4 * r] = -clip(rel_r / cw, 1.0);               /* y = B_s r - D_s: the friction enters with - */
        f[4 * r + 1] = -rel_r;
        f[4 * r + 2] = -clip(w_s[r] / cw, 1.0);
        f[4 * r + 3] = -w_s[r];
    }
}

/* BB_RIP_INPUT_NONFINITE or BB_RIP_NOT_ROTATION for inputs the canceller cannot use, else 0 */
static int input_problem(int n, const double *tau_cmd, const double *enc, const double gyro[3], const double R_b[9],
                         const double omega_b[3])
{
    for (int j = 0; j < n; j++)
        if (!isfinite(tau_cmd[j]) || !isfinite(enc[j])) return BB_RIP_INPUT_NONFINITE;
    for (int i = 0; i < 9; i++)
        if (!isfinite(R_b[i]) || (i < 3 && !(isfinite(gyro[i]) && isfinite(omega_b[i])))) return BB_RIP_INPUT_NONFINITE;
    return bb_rotation_problem(R_b) ? BB_RIP_NOT_ROTATION : 0;
}

/* the coefficients drift over h: theta <- lambda theta, P <- lambda^2 P + (1 - lambda^2) prior^2 */
static void drift(const bb_ripple_params *p, int nt, double h, double *th, double *P)
{
    double lam = decay(p, h);
    for (int c = 0; c < nt; c++) th[c] *= lam;
    for (int k = 0; k < nt * nt; k++) P[k] *= lam * lam;
    for (int c = 0; c < nt; c++) P[c * nt + c] += (1.0 - lam * lam) * p->amplitude_prior * p->amplitude_prior;
}

/* The Kalman update of (th, P) with the window X's measurement (U the torques applied over it; Hlp
 * and ylp the low-passed measurement, updated). High-pass y and H alike (y - y_lp = (H - H_lp) theta
 * for constant theta): what varies slowly (the model's error, a wheel at rest) carries no
 * information on theta once seen; y_lp and H_lp start at zero, so the first windows' values count
 * (a held wheel's ripple). Then S = H P H^T + sigma^2 I, K = P H^T S^-1. 0, or BB_RIP_NONFINITE. */
static int kalman_update(const bb_model *m, const bb_ripple_params *p, const double *X, const double *U,
                         const double R_b[9], double h, double *Hlp, double *ylp, double *th, double *P)
{
    int nt = n_theta(p, m->n_wheels);
    double y[3], H[3 * (BB_RIP_MAX_COEF + N_FRICTION)], PHt[(BB_RIP_MAX_COEF + N_FRICTION) * 3], S[9], L[9],
        X2[3 * (BB_RIP_MAX_COEF + N_FRICTION)], a = exp(-h / p->highpass);
    measurement(m, p, X, U, R_b, h, y, H);
    for (int k = 0; k < 3 * nt; k++) {
        Hlp[k] = a * Hlp[k] + (1.0 - a) * H[k];
        H[k] -= Hlp[k];
    }
    for (int r = 0; r < 3; r++) {
        ylp[r] = a * ylp[r] + (1.0 - a) * y[r];
        y[r] -= ylp[r];
    }
    mul(P, 0, H, 1, nt, nt, 3, PHt);
    mul(H, 0, PHt, 0, 3, nt, 3, S);
    for (int r = 0; r < 3; r++) S[4 * r] += p->residual_noise * p->residual_noise;
    if (!cholesky(S, 3, L)) return BB_RIP_NONFINITE;
    for (int r = 0; r < 3; r++)                     /* innovation y - H theta */
        for (int c = 0; c < nt; c++) y[r] -= H[r * nt + c] * th[c];
    for (int r = 0; r < 3; r++)                     /* X2 = S^-1 (P H^T)^T (3 x nc) */
        for (int c = 0; c < nt; c++) X2[r * nt + c] = PHt[c * 3 + r];
    chol_solve(L, 3, X2, nt);
    for (int c = 0; c < nt; c++)
        for (int r = 0; r < 3; r++) th[c] += X2[r * nt + c] * y[r];
    for (int i = 0; i < nt; i++)                    /* P <- P - P H^T S^-1 H P */
        for (int k = 0; k < nt; k++) {
            double v = 0.0;
            for (int r = 0; r < 3; r++) v += PHt[i * 3 + r] * X2[r * nt + k];
            P[i * nt + k] -= v;
        }
    symmetrize(P, nt);
    return 0;
}

/* The significant part sig of each harmonic's estimate (of nc coefficients): (a, b) shrunk by
 * max(0, 1 - k^2 / z^2), z^2 = (a, b) P_ab^-1 (a, b)^T its squared distance from zero in posterior
 * standard deviations (k = threshold), so that an estimate within noise of zero is zero */
static void significant(const bb_ripple_params *p, int nc, int nt, const double *th, const double *P, double *sig)
{
    for (int c = 0; c < nc; c += 2) {
        double a = th[c], b = th[c + 1], p11 = P[c * nt + c], p12 = P[c * nt + c + 1], p22 = P[(c + 1) * nt + c + 1],
               det = p11 * p22 - p12 * p12;
        double z2 = det > 0.0 ? (a * a * p22 - 2.0 * a * b * p12 + b * b * p11) / det : 0.0,
               k2 = p->threshold * p->threshold;
        double shrink = z2 > k2 ? 1.0 - k2 / z2 : 0.0;
        sig[c] = shrink * a;
        sig[c + 1] = shrink * b;
    }
}

/* The feedforward at the wheel angle phi_next in the middle of the next sample (prev: the last
 * readings, NULL before the second sample): tau and out (ripple torque, A_h, psi_h per wheel) */
static void feedforward(const bb_ripple_params *p, int n, const double *sig, const double *tau_cmd, const double *enc,
                        const double *prev, double *tau, double *out)
{
    int nb = 2 * p->harmonics;
    for (int j = 0; j < n; j++) {
        double phi = prev ? enc[j] + 0.5 * (enc[j] - prev[j]) : enc[j], reg[4], r = 0.0;
        regressors(p, phi, reg);
        for (int k = 0; k < nb; k++) r += sig[j * nb + k] * reg[k];
        tau[j] = p->cancel ? tau_cmd[j] - r : tau_cmd[j];
        out[j] = r;
        for (int hm = 0; hm < BB_RIP_MAX_HARMONICS; hm++) {
            double a = hm < p->harmonics ? sig[j * nb + 2 * hm] : 0.0,
                   b = hm < p->harmonics ? sig[j * nb + 2 * hm + 1] : 0.0;
            out[(1 + 2 * hm) * n + j] = hypot(a, b);                            /* A_h */
            out[(2 + 2 * hm) * n + j] = atan2(b, a);                            /* psi_h */
        }
    }
}

int bb_ripple_update(const bb_model *m, const bb_ripple_params *p, double *s, const double *tau_cmd, const double *enc,
                     const double gyro[3], const double R_b[9], const double omega_b[3], double h, double *tau,
                     double *out)
{
    int n = m->n_wheels, w = n + 6, nc = bb_ripple_coefficients(p, n), nt = nc + N_FRICTION, rows = 2 * p->span + 1;
    int problem = input_problem(n, tau_cmd, enc, gyro, R_b, omega_b);
    if (problem) return problem;

    double *E = s + 1, *U = s + u_offset(p, n), *th = s + theta_offset(p, n), *P = th + nt;
    double th1[BB_RIP_MAX_COEF + N_FRICTION], P1[(BB_RIP_MAX_COEF + N_FRICTION) * (BB_RIP_MAX_COEF + N_FRICTION)];
    memcpy(th1, th, sizeof(double) * (size_t)nt);
    memcpy(P1, P, sizeof(double) * (size_t)(nt * nt));
    int seen = (int)s[0];
    drift(p, nt, h, th1, P1);

    /* the window of readings with this one last (the oldest row drops out once it is full) */
    double X[(2 * BB_RIP_MAX_SPAN + 1) * (BB_MAX_WHEELS + 6)];
    int have = seen < rows ? seen : rows - 1;           /* rows kept from before */
    memcpy(X, E + (seen < rows ? 0 : w), sizeof(double) * (size_t)(have * w));
    memcpy(X + have * w, enc, sizeof(double) * (size_t)n);
    memcpy(X + have * w + n, gyro, 3 * sizeof(double));
    memcpy(X + have * w + n + 3, omega_b, 3 * sizeof(double));
    if (have + 1 == rows &&
        kalman_update(m, p, X, U + (seen < rows ? 0 : n), R_b, h, P + nt * nt, P + nt * nt + 3 * nt, th1, P1))
        return BB_RIP_NONFINITE;
    for (int c = 0; c < nt; c++)
        if (!isfinite(th1[c])) return BB_RIP_NONFINITE;

    double sig[BB_RIP_MAX_COEF], out_tau[BB_MAX_WHEELS];
    significant(p, nc, nt, th1, P1, sig);
    feedforward(p, n, sig, tau_cmd, enc, have > 0 ? X + (have - 1) * w : NULL, out_tau, out);

    /* commit: the history (oldest row dropped once full), theta, P */
    memcpy(E, X, sizeof(double) * (size_t)((have + 1) * w));
    if (seen >= rows) memmove(U, U + n, sizeof(double) * (size_t)((rows - 1) * n));
    for (int j = 0; j < n; j++) U[have * n + j] = clip(out_tau[j], p->tau_max);
    memcpy(th, th1, sizeof(double) * (size_t)nt);
    memcpy(P, P1, sizeof(double) * (size_t)(nt * nt));
    s[0] = have + 1;
    memcpy(tau, out_tau, sizeof(double) * (size_t)n);
    return 0;
}
