/* Geometric observers (thesis chapter 6): the attitude measurement from accelerometer and
 * magnetometer (6-12)-(6-17, errata) and the correction step of the SO(3) observer (6-25) and the
 * ballbot observer (6-50, and the derived form of docs/observer.md). The prediction is the plant
 * model core's own integrator (bb_advance). Compiled into the model library (plant/libballbot);
 * bound by observer/_core.py. Rotations row-major, body to inertial; vectors inertial. */
#ifndef GEOMETRIC_OBSERVER_H
#define GEOMETRIC_OBSERVER_H

#include "ballbot.h"

#define BB_PARALLEL_TOL 1e-6   /* readings whose normalised cross product is shorter are parallel */
#define BB_OBS_DIAG 11         /* e_R (3), e_omega_b (3), e_phi (3), V, rotation angle of R_e */

typedef struct {
    int32_t kind;              /* 0 ballbot (section 6-3), 1 so3 (6-25, the 3D pendulum) */
    int32_t form;              /* 0 derived (consistent frames), 1 printed (the equations as printed) */
    double alpha, L1[3], L2[3], L3[3], L4[3];
    double C[9], C_inv[9];     /* encoder map C = (r_s / r_w) W^T and its inverse */
} bb_observer_params;

BB_API int bb_triad(const double v_a[3], const double v_m[3], double M[9]);
BB_API int bb_measured_attitude(const double M0[9], const double acc[3], const double mag[3], double R_y[9]);
BB_API void bb_observer_correct(const bb_observer_params *g, double *x, const double R_y[9], const double gyro[3],
                                const double enc[3], double h, double diag[BB_OBS_DIAG]);

#endif
