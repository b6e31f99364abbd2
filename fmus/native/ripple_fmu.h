/* Run-time state and derived data of the native RippleCanceller FMUs (ripple_fmu.c). */
#ifndef RIPPLE_FMU_H
#define RIPPLE_FMU_H

#include "ripple.h"

typedef struct {
    double s[BB_RIP_STATE_MAX(N_WHEELS)];   /* the kernel's state (bb_ripple_state_size of it used) */
} model_state;

typedef struct {
    bb_model model;                         /* the canceller's own model of the robot */
    bb_ripple_params p;
} model_cache;

#endif
