/* Geometric attitude control and the shape-space planner; declarations and references in
 * geometric_control.h. Standard signs of sgn and of e_b3 as in the errata. */
#include "geometric_control.h"

#include <math.h>
#include <string.h>

#include "vec3.h"

void bb_attitude_from_axis(const double b3d[3], const double b1d[3], double Rd[9])
{
    /* R_d = [b1', b2', b3_d], b2' = b3_d x b1_d / |.|, b1' = b2' x b3_d / |.| (section 5-4, errata) */
    double b1[3], b2[3];
    cross(b3d, b1d, b2);
    double n2 = sqrt(dot(b2, b2));
    for (int i = 0; i < 3; i++) b2[i] /= n2;
    cross(b2, b3d, b1);
    double n1 = sqrt(dot(b1, b1));
    for (int i = 0; i < 3; i++) {
        b1[i] /= n1;
        Rd[3 * i] = b1[i];
        Rd[3 * i + 1] = b2[i];
        Rd[3 * i + 2] = b3d[i];
    }
}

void bb_geometric_prepare(const bb_model *m, double max_tilt, bb_geometric_params *g)
{
    double b3[3] = {sin(max_tilt), 0.0, cos(max_tilt)}, f[3], nh = norm(g->heading);
    bb_static_acceleration(m, b3, f);
    g->omega_s_dot_max = norm(f);                                                /* (5-76) */
    for (int i = 0; i < 3; i++) g->heading[i] /= nh;
}

double bb_sgn(double s) { return s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0); }    /* standard sgn (errata to 5-41) */

double bb_sat(double s, double delta)
{
    double y = s / delta;                                                       /* boundary layer (5-58) */
    return y > 1.0 ? 1.0 : (y < -1.0 ? -1.0 : y);
}

static double switch_fn(const bb_geometric_params *g, double s)
{
    return g->switching == 0 ? bb_sgn(s) : bb_sat(s, g->Delta);
}

/* wheel torques tau (n) for the body acceleration term t: g2 tau = t. Three wheels: tau = g2^-1 t
 * (5-11); more: the least-norm solution tau = g2^T (g2 g2^T)^-1 t (g2 is 3 x n, row-major) */
static void allocate(const double *g2, int n, const double t[3], double *tau)
{
    if (n == 3) {
        bb_solve3(g2, t, tau);
        return;
    }
    double A[9], y[3];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += g2[i * n + j] * g2[k * n + j];
            A[3 * i + k] = s;
        }
    bb_solve3(A, t, y);
    for (int j = 0; j < n; j++) tau[j] = g2[j] * y[0] + g2[n + j] * y[1] + g2[2 * n + j] * y[2];
}

void bb_attitude_law(const bb_model *m, const bb_geometric_params *g, const double Rb[9], const double ws[3],
                     const double wb[3], const double Rd[9], const double bd[3], const double wd[3],
                     const double wd_dot[3], double *out)
{
    /* out: tau (3), e_att (3), e_w (3), S (3), V1, V2 */
    double f1[3], f2[3], g1[3 * BB_MAX_WHEELS], g2[3 * BB_MAX_WHEELS];
    bb_partition(m, Rb, ws, wb, g->use_friction, f1, f2, g1, g2);
    double e_w[3], e_att[3], S[3] = {0.0, 0.0, 0.0}, u[3], V1, t[3], q[3];
    for (int i = 0; i < 3; i++) e_w[i] = wb[i] - wd[i];                         /* (3-39) */
    if (g->manifold == 0) {
        bb_so3_errors(Rb, Rd, &V1, e_att);
        if (g->law == 0) {
            mat_vec(Rb, e_att, t);
            for (int i = 0; i < 3; i++) u[i] = wd_dot[i] - g->k_p * t[i] - g->K_d[i] * e_w[i];      /* (5-12) */
        } else {
            mat_t_vec(Rb, e_w, t);
            for (int i = 0; i < 3; i++) S[i] = g->alpha * e_att[i] + t[i];                        /* (5-32) */
            double r[3], c[3], sw[3];
            bb_so3_error_rate(Rb, Rd, e_w, q);
            mat_vec(Rb, q, r);
            cross(wb, e_w, c);
            for (int i = 0; i < 3; i++) sw[i] = g->eta * switch_fn(g, S[i]) + g->k * S[i];
            mat_vec(Rb, sw, t);
            for (int i = 0; i < 3; i++) u[i] = wd_dot[i] - g->alpha * r[i] + c[i] - t[i];          /* (5-44) */
        }
    } else {
        double b3[3] = {Rb[2], Rb[5], Rb[8]};
        bb_s2_errors(b3, bd, &V1, e_att);
        if (g->law == 0) {
            for (int i = 0; i < 3; i++) u[i] = wd_dot[i] - g->k_p * e_att[i] - g->K_d[i] * e_w[i]; /* (5-19) */
        } else {
            for (int i = 0; i < 3; i++) S[i] = g->alpha * e_att[i] + e_w[i];                       /* (5-46) */
            bb_s2_error_rate(b3, bd, wb, wd, q);
            for (int i = 0; i < 3; i++)
                u[i] = wd_dot[i] - g->alpha * q[i] - g->eta * switch_fn(g, S[i]) - g->k * S[i];    /* (5-56) */
        }
    }
    double V2 = g->law == 0 ? g->k_p * V1 + 0.5 * dot(e_w, e_w)                   /* (5-16), (5-23) */
                            : 0.5 * dot(S, S);                                    /* (5-45), (5-57) */
    for (int i = 0; i < 3; i++) t[i] = u[i] - f2[i];
    int n = m->n_wheels;
    allocate(g2, n, t, out);                                                      /* tau = g2^+ (u - f2) (5-11) */
    memcpy(out + n, e_att, sizeof e_att);
    memcpy(out + n + 3, e_w, sizeof e_w);
    memcpy(out + n + 6, S, sizeof S);
    out[n + 9] = V1;
    out[n + 10] = V2;
}

void bb_plan(const bb_model *m, const bb_geometric_params *g, const double p[2], const double v[2],
             const double p_ref[2], const double v_ref[2], const double a_ref[2], double dt, double integral[2],
             double b3d[3], double wd[2])
{
    double e_p[2], vdot[2];
    for (int i = 0; i < 2; i++) {
        e_p[i] = p[i] - p_ref[i];
        vdot[i] = -g->C_p * e_p[i] - g->C_d * (v[i] - v_ref[i]) + a_ref[i] - g->C_i * integral[i];   /* (5-63) */
    }
    wd[0] = -vdot[1] / m->r_s;                                                    /* (5-67) */
    wd[1] = vdot[0] / m->r_s;
    double n = hypot(wd[0], wd[1]);
    if (n > g->omega_s_dot_max) {
        wd[0] *= g->omega_s_dot_max / n;                                          /* (5-77) */
        wd[1] *= g->omega_s_dot_max / n;
    } else if (g->C_i > 0.0) {
        integral[0] += e_p[0] * dt;                 /* conditional integration: frozen while saturated */
        integral[1] += e_p[1] * dt;
    }
    bb_invert_static_relation(m, wd, g->n_iter, b3d);                             /* (5-73)-(5-75) */
}

int bb_geometric_update(const bb_model *m, const bb_geometric_params *g, const double in[BB_GC_IN], double integral[2],
                        double *y)
{
    if (bb_rotation_problem(in)) return -1;
    const double *Rb = in, *ws = in + 9, *wb = in + 12, *p = in + 15, *v = in + 17, *p_ref = in + 19, *v_ref = in + 21,
                 *a_ref = in + 23;
    double bd[3] = {0.0, 0.0, 1.0}, wd_s[2] = {0.0, 0.0}, Rd[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    double zero[3] = {0.0, 0.0, 0.0}, law[11 + BB_MAX_WHEELS];
    int n = m->n_wheels;
    if (g->position_control) {
        bb_plan(m, g, p, v, p_ref, v_ref, a_ref, in[25], integral, bd, wd_s);
        bb_attitude_from_axis(bd, g->heading, Rd);
    }
    bb_attitude_law(m, g, Rb, ws, wb, Rd, bd, zero, zero, law);   /* the planner gives omega_d = omega_d' = 0 */
    memcpy(y, law, n * sizeof(double));                           /* tau */
    memcpy(y + n, bd, sizeof bd);
    memcpy(y + n + 3, law + n, 11 * sizeof(double));              /* e_att, e_omega, S, V1, V2 */
    y[n + 14] = wd_s[0];
    y[n + 15] = wd_s[1];
    for (int i = 0; i < BB_GC_OUT(n); i++)
        if (!isfinite(y[i])) return 0;
    return 1;
}

int bb_geometric_sample(const bb_model *m, const bb_geometric_params *g, double tau_sat, const double in[BB_GC_IN],
                        double integral[2], double *y)
{
    int n = m->n_wheels, flags = 0;
    for (int i = 0; i < BB_GC_IN; i++)
        if (!isfinite(in[i])) return BB_GC_INPUT_NONFINITE;
    int r = bb_geometric_update(m, g, in, integral, y);
    if (r < 0) {                  /* e.g. the zeros a host feeds before its first exchange */
        for (int i = 0; i < BB_GC_OUT(n); i++) y[i] = 0.0;
        y[n + 2] = 1.0;           /* b_d = e3 */
        return BB_GC_NOT_ROTATION | BB_GC_OUT_OF_DOMAIN;
    }
    double b3z = in[8];
    if (r == 0 && b3z > 0.0) return BB_GC_OVERFLOW;
    if (!(b3z > 0.0)) flags |= BB_GC_OUT_OF_DOMAIN;
    if (r == 0) {                 /* outside the domain: g2 singular */
        for (int i = 0; i < BB_GC_OUT(n); i++)
            if (!isfinite(y[i])) y[i] = 0.0;
        flags |= BB_GC_ZEROED | BB_GC_OUT_OF_DOMAIN;
    }
    double peak = 0.0;
    for (int j = 0; j < n; j++) peak = fmax(peak, fabs(y[j]));
    if (peak > tau_sat) {
        for (int j = 0; j < n; j++) y[j] = fmin(fmax(y[j], -tau_sat), tau_sat);
        flags |= BB_GC_SATURATED;
    }
    return flags;
}
