/* Run-time state and derived data of the native BallbotPlant, BallbotPlant4 and Pendulum3D
 * (model part plant_fmu.c); N_WHEELS comes from config.h. */
#ifndef PLANT_FMU_H
#define PLANT_FMU_H

#include "ballbot.h"

typedef struct {
    double x[BB_NX(N_WHEELS)];            /* model state, layout of ballbot.h */
    bb_rng rng;                           /* sensor-noise generator */
} model_state;

typedef struct {
    bb_model model;
    bb_sensors sensors;
    double y[BB_N_OUTPUTS(N_WHEELS)];     /* the core's outputs, before mapping to variables */
} model_cache;

#endif
