/* The ballbot model of thesis chapter 4: reduced equations (4-55), their partition (5-6), the
 * static relation (5-70) and its inversion (5-73)-(5-75), energy, and the RKMK4 integrator on
 * SO(3) x SO(3) x R^2 x R^6 x R^n.  Declarations and layouts: ballbot.h.
 *
 * With rho = l b3 (ball centre to body CoM) and r = [0, 0, -r_s] (ball centre to contact):
 *   M11 = j_s I + (m_s + m_b) r~^T r~ = diag(a, a, j_s),  a = j_s + (m_s + m_b) r_s^2
 *   M12 = m_b r~ rho~ = M21^T,   M22 = R_b J_b R_b^T + m_b rho~^T rho~
 *   h1 = -m_b r x (w_b (w_b . rho) - rho |w_b|^2)
 *   h2 = w_b x (R_b J_b R_b^T w_b) + m_b (w_b . rho) rho x w_b
 *   G2 = m_b g rho x e3,  B = (r_s / r_w) [I; -I] R_b W,  W = [r^_1 x u^_1, ..., r^_n x u^_n]
 * The operation order follows the earlier numba kernels, so that results agree to rounding.
 */
#include "ballbot.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define RB(R, i, j) ((R)[3 * (i) + (j)])

const long bb_max_substeps = BB_MAX_SUBSTEPS;

int bb_version(void) { return BB_VERSION; }
size_t bb_model_size(void) { return sizeof(bb_model); }

/* --- small dense algebra ----------------------------------------------------------------- */
static void mat_vec(const double A[9], const double v[3], double out[3])
{
    for (int i = 0; i < 3; i++) {
        double s = 0.0;
        for (int j = 0; j < 3; j++) s += RB(A, i, j) * v[j];
        out[i] = s;
    }
}

static void mat_t_vec(const double A[9], const double v[3], double out[3])
{
    out[0] = out[1] = out[2] = 0.0;
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) out[i] += RB(A, j, i) * v[j];
}

static void mat_mul(const double A[9], const double B[9], double out[9])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0.0;
            for (int q = 0; q < 3; q++) s += RB(A, i, q) * RB(B, q, j);
            RB(out, i, j) = s;
        }
}

static void cross(const double a[3], const double b[3], double out[3])
{
    double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* W tau for the 3 x n wheel map */
static void w_vec(const bb_model *m, const double *tau, double out[3])
{
    int n = m->n_wheels;
    for (int i = 0; i < 3; i++) {
        double s = 0.0;
        for (int j = 0; j < n; j++) s += m->W[i * n + j] * tau[j];
        out[i] = s;
    }
}

/* W^T v, length n */
static void w_t_vec(const bb_model *m, const double v[3], double *out)
{
    int n = m->n_wheels;
    for (int i = 0; i < n; i++) out[i] = 0.0;
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < n; i++) out[i] += m->W[j * n + i] * v[j];
}

int bb_rotation_problem(const double R[9])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = R[i] * R[j] + R[3 + i] * R[3 + j] + R[6 + i] * R[6 + j];
            if (!(fabs(s - (i == j ? 1.0 : 0.0)) <= 1e-6)) return 1;
        }
    double det =
        R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) + R[2] * (R[3] * R[7] - R[4] * R[6]);
    return det > 0.0 ? 0 : 2;
}

int bb_solve3(const double A[9], const double b[3], double x[3])
{
    /* cofactors; a singular A gives inf/nan (checked by the callers), never a trap */
    double c00 = A[4] * A[8] - A[5] * A[7];
    double c01 = A[5] * A[6] - A[3] * A[8];
    double c02 = A[3] * A[7] - A[4] * A[6];
    double det = A[0] * c00 + A[1] * c01 + A[2] * c02;
    double c10 = A[2] * A[7] - A[1] * A[8];
    double c11 = A[0] * A[8] - A[2] * A[6];
    double c12 = A[1] * A[6] - A[0] * A[7];
    double c20 = A[1] * A[5] - A[2] * A[4];
    double c21 = A[2] * A[3] - A[0] * A[5];
    double c22 = A[0] * A[4] - A[1] * A[3];
    double b0 = b[0], b1 = b[1], b2 = b[2];
    x[0] = (c00 * b0 + c10 * b1 + c20 * b2) / det;
    x[1] = (c01 * b0 + c11 * b1 + c21 * b2) / det;
    x[2] = (c02 * b0 + c12 * b1 + c22 * b2) / det;
    return det != 0.0 && isfinite(det);
}

/* --- SO(3) --------------------------------------------------------------------------------- */
void bb_exp_so3(const double w[3], double R[9])
{
    /* Rodrigues: exp(w~) = I + sin(t)/t w~ + (1 - cos t)/t^2 w~^2, t = |w| */
    double x = w[0], y = w[1], z = w[2], th2 = x * x + y * y + z * z, a, b;
    if (th2 < 1e-8) {
        a = 1.0 - th2 / 6.0;
        b = 0.5 - th2 / 24.0;
    } else {
        double t = sqrt(th2);
        a = sin(t) / t;
        b = (1.0 - cos(t)) / th2;
    }
    R[0] = 1.0 - b * (y * y + z * z);
    R[4] = 1.0 - b * (x * x + z * z);
    R[8] = 1.0 - b * (x * x + y * y);
    R[1] = b * x * y - a * z;
    R[3] = b * x * y + a * z;
    R[2] = b * x * z + a * y;
    R[6] = b * x * z - a * y;
    R[5] = b * y * z - a * x;
    R[7] = b * y * z + a * x;
}

void bb_log_so3(const double R[9], double w[3])
{
    /* w = log(R)^vee, |w| <= pi: theta / sin(theta) times the skew part, and near pi the axis
     * from the symmetric part R + R^T = 2 cos(theta) I + 2 (1 - cos(theta)) a a^T */
    double v[3] = {0.5 * (R[7] - R[5]), 0.5 * (R[2] - R[6]), 0.5 * (R[3] - R[1])};
    double s = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), c = 0.5 * (R[0] + R[4] + R[8] - 1.0);
    double th = atan2(s, c);
    if (c > -0.99) {
        double f = s > 1e-12 ? th / s : 1.0 + s * s / 6.0;
        for (int i = 0; i < 3; i++) w[i] = f * v[i];
        return;
    }
    int k = (R[0] >= R[4] && R[0] >= R[8]) ? 0 : (R[4] >= R[8] ? 1 : 2);
    double a[3];
    for (int i = 0; i < 3; i++) a[i] = 0.5 * (R[3 * i + k] + R[3 * k + i]) - (i == k ? c : 0.0);
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double sgn = a[0] * v[0] + a[1] * v[1] + a[2] * v[2] < 0.0 ? -1.0 : 1.0;
    for (int i = 0; i < 3; i++) w[i] = sgn * th * a[i] / na;
}

void bb_dexpinv_so3(const double w[3], const double v[3], double out[3])
{
    /* dexp^-1_Theta = I - Theta~/2 + (1 - (t/2) cot(t/2)) / t^2 Theta~^2, exact for t < 2 pi */
    double th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2], c;
    if (th2 < 1e-6) {
        c = 1.0 / 12.0 + th2 / 720.0;
    } else {
        double t = sqrt(th2);
        c = (1.0 - 0.5 * t / tan(0.5 * t)) / th2;
    }
    double cx = w[1] * v[2] - w[2] * v[1];
    double cy = w[2] * v[0] - w[0] * v[2];
    double cz = w[0] * v[1] - w[1] * v[0];
    double ccx = w[1] * cz - w[2] * cy;
    double ccy = w[2] * cx - w[0] * cz;
    double ccz = w[0] * cy - w[1] * cx;
    out[0] = v[0] - 0.5 * cx + c * ccx;
    out[1] = v[1] - 0.5 * cy + c * ccy;
    out[2] = v[2] - 0.5 * cz + c * ccz;
}

void bb_rot_from_theta(const double theta[3], double R[9])
{
    /* R = Rz(theta3) Ry(theta2) Rx(theta1), sections 5-5-1, 6-2-3, (7-9) */
    double c1 = cos(theta[0]), s1 = sin(theta[0]), c2 = cos(theta[1]), s2 = sin(theta[1]);
    double c3 = cos(theta[2]), s3 = sin(theta[2]);
    double Rx[9] = {1.0, 0.0, 0.0, 0.0, c1, -s1, 0.0, s1, c1};
    double Ry[9] = {c2, 0.0, s2, 0.0, 1.0, 0.0, -s2, 0.0, c2};
    double Rz[9] = {c3, -s3, 0.0, s3, c3, 0.0, 0.0, 0.0, 1.0};
    double Ryx[9];
    mat_mul(Ry, Rx, Ryx);
    mat_mul(Rz, Ryx, R);
}

/* --- parameters ------------------------------------------------------------------------- */
/* --- errors on SO(3) (3-34)-(3-36) and S^2 (5-2), (5-5), all rates inertial ----------------- */
static void error_rotation(const double R[9], const double Rd[9], double Re[9])
{
    for (int i = 0; i < 3; i++)                                   /* R_e = R_d^T R (3-34) */
        for (int j = 0; j < 3; j++) Re[3 * i + j] = Rd[i] * R[j] + Rd[3 + i] * R[3 + j] + Rd[6 + i] * R[6 + j];
}

void bb_so3_errors(const double R[9], const double Rd[9], double *phi, double e_R[3])
{
    double Re[9];
    error_rotation(R, Rd, Re);
    *phi = 0.5 * (3.0 - (Re[0] + Re[4] + Re[8]));                  /* (3-35) */
    e_R[0] = 0.5 * (Re[7] - Re[5]);                                /* e_R = 1/2 (R_e - R_e^T)^vee (3-36) */
    e_R[1] = 0.5 * (Re[2] - Re[6]);
    e_R[2] = 0.5 * (Re[3] - Re[1]);
}

void bb_so3_error_rate(const double R[9], const double Rd[9], const double e_w[3], double out[3])
{
    /* e_R' = 1/2 (tr(R_e) I - R_e^T) R^T e_w (errata to 5-3-3) */
    double Re[9], ew_b[3], t[3];
    error_rotation(R, Rd, Re);
    mat_t_vec(R, e_w, ew_b);
    mat_t_vec(Re, ew_b, t);
    double tr = Re[0] + Re[4] + Re[8];
    for (int i = 0; i < 3; i++) out[i] = 0.5 * (tr * ew_b[i] - t[i]);
}

void bb_s2_errors(const double b3[3], const double bd[3], double *phi, double e_b3[3])
{
    *phi = 1.0 - (bd[0] * b3[0] + bd[1] * b3[1] + bd[2] * b3[2]);  /* (5-2) */
    cross(bd, b3, e_b3);                                           /* e_b3 = b_d x b3 (5-5, errata) */
}

void bb_s2_error_rate(const double b3[3], const double bd[3], const double w[3], const double wd[3], double out[3])
{
    /* e_b3' = b3~ b_d~ w_d - b_d~ b3~ w (5-3-3, errata) */
    double a[3], b[3], c[3], d[3];
    cross(bd, wd, a);
    cross(b3, a, b);
    cross(b3, w, c);
    cross(bd, c, d);
    for (int i = 0; i < 3; i++) out[i] = b[i] - d[i];
}

static int fail(char *msg, size_t len, const char *text)
{
    if (msg && len) snprintf(msg, len, "%s", text);
    return 0;
}

int bb_model_check(const bb_model *m, char *msg, size_t len)
{
    char buf[256];
    const double *vec[] = {m->j_b, m->D_c1, m->D_v1, m->D_c2, m->D_v2};
    const char *vname[] = {"j_b", "D_c1", "D_v1", "D_c2", "D_v2"};
    struct {
        const char *name;
        double v;
        int positive;
    } s[] = {{"m_s", m->m_s, 1},
             {"m_b", m->m_b, 1},
             {"j_s", m->j_s, 1},
             {"l", m->l, 1},
             {"r_s", m->r_s, 1},
             {"r_w", m->r_w, 1},
             {"g", m->g, 1},
             {"coulomb_width", m->coulomb_width, 1},
             {"ripple_switches", m->ripple_switches, 1},
             {"tau_max", m->tau_max, 0},
             {"ripple_amplitude", m->ripple_amplitude, 0},
             {"ripple_amplitude2", m->ripple_amplitude2, 0}};
    for (size_t k = 0; k < sizeof s / sizeof s[0]; k++) {
        if (!isfinite(s[k].v)) {
            snprintf(buf, sizeof buf, "parameter '%s' must be finite, got %g", s[k].name, s[k].v);
            return fail(msg, len, buf);
        }
        if (s[k].positive ? !(s[k].v > 0.0) : !(s[k].v >= 0.0)) {
            snprintf(buf, sizeof buf, "parameter '%s' must be %s, got %.17g", s[k].name, s[k].positive ? "> 0" : ">= 0",
                     s[k].v);
            return fail(msg, len, buf);
        }
    }
    for (int k = 0; k < 5; k++)
        for (int i = 0; i < 3; i++) {
            double v = vec[k][i];
            if (!isfinite(v) || (k == 0 ? !(v > 0.0) : !(v >= 0.0))) {
                snprintf(buf, sizeof buf, "parameter '%s' must be %s, got %.17g in component %d", vname[k],
                         !isfinite(v) ? "finite" : (k == 0 ? "> 0" : ">= 0"), v, i + 1);
                return fail(msg, len, buf);
            }
        }
    for (int i = 0; i < 3; i++) {
        double a = m->j_b[i], b = m->j_b[(i + 1) % 3], c = m->j_b[(i + 2) % 3];
        if (a > b + c) {
            snprintf(buf, sizeof buf,
                     "parameter 'j_b' violates the triangle inequality: j_b[%d] = %.17g > "
                     "j_b[%d] + j_b[%d] = %.17g",
                     i + 1, a, (i + 1) % 3 + 1, (i + 2) % 3 + 1, b + c);
            return fail(msg, len, buf);
        }
    }
    if (m->n_wheels < 3 || m->n_wheels > BB_MAX_WHEELS) {
        snprintf(buf, sizeof buf, "the number of wheels must lie in [3, %d], got %d", BB_MAX_WHEELS, m->n_wheels);
        return fail(msg, len, buf);
    }
    for (int j = 0; j < m->n_wheels; j++)
        if (!isfinite(m->ripple_phase[j]) || !isfinite(m->ripple_phase2[j])) {
            snprintf(buf, sizeof buf, "parameter '%s' must be finite, got %g for wheel %d",
                     isfinite(m->ripple_phase[j]) ? "ripple_phase2" : "ripple_phase",
                     isfinite(m->ripple_phase[j]) ? m->ripple_phase2[j] : m->ripple_phase[j], j + 1);
            return fail(msg, len, buf);
        }
    return 1;
}

/* cos and sin of 2 pi j / n, exact at the multiples of 90 and 60 degrees (so that the three- and
 * four-wheel layouts are the closed forms of Figure 4-3) */
static void unit_circle(int j, int n, double *c, double *s)
{
    static const double h = 0.8660254037844386;                  /* sqrt(3) / 2 */
    if ((4 * j) % n == 0) {
        int q = (4 * j / n) % 4;
        *c = q == 0 ? 1.0 : (q == 2 ? -1.0 : 0.0);
        *s = q == 1 ? 1.0 : (q == 3 ? -1.0 : 0.0);
    } else if ((6 * j) % n == 0) {
        static const double cs[6][2] = {{1.0, 0.0}, {0.5, 0.0}, {-0.5, 0.0}, {-1.0, 0.0}, {-0.5, 0.0}, {0.5, 0.0}};
        int k = (6 * j / n) % 6;
        *c = cs[k][0];
        *s = (k == 1 || k == 2) ? h : -h;
    } else {
        *c = cos(2.0 * BB_PI * j / n);
        *s = sin(2.0 * BB_PI * j / n);
    }
}

int bb_omni_layout(double alpha, int n, double *r_hat, double *u_hat, char *msg, size_t len)
{
    /* n omni-wheels evenly spaced in azimuth psi_j = 2 pi j / n at zenith angle alpha, section 4-4-1
     * (Figure 4-3 for n = 3): r^_j = [sin(alpha) cos(psi_j), sin(alpha) sin(psi_j), cos(alpha)],
     * u^_j = [-sin(psi_j), cos(psi_j), 0] (n x 3, row j: wheel j) */
    char buf[128];
    if (!(alpha > 0.0 && alpha < BB_HALF_PI)) {
        snprintf(buf, sizeof buf, "parameter 'alpha' must lie in (0, pi/2) rad, got %.17g", alpha);
        return fail(msg, len, buf);
    }
    if (n < 3 || n > BB_MAX_WHEELS) {
        snprintf(buf, sizeof buf, "the number of wheels must lie in [3, %d], got %d", BB_MAX_WHEELS, n);
        return fail(msg, len, buf);
    }
    double s = sin(alpha), c = cos(alpha);
    for (int j = 0; j < n; j++) {
        double cp, sp;
        unit_circle(j, n, &cp, &sp);
        double r[3] = {s * cp, s * sp, c}, u[3] = {sp == 0.0 ? 0.0 : -sp, cp, 0.0};
        memcpy(r_hat + 3 * j, r, sizeof r);
        memcpy(u_hat + 3 * j, u, sizeof u);
    }
    return 1;
}

/* smallest eigenvalue of a symmetric 3x3 matrix (closed form, Smith 1961) */
static double min_eig_sym3(const double A[9])
{
    double p1 = A[1] * A[1] + A[2] * A[2] + A[5] * A[5];
    double q = (A[0] + A[4] + A[8]) / 3.0;
    if (p1 == 0.0) return fmin(A[0], fmin(A[4], A[8]));
    double p2 = (A[0] - q) * (A[0] - q) + (A[4] - q) * (A[4] - q) + (A[8] - q) * (A[8] - q) + 2.0 * p1;
    double p = sqrt(p2 / 6.0), B[9];
    for (int i = 0; i < 9; i++) B[i] = (A[i] - (i % 4 == 0 ? q : 0.0)) / p;
    double r = 0.5 * (B[0] * (B[4] * B[8] - B[5] * B[7]) - B[1] * (B[3] * B[8] - B[5] * B[6]) +
                      B[2] * (B[3] * B[7] - B[4] * B[6]));
    double phi = r <= -1.0 ? 3.14159265358979323846 / 3.0 : (r >= 1.0 ? 0.0 : acos(r) / 3.0);
    return q + 2.0 * p * cos(phi + 2.0 * 3.14159265358979323846 / 3.0);
}

int bb_wheel_matrix(const double *r_hat, const double *u_hat, int n, double *W, char *msg, size_t len)
{
    /* W = [r^_1 x u^_1, ..., r^_n x u^_n] (4-43); r_hat, u_hat are n x 3 (row j: wheel j) */
    char buf[200];
    if (n < 3 || n > BB_MAX_WHEELS) {
        snprintf(buf, sizeof buf, "the number of wheels must lie in [3, %d], got %d", BB_MAX_WHEELS, n);
        return fail(msg, len, buf);
    }
    for (int j = 0; j < n; j++) {
        const double *v[2] = {r_hat + 3 * j, u_hat + 3 * j};
        for (int k = 0; k < 2; k++) {
            double nrm = sqrt(v[k][0] * v[k][0] + v[k][1] * v[k][1] + v[k][2] * v[k][2]);
            if (!isfinite(nrm) || fabs(nrm - 1.0) > 1e-9 + 1e-5) {
                snprintf(buf, sizeof buf,
                         "wheel vectors '%s' must be unit vectors: wheel %d has "
                         "[%g, %g, %g]",
                         k ? "u_hat" : "r_hat", j + 1, v[k][0], v[k][1], v[k][2]);
                return fail(msg, len, buf);
            }
        }
        double c[3];
        cross(v[0], v[1], c);
        for (int i = 0; i < 3; i++) W[i * n + j] = c[i];
    }
    double G[9];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += W[a * n + j] * W[b * n + j];
            G[3 * a + b] = s;
        }
    if (sqrt(fmax(min_eig_sym3(G), 0.0)) <= 1e-9)
        return fail(msg, len,
                    "wheel vectors 'r_hat', 'u_hat' give an input map W of rank < 3: "
                    "the wheels cannot torque the sphere about every axis");
    return 1;
}

/* --- blocks of the equations of motion (4-55) ------------------------------------------- */
static void sphere_inertia(const bb_model *m, double m11[3])
{
    double a = m->j_s + (m->m_s + m->m_b) * m->r_s * m->r_s;
    m11[0] = a;
    m11[1] = a;
    m11[2] = m->j_s;
}

static void coupling_block(const bb_model *m, const double b3[3], double M12[9])
{
    /* M12 = m_b r~ rho~ = m_b (rho r^T - (r . rho) I), rho = l b3, r = -r_s e3 */
    double mb = m->m_b, l = m->l, rs = m->r_s;
    memset(M12, 0, 9 * sizeof(double));
    for (int i = 0; i < 3; i++) {
        RB(M12, i, 2) = -mb * rs * l * b3[i];
        RB(M12, i, i) += mb * rs * l * b3[2];
    }
}

void bb_mass_blocks(const bb_model *m, const double Rb[9], double m11[3], double M12[9], double M21[9], double M22[9])
{
    double mb = m->m_b, l = m->l;
    double b3[3] = {Rb[2], Rb[5], Rb[8]};
    double rho[3] = {l * b3[0], l * b3[1], l * b3[2]};
    coupling_block(m, b3, M12);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) RB(M21, i, j) = RB(M12, j, i);
    double rr = rho[0] * rho[0] + rho[1] * rho[1] + rho[2] * rho[2];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += RB(Rb, i, k) * m->j_b[k] * RB(Rb, j, k);
            RB(M22, i, j) = s - mb * rho[i] * rho[j];
        }
        RB(M22, i, i) += mb * rr;
    }
    sphere_inertia(m, m11);
}

void bb_bias(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3], double h1[3], double h2[3])
{
    /* h = C qdot_r as a vector (never as a matrix product) */
    double mb = m->m_b, l = m->l, rs = m->r_s;
    double rho[3] = {l * Rb[2], l * Rb[5], l * Rb[8]};
    double wr = wb[0] * rho[0] + wb[1] * rho[1] + wb[2] * rho[2];
    double ww = wb[0] * wb[0] + wb[1] * wb[1] + wb[2] * wb[2];
    double q[3];
    for (int i = 0; i < 3; i++) q[i] = wb[i] * wr - rho[i] * ww;     /* w x (w x rho) */
    (void)ws;
    h1[0] = -mb * rs * q[1];                                          /* h1 = -m_b r x q */
    h1[1] = mb * rs * q[0];
    h1[2] = 0.0;
    double wbb[3], Lb[3], c1[3], c2[3];
    mat_t_vec(Rb, wb, wbb);
    for (int i = 0; i < 3; i++) wbb[i] = m->j_b[i] * wbb[i];
    mat_vec(Rb, wbb, Lb);                                              /* R_b J_b R_b^T w_b */
    cross(wb, Lb, c1);
    cross(rho, wb, c2);
    for (int i = 0; i < 3; i++) h2[i] = c1[i] + mb * wr * c2[i];
}

void bb_gravity_body(const bb_model *m, const double b3[3], double G2[3])
{
    /* G2 = m_b g rho x e3; the sphere's G1 is zero */
    double c = m->m_b * m->g * m->l;
    G2[0] = c * b3[1];
    G2[1] = -c * b3[0];
    G2[2] = 0.0;
}

static double sat_width(double x, double width)
{
    /* saturation replacing sgn in Coulomb friction (section 5-5-3) */
    double y = x / width;
    return y > 1.0 ? 1.0 : (y < -1.0 ? -1.0 : y);
}

void bb_friction(const bb_model *m, const double ws[3], const double wb[3], double Ds[3], double Db[3])
{
    /* (4-52)-(4-54) as corrected in the errata:
     * D^{0,b} = D_c1 sat(w_b - w_s) + D_v1 (w_b - w_s)
     * D^{0,s} = D_c1 sat(w_s - w_b) + D_v1 (w_s - w_b) + D_c2 sat(w_s) + D_v2 w_s */
    double w = m->coulomb_width;
    for (int i = 0; i < 3; i++) {
        double rel = ws[i] - wb[i];
        double f1 = m->D_c1[i] * sat_width(rel, w) + m->D_v1[i] * rel;
        Ds[i] = f1 + m->D_c2[i] * sat_width(ws[i], w) + m->D_v2[i] * ws[i];
        Db[i] = -f1;
    }
}

void bb_input_matrix(const bb_model *m, const double Rb[9], double *B)
{
    /* B = (r_s / r_w) [I; -I] R_b W, 6 x n row-major */
    int n = m->n_wheels;
    double k = m->r_s / m->r_w;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int q = 0; q < 3; q++) s += RB(Rb, i, q) * m->W[q * n + j];
            B[i * n + j] = k * s;
            B[(i + 3) * n + j] = -(k * s);
        }
}

static void solve_mass(const bb_model *m, const double Rb[9], const double rhs_s[3], const double rhs_b[3],
                       double ws_dot[3], double wb_dot[3])
{
    /* Schur complement: S wb_dot = rhs_b - M21 M11^-1 rhs_s, ws_dot = M11^-1 (rhs_s - M12 wb_dot) */
    double m11[3], M12[9], M21[9], M22[9], inv[3], T[9], S[9], t[3], r[3];
    bb_mass_blocks(m, Rb, m11, M12, M21, M22);
    for (int i = 0; i < 3; i++) inv[i] = 1.0 / m11[i];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) RB(T, i, j) = inv[i] * RB(M12, i, j);
    mat_mul(M21, T, S);
    for (int i = 0; i < 9; i++) S[i] = M22[i] - S[i];
    for (int i = 0; i < 3; i++) t[i] = inv[i] * rhs_s[i];
    mat_vec(M21, t, r);
    for (int i = 0; i < 3; i++) r[i] = rhs_b[i] - r[i];
    bb_solve3(S, r, wb_dot);
    mat_vec(M12, wb_dot, t);
    for (int i = 0; i < 3; i++) ws_dot[i] = inv[i] * (rhs_s[i] - t[i]);
}

static void wheel_torque_on_sphere(const bb_model *m, const double Rb[9], const double *tau, double out[3])
{
    /* inertial torque of the wheels on the sphere, (r_s / r_w) R_b W tau (4-48) */
    double wt[3], k = m->r_s / m->r_w;
    w_vec(m, tau, wt);
    mat_vec(Rb, wt, out);
    for (int i = 0; i < 3; i++) out[i] = k * out[i];
}

void bb_encoder_rates(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3], double *phi_dot)
{
    /* wheel angle rates relative to the body (errata): (r_s / r_w) W^T R_b^T (w_s - w_b) */
    double d[3] = {ws[0] - wb[0], ws[1] - wb[1], ws[2] - wb[2]}, db[3], k = m->r_s / m->r_w;
    mat_t_vec(Rb, d, db);
    w_t_vec(m, db, phi_dot);
    for (int i = 0; i < m->n_wheels; i++) phi_dot[i] = k * phi_dot[i];
}

void bb_ball_velocity(const bb_model *m, const double ws[3], double v[2])
{
    v[0] = m->r_s * ws[1];                                         /* v_k = r~ omega_s, r = -r_s e3 (4-32, errata) */
    v[1] = -m->r_s * ws[0];
}

void bb_static_acceleration(const bb_model *m, const double b3[3], double out[3])
{
    /* f(b3) = -(M11 + M21)^-1 (G1 + G2) (5-70): the dynamic constraint (5-68) at rest */
    double M12[9], A[9], m11[3], G2[3];
    coupling_block(m, b3, M12);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) RB(A, i, j) = RB(M12, j, i);
    sphere_inertia(m, m11);
    for (int i = 0; i < 3; i++) RB(A, i, i) += m11[i];
    bb_gravity_body(m, b3, G2);
    for (int i = 0; i < 3; i++) G2[i] = -G2[i];
    bb_solve3(A, G2, out);
}

static void f_xy(const bb_model *m, double bx, double by, double out[2])
{
    double b3[3] = {bx, by, sqrt(fmax(0.0, 1.0 - bx * bx - by * by))}, f[3];
    bb_static_acceleration(m, b3, f);
    out[0] = f[0];
    out[1] = f[1];
}

void bb_invert_static_relation(const bb_model *m, const double wd[2], int n_iter, double b3[3])
{
    /* f(b3_xy) = wd on the upper half sphere by repeated first-order Taylor steps (5-73)-(5-75),
     * Jacobian by central differences; stops after n_iter steps or at a step below 1e-12 */
    double b[2] = {0.0, 0.0}, d = 1e-6;
    for (int it = 0; it < n_iter; it++) {
        double f0[2], fp[2], fm[2], A[4], r[2], step[2];
        f_xy(m, b[0], b[1], f0);
        f_xy(m, b[0] + d, b[1], fp);
        f_xy(m, b[0] - d, b[1], fm);
        A[0] = (fp[0] - fm[0]) / (2 * d);
        A[2] = (fp[1] - fm[1]) / (2 * d);
        f_xy(m, b[0], b[1] + d, fp);
        f_xy(m, b[0], b[1] - d, fm);
        A[1] = (fp[0] - fm[0]) / (2 * d);
        A[3] = (fp[1] - fm[1]) / (2 * d);
        r[0] = wd[0] - f0[0];
        r[1] = wd[1] - f0[1];
        double det = A[0] * A[3] - A[1] * A[2];
        step[0] = (A[3] * r[0] - A[1] * r[1]) / det;
        step[1] = (-A[2] * r[0] + A[0] * r[1]) / det;
        b[0] = b[0] + step[0];                                          /* (5-74) */
        b[1] = b[1] + step[1];
        double nb = sqrt(b[0] * b[0] + b[1] * b[1]);
        if (nb > 0.999) {                                                /* stay on the upper half sphere */
            b[0] = b[0] * (0.999 / nb);
            b[1] = b[1] * (0.999 / nb);
        }
        if (fabs(step[0]) + fabs(step[1]) < 1e-12) break;
    }
    b3[0] = b[0];
    b3[1] = b[1];
    b3[2] = sqrt(fmax(0.0, 1.0 - b[0] * b[0] - b[1] * b[1]));          /* (5-75) */
}

void bb_ripple_torque(const bb_model *m, const double *phi, double *out)
{
    /* the double-row omni-wheel ripple (section 8-1, docs/ripple.md): the contact switches rows n
     * times a wheel turn, so wheel j adds A sin(n phi_j + psi_j) + A2 sin(2 n phi_j + psi2_j) */
    double n = m->ripple_switches;
    for (int j = 0; j < m->n_wheels; j++) {
        out[j] = 0.0;
        if (m->ripple_amplitude != 0.0) out[j] = m->ripple_amplitude * sin(n * phi[j] + m->ripple_phase[j]);
        if (m->ripple_amplitude2 != 0.0) out[j] += m->ripple_amplitude2 * sin(2.0 * n * phi[j] + m->ripple_phase2[j]);
    }
}

void bb_accelerations(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3], const double *phi,
                      const double *tau, const double tau_dist[3], double ws_dot[3], double wb_dot[3])
{
    /* (4-55) with friction and the omni-wheel ripple (bb_ripple_torque) added to each motor torque */
    int n = m->n_wheels;
    double u[BB_MAX_WHEELS], tw[3], h1[3], h2[3], Ds[3], Db[3], G2[3], rs_[3], rb_[3];
    bb_ripple_torque(m, phi, u);
    for (int j = 0; j < n; j++) u[j] += tau[j];
    wheel_torque_on_sphere(m, Rb, u, tw);
    bb_bias(m, Rb, ws, wb, h1, h2);
    bb_friction(m, ws, wb, Ds, Db);
    double b3[3] = {Rb[2], Rb[5], Rb[8]};
    bb_gravity_body(m, b3, G2);
    for (int i = 0; i < 3; i++) {
        rs_[i] = tw[i] - h1[i] - Ds[i];
        rb_[i] = tau_dist[i] - tw[i] - h2[i] - G2[i] - Db[i];
    }
    solve_mass(m, Rb, rs_, rb_, ws_dot, wb_dot);
}

void bb_pendulum_acceleration(const bb_model *m, const double Rb[9], const double wb[3], const double tau_dist[3],
                              double wb_dot[3])
{
    /* the body on a held ball, the 3D pendulum of (6-31)/(6-32): M22 wb_dot + h2 + G2 = tau_dist */
    double m11[3], M12[9], M21[9], M22[9], h1[3], h2[3], G2[3], r[3], z[3] = {0.0, 0.0, 0.0};
    double b3[3] = {Rb[2], Rb[5], Rb[8]};
    bb_mass_blocks(m, Rb, m11, M12, M21, M22);
    bb_bias(m, Rb, z, wb, h1, h2);
    bb_gravity_body(m, b3, G2);
    for (int i = 0; i < 3; i++) r[i] = tau_dist[i] - h2[i] - G2[i];
    bb_solve3(M22, r, wb_dot);
}

void bb_partition(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3], int with_friction,
                  double f1[3], double f2[3], double *g1, double *g2)
{
    /* (5-6): [f1; f2] = -M^-1 (C qdot_r + G [+ D]), [g1; g2] = M^-1 B (g1, g2: 3 x n row-major) */
    int n = m->n_wheels;
    double h1[3], h2[3], G2[3], d1[3], d2[3], b3[3] = {Rb[2], Rb[5], Rb[8]};
    bb_bias(m, Rb, ws, wb, h1, h2);
    bb_gravity_body(m, b3, G2);
    for (int i = 0; i < 3; i++) {
        d1[i] = -h1[i];
        d2[i] = -h2[i] - G2[i];
    }
    if (with_friction) {
        double Ds[3], Db[3];
        bb_friction(m, ws, wb, Ds, Db);
        for (int i = 0; i < 3; i++) {
            d1[i] = d1[i] - Ds[i];
            d2[i] = d2[i] - Db[i];
        }
    }
    solve_mass(m, Rb, d1, d2, f1, f2);
    for (int j = 0; j < n; j++) {
        double e[BB_MAX_WHEELS] = {0.0}, tw[3], mtw[3], a1[3], a2[3];
        e[j] = 1.0;
        wheel_torque_on_sphere(m, Rb, e, tw);
        for (int i = 0; i < 3; i++) mtw[i] = -tw[i];
        solve_mass(m, Rb, tw, mtw, a1, a2);
        for (int i = 0; i < 3; i++) {
            g1[i * n + j] = a1[i];
            g2[i * n + j] = a2[i];
        }
    }
}

double bb_energy(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3])
{
    /* 1/2 qdot_r^T M qdot_r + m_b g l b3z (J), sphere centre at height 0 */
    double m11[3], M12[9], M21[9], M22[9], a[3], b[3];
    bb_mass_blocks(m, Rb, m11, M12, M21, M22);
    mat_vec(M12, wb, a);
    mat_vec(M22, wb, b);
    double s1 = 0.0, s2 = 0.0, s3 = 0.0;
    for (int i = 0; i < 3; i++) {
        s1 += ws[i] * m11[i] * ws[i];
        s2 += ws[i] * a[i];
        s3 += wb[i] * b[i];
    }
    return 0.5 * s1 + s2 + 0.5 * s3 + m->m_b * m->g * m->l * Rb[8];
}

/* --- integration ------------------------------------------------------------------------ */
typedef struct {
    double ths[3], thb[3], p[2], ws[3], wb[3], phi[BB_MAX_WHEELS];
} stage;

static void stage_rates(const bb_model *m, const double Rb0[9], const double thb[3], const double ths[3],
                        const double ws[3], const double wb[3], const double *phi, const double *tau,
                        const double tau_dist[3], stage *k)
{
    /* derivatives of the RKMK stage variables (Theta_s, Theta_b, p, omega_s, omega_b, phi) */
    double E[9], Rb[9];
    bb_exp_so3(thb, E);
    mat_mul(E, Rb0, Rb);
    if (m->fixed_ball) {
        k->ws[0] = k->ws[1] = k->ws[2] = 0.0;
        bb_pendulum_acceleration(m, Rb, wb, tau_dist, k->wb);
    } else {
        bb_accelerations(m, Rb, ws, wb, phi, tau, tau_dist, k->ws, k->wb);
    }
    bb_ball_velocity(m, ws, k->p);
    bb_dexpinv_so3(ths, ws, k->ths);
    bb_dexpinv_so3(thb, wb, k->thb);
    bb_encoder_rates(m, Rb, ws, wb, k->phi);
}

void bb_rkmk4_step(const bb_model *m, const double *x, const double *tau, const double tau_dist[3], double h,
                   double *out)
{
    /* one Runge-Kutta-Munthe-Kaas step of order 4: R = exp(Theta~) R_0, Theta by classical RK4
     * from Theta_dot = dexp^-1_Theta omega; inputs held over the step, no re-projection */
    int n = m->n_wheels;
    const double *Rs0 = x + BB_X_RS, *Rb0 = x + BB_X_RB, *p0 = x + BB_X_P, *ws0 = x + BB_X_WS, *wb0 = x + BB_X_WB,
                 *phi0 = x + BB_X_PHI;
    stage k[4];
    double z[3] = {0.0, 0.0, 0.0};
    stage_rates(m, Rb0, z, z, ws0, wb0, phi0, tau, tau_dist, &k[0]);
    const double c_stage[3] = {0.5 * h, 0.5 * h, h};
    for (int s = 1; s < 4; s++) {
        double a = c_stage[s - 1], ths[3], thb[3], ws[3], wb[3], phi[BB_MAX_WHEELS];
        const stage *q = &k[s - 1];
        for (int i = 0; i < 3; i++) {
            ths[i] = a * q->ths[i];
            thb[i] = a * q->thb[i];
            ws[i] = ws0[i] + a * q->ws[i];
            wb[i] = wb0[i] + a * q->wb[i];
        }
        for (int j = 0; j < n; j++) phi[j] = phi0[j] + a * q->phi[j];
        stage_rates(m, Rb0, thb, ths, ws, wb, phi, tau, tau_dist, &k[s]);
    }
    double c = h / 6.0, ths[3], thb[3], E[9];
#define RK(f, i) (c * (k[0].f[i] + 2.0 * (k[1].f[i] + k[2].f[i]) + k[3].f[i]))
    for (int i = 0; i < 3; i++) {
        ths[i] = RK(ths, i);
        thb[i] = RK(thb, i);
    }
    bb_exp_so3(ths, E);
    mat_mul(E, Rs0, out + BB_X_RS);
    bb_exp_so3(thb, E);
    mat_mul(E, Rb0, out + BB_X_RB);
    for (int i = 0; i < 2; i++) out[BB_X_P + i] = p0[i] + RK(p, i);
    for (int i = 0; i < 3; i++) {
        out[BB_X_WS + i] = ws0[i] + RK(ws, i);
        out[BB_X_WB + i] = wb0[i] + RK(wb, i);
    }
    for (int j = 0; j < n; j++) out[BB_X_PHI + j] = phi0[j] + RK(phi, j);
#undef RK
}

int bb_advance(const bb_model *m, double *x, const double *tau, const double tau_dist[3], double T, double h_max,
               long max_substeps)
{
    /* advance x by T in equal RKMK4 steps no longer than h_max; motor torques beyond tau_max
     * (if > 0) are saturated. Returns BB_ST_* bits; x is unchanged when an error bit is set. */
    int n = m->n_wheels, status = 0;
    double u[BB_MAX_WHEELS], a[BB_NX(BB_MAX_WHEELS)], b[BB_NX(BB_MAX_WHEELS)];
    for (int j = 0; j < n; j++)
        if (!isfinite(tau[j])) status |= BB_ST_TAU_NONFINITE;
    for (int i = 0; i < 3; i++)
        if (!isfinite(tau_dist[i])) status |= BB_ST_DIST_NONFINITE;
    if (status) return status;
    for (int j = 0; j < n; j++) {
        u[j] = tau[j];
        if (m->tau_max > 0.0 && fabs(u[j]) > m->tau_max) {
            u[j] = copysign(m->tau_max, u[j]);
            status |= BB_ST_SATURATED;
        }
    }
    double steps = ceil(T / h_max - 1e-9);
    if (!(steps <= (double)max_substeps)) return status | BB_ST_TOO_MANY_SUBSTEPS;
    long ns = steps < 1.0 ? 1 : (long)steps;
    double h = T / (double)ns;
    int nx = BB_NX(n);
    memcpy(a, x, nx * sizeof(double));
    for (long s = 0; s < ns; s++) {
        bb_rkmk4_step(m, a, u, tau_dist, h, b);
        memcpy(a, b, nx * sizeof(double));
    }
    for (int i = 0; i < nx; i++)
        if (!isfinite(a[i])) return status | BB_ST_STATE_NONFINITE;
    memcpy(x, a, nx * sizeof(double));
    return status;
}

void bb_initial_state(const bb_model *m, const double theta0[3], const double omega_b0[3], const double omega_s0[3],
                      const double p0[2], double *x)
{
    /* R_s(0) = I, R_b(0) = Rz(theta3) Ry(theta2) Rx(theta1), encoders at zero */
    memset(x, 0, BB_NX(m->n_wheels) * sizeof(double));
    x[BB_X_RS] = x[BB_X_RS + 4] = x[BB_X_RS + 8] = 1.0;
    bb_rot_from_theta(theta0, x + BB_X_RB);
    x[BB_X_P] = p0[0];
    x[BB_X_P + 1] = p0[1];
    for (int i = 0; i < 3; i++) {
        x[BB_X_WS + i] = omega_s0[i];
        x[BB_X_WB + i] = omega_b0[i];
    }
}
