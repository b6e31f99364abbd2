/* The native DisturbanceSchedule (disturbance_fmu.c): the torque is a function of time alone. */
#ifndef DISTURBANCE_FMU_H
#define DISTURBANCE_FMU_H

#include "disturbance.h"

typedef struct {
    int32_t none;
} model_state;
typedef struct {
    bb_disturbance d;
} model_cache;

#endif
