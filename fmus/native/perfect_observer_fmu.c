/* The model part of the native PerfectObserver: a sampled pass-through of the plant's true state
 * (inputs true.R_b, ...) under the standard state names (N_SIGNALS scalars, in one block each). */
#include "fmu.h"

#include <string.h>

int model_build(fmu_instance *inst)
{
    (void)inst;
    return 1;
}

static int pass(fmu_instance *inst)
{
    if (!fmu_finite_inputs(inst, V_true_R_b, N_SIGNALS)) return 0;
    memcpy(&V(R_b), &V(true_R_b), N_SIGNALS * sizeof(double));
    return 1;
}

int model_initialise(fmu_instance *inst) { return pass(inst); }

int model_step(fmu_instance *inst, double h)
{
    (void)h;
    return pass(inst);
}

const char *model_state_problem(const model_state *m, int phase)
{
    (void)m;
    (void)phase;
    return NULL;
}
