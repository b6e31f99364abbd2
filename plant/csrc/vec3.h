/* Small 3-vector and 3x3 helpers for the control and observer kernels (controller/csrc,
 * observer/csrc). Row-major matrices; results may alias the inputs. The model core keeps its
 * own loops (ballbot_model.c), whose operation order the recorded results depend on. */
#ifndef BALLBOT_VEC3_H
#define BALLBOT_VEC3_H

#include <math.h>
#include <string.h>

static inline void cross(const double a[3], const double b[3], double out[3])
{
    double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

static inline double dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static inline double norm(const double a[3]) { return sqrt(dot(a, a)); }

static inline void mat_vec(const double A[9], const double v[3], double out[3])
{
    double r[3];
    for (int i = 0; i < 3; i++) r[i] = A[3 * i] * v[0] + A[3 * i + 1] * v[1] + A[3 * i + 2] * v[2];
    memcpy(out, r, sizeof r);
}

static inline void mat_t_vec(const double A[9], const double v[3], double out[3])
{
    double r[3];
    for (int i = 0; i < 3; i++) r[i] = A[i] * v[0] + A[3 + i] * v[1] + A[6 + i] * v[2];
    memcpy(out, r, sizeof r);
}

#endif
