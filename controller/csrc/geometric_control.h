/* Geometric attitude control (thesis section 5-3) and the shape-space position planner (5-4)
 * over the C model core: error functions on SO(3) and S^2 (3-34)-(3-36), (5-2), (5-5), the
 * computed-torque laws (5-11), (5-12), (5-19), the sliding-mode laws (5-32), (5-44), (5-46),
 * (5-56), the planner (5-63), (5-67), (5-76), (5-77) with the inversion (5-73)-(5-75).
 * Compiled into the same library as the model (plant/libballbot); bound by controller/_core.py.
 * Frames: vectors inertial; rotations row-major, moving frame to inertial. */
#ifndef GEOMETRIC_CONTROL_H
#define GEOMETRIC_CONTROL_H

#include "ballbot.h"

typedef struct {
    int32_t law;              /* 0 computed torque, 1 sliding mode */
    int32_t manifold;         /* 0 SO(3), 1 S^2 */
    int32_t switching;        /* 0 sgn, 1 sat */
    int32_t use_friction;     /* include the model's friction in f2 */
    int32_t position_control; /* plan b_d from the position reference, else R_d = I */
    int32_t n_iter;           /* Taylor-inversion iterations of (5-74) */
    double k_p, K_d[3], alpha, k, eta, Delta;        /* attitude gains */
    double C_p, C_d, C_i, omega_s_dot_max;            /* planner gains, (5-76) limit */
    double heading[3];                                /* unit b1_d */
} bb_geometric_params;

/* inputs of one sample (bb_geometric_update), in this order */
#define BB_GC_IN 26           /* R_b (9), omega_s, omega_b, p (2), v (2), p_ref (2), v_ref (2), a_ref (2), dt */
/* outputs for n wheels: tau (n), b_d (3), e_att (3), e_omega (3), S (3), V1, V2, omega_s_dot_d (2) */
#define BB_GC_OUT(n) (16 + (n))

/* complete g for model m: heading normalised to unit length, omega_s_dot_max = |f(b3_max)| of
 * (5-76) with b3_max = [sin max_tilt, 0, cos max_tilt] */
BB_API void bb_geometric_prepare(const bb_model *m, double max_tilt, bb_geometric_params *g);
BB_API double bb_sgn(double s);                 /* standard sign: +1 for s > 0, 0 at 0 */
BB_API double bb_sat(double s, double delta);   /* s / delta inside |s| <= delta, sgn(s) outside */
BB_API void bb_attitude_from_axis(const double b3d[3], const double b1d[3], double Rd[9]);
BB_API void bb_attitude_law(const bb_model *m, const bb_geometric_params *g, const double Rb[9], const double ws[3],
                            const double wb[3], const double Rd[9], const double bd[3], const double wd[3],
                            const double wd_dot[3], double *out);
BB_API void bb_plan(const bb_model *m, const bb_geometric_params *g, const double p[2], const double v[2],
                    const double p_ref[2], const double v_ref[2], const double a_ref[2], double dt, double integral[2],
                    double b3d[3], double wd[2]);
/* one sample: planner (if position_control) and law; returns 1, 0 if any output is not finite,
 * -1 (nothing computed) if R_b is not a rotation (R^T R = I to 1e-6, det > 0) */
BB_API int bb_geometric_update(const bb_model *m, const bb_geometric_params *g, const double in[BB_GC_IN],
                               double integral[2], double *y);

/* what bb_geometric_sample found (bits) */
enum {
    BB_GC_INPUT_NONFINITE = 1,    /* an input is not finite: nothing computed (an error) */
    BB_GC_NOT_ROTATION = 2,       /* R_b is not a rotation: torque 0, b_d = e3 */
    BB_GC_OVERFLOW = 4,           /* non-finite result inside Lemma 1's domain from finite inputs (an error) */
    BB_GC_OUT_OF_DOMAIN = 8,      /* b3z <= 0, g2 singular, or R_b not a rotation */
    BB_GC_ZEROED = 16,            /* outside the domain: the non-finite outputs set to 0 */
    BB_GC_SATURATED = 32          /* torque clipped at tau_sat */
};
/* one sample of the controller as a component: bb_geometric_update, then what the law does at the
 * edges of its domain (Lemma 1): an R_b that is no rotation gives no torque; outside b3z > 0 a
 * non-finite result (g2 singular) becomes 0; a torque beyond tau_sat is clipped. Returns the bits
 * above (0: a regular sample) */
BB_API int bb_geometric_sample(const bb_model *m, const bb_geometric_params *g, double tau_sat,
                               const double in[BB_GC_IN], double integral[2], double *y);

#endif
