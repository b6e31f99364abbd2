/* Error-state extended Kalman filter on the ballbot's configuration space (thesis section 8-1,
 * docs/observer.md "Minimum-variance observer"). Error state (12): the attitude error on the Lie
 * algebra, theta with R_b = exp(theta~) R_b^ (inertial frame), then d omega_b, d omega_s
 * (inertial, rad/s) and d phi (rad, per wheel). The prediction is the model core's own step
 * (bb_advance); its Jacobians in the state and in the body torque are central differences of that
 * step. Rounded encoders are read at their count changes (ekf.c, rows). Compiled into the model
 * library (plant/libballbot); bound by observer/_core.py. Matrices row-major. */
#ifndef BB_EKF_H
#define BB_EKF_H

#include "ballbot.h"

#define BB_EKF_N 12            /* error state: theta (3), omega_b (3), omega_s (3), phi (3) */

/* status bits of bb_ekf_correct, besides those of bb_advance */
#define BB_EKF_NO_ACC 32       /* accelerometer reading zero: its rows left out */
#define BB_EKF_NO_MAG 64       /* magnetometer reading zero: its rows left out */
#define BB_EKF_NOT_PD 128      /* innovation or state covariance not positive definite */

typedef struct {
    double var_gyro, var_acc, var_mag, var_enc; /* white measurement noise variances per sample */
    double enc_quantum;                          /* encoder resolution (rad), 0 = not rounded */
    double q_omega_b, q_omega_s;                 /* angular-acceleration noise densities, rad2/s3 */
    double var_dist[3];                          /* variance of the unknown body torque (inertial), N2.m2:
                                                    white per sample and held over it */
    double v_acc[3], v_mag[3];                   /* unit directions, inertial: the readings at R_b = I */
    double eps;                                  /* step of the central-difference Jacobian */
} bb_ekf_params;

BB_API int bb_ekf_predict(const bb_model *m, const bb_ekf_params *e, double *x, double P[BB_EKF_N * BB_EKF_N],
                          const double tau[3], const double tau_dist[3], double h, double h_int, long max_substeps);
/* enc_prev: the last sample's encoder readings, NULL at the first sample; h: the period since it (s);
 * out: the NIS and its degrees of freedom */
BB_API int bb_ekf_correct(const bb_model *mdl, const bb_ekf_params *e, double *x, double P[BB_EKF_N * BB_EKF_N],
                          const double gyro[3], const double acc[3], const double mag[3], const double enc[3],
                          const double *enc_prev, double h, double *nis, int *nis_dof);
BB_API void bb_ekf_error(const double *x_hat, const double Rb[9], const double wb[3], const double ws[3],
                         double err[9]);

#endif
