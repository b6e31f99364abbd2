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
    double C[9], C_inv[9];     /* encoder map C = (r_s / r_w) W^T and its inverse (bb_observer_setup) */
    double M0[9];              /* calibration triad of acc_cal, mag_cal (bb_observer_setup) */
    double h_int;              /* internal step of the prediction (s) */
    int32_t init_from_measurement;   /* the first sample sets R^ = R_y, w_b^ = w_y (and phi^ = enc) */
    int32_t max_substeps;      /* internal steps of one prediction at most */
} bb_observer_params;

/* flags of the observer's run-time state (bb_observer_update) */
enum { BB_OBS_STARTED = 0, BB_OBS_CORRECTING = 1, BB_OBS_FALLBACK = 2, BB_OBS_NFLAGS = 3 };

BB_API int bb_triad(const double v_a[3], const double v_m[3], double M[9]);
BB_API int bb_measured_attitude(const double M0[9], const double acc[3], const double mag[3], double R_y[9]);
/* complete g for the prediction model m: C, C_inv and M0 from the calibration readings; 1, or
 * -1 if the readings are zero or parallel (no M0), 0 if C is singular */
BB_API int bb_observer_setup(const bb_model *m, const double acc_cal[3], const double mag_cal[3],
                             bb_observer_params *g);
/* the initial estimate: x (three wheels) zero but R_s = I, R_b = Rz Ry Rx of theta_hat0; R_y = I;
 * no flag raised */
BB_API void bb_observer_reset(const double theta_hat0[3], double *x, double R_y[9], int32_t flags[BB_OBS_NFLAGS]);
/* one sample: predict x (layout of ballbot.h, three wheels) over the last period h with the held
 * tau (per wheel) and tau_dist (inertial) by the model core's integrator (not at the first sample),
 * take R_y from acc/mag (the last good one if they are unusable: flag BB_OBS_FALLBACK), then
 * correct (bb_observer_correct). R_y[9] and flags[BB_OBS_NFLAGS] are the rest of the state.
 * Returns the prediction's bb_advance status (nothing corrected when it has an error bit) */
BB_API int bb_observer_update(const bb_model *m, const bb_observer_params *g, double *x, double R_y[9],
                              int32_t flags[BB_OBS_NFLAGS], const double gyro[3], const double acc[3],
                              const double mag[3], const double enc[3], const double tau[3], const double tau_dist[3],
                              double h, double diag[BB_OBS_DIAG]);
BB_API void bb_observer_correct(const bb_observer_params *g, double *x, const double R_y[9], const double gyro[3],
                                const double enc[3], double h, double diag[BB_OBS_DIAG]);

#endif
