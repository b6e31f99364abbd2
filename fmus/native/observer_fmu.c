/* The model part of the native GeometricObserver: gains and model parameters as the kernel's
 * bb_observer_params and the prediction model (as observer.prediction.prediction_model: no torque
 * limit, no ripple, friction only with use_friction), checked as observer.geometric checks them;
 * one bb_observer_update per step (observer/csrc), outputs the standard state signals. */
#define CONFIG_MODEL_DATA
#include "fmu.h"

#include <math.h>
#include <string.h>

#include "ballbot_params.h"

static const char *const KINDS[] = {"ballbot", "so3"};
static const char *const FORMS[] = {"derived", "printed"};
enum { WARN_FALLBACK = 1 };

int model_build(fmu_instance *inst)
{
    bb_observer_params *g = &inst->c.g;
    int kind = fmu_choice(inst, V_kind, "kind", KINDS, 2), form = fmu_choice(inst, V_form, "form", FORMS, 2);
    if (kind < 0 || form < 0) return 0;
    if (!fmu_positive(inst, V_alpha_obs, 1, "alpha_obs") || !fmu_positive(inst, V_L1, 3, "L1") ||
        !fmu_positive(inst, V_L2, 3, "L2") || !fmu_positive(inst, V_L3, 3, "L3") || !fmu_positive(inst, V_L4, 3, "L4"))
        return 0;
    if (!(V(h_int) > 0.0)) return fmu_error(inst, "parameter 'h_int' must be > 0 and finite, got %g", V(h_int)), 0;
    bb_model *m = &inst->c.model;
    if (!fmu_ballbot_model(inst, m, kind == 1, 3, NULL, NULL)) return 0;
    m->tau_max = m->ripple_amplitude = m->ripple_amplitude2 = 0.0; /* the observer knows the torque it is told */
    if (V(use_friction) == 0.0) {
        memset(m->D_c1, 0, sizeof m->D_c1);
        memset(m->D_v1, 0, sizeof m->D_v1);
        memset(m->D_c2, 0, sizeof m->D_c2);
        memset(m->D_v2, 0, sizeof m->D_v2);
    }
    memset(g, 0, sizeof *g);
    g->kind = kind;
    g->form = form;
    g->alpha = V(alpha_obs);
    fmu_vecn(inst, V_L1, 3, g->L1);
    fmu_vecn(inst, V_L2, 3, g->L2);
    fmu_vecn(inst, V_L3, 3, g->L3);
    fmu_vecn(inst, V_L4, 3, g->L4);
    g->h_int = V(h_int);
    g->init_from_measurement = V(init_from_measurement) != 0.0;
    g->max_substeps = (int32_t)BB_MAX_SUBSTEPS;
    double acc[3], mag[3];
    fmu_vecn(inst, V_acc_cal, 3, acc);
    fmu_vecn(inst, V_mag_cal, 3, mag);
    int ok = bb_observer_setup(m, acc, mag, g);
    if (ok < 0) return fmu_error(inst, "parameters 'acc_cal' and 'mag_cal' must be non-zero and not parallel"), 0;
    if (!ok) return fmu_error(inst, "the observer model's encoder map C = (r_s/r_w) W^T is singular"), 0;
    return 1;
}

static void publish(fmu_instance *inst)
{
    /* the standard state signals R_b, omega_b, omega_s, p, v, b3 of the estimate */
    const double *x = inst->d.m.x, *R = x + BB_X_RB;
    memcpy(&V(R_b), R, 9 * sizeof(double));
    memcpy(&V(omega_b), x + BB_X_WB, 3 * sizeof(double));
    memcpy(&V(omega_s), x + BB_X_WS, 3 * sizeof(double));
    memcpy(&V(p), x + BB_X_P, 2 * sizeof(double));
    bb_ball_velocity(&inst->c.model, x + BB_X_WS, &V(v));
    for (int i = 0; i < 3; i++) inst->d.v[V_b3 + i] = R[3 * i + 2];
    V(attitude_fallback) = inst->d.m.flags[BB_OBS_FALLBACK] != 0;
}

int model_initialise(fmu_instance *inst)
{
    if (!model_build(inst)) return 0;
    model_state *s = &inst->d.m;
    double theta[3];
    fmu_vecn(inst, V_theta_hat0, 3, theta);
    bb_observer_reset(theta, s->x, s->R_y, s->flags);
    memset(&V(e_R), 0, BB_OBS_DIAG * sizeof(double));
    inst->d.warned = 0;
    publish(inst);
    return 1;
}

int model_step(fmu_instance *inst, double h)
{
    if (!fmu_finite_inputs(inst, V_gyro, 12) || !fmu_finite_inputs(inst, V_tau, 6)) return 0;
    model_state *s = &inst->d.m;
    int st = bb_observer_update(&inst->c.model, &inst->c.g, s->x, s->R_y, s->flags, &V(gyro), &V(acc), &V(mag), &V(enc),
                                &V(tau), &V(tau_dist), h, &V(e_R));
    double t = inst->d.time;
    if (st & BB_ST_TOO_MANY_SUBSTEPS)
        return fmu_error(inst,
                         "parameter 'h_int' = %g s would take more than %ld internal steps for the period of "
                         "%g s",
                         V(h_int), BB_MAX_SUBSTEPS, h),
               0;
    if (st & (BB_ST_STATE_NONFINITE | BB_ST_TAU_NONFINITE | BB_ST_DIST_NONFINITE))
        return fmu_error(inst, "the observer's prediction became non-finite during [%g, %g] s", t - h, t), 0;
    if (s->flags[BB_OBS_FALLBACK] && !(inst->d.warned & WARN_FALLBACK)) {
        inst->d.warned |= WARN_FALLBACK;
        fmu_log(inst, ST_WARNING,
                "accelerometer and magnetometer readings are zero or parallel at t = %g s: keeping "
                "the last good attitude (flag attitude_fallback)",
                t);
    }
    publish(inst);
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    for (int i = 0; i < BB_NX(3); i++)
        if (!isfinite(m->x[i])) return "a non-finite estimate";
    for (int i = 0; i < 9; i++)
        if (!isfinite(m->R_y[i])) return "a non-finite measured attitude";
    for (int i = 0; i < BB_OBS_NFLAGS; i++)
        if (m->flags[i] != 0 && m->flags[i] != 1) return "an observer flag that is neither 0 nor 1";
    if ((phase & (PH_STEP | PH_TERMINATED)) && bb_rotation_problem(m->x + BB_X_RB))
        return "an estimate R_hat that is not a rotation";
    return NULL;
}
