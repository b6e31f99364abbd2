/* Position references of the shape-space planner (thesis section 5-5) and of the trajectory
 * planner (trajectory.h): set point, circle (5-78), sinusoidal segments through vertices (5-5-6,
 * errata form) and a figure-eight (docs/trajectory.md). Compiled into the model library
 * (plant/libballbot, bound by controller/reference.py) and into the ReferenceGenerator FMU. */
#ifndef BB_REFERENCE_H
#define BB_REFERENCE_H

#include "ballbot.h"

#define BB_REF_MAX_VERTICES 8
#define BB_REF_OUT 6              /* p_ref (2), v_ref (2), a_ref (2) */

typedef struct {
    int32_t kind;                 /* 0 set point, 1 circle, 2 segments, 3 figure-eight */
    int32_t n_vertices;           /* segments: 2..BB_REF_MAX_VERTICES */
    double p_d[2];                /* set point (m) */
    double center[2], radius, rate;               /* circle, figure-eight: c_0 (m), a (m), c (rad/s) */
    double vertices[2 * BB_REF_MAX_VERTICES];     /* segments: (x, y) per vertex (m) */
    double t_delta;               /* segments: time between two vertices (s) */
} bb_reference;

/* the reference at time t (s): out = p (m), v (m/s), a (m/s^2), inertial x-y */
BB_API void bb_reference_value(const bb_reference *r, double t, double out[BB_REF_OUT]);

#endif
