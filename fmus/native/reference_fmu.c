/* The model part of the native ReferenceGenerator: the parameters as a bb_reference
 * (reference_params.h), p_ref, v_ref, a_ref at the sample time (the kernel of
 * controller/csrc/reference.c). */
#include "fmu.h"

#include "reference_params.h"

int model_build(fmu_instance *inst) { return fmu_reference(inst, &inst->c.r); }

static void publish(fmu_instance *inst, double t) { bb_reference_value(&inst->c.r, t, &V(p_ref)); }

int model_initialise(fmu_instance *inst)
{
    if (!model_build(inst)) return 0;
    publish(inst, inst->d.start_time);
    return 1;
}

int model_step(fmu_instance *inst, double h)
{
    (void)h;
    publish(inst, inst->d.time);          /* sampled: the value at the start of the step, held */
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    (void)m;
    (void)phase;
    return NULL;
}
