/* Disturbance-torque schedules for the plant's tau_dist input (thesis 5-5-5, the "push") and a
 * random torque held per period. Compiled into the model library (plant/libballbot, bound by
 * plant/disturbance.py) and into the DisturbanceSchedule FMU. */
#ifndef BB_DISTURBANCE_H
#define BB_DISTURBANCE_H

#include "ballbot.h"

typedef struct {
    int32_t shape;                /* 0 none, 1 step, 2 pulse, 3 noise */
    int32_t pad;
    double start, duration;       /* s */
    double amplitude[3];          /* N.m, inertial (noise: standard deviation per axis) */
    double period;                /* noise: time each draw is held (s) */
    uint64_t seed;                /* noise: seed of the draws */
} bb_disturbance;

/* the torque at time t (s), N.m inertial:
 *   step: A for t >= t0;  pulse: A for t0 <= t < t0 + dt;  noise: A o z_k for t >= t0, with
 *   z_k ~ N(0, I3) drawn from a generator seeded by (seed, k), k = floor((t - t0) / T);  else 0.
 * Switching times are compared with a tolerance of 1e-9 s (relative above 1 s). */
BB_API void bb_disturbance_value(const bb_disturbance *d, double t, double out[3]);

#endif
