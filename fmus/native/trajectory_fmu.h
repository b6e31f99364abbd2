/* Run-time state and derived data of the native TrajectoryController (trajectory_fmu.c). */
#ifndef TRAJECTORY_FMU_H
#define TRAJECTORY_FMU_H

#include "trajectory.h"

typedef struct {
    int32_t planned;                      /* the plan was made (at the first step whose R_b is a rotation) */
    double t0;                            /* when (s): the plan's time origin */
    double h;                             /* its step (s); 0 before the plan */
    double x0[BB_TRAJ_NS];                /* the state it was made from: R_b, omega_b, omega_s, p */
    double z[2];                          /* the path-frame integral of the position error (m.s) */
} model_state;

typedef struct {
    bb_model model;                       /* the controller's own model of the robot */
    bb_traj_params tp;
    double *plan;                         /* xs, us, K, psi of the plan (inst->alloc), or NULL */
    double from[BB_TRAJ_NS];              /* the state, model and parameters the plan was made with */
    bb_model from_model;
    bb_traj_params from_tp;
} model_cache;

#define MODEL_RELEASE 1

#endif
