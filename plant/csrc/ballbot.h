/* The coordinate-free ballbot model of the thesis (chapter 4), its sensors (section 6-1) and
 * its integrator: the one implementation of the plant, used by the Python library through
 * ctypes (plant/_core.py) and compiled into the native BallbotPlant and Pendulum3D FMUs.
 *
 * Frames: every vector is inertial unless its name says body; rotation matrices map the moving
 * frame into the inertial frame and are stored row-major (R[3*i + j] = R_ij).
 * Reduced velocities qdot_r = [omega_s; omega_b] (errata: this order).
 *
 * State layout x (double[BB_X_PHI + n]):
 *   R_s (9, row-major), R_b (9), p (2), omega_s (3), omega_b (3), phi (n wheel angles)
 *
 * Pure C99 with <math.h> only: no allocation, no globals, thread safe.
 */
#ifndef BALLBOT_H
#define BALLBOT_H

#include <stdint.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef BB_API          /* exported from the Python binding's library; -DBB_API= inside an FMU */
#    if defined(_WIN32)
#        define BB_API __declspec(dllexport)
#    else
#        define BB_API __attribute__((visibility("default")))
#    endif
#endif

#define BB_VERSION 2           /* bumped whenever the model's equations or layouts change */
#define BB_MAX_WHEELS 8
#define BB_MAX_SUBSTEPS 100000L   /* internal steps of one advance at most: a smaller h_int is an error, not a hang */
#define BB_PI 3.14159265358979323846
#define BB_HALF_PI (0.5 * BB_PI)
#define BB_STR_(x) #x
#define BB_STR(x) BB_STR_(x)       /* a constant's digits in a string literal (a message) */

/* state layout */
#define BB_X_RS 0
#define BB_X_RB 9
#define BB_X_P 18
#define BB_X_WS 20
#define BB_X_WB 23
#define BB_X_PHI 26
#define BB_NX(n) (BB_X_PHI + (n))

/* status bits of bb_advance */
#define BB_ST_TAU_NONFINITE 1
#define BB_ST_DIST_NONFINITE 2
#define BB_ST_STATE_NONFINITE 4
#define BB_ST_SATURATED 8
#define BB_ST_TOO_MANY_SUBSTEPS 16

/* Physical parameters (Table 5-1 / 7-1 names; SI units) and the wheel map W (4-43). */
typedef struct {
    double m_s, m_b, j_s, j_b[3], l, r_s, r_w, g;       /* kg, kg, kg m2, kg m2, m, m, m, m/s2 */
    double D_c1[3], D_v1[3], D_c2[3], D_v2[3];          /* friction (4-52)-(4-54) */
    double coulomb_width;                               /* rad/s */
    double ripple_amplitude, ripple_switches;           /* N m, 1: A sin(n phi_j + psi_j) on wheel j */
    double ripple_phase[BB_MAX_WHEELS];                 /* rad: psi_j, one per wheel */
    double ripple_amplitude2;                           /* N m: second harmonic A2 sin(2 n phi_j + psi2_j) */
    double ripple_phase2[BB_MAX_WHEELS];                /* rad: psi2_j */
    double tau_max;                                     /* N m per wheel, 0 = no limit */
    int32_t fixed_ball;                                 /* 1: the 3D pendulum of (6-31) */
    int32_t n_wheels;
    double W[3 * BB_MAX_WHEELS];                        /* W (3 x n, row-major: W[i*n + j]) */
} bb_model;

/* Sensor models of section 6-1 and the noise generator (state: 4 x uint64). */
typedef struct {
    double bias[9 + BB_MAX_WHEELS]; /* gyro (3), acc (3), mag (3), enc (one per wheel) biases */
    double sigma[4];               /* noise std of gyro, acc, mag, enc */
    double enc_quantum;            /* rad, 0 = continuous */
    double m_hat[3];               /* unit magnetic field direction, inertial */
    int32_t noisy;
} bb_sensors;

typedef struct {
    uint64_t s[4];
} bb_rng;

/* --- model (plant/csrc/ballbot_model.c) ----------------------------------------------- */
BB_API int bb_version(void);
/* BB_MAX_SUBSTEPS, for the Python binding (plant/_core.py) */
BB_API extern const long bb_max_substeps;
BB_API size_t bb_model_size(void);
BB_API int bb_model_check(const bb_model *m, char *msg, size_t len);
BB_API int bb_omni_layout(double alpha, int n, double *r_hat, double *u_hat, char *msg, size_t len);
BB_API int bb_wheel_matrix(const double *r_hat, const double *u_hat, int n, double *W, char *msg, size_t len);

BB_API void bb_exp_so3(const double w[3], double R[9]);
/* w = log(R)^vee, the rotation vector of R (|w| <= pi) */
BB_API void bb_log_so3(const double R[9], double w[3]);
BB_API void bb_dexpinv_so3(const double w[3], const double v[3], double out[3]);
BB_API void bb_rot_from_theta(const double theta[3], double R[9]);
BB_API int bb_solve3(const double A[9], const double b[3], double x[3]);
/* 0 if R is a rotation (R^T R = I to 1e-6, det R > 0), 1 if R^T R != I (or not finite), 2 if det R <= 0 */
BB_API int bb_rotation_problem(const double R[9]);
BB_API void bb_so3_errors(const double R[9], const double Rd[9], double *phi, double e_R[3]);
BB_API void bb_so3_error_rate(const double R[9], const double Rd[9], const double e_w[3], double out[3]);
BB_API void bb_s2_errors(const double b3[3], const double bd[3], double *phi, double e_b3[3]);
BB_API void bb_s2_error_rate(const double b3[3], const double bd[3], const double w[3], const double wd[3],
                             double out[3]);

BB_API void bb_mass_blocks(const bb_model *m, const double Rb[9], double m11[3], double M12[9], double M21[9],
                           double M22[9]);
BB_API void bb_bias(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3], double h1[3],
                    double h2[3]);
BB_API void bb_gravity_body(const bb_model *m, const double b3[3], double G2[3]);
BB_API void bb_friction(const bb_model *m, const double ws[3], const double wb[3], double Ds[3], double Db[3]);
BB_API void bb_input_matrix(const bb_model *m, const double Rb[9], double *B);
BB_API void bb_ball_velocity(const bb_model *m, const double ws[3], double v[2]);
BB_API void bb_static_acceleration(const bb_model *m, const double b3[3], double out[3]);
BB_API void bb_invert_static_relation(const bb_model *m, const double wd[2], int n_iter, double b3[3]);
/* the omni-wheel ripple torque of each wheel at the wheel angles phi (n of them) */
BB_API void bb_ripple_torque(const bb_model *m, const double *phi, double *out);
BB_API void bb_accelerations(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3],
                             const double *phi, const double *tau, const double tau_dist[3], double ws_dot[3],
                             double wb_dot[3]);
BB_API void bb_pendulum_acceleration(const bb_model *m, const double Rb[9], const double wb[3],
                                     const double tau_dist[3], double wb_dot[3]);
BB_API void bb_partition(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3],
                         int with_friction, double f1[3], double f2[3], double *g1, double *g2);
BB_API void bb_encoder_rates(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3],
                             double *phi_dot);
BB_API double bb_energy(const bb_model *m, const double Rb[9], const double ws[3], const double wb[3]);
BB_API void bb_rkmk4_step(const bb_model *m, const double *x, const double *tau, const double tau_dist[3], double h,
                          double *out);
BB_API int bb_advance(const bb_model *m, double *x, const double *tau, const double tau_dist[3], double T, double h_max,
                      long max_substeps);
BB_API void bb_initial_state(const bb_model *m, const double theta0[3], const double omega_b0[3],
                             const double omega_s0[3], const double p0[2], double *x);

/* --- sensors and noise (plant/csrc/ballbot_sensors.c) -------------------------------- */
#define BB_N_OUTPUTS(n) (41 + (n))   /* real outputs for n wheels (44 for three) */
#define BB_N_NOISE(n) (9 + (n))      /* standard-normal draws per sample: gyro, acc, mag, enc */
BB_API void bb_rng_seed(bb_rng *r, uint64_t seed);
BB_API double bb_rng_normal(bb_rng *r);
BB_API int bb_sensors_check(int n, const double *bias, const double sigma[4], double enc_quantum,
                            const double mag_field[3], char *msg, size_t len);
BB_API void bb_sensors_init(bb_sensors *s, int n, const double *bias, const double sigma[4], double enc_quantum,
                            const double mag_field[3]);
BB_API void bb_sensor_readings(const bb_sensors *s, int n, const double Rb[9], const double wb[3], const double *phi,
                               const double *z, double gyro[3], double acc[3], double mag[3], double *enc);
BB_API void bb_fill_outputs(const bb_model *m, const bb_sensors *s, bb_rng *rng, const double *x, double *y);

#ifdef __cplusplus
}
#endif
#endif
