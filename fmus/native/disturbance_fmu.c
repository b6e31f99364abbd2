/* The model part of the native DisturbanceSchedule: the parameters as a bb_disturbance (checked
 * as plant.disturbance.DisturbanceSchedule checks them), tau_dist at the sample time (the kernel
 * of plant/csrc/disturbance.c). */
#include "fmu.h"

static const char *const SHAPES[] = {"none", "step", "pulse", "noise"};

int model_build(fmu_instance *inst)
{
    bb_disturbance *d = &inst->c.d;
    int shape = fmu_choice(inst, V_shape, "shape", SHAPES, 4);
    if (shape < 0) return 0;
    if (shape == 2 && !(V(duration) > 0.0))
        return fmu_error(inst, "parameter 'duration' must be > 0 for a pulse, got %g", V(duration)), 0;
    if (!fmu_positive(inst, V_period, 1, "period")) return 0;
    if (V(seed) < 0.0) return fmu_error(inst, "parameter 'seed' must be an integer >= 0, got %.0f", V(seed)), 0;
    d->shape = shape;
    d->start = V(start);
    d->duration = V(duration);
    for (int i = 0; i < 3; i++) {
        d->amplitude[i] = inst->d.v[V_amplitude + i];
        if (shape == 3 && d->amplitude[i] < 0.0)
            return fmu_error(inst,
                             "parameter 'amplitude' is a standard deviation for noise, >= 0, got element "
                             "%d = %g",
                             i + 1, d->amplitude[i]),
                   0;
    }
    d->period = V(period);
    d->seed = (uint64_t)V(seed);
    return 1;
}

int model_initialise(fmu_instance *inst)
{
    if (!model_build(inst)) return 0;
    bb_disturbance_value(&inst->c.d, inst->d.start_time, &V(tau_dist));
    return 1;
}

int model_step(fmu_instance *inst, double h)
{
    (void)h;
    bb_disturbance_value(&inst->c.d, inst->d.time, &V(tau_dist));   /* sampled: the value at t, held */
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    (void)m;
    (void)phase;
    return NULL;
}
