/* The model core's bb_model from the BallbotParams variables of a native FMU (the plant's, and
 * the model a controller or observer designs with, its own parameter set): included by the
 * model parts after fmu.h, whose config.h gives the storage offsets (V_name, -1 when absent). */
#ifndef BALLBOT_PARAMS_H
#define BALLBOT_PARAMS_H

#include <string.h>

#include "fmu.h"

/* a parameter the model may not declare (Pendulum3D has no tau_max ...): its value or a default */
#define PV(name, dflt) (V_##name >= 0 ? inst->d.v[V_##name >= 0 ? V_##name : 0] : (dflt))

static inline void fmu_vecn(const fmu_instance *inst, int offset, int n, double *out)
{
    for (int i = 0; i < n; i++) out[i] = offset >= 0 ? inst->d.v[offset + i] : 0.0;
}

/* fill m from the parameters (tau_max, ripple: 0 where the FMU has none) with n_wheels wheels,
 * evenly spaced at alpha unless r_hat and u_hat (3 n each) are given; checked by the core:
 * 0 and an error logged naming the parameter */
static inline int fmu_ballbot_model(fmu_instance *inst, bb_model *m, int fixed_ball, int n_wheels, const double *r_hat,
                                    const double *u_hat)
{
    char msg[256];
    memset(m, 0, sizeof *m);
    m->m_s = V(m_s);
    m->m_b = V(m_b);
    m->j_s = V(j_s);
    fmu_vecn(inst, V_j_b, 3, m->j_b);
    m->l = V(l);
    m->r_s = V(r_s);
    m->r_w = V(r_w);
    m->g = V(g);
    fmu_vecn(inst, V_D_c1, 3, m->D_c1);
    fmu_vecn(inst, V_D_v1, 3, m->D_v1);
    fmu_vecn(inst, V_D_c2, 3, m->D_c2);
    fmu_vecn(inst, V_D_v2, 3, m->D_v2);
    m->coulomb_width = V(coulomb_width);
    m->ripple_amplitude = PV(ripple_amplitude, 0.0);
    m->ripple_switches = PV(ripple_switches, 10.0);
    m->ripple_amplitude2 = PV(ripple_amplitude2, 0.0);
    fmu_vecn(inst, V_ripple_phase, n_wheels, m->ripple_phase);
    fmu_vecn(inst, V_ripple_phase2, n_wheels, m->ripple_phase2);
    m->tau_max = PV(tau_max, 0.0);
    m->fixed_ball = fixed_ball;
    m->n_wheels = n_wheels;
    if (!bb_model_check(m, msg, sizeof msg)) return fmu_error(inst, "%s", msg), 0;
    double r[3 * BB_MAX_WHEELS], u[3 * BB_MAX_WHEELS];
    if (!r_hat) {
        if (!bb_omni_layout(PV(alpha, 0.7853981633974483), n_wheels, r, u, msg, sizeof msg))
            return fmu_error(inst, "%s", msg), 0;
        r_hat = r;
        u_hat = u;
    }
    if (!bb_wheel_matrix(r_hat, u_hat, n_wheels, m->W, msg, sizeof msg)) return fmu_error(inst, "%s", msg), 0;
    return 1;
}

#endif
