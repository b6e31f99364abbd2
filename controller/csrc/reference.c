/* Position references; declarations and references in reference.h. */
#include "reference.h"

#include <math.h>

void bb_reference_value(const bb_reference *r, double t, double out[BB_REF_OUT])
{
    if (r->kind == 0) {                                    /* set point */
        out[0] = r->p_d[0];
        out[1] = r->p_d[1];
        for (int i = 2; i < 6; i++) out[i] = 0.0;
        return;
    }
    if (r->kind == 1) {                                    /* circle (5-78) */
        double a = r->radius, c = r->rate, s = sin(c * t), co = cos(c * t);
        out[0] = r->center[0] + a * s;                     /* p = c_0 + a [sin ct, cos ct] */
        out[1] = r->center[1] + a * co;
        out[2] = a * c * co;                               /* v = a c [cos ct, -sin ct] */
        out[3] = -a * c * s;
        out[4] = -a * c * c * s;                           /* a = -a c^2 [sin ct, cos ct] */
        out[5] = -a * c * c * co;
        return;
    }
    if (r->kind == 3) {                                    /* figure-eight (lemniscate of Gerono) */
        double a = r->radius, c = r->rate, s1 = sin(c * t), c1 = cos(c * t), s2 = sin(2 * c * t), c2 = cos(2 * c * t);
        out[0] = r->center[0] + a * s1;                    /* p = c_0 + a [sin ct, sin(2ct) / 2] */
        out[1] = r->center[1] + 0.5 * a * s2;
        out[2] = a * c * c1;                               /* v = a c [cos ct, cos 2ct] */
        out[3] = a * c * c2;
        out[4] = -a * c * c * s1;                          /* a = -a c^2 [sin ct, 2 sin 2ct] */
        out[5] = -2.0 * a * c * c * s2;
        return;
    }
    /* segments p_i -> p_j in t_delta: p = p_i + (p_j - p_i) (1 - cos(pi tau / t_delta)) / 2 (5-5-6, errata) */
    int n = r->n_vertices;
    double kf = floor(t / r->t_delta), tau = t - kf * r->t_delta;
    long long k = (long long)kf;
    int i = (int)(((k % n) + n) % n), j = (i + 1) % n;
    double w = 3.141592653589793 / r->t_delta, s = sin(w * tau), co = cos(w * tau);
    for (int e = 0; e < 2; e++) {
        double pi_ = r->vertices[2 * i + e], d = r->vertices[2 * j + e] - pi_;
        out[e] = pi_ + d * 0.5 * (1 - co);
        out[2 + e] = d * 0.5 * w * s;
        out[4 + e] = d * 0.5 * w * w * co;
    }
}
