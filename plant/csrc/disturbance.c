/* Disturbance-torque schedules; declarations in disturbance.h. */
#include "disturbance.h"

#include <math.h>

void bb_disturbance_value(const bb_disturbance *d, double t, double out[3])
{
    double eps = 1e-9 * fmax(1.0, fabs(t));
    int started = t >= d->start - eps, on = 0;
    for (int i = 0; i < 3; i++) out[i] = 0.0;
    if (d->shape == 3) {
        if (!started) return;
        /* draw k: reproducible from (seed, k) alone, so the same at any step that divides T and
         * after an FMU state restore; the generator is seeded by splitmix64 of the pair */
        uint64_t k = (uint64_t)floor((t - d->start + eps) / d->period);
        bb_rng r;
        bb_rng_seed(&r, d->seed);
        bb_rng_seed(&r, r.s[0] ^ k);
        for (int i = 0; i < 3; i++) out[i] = d->amplitude[i] * bb_rng_normal(&r);
        return;
    }
    on = (d->shape == 1 && started) || (d->shape == 2 && started && t < d->start + d->duration - eps);
    if (on)
        for (int i = 0; i < 3; i++) out[i] = d->amplitude[i];
}
