/* Trajectory planning with the full dynamics and one tracking controller for position and
 * attitude (thesis 8-1, recommendations 2 and 3; docs/trajectory.md).
 *
 * The plan is iterative LQR (iLQR) over the model core's own step, x_{k+1} = f(x_k, u_k) =
 * bb_advance(x_k, u_k, h): every planned state is a solution of the plant's integrator, so the
 * plan is dynamically feasible by construction. Its linearisations A_k = df/d(delta x),
 * B_k = df/du are central differences of that step on the Lie-algebra error state
 *
 *   delta = (theta_b, d omega_b, d omega_s, d p)  (11),  R_b = exp(theta_b~) R_b^  (inertial),
 *
 * the only states the dynamics depend on (R_s and the wheel angles do not enter them). The
 * tracker is the time-varying LQR of the same A_k, B_k, with the integral z of the position
 * error expressed in the frame of the planned path (it turns with the planned velocity, where a
 * floor friction along the path is constant):
 *
 *   u = u_k - K_k [delta(x, x_k); z],  z_{k+1} = z_k + h Rot(psi_k)^T (p - p_k).
 *
 * Compiled into the model library (plant/libballbot, bound by controller/trajectory.py) and into
 * the TrajectoryController FMU. Pure C99: the caller owns every buffer.
 */
#ifndef BB_TRAJECTORY_H
#define BB_TRAJECTORY_H

#include "ballbot.h"
#include "reference.h"

#define BB_TRAJ_ND 11           /* error state: theta_b (3), omega_b (3), omega_s (3), p (2) */
#define BB_TRAJ_NA 13           /* with the path-frame integral of the position error (2) */
#define BB_TRAJ_NS 17           /* a planned sample: R_b (9), omega_b (3), omega_s (3), p (2) */
#define BB_TRAJ_MAX_N 10000000  /* samples in a plan at most */

/* the plan's diagnostics: the entries of bb_traj_plan's info */
enum {
    BB_TRAJ_INFO_ITERATIONS,        /* iLQR iterations */
    BB_TRAJ_INFO_COST,              /* the plan's cost */
    BB_TRAJ_INFO_MAX_TILT,          /* rad */
    BB_TRAJ_INFO_MAX_TORQUE,        /* max |tau|, N m */
    BB_TRAJ_INFO_RMS_ERROR,         /* m: the plan against the path after the lead-in, RMS */
    BB_TRAJ_INFO_FINAL_ERROR,       /* m: at the horizon */
    BB_TRAJ_INFO_JACOBIAN_COLUMNS,  /* central-difference columns computed */
    BB_TRAJ_INFO                    /* their number */
};

/* status bits of bb_traj_plan */
enum {
    BB_PLAN_NOT_CONVERGED = 1,  /* the cost had not settled at max_iter, or the iteration got stuck (a failed
                                   step in a linearisation, no positive-definite Q_uu): the last plan is kept,
                                   still a rollout of the step */
    BB_PLAN_TILT = 2,           /* the plan leans beyond max_tilt (a penalty, not a constraint) */
    BB_PLAN_FAILED = 8          /* no rollout stayed finite and upright: there is no plan */
};

typedef struct {
    bb_reference path;          /* the desired ball path (reference.h) */
    double lead_in;             /* s: the reference blends from the start position onto the path */
    double h;                   /* s: the plan's sample period (the tracker's too) */
    double h_int;               /* s: the integrator's step inside one sample (the plant's) */
    int32_t n;                  /* samples in the plan: horizon n h */
    int32_t jacobian_stride;    /* A_k, B_k computed every stride samples and held in between */
    int32_t max_iter;           /* iLQR iterations at most */
    int32_t use_friction;       /* plan with the model's friction (0: the model without it) */
    double tol;                 /* stop once an iteration lowers the cost by less than tol (relative) */
    double q_p, q_v, q_w, r;    /* planning cost: position (1/m2), velocity (s2/m2), body rate (s2/rad2),
                                   torque (1/N2m2) */
    double max_tilt, max_torque;   /* rad, N m: the limits the plan keeps */
    double w_limit;             /* weight of the penalties beyond the limits */
    double k_theta, k_omega_b, k_omega_s, k_p, k_i, k_u;   /* tracking weights of the TVLQR */
    double v_min;               /* m/s: slower than this the path frame keeps its heading */
    double tau_sat;             /* N m: the tracker's torque limit (the plan keeps max_torque below it) */
} bb_traj_params;

/* doubles of workspace bb_traj_plan needs for n samples and nu wheels */
BB_API size_t bb_traj_workspace(int n, int nu);
/* sizeof(bb_traj_params): the Python binding checks its struct against it */
BB_API size_t bb_traj_params_size(void);
/* 1 if the parameters can make a plan, else 0 with msg naming the parameter at fault */
BB_API int bb_traj_check(const bb_traj_params *pp, int nu, char *msg, size_t len);
/* The desired ball position and velocity at sample k of the plan from start position p0: the
 * path, blended from p0 over the lead-in by the quintic s(t/T) = 10s^3 - 15s^4 + 6s^5. */
BB_API void bb_traj_reference(const bb_traj_params *pp, const double p0[2], double t, double out[4]);
/* Plan from the robot's state `start` (a sample: R_b, omega_b, omega_s, p; BB_TRAJ_NS) with the
 * model m (its friction left out unless use_friction): xs ((n+1) x BB_TRAJ_NS), us (n x nu),
 * K (n x nu x BB_TRAJ_NA), psi (n), info (BB_TRAJ_INFO). Returns BB_TRAJ_* bits. */
BB_API int bb_traj_plan(const bb_model *m, const bb_traj_params *pp, const double *start, double *work, double *xs,
                        double *us, double *K, double *psi, double *info);
/* The tracker at time t from the plan's start: in = R_b (9), omega_b (3), omega_s (3), p (2) (the
 * controller's standard inputs, a sample's layout), z the integral (2, advanced by h); out =
 * tau (nu), p_plan (2), R_b_plan (9), e_att (3), e_p (2), z (2) (BB_TRAJ_OUT(nu)). Beyond the
 * horizon the last sample and gains are held; a torque beyond tau_sat is clipped to it.
 * Returns BB_TRACK_BEYOND and BB_TRACK_CLIPPED bits. */
#define BB_TRAJ_OUT(nu) ((nu) + 18)
/* status bits of bb_traj_track */
enum {
    BB_TRACK_BEYOND = 1,        /* beyond the horizon: the last sample and gains held */
    BB_TRACK_CLIPPED = 2,       /* a torque beyond tau_sat clipped to it */
    BB_TRACK_NONFINITE = 4      /* the torque is not finite (an input beyond the model's range): out not written */
};
BB_API int bb_traj_track(const bb_traj_params *pp, int nu, const double *xs, const double *us, const double *K,
                         const double *psi, double t, const double *in, double z[2], double *out);

#endif
