/* The model part of the native RippleCanceller FMUs: the parameters as the kernel's
 * bb_ripple_params and the canceller's own model, checked by the kernel and the model core; one
 * bb_ripple_update per step (controller/csrc/ripple.c). */
#define CONFIG_MODEL_DATA
#include "fmu.h"

#include <math.h>
#include <string.h>

#include "ballbot_params.h"

int model_build(fmu_instance *inst)
{
    char msg[256];
    bb_ripple_params *p = &inst->c.p;
    p->switches = V(switches);
    p->harmonics = (int32_t)V(harmonics);
    p->span = (int32_t)V(span);
    p->amplitude_prior = V(amplitude_prior);
    p->memory = V(memory);
    p->highpass = V(highpass);
    p->residual_noise = V(residual_noise);
    p->threshold = V(threshold);
    p->tau_max = V(tau_max);
    p->cancel = V(cancel) != 0.0;
    if (!bb_ripple_check(p, msg, sizeof msg)) return fmu_error(inst, "%s", msg), 0;
    p->use_friction = V(use_friction) != 0.0;
    return fmu_ballbot_model(inst, &inst->c.model, 0, N_WHEELS, NULL, NULL);
}

int model_initialise(fmu_instance *inst)
{
    if (!model_build(inst)) return 0;
    bb_ripple_reset(&inst->c.p, N_WHEELS, inst->d.m.s);
    memcpy(&V(tau), &V(cmd_tau), N_WHEELS * sizeof(double));        /* no estimate yet: the command */
    memset(&V(tau_ripple), 0, BB_RIP_OUT_PER_WHEEL * N_WHEELS * sizeof(double));
    return 1;
}

int model_step(fmu_instance *inst, double h)
{
    int st = bb_ripple_update(&inst->c.model, &inst->c.p, inst->d.m.s, &V(cmd_tau), &V(enc), &V(gyro), &V(est_R_b),
                              &V(est_omega_b), h, &V(tau), &V(tau_ripple));
    if (st & BB_RIP_INPUT_NONFINITE)                    /* the inputs are one block: name the one at fault */
        return fmu_finite_inputs(inst, V_cmd_tau, 2 * N_WHEELS + 15), 0;
    if (st & BB_RIP_NOT_ROTATION)
        return fmu_error(inst, "input 'est.R_b' is not a rotation (R^T R = I to 1e-6, det > 0) at t = %g s",
                         inst->d.time),
               0;
    if (st) return fmu_error(inst, "the ripple estimate became non-finite at t = %g s", inst->d.time), 0;
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    (void)phase;
    for (size_t i = 0; i < sizeof m->s / sizeof m->s[0]; i++)
        if (!isfinite(m->s[i])) return "a non-finite canceller state";
    if (!(m->s[0] >= 0.0 && m->s[0] <= 2 * BB_RIP_MAX_SPAN + 1 && m->s[0] == floor(m->s[0])))
        return "a sample count that is not an integer in [0, 2 * " BB_STR(BB_RIP_MAX_SPAN) " + 1]";
    return NULL;
}
