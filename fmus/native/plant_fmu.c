/* The model part of the native BallbotPlant and Pendulum3D FMUs: parameters -> bb_model and
 * bb_sensors (checked by the C core), the initial state, a step, and the outputs. Which model
 * this is, and where each variable lives, comes from config.h (fmus/native/build.py). */
#define CONFIG_MODEL_DATA
#include "fmu.h"

#include <math.h>
#include <string.h>

#include "ballbot_params.h"

enum { WARN_SATURATED = 1, WARN_FALLEN = 2 };

static void vec3(const fmu_instance *inst, int offset, double out[3]) { fmu_vecn(inst, offset, 3, out); }

int model_build(fmu_instance *inst)
{
    char msg[256];
    const double *r_hat = NULL, *u_hat = NULL;
#if V_wheel_layout >= 0
    const char *layout = inst->d.str[V_wheel_layout];
    if (strcmp(layout, "custom") == 0) {
        r_hat = &inst->d.v[V_r_hat];
        u_hat = &inst->d.v[V_u_hat];
    } else if (strcmp(layout, OMNI_LAYOUT) != 0) {
        return fmu_error(inst, "parameter 'wheel_layout' must be " OMNI_LAYOUT " or custom, got '%s'", layout), 0;
    }
#endif
    if (!fmu_ballbot_model(inst, &inst->c.model, FIXED_BALL, N_WHEELS, r_hat, u_hat)) return 0;
    double bias[9 + N_WHEELS], sigma[4] = {V(gyro_noise), V(acc_noise), V(mag_noise), V(enc_noise)}, field[3];
    vec3(inst, V_gyro_bias, bias);
    vec3(inst, V_acc_bias, bias + 3);
    vec3(inst, V_mag_bias, bias + 6);
    fmu_vecn(inst, V_enc_bias, N_WHEELS, bias + 9);
    vec3(inst, V_mag_field, field);
    if (!bb_sensors_check(N_WHEELS, bias, sigma, V(enc_quantum), field, msg, sizeof msg))
        return fmu_error(inst, "%s", msg), 0;
    if (!(V(seed) >= 0.0)) return fmu_error(inst, "parameter 'seed' must be >= 0, got %.0f", V(seed)), 0;
    double h_int = V(h_int);
    if (!(h_int > 0.0)) return fmu_error(inst, "parameter 'h_int' must be > 0 and finite, got %g", h_int), 0;
    bb_sensors_init(&inst->c.sensors, N_WHEELS, bias, sigma, V(enc_quantum), field);
    return 1;
}

static void model_outputs(fmu_instance *inst)
{
    bb_fill_outputs(&inst->c.model, &inst->c.sensors, &inst->d.m.rng, inst->d.m.x, inst->c.y);
    for (int k = 0; k < N_REAL_OUTPUTS; k++) inst->d.v[V_OUTPUTS + k] = inst->c.y[OUTPUT_Y[k]];
#if V_fallen >= 0
    V(fallen) = inst->d.m.x[BB_X_RB + 8] < 0.0;
#endif
}

int model_initialise(fmu_instance *inst)
{
    if (!model_build(inst)) return 0;
    double theta0[3], wb0[3], ws0[3], p0[2] = {0.0, 0.0};
    vec3(inst, V_theta0, theta0);
    vec3(inst, V_omega_b0, wb0);
    vec3(inst, V_omega_s0, ws0);
#if V_p0 >= 0
    p0[0] = V(p0);
    p0[1] = inst->d.v[V_p0 + 1];
#endif
    bb_initial_state(&inst->c.model, theta0, wb0, ws0, p0, inst->d.m.x);
    double e = bb_energy(&inst->c.model, inst->d.m.x + BB_X_RB, inst->d.m.x + BB_X_WS, inst->d.m.x + BB_X_WB);
    if (!isfinite(e))
        return fmu_error(inst, "the initial state (theta0, omega_b0, omega_s0) gives a non-finite energy %g J", e), 0;
    bb_rng_seed(&inst->d.m.rng, (uint64_t)V(seed));
    inst->d.warned = 0;
    model_outputs(inst);
    return 1;
}

int model_step(fmu_instance *inst, double h)
{
    double tau[N_WHEELS] = {0.0}, tau_dist[3];
    fmu_vecn(inst, V_tau, N_WHEELS, tau);
    vec3(inst, V_tau_dist, tau_dist);
    int st = bb_advance(&inst->c.model, inst->d.m.x, tau, tau_dist, h, V(h_int), BB_MAX_SUBSTEPS);
    double t = inst->d.time;
    if (st & (BB_ST_TAU_NONFINITE | BB_ST_DIST_NONFINITE))
        return fmu_error(inst, "input '%s' is not finite at t = %g s", st & BB_ST_TAU_NONFINITE ? "tau" : "tau_dist",
                         t),
               0;
    if (st & BB_ST_TOO_MANY_SUBSTEPS)
        return fmu_error(inst,
                         "parameter 'h_int' = %g s would take more than %ld internal steps for the step of "
                         "%g s",
                         V(h_int), BB_MAX_SUBSTEPS, h),
               0;
    if (st & BB_ST_STATE_NONFINITE)
        return fmu_error(inst,
                         "the plant state became non-finite during [%g, %g] s; reduce h_int or check the "
                         "inputs",
                         t, t + h),
               0;
    if ((st & BB_ST_SATURATED) && !(inst->d.warned & WARN_SATURATED)) {
        inst->d.warned |= WARN_SATURATED;
        fmu_log(inst, ST_WARNING,
                "motor torque [%g, %g, %g] N.m saturated at tau_max = %g N.m (t = %g s; warned "
                "once)",
                tau[0], tau[1], tau[2], inst->c.model.tau_max, t);
    }
    model_outputs(inst);
    if (inst->d.m.x[BB_X_RB + 8] < 0.0 && !(inst->d.warned & WARN_FALLEN)) {
        inst->d.warned |= WARN_FALLEN;
        fmu_log(inst, ST_WARNING, "the body is below horizontal (b3z = %.3f) at t = %g s", inst->d.m.x[BB_X_RB + 8],
                t + h);
    }
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    const double *x = m->x;
    for (int i = 0; i < BB_NX(N_WHEELS); i++)
        if (!isfinite(x[i])) return "a non-finite model state";
    if (!(phase & (PH_STEP | PH_TERMINATED))) return NULL;
    /* R_s and R_b must be rotations: R^T R = I to 1e-6 and det R > 0 */
    static const char *const why[2][3] = {{NULL, "an R_s that is not a rotation", "an R_s with det <= 0"},
                                          {NULL, "an R_b that is not a rotation", "an R_b with det <= 0"}};
    for (int k = 0; k < 2; k++) {
        int problem = bb_rotation_problem(x + (k ? BB_X_RB : BB_X_RS));
        if (problem) return why[k][problem];
    }
    return NULL;
}
