/* Trajectory planner (iLQR over the model core's step) and its TVLQR tracker; see trajectory.h
 * and docs/trajectory.md for the formulation. */
#include "trajectory.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "error_state.h"
#include "matn.h"
#include "vec3.h"

#define ND BB_TRAJ_ND
#define NA BB_TRAJ_NA
#define NS BB_TRAJ_NS
#define EPS_X 1e-6             /* central-difference step in the error state (rad, rad/s, m) */
#define EPS_U 1e-4             /* and in the torque (N m); f is nearly affine in it */
#define MU_MIN 1e-9            /* Levenberg-Marquardt regularisation of Q_uu: its floor, ceiling */
#define MU_MAX 1e8
#define LINE_SEARCH 12         /* step lengths 1, 1/2, ... 1/2^11 */

static const double ZERO3[3] = {0.0, 0.0, 0.0};

/* the sample (R_b, omega_b, omega_s, p) of a model-core state x */
static void sample_of(const double *x, double *s)
{
    memcpy(s, x + BB_X_RB, 9 * sizeof(double));
    memcpy(s + 9, x + BB_X_WB, 3 * sizeof(double));
    memcpy(s + 12, x + BB_X_WS, 3 * sizeof(double));
    memcpy(s + 15, x + BB_X_P, 2 * sizeof(double));
}

/* the error state delta (trajectory.h) of a model-core state and of a planned sample */
static const bb_es_layout STATE = {BB_X_RB, 3, {BB_X_WB, BB_X_WS, BB_X_P}, {3, 3, 2}};
static const bb_es_layout SAMPLE = {0, 3, {9, 12, 15}, {3, 3, 2}};

static bb_es_step step_of(const bb_traj_params *pp) { return (bb_es_step){pp->h, pp->h_int, BB_MAX_SUBSTEPS}; }

static int step(const bb_model *m, const bb_traj_params *pp, double *x, const double *u)
{
    return bb_advance(m, x, u, ZERO3, pp->h, pp->h_int, BB_MAX_SUBSTEPS);
}

size_t bb_traj_workspace(int n, int nu)
{
    size_t N = (size_t)n, U = (size_t)nu, nx = (size_t)BB_NX(nu);
    return 2 * (N + 1) * nx + 3 * N * U + N * U * ND + (N + 1) * (size_t)(ND * ND + ND * nu);
}

int bb_traj_check(const bb_traj_params *pp, int nu, char *msg, size_t len)
{
#define BAD(...) return snprintf(msg, len, __VA_ARGS__), 0
    if (nu < 3 || nu > BB_MAX_WHEELS) BAD("the plan needs 3 to %d wheels, got %d", BB_MAX_WHEELS, nu);
    if (!(pp->h > 0.0) || !isfinite(pp->h))
        BAD("parameter 'sample_period' (the plan's step) must be > 0, got %g", pp->h);
    if (!(pp->h_int > 0.0) || !isfinite(pp->h_int)) BAD("parameter 'h_int' must be > 0, got %g", pp->h_int);
    if (!(ceil(pp->h / pp->h_int - 1e-9) <= (double)BB_MAX_SUBSTEPS))
        BAD("parameter 'h_int' (%g s) needs more than %ld steps per sample of %g s", pp->h_int, BB_MAX_SUBSTEPS, pp->h);
    if (pp->n < 1 || pp->n > BB_TRAJ_MAX_N)
        BAD("parameter 'horizon' must give 1 to %d samples of sample_period, got %d", BB_TRAJ_MAX_N, pp->n);
    if (!(pp->lead_in >= 0.0) || !isfinite(pp->lead_in)) BAD("parameter 'lead_in' must be >= 0, got %g", pp->lead_in);
    if (pp->jacobian_stride < 1) BAD("parameter 'jacobian_stride' must be >= 1, got %d", pp->jacobian_stride);
    if (pp->max_iter < 1) BAD("parameter 'max_iter' must be >= 1, got %d", pp->max_iter);
    if (!(pp->tol > 0.0)) BAD("parameter 'tol' must be > 0, got %g", pp->tol);
    if (!(pp->max_tilt > 0.0 && pp->max_tilt < BB_HALF_PI))
        BAD("parameter 'max_tilt' must lie in (0, pi/2) rad, got %g", pp->max_tilt);
    if (!(pp->max_torque > 0.0) || !isfinite(pp->max_torque))
        BAD("parameter 'max_torque' must be > 0, got %g", pp->max_torque);
    const char *names[] = {"q_p", "q_v", "q_w", "w_limit", "k_theta", "k_omega_b", "k_omega_s", "k_p", "k_i", "v_min"};
    const double vals[] = {pp->q_p,       pp->q_v,       pp->q_w, pp->w_limit, pp->k_theta,
                           pp->k_omega_b, pp->k_omega_s, pp->k_p, pp->k_i,     pp->v_min};
    for (int i = 0; i < 10; i++)
        if (!(vals[i] >= 0.0) || !isfinite(vals[i])) BAD("parameter '%s' must be >= 0, got %g", names[i], vals[i]);
    if (!(pp->r > 0.0) || !isfinite(pp->r)) BAD("parameter 'r' must be > 0, got %g", pp->r);
    if (!(pp->k_u > 0.0) || !isfinite(pp->k_u)) BAD("parameter 'k_u' must be > 0, got %g", pp->k_u);
    if (!(pp->tau_sat >= pp->max_torque) || !isfinite(pp->tau_sat))
        BAD("parameter 'tau_sat' must be finite and >= max_torque (%g N.m), got %g", pp->max_torque, pp->tau_sat);
#undef BAD
    return 1;
}

void bb_traj_reference(const bb_traj_params *pp, const double p0[2], double t, double out[4])
{
    double path[BB_REF_OUT];
    bb_reference_value(&pp->path, t, path);
    double s = 1.0, ds = 0.0;
    if (t < pp->lead_in) {                 /* s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / T */
        double tau = t / pp->lead_in;
        s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / pp->lead_in;
    }
    for (int i = 0; i < 2; i++) {
        out[i] = p0[i] + s * (path[i] - p0[i]);
        out[2 + i] = ds * (path[i] - p0[i]) + s * path[2 + i];
    }
}

/* the ball-velocity map v = J_v omega_s (2 x 3) of the model core */
static void velocity_map(const bb_model *m, double Jv[6])
{
    for (int j = 0; j < 3; j++) {
        double e[3] = {0.0, 0.0, 0.0}, v[2];
        e[j] = 1.0;
        bb_ball_velocity(m, e, v);
        Jv[j] = v[0];
        Jv[3 + j] = v[1];
    }
}

/* The planning cost of a sample and its Gauss-Newton derivatives in (delta, u) (lx, lxx, lu,
 * luu diagonal; NULL for the value only):
 *   l = 1/2 [q_p |p - p_r|^2 + q_v |v - v_r|^2 + q_w |omega_b|^2 + r |u|^2 + w (sin(tilt) - sin(max_tilt))_+^2],
 * with sin(tilt) = |b3_xy| and d b3 = theta x b3 (the torque limit is kept by the rollouts' clipping). */
static double cost(const bb_model *m, const bb_traj_params *pp, const double *Jv, const double *x, const double *u,
                   int nu, const double ref[4], double *lx, double *lxx, double *lu, double *luu)
{
    const double *R = x + BB_X_RB, *wb = x + BB_X_WB, *ws = x + BB_X_WS, *p = x + BB_X_P;
    double v[2], ep[2], ev[2], b3[3] = {R[2], R[5], R[8]};
    bb_ball_velocity(m, ws, v);
    for (int i = 0; i < 2; i++) ep[i] = p[i] - ref[i], ev[i] = v[i] - ref[2 + i];
    double s = hypot(b3[0], b3[1]), over = s - sin(pp->max_tilt);
    double c = pp->q_p * (ep[0] * ep[0] + ep[1] * ep[1]) + pp->q_v * (ev[0] * ev[0] + ev[1] * ev[1]) +
               pp->q_w * dot(wb, wb) + (over > 0.0 ? pp->w_limit * over * over : 0.0);
    for (int j = 0; u && j < nu; j++) {
        c += pp->r * u[j] * u[j];
        if (lu) lu[j] = pp->r * u[j], luu[j] = pp->r;
    }
    if (!lx) return 0.5 * c;
    memset(lx, 0, ND * sizeof(double));
    memset(lxx, 0, ND * ND * sizeof(double));
    for (int i = 0; i < 3; i++) {
        lx[3 + i] = pp->q_w * wb[i];
        lxx[(3 + i) * ND + 3 + i] = pp->q_w;
        for (int j = 0; j < 3; j++) {
            lxx[(6 + i) * ND + 6 + j] = pp->q_v * (Jv[i] * Jv[j] + Jv[3 + i] * Jv[3 + j]);
        }
        lx[6 + i] = pp->q_v * (Jv[i] * ev[0] + Jv[3 + i] * ev[1]);
    }
    for (int i = 0; i < 2; i++) {
        lx[9 + i] = pp->q_p * ep[i];
        lxx[(9 + i) * ND + 9 + i] = pp->q_p;
    }
    if (over > 0.0) {                      /* d s / d theta = (b3_xy / s)^T (rows 1, 2 of -b3~) */
        double B[9], ds[3];
        hat(b3, B);
        for (int j = 0; j < 3; j++) ds[j] = -(b3[0] * B[j] + b3[1] * B[3 + j]) / s;
        for (int i = 0; i < 3; i++) {
            lx[i] = pp->w_limit * over * ds[i];
            for (int j = 0; j < 3; j++) lxx[i * ND + j] = pp->w_limit * ds[i] * ds[j];
        }
    }
    return 0.5 * c;
}

/* A = df/d delta (ND x ND), B = df/du (ND x nu) at (x, u): central differences of the step */
static int jacobians(const bb_model *m, const bb_traj_params *pp, const double *x, const double *u, double *A,
                     double *B)
{
    int nu = m->n_wheels, nx = BB_NX(nu), status = 0;
    const bb_es_step st = step_of(pp);
    double xp[BB_NX(BB_MAX_WHEELS)], xm[BB_NX(BB_MAX_WHEELS)];
    for (int j = 0; j < ND + nu; j++) {
        double up[BB_MAX_WHEELS], um[BB_MAX_WHEELS], eps = j < ND ? EPS_X : EPS_U;
        memcpy(up, u, (size_t)nu * sizeof(double));
        memcpy(um, u, (size_t)nu * sizeof(double));
        if (j < ND) {
            bb_es_retract_axis(&STATE, x, nx, j, eps, xp);
            bb_es_retract_axis(&STATE, x, nx, j, -eps, xm);
        } else {
            memcpy(xp, x, (size_t)nx * sizeof(double));
            memcpy(xm, x, (size_t)nx * sizeof(double));
            up[j - ND] += eps;
            um[j - ND] -= eps;
        }
        status |= j < ND ? bb_es_jacobian_column(m, &STATE, &st, xp, xm, up, um, ZERO3, ZERO3, eps, j, ND, A)
                         : bb_es_jacobian_column(m, &STATE, &st, xp, xm, up, um, ZERO3, ZERO3, eps, j - ND, nu, B);
    }
    return status & ~BB_ST_SATURATED;
}

typedef struct {
    double *X, *U, *Xn, *Un, *kff, *Kfb, *AB;
} workspace;

static workspace carve(double *w, int n, int nu)
{
    int nx = BB_NX(nu);
    workspace ws;
    ws.X = w, w += (n + 1) * nx;
    ws.Xn = w, w += (n + 1) * nx;
    ws.U = w, w += n * nu;
    ws.Un = w, w += n * nu;
    ws.kff = w, w += n * nu;
    ws.Kfb = w, w += n * nu * ND;
    ws.AB = w;
    return ws;
}

/* A_k, B_k of every sample (computed at every stride-th and held); nonzero if a step failed */
static int linearise(const bb_model *m, const bb_traj_params *pp, const workspace *w, long *columns)
{
    int nu = m->n_wheels, nx = BB_NX(nu), sz = ND * ND + ND * nu;
    for (int k = 0; k < pp->n; k++) {
        double *A = w->AB + (size_t)k * sz;
        if (k % pp->jacobian_stride) {
            memcpy(A, A - sz, (size_t)sz * sizeof(double));
            continue;
        }
        if (jacobians(m, pp, w->X + (size_t)k * nx, w->U + (size_t)k * nu, A, A + ND * ND)) return 1;
        *columns += ND + nu;
    }
    return 0;
}

/* The iLQR backward pass about (X, U): feed-forward kff and feedback Kfb, the expected decrease
 * dV = alpha d1 + alpha^2 d2. 0 if Q_uu (regularised by mu) is not positive definite. */
static int backward(const bb_model *m, const bb_traj_params *pp, const double *Jv, const double *p0, const workspace *w,
                    double mu, double *d1, double *d2)
{
    int nu = m->n_wheels, nx = BB_NX(nu), n = pp->n, sz = ND * ND + ND * nu;
    double Vx[ND], Vxx[ND * ND], lx[ND], lxx[ND * ND], lu[BB_MAX_WHEELS], luu[BB_MAX_WHEELS], ref[4];
    double Qx[ND], Qu[BB_MAX_WHEELS], Qxx[ND * ND], Quu[BB_MAX_WHEELS * BB_MAX_WHEELS], Qux[BB_MAX_WHEELS * ND];
    double VA[ND * ND], VB[ND * BB_MAX_WHEELS], L[BB_MAX_WHEELS * BB_MAX_WHEELS], T[ND * ND];
    bb_traj_reference(pp, p0, n * pp->h, ref);
    cost(m, pp, Jv, w->X + (size_t)n * nx, NULL, nu, ref, Vx, Vxx, NULL, NULL);
    *d1 = *d2 = 0.0;
    for (int k = n - 1; k >= 0; k--) {
        const double *A = w->AB + (size_t)k * sz, *B = A + ND * ND;
        double *kf = w->kff + (size_t)k * nu, *Kf = w->Kfb + (size_t)k * nu * ND;
        bb_traj_reference(pp, p0, k * pp->h, ref);
        cost(m, pp, Jv, w->X + (size_t)k * nx, w->U + (size_t)k * nu, nu, ref, lx, lxx, lu, luu);
        mul(A, 1, Vx, 0, ND, ND, 1, Qx);                   /* Q_x = l_x + A^T V_x */
        mul(B, 1, Vx, 0, nu, ND, 1, Qu);                   /* Q_u = l_u + B^T V_x */
        mul(Vxx, 0, A, 0, ND, ND, ND, VA);
        mul(Vxx, 0, B, 0, ND, ND, nu, VB);
        mul(A, 1, VA, 0, ND, ND, ND, Qxx);                 /* Q_xx = l_xx + A^T V_xx A */
        mul(B, 1, VB, 0, nu, ND, nu, Quu);                 /* Q_uu = l_uu + B^T V_xx B + mu I */
        mul(B, 1, VA, 0, nu, ND, ND, Qux);                 /* Q_ux = B^T V_xx A */
        for (int i = 0; i < ND; i++) Qx[i] += lx[i];
        for (int i = 0; i < ND * ND; i++) Qxx[i] += lxx[i];
        for (int i = 0; i < nu; i++) Qu[i] += lu[i], Quu[i * nu + i] += luu[i] + mu;
        if (!cholesky(Quu, nu, L)) return 0;
        for (int i = 0; i < nu; i++) kf[i] = -Qu[i];       /* k = -Q_uu^-1 Q_u, K = -Q_uu^-1 Q_ux */
        chol_solve(L, nu, kf, 1);
        for (int i = 0; i < nu * ND; i++) Kf[i] = -Qux[i];
        chol_solve(L, nu, Kf, ND);
        double Qk[BB_MAX_WHEELS];
        mul(Quu, 0, kf, 0, nu, nu, 1, Qk);
        for (int i = 0; i < nu; i++) *d1 += kf[i] * Qu[i], *d2 += 0.5 * kf[i] * Qk[i];
        /* V_x = Q_x + K^T Q_uu k + K^T Q_u + Q_ux^T k;  V_xx = Q_xx + K^T Q_uu K + K^T Q_ux + Q_ux^T K */
        for (int i = 0; i < ND; i++) {
            double s = Qx[i];
            for (int a = 0; a < nu; a++) s += Kf[a * ND + i] * (Qk[a] + Qu[a]) + Qux[a * ND + i] * kf[a];
            Vx[i] = s;
        }
        mul(Quu, 0, Kf, 0, nu, nu, ND, VB);                /* VB (nu x ND) = Q_uu K */
        mul(Kf, 1, VB, 0, ND, nu, ND, T);
        for (int i = 0; i < ND; i++)
            for (int j = 0; j < ND; j++) {
                double s = Qxx[i * ND + j] + T[i * ND + j];
                for (int a = 0; a < nu; a++) s += Kf[a * ND + i] * Qux[a * ND + j] + Qux[a * ND + i] * Kf[a * ND + j];
                Vxx[i * ND + j] = s;
            }
        symmetrize(Vxx, ND);
    }
    return 1;
}

/* Roll the policy u = U_k + alpha kff_k + Kfb_k (x - X_k) out from x0 into (Xn, Un): its cost,
 * or INFINITY if a step failed or the body fell below horizontal */
static double rollout(const bb_model *m, const bb_traj_params *pp, const double *Jv, const double *p0,
                      const workspace *w, double alpha)
{
    int nu = m->n_wheels, nx = BB_NX(nu);
    double J = 0.0, ref[4], d[ND];
    for (int k = 0; k < pp->n; k++) {
        double *x = w->Xn + (size_t)k * nx, *u = w->Un + (size_t)k * nu;
        bb_es_difference(&STATE, x, w->X + (size_t)k * nx, d);
        for (int i = 0; i < nu; i++) {
            u[i] = w->U[(size_t)k * nu + i] + alpha * w->kff[(size_t)k * nu + i];
            for (int j = 0; j < ND; j++) u[i] += w->Kfb[((size_t)k * nu + i) * ND + j] * d[j];
            u[i] = fmax(-pp->max_torque, fmin(pp->max_torque, u[i]));   /* the plan keeps the limit exactly */
        }
        bb_traj_reference(pp, p0, k * pp->h, ref);
        J += cost(m, pp, Jv, x, u, nu, ref, NULL, NULL, NULL, NULL);
        memcpy(x + nx, x, (size_t)nx * sizeof(double));
        if ((step(m, pp, x + nx, u) & ~BB_ST_SATURATED) || !(x[nx + BB_X_RB + 8] > 0.0) || !isfinite(J))
            return INFINITY;
    }
    bb_traj_reference(pp, p0, pp->n * pp->h, ref);
    return J + cost(m, pp, Jv, w->Xn + (size_t)pp->n * nx, NULL, nu, ref, NULL, NULL, NULL, NULL);
}

/* TVLQR of the tracker on the plan's A_k, B_k with the path-frame integral:
 * A_a = [A 0; h Rot(psi)^T S_p I], B_a = [B; 0], P_n = Q, K = (R + B^T P B)^-1 B^T P A, P = Q + A^T P (A - B K) */
static int tracking_gains(const bb_model *m, const bb_traj_params *pp, const workspace *w, const double *psi, double *K)
{
    int nu = m->n_wheels, n = pp->n, sz = ND * ND + ND * nu;
    double P[NA * NA], Q[NA], Aa[NA * NA], Ba[NA * BB_MAX_WHEELS], PA[NA * NA], PB[NA * BB_MAX_WHEELS];
    double S[BB_MAX_WHEELS * BB_MAX_WHEELS], L[BB_MAX_WHEELS * BB_MAX_WHEELS], AK[NA * NA];
    for (int i = 0; i < NA; i++)
        Q[i] = i < 3 ? pp->k_theta : i < 6 ? pp->k_omega_b : i < 9 ? pp->k_omega_s : i < 11 ? pp->k_p : pp->k_i;
    memset(P, 0, sizeof P);
    for (int i = 0; i < NA; i++) P[i * NA + i] = Q[i];
    for (int k = n - 1; k >= 0; k--) {
        const double *A = w->AB + (size_t)k * sz, *B = A + ND * ND;
        double c = cos(psi[k]), s = sin(psi[k]);
        memset(Aa, 0, sizeof Aa);
        memset(Ba, 0, sizeof Ba);
        for (int i = 0; i < ND; i++) {
            for (int j = 0; j < ND; j++) Aa[i * NA + j] = A[i * ND + j];
            for (int j = 0; j < nu; j++) Ba[i * nu + j] = B[i * nu + j];
        }
        Aa[11 * NA + 11] = Aa[12 * NA + 12] = 1.0;
        Aa[11 * NA + 9] = pp->h * c, Aa[11 * NA + 10] = pp->h * s;      /* z += h Rot(psi)^T dp */
        Aa[12 * NA + 9] = -pp->h * s, Aa[12 * NA + 10] = pp->h * c;
        mul(P, 0, Aa, 0, NA, NA, NA, PA);
        mul(P, 0, Ba, 0, NA, NA, nu, PB);
        mul(Ba, 1, PB, 0, nu, NA, nu, S);
        for (int i = 0; i < nu; i++) S[i * nu + i] += pp->k_u;
        if (!cholesky(S, nu, L)) return 0;
        double *Kk = K + (size_t)k * nu * NA;
        mul(Ba, 1, PA, 0, nu, NA, NA, Kk);
        chol_solve(L, nu, Kk, NA);
        mul(Ba, 0, Kk, 0, NA, nu, NA, AK);
        for (int i = 0; i < NA * NA; i++) AK[i] = Aa[i] - AK[i];   /* A - B K */
        mul(P, 0, AK, 0, NA, NA, NA, PA);
        mul(Aa, 1, PA, 0, NA, NA, NA, P);                    /* P <- A^T P (A - B K) + Q */
        for (int i = 0; i < NA; i++) P[i * NA + i] += Q[i];
        symmetrize(P, NA);
    }
    return 1;
}

/* the planner's model: the robot's without its friction unless use_friction */
static bb_model planning_model(const bb_model *model, const bb_traj_params *pp)
{
    bb_model mf = *model;
    if (!pp->use_friction) {
        memset(mf.D_c1, 0, sizeof mf.D_c1), memset(mf.D_v1, 0, sizeof mf.D_v1);
        memset(mf.D_c2, 0, sizeof mf.D_c2), memset(mf.D_v2, 0, sizeof mf.D_v2);
    }
    return mf;
}

/* the core's state x0 of the start sample: R_s = I and the wheel angles 0 (neither enters the dynamics) */
static void state_of_sample(const double *start, double *x0)
{
    memset(x0, 0, BB_NX(BB_MAX_WHEELS) * sizeof(double));
    x0[BB_X_RS] = x0[BB_X_RS + 4] = x0[BB_X_RS + 8] = 1.0;
    memcpy(x0 + BB_X_RB, start, 9 * sizeof(double));
    memcpy(x0 + BB_X_WB, start + 9, 3 * sizeof(double));
    memcpy(x0 + BB_X_WS, start + 12, 3 * sizeof(double));
    memcpy(x0 + BB_X_P, start + 15, 2 * sizeof(double));
}

/* The first backward pass is about the robot upright at rest at the start (its heading kept,
 * u = 0): a time-varying LQR about that equilibrium brings the first rollout from x0 near the
 * path; later passes are about the rollouts. X, U and every A_k, B_k of that equilibrium;
 * nonzero if a step failed. */
static int linearise_upright(const bb_model *m, const bb_traj_params *pp, const double *x0, const workspace *w,
                             long *columns)
{
    int nu = m->n_wheels, nx = BB_NX(nu), n = pp->n, sz = ND * ND + ND * nu;
    double up[BB_NX(BB_MAX_WHEELS)], yaw = atan2(x0[BB_X_RB + 3], x0[BB_X_RB]);
    memcpy(up, x0, (size_t)nx * sizeof(double));
    memset(up + BB_X_RB, 0, 9 * sizeof(double));
    up[BB_X_RB] = up[BB_X_RB + 4] = cos(yaw);
    up[BB_X_RB + 1] = -sin(yaw), up[BB_X_RB + 3] = sin(yaw);
    up[BB_X_RB + 8] = 1.0;
    memset(up + BB_X_WS, 0, 6 * sizeof(double));        /* omega_s, omega_b */
    for (int k = 0; k <= n; k++) memcpy(w->X + (size_t)k * nx, up, (size_t)nx * sizeof(double));
    memset(w->U, 0, (size_t)n * nu * sizeof(double));
    if (jacobians(m, pp, up, w->U, w->AB, w->AB + ND * ND)) return 1;
    *columns += ND + nu;
    for (int k = 1; k < n; k++) memcpy(w->AB + (size_t)k * sz, w->AB, (size_t)sz * sizeof(double));
    return 0;
}

/* the rollout (Xn, Un) becomes the plan (X, U) */
static void accept(workspace *w)
{
    double *t;
    t = w->X, w->X = w->Xn, w->Xn = t;
    t = w->U, w->U = w->Un, w->Un = t;
}

/* Iteration 0, the first policy: the time-varying LQR about the upright equilibrium, from x0 through
 * the core's step. From a start far from upright (a large tilt) its position weight is softened
 * (q_p / 10, / 100, ...) until the rollout stays upright; its cost, and every later one, is with the
 * full weights. The cost of the first plan, INFINITY if there is none. */
static double first_plan(const bb_model *m, const bb_traj_params *pp, const double *Jv, const double *p0,
                         const double *x0, workspace *w, double *mu)
{
    int nx = BB_NX(m->n_wheels);
    double J = INFINITY, d1, d2;
    bb_traj_params soft = *pp;
    for (int s = 0; s < 4 && !isfinite(J); s++, soft.q_p *= 0.1) {
        while (!backward(m, &soft, Jv, p0, w, *mu, &d1, &d2))
            if ((*mu *= 10.0) > MU_MAX) return INFINITY;
        for (int ls = 0; ls < LINE_SEARCH && !isfinite(J); ls++) {
            memcpy(w->Xn, x0, (size_t)nx * sizeof(double));
            J = rollout(m, pp, Jv, p0, w, ldexp(1.0, -ls));
        }
    }
    if (isfinite(J)) accept(w);
    return J;
}

/* The iLQR iterations 1 .. max_iter - 1 from the first plan of cost *J: each linearises about the
 * plan, and a backward pass and a line search find a step that lowers the cost (a refused step: the
 * same A_k, B_k, a larger mu). 1 if the cost settled; the iterations in *iter. */
static int iterate(const bb_model *m, const bb_traj_params *pp, const double *Jv, const double *p0, const double *x0,
                   workspace *w, double *J, double *mu, long *columns, int *iter)
{
    int nx = BB_NX(m->n_wheels), converged = 0;
    int stuck = 0;                          /* no linearisation or no positive-definite Q_uu: keep the last plan */
    double d1, d2;
    for (*iter = 1; *iter < pp->max_iter && !converged && !stuck; (*iter)++) {
        if (linearise(m, pp, w, columns)) {
            stuck = 1;
            break;
        }
        int accepted = 0;
        double Jn = INFINITY;
        while (!accepted && !stuck) {
            while (!stuck && !backward(m, pp, Jv, p0, w, *mu, &d1, &d2)) stuck = (*mu *= 10.0) > MU_MAX;
            if (stuck || -(d1 + d2) <= pp->tol * *J) break;   /* the full step's expected decrease is below tol */
            double alpha = 1.0;
            for (int ls = 0; ls < LINE_SEARCH && !accepted; ls++, alpha *= 0.5) {
                memcpy(w->Xn, x0, (size_t)nx * sizeof(double));
                Jn = rollout(m, pp, Jv, p0, w, alpha);
                accepted = Jn < *J && (*J - Jn) >= 1e-4 * -(alpha * d1 + alpha * alpha * d2);
            }
            if (!accepted && (*mu *= 10.0) > MU_MAX) break;    /* no step lowers the cost: a local minimum */
        }
        if (stuck) break;
        if (!accepted) {
            converged = 1;
            break;
        }
        if ((*J - Jn) <= pp->tol * *J) converged = 1;
        *J = Jn;
        accept(w);
        *mu = fmax(*mu * 0.3, MU_MIN);
    }
    return converged;
}

/* the plan's samples xs, torques us and path heading psi, and its diagnostics into info (all but
 * the iterations, the cost and the Jacobian columns); BB_PLAN_TILT if it leans beyond max_tilt */
static int write_plan(const bb_model *m, const bb_traj_params *pp, const double *p0, const workspace *w, double *xs,
                      double *us, double *psi, double *info)
{
    int nu = m->n_wheels, nx = BB_NX(nu), n = pp->n, counted = 0;
    double max_tilt = 0.0, max_tau = 0.0, sq = 0.0, ref[4];
    for (int k = 0; k <= n; k++) {
        const double *x = w->X + (size_t)k * nx;
        sample_of(x, xs + (size_t)k * NS);
        max_tilt = fmax(max_tilt, acos(fmin(1.0, x[BB_X_RB + 8])));
        bb_traj_reference(pp, p0, k * pp->h, ref);
        if (k * pp->h >= pp->lead_in - 1e-12) {
            sq += (x[BB_X_P] - ref[0]) * (x[BB_X_P] - ref[0]) + (x[BB_X_P + 1] - ref[1]) * (x[BB_X_P + 1] - ref[1]);
            counted++;
        }
        if (k == n) info[BB_TRAJ_INFO_FINAL_ERROR] = hypot(x[BB_X_P] - ref[0], x[BB_X_P + 1] - ref[1]);
        if (k < n) {
            double v[2], heading = k > 0 ? psi[k - 1] : 0.0;
            for (int j = 0; j < nu; j++) {
                us[(size_t)k * nu + j] = w->U[(size_t)k * nu + j];
                max_tau = fmax(max_tau, fabs(w->U[(size_t)k * nu + j]));
            }
            bb_ball_velocity(m, x + BB_X_WS, v);
            psi[k] = hypot(v[0], v[1]) > pp->v_min ? atan2(v[1], v[0]) : heading;
        }
    }
    info[BB_TRAJ_INFO_MAX_TILT] = max_tilt;
    info[BB_TRAJ_INFO_MAX_TORQUE] = max_tau;
    info[BB_TRAJ_INFO_RMS_ERROR] = counted ? sqrt(sq / counted) : 0.0;
    return max_tilt > pp->max_tilt * (1.0 + 1e-3) ? BB_PLAN_TILT : 0;
}

int bb_traj_plan(const bb_model *model, const bb_traj_params *pp, const double *start, double *work, double *xs,
                 double *us, double *K, double *psi, double *info)
{
    const bb_model mf = planning_model(model, pp), *m = &mf;
    double x0[BB_NX(BB_MAX_WHEELS)], Jv[6], mu = 1e-6;
    state_of_sample(start, x0);
    double p0[2] = {x0[BB_X_P], x0[BB_X_P + 1]};
    int status = 0, iter = 0;
    long columns = 0;
    workspace w = carve(work, pp->n, m->n_wheels);
    velocity_map(m, Jv);
    if (linearise_upright(m, pp, x0, &w, &columns)) return BB_PLAN_FAILED;
    double J = first_plan(m, pp, Jv, p0, x0, &w, &mu);
    if (!isfinite(J)) return BB_PLAN_FAILED;
    if (!iterate(m, pp, Jv, p0, x0, &w, &J, &mu, &columns, &iter)) status |= BB_PLAN_NOT_CONVERGED;
    if (linearise(m, pp, &w, &columns)) return BB_PLAN_FAILED;   /* the tracker's A_k, B_k: about the plan */
    status |= write_plan(m, pp, p0, &w, xs, us, psi, info);
    if (!tracking_gains(m, pp, &w, psi, K)) return status | BB_PLAN_FAILED;
    info[BB_TRAJ_INFO_ITERATIONS] = iter;
    info[BB_TRAJ_INFO_COST] = J;
    info[BB_TRAJ_INFO_JACOBIAN_COLUMNS] = (double)columns;
    return status;
}

int bb_traj_track(const bb_traj_params *pp, int nu, const double *xs, const double *us, const double *K,
                  const double *psi, double t, const double *in, double z[2], double *out)
{
    long k = (long)floor(t / pp->h + 1e-6);
    int beyond = k >= pp->n;
    if (k < 0) k = 0;
    if (beyond) k = pp->n - 1;
    const double *plan = xs + (size_t)(beyond ? pp->n : k) * NS, *Kk = K + (size_t)k * nu * NA;
    double a[NA];
    bb_es_difference(&SAMPLE, in, plan, a);
    a[11] = z[0], a[12] = z[1];
    int clipped = 0;
    double u[BB_MAX_WHEELS];
    for (int i = 0; i < nu; i++) {                       /* u = u_k - K_k [delta; z] */
        u[i] = us[(size_t)k * nu + i];
        for (int j = 0; j < NA; j++) u[i] -= Kk[i * NA + j] * a[j];
        if (!isfinite(u[i])) return BB_TRACK_NONFINITE; /* an input beyond the range of the model: nothing written */
    }
    for (int i = 0; i < nu; i++) { /* within tau_sat */
        clipped |= fabs(u[i]) > pp->tau_sat;
        out[i] = fmax(-pp->tau_sat, fmin(pp->tau_sat, u[i]));
    }
    double c = cos(psi[k]), sn = sin(psi[k]); /* z += h Rot(psi_k)^T (p - p_k) */
    z[0] += pp->h * (c * a[9] + sn * a[10]);
    z[1] += pp->h * (-sn * a[9] + c * a[10]);
    double *o = out + nu;
    memcpy(o, plan + 15, 2 * sizeof(double)); /* p_plan */
    memcpy(o + 2, plan, 9 * sizeof(double)); /* R_b_plan */
    memcpy(o + 11, a, 3 * sizeof(double)); /* e_att */
    memcpy(o + 14, a + 9, 2 * sizeof(double)); /* e_p */
    memcpy(o + 16, z, 2 * sizeof(double)); /* z */
    return (beyond ? BB_TRACK_BEYOND : 0) | (clipped ? BB_TRACK_CLIPPED : 0);
}

size_t bb_traj_params_size(void) { return sizeof(bb_traj_params); }
