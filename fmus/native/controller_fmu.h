/* Run-time state and derived data of the native GeometricController and GeometricController4
 * (controller_fmu.c); N_WHEELS comes from config.h. */
#ifndef CONTROLLER_FMU_H
#define CONTROLLER_FMU_H

#include "geometric_control.h"

typedef struct {
    double integral[2];                   /* the planner's integral of the position error (m.s) */
} model_state;

typedef struct {
    bb_model model;                       /* the controller's own model of the robot */
    bb_geometric_params g;
} model_cache;

#endif
