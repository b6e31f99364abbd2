/* Run-time state and derived data of the native GeometricObserver (observer_fmu.c). */
#ifndef OBSERVER_FMU_H
#define OBSERVER_FMU_H

#include "geometric_observer.h"

typedef struct {
    double x[BB_NX(3)];                   /* the estimate, the model core's state layout */
    double R_y[9];                        /* the last measured attitude */
    int32_t flags[BB_OBS_NFLAGS];         /* started, correcting, fallback */
} model_state;

typedef struct {
    bb_model model;                       /* the observer's prediction model */
    bb_observer_params g;
} model_cache;

#endif
