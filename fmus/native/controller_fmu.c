/* The model part of the native geometric controllers: the gains, planner and model parameters as
 * the kernel's bb_geometric_params and bb_model (checked as controller.geometric checks them),
 * one bb_geometric_sample per step (controller/csrc), warnings once as the library warns. */
#define CONFIG_MODEL_DATA
#include "fmu.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "ballbot_params.h"

static const char *const LAWS[] = {"computed-torque", "sliding-mode"};
static const char *const MANIFOLDS[] = {"SO3", "S2"};
static const char *const SWITCHINGS[] = {"sgn", "sat"};
enum { WARN_ROTATION = 1, WARN_DOMAIN = 2, WARN_NONFINITE = 4, WARN_SATURATED = 8 };

static int gains(fmu_instance *inst, bb_geometric_params *g)
{
    int law = fmu_choice(inst, V_law, "law", LAWS, 2), man = fmu_choice(inst, V_manifold, "manifold", MANIFOLDS, 2),
        sw = fmu_choice(inst, V_switching, "switching", SWITCHINGS, 2);
    if (law < 0 || man < 0 || sw < 0) return 0;
    if (!fmu_positive(inst, V_k_p, 1, "k_p") || !fmu_positive(inst, V_K_d, 3, "K_d") ||
        !fmu_positive(inst, V_alpha_S, 1, "alpha_S") || !fmu_positive(inst, V_k, 1, "k") ||
        !fmu_positive(inst, V_eta, 1, "eta") || !fmu_positive(inst, V_Delta, 1, "Delta") ||
        !fmu_positive(inst, V_tau_sat, 1, "tau_sat") || !fmu_positive(inst, V_C_p, 1, "C_p") ||
        !fmu_positive(inst, V_C_d, 1, "C_d"))
        return 0;
    if (V(C_i) < 0.0) return fmu_error(inst, "parameter 'C_i' must be >= 0, got %g", V(C_i)), 0;
    if (!(V(max_tilt) > 0.0 && V(max_tilt) < BB_HALF_PI))
        return fmu_error(inst, "parameter 'max_tilt' must lie in (0, pi/2) rad, got %g", V(max_tilt)), 0;
    if (V(n_iter) < 1) return fmu_error(inst, "parameter 'n_iter' must be >= 1, got %.0f", V(n_iter)), 0;
    if (hypot(inst->d.v[V_heading], inst->d.v[V_heading + 1]) == 0.0)
        return fmu_error(inst, "parameter 'heading' must have a horizontal component"), 0;
    memset(g, 0, sizeof *g);
    g->law = law;
    g->manifold = man;
    g->switching = sw;
    g->use_friction = V(use_friction) != 0.0;
    g->position_control = V(position_control) != 0.0;
    g->n_iter = (int32_t)V(n_iter);
    g->k_p = V(k_p);
    fmu_vecn(inst, V_K_d, 3, g->K_d);
    g->alpha = V(alpha_S);
    g->k = V(k);
    g->eta = V(eta);
    g->Delta = V(Delta);
    g->C_p = V(C_p);
    g->C_d = V(C_d);
    g->C_i = V(C_i);
    fmu_vecn(inst, V_heading, 3, g->heading);
    return 1;
}

int model_build(fmu_instance *inst)
{
    if (!gains(inst, &inst->c.g) || !fmu_ballbot_model(inst, &inst->c.model, 0, N_WHEELS, NULL, NULL)) return 0;
    bb_geometric_prepare(&inst->c.model, V(max_tilt), &inst->c.g);
    V(omega_s_dot_max) = inst->c.g.omega_s_dot_max;
    return 1;
}

int model_initialise(fmu_instance *inst)
{
    if (!model_build(inst)) return 0;
    inst->d.m.integral[0] = inst->d.m.integral[1] = 0.0;
    inst->d.warned = 0;
    memset(&V(tau), 0, BB_GC_OUT(N_WHEELS) * sizeof(double));
    inst->d.v[V_b_d + 2] = 1.0;           /* before the first sample: no torque, b_d = e3 */
    V(saturated) = V(out_of_domain) = 0.0;
    return 1;
}

static void warn_once(fmu_instance *inst, int which, const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    if (inst->d.warned & which) return;
    inst->d.warned |= which;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    fmu_log(inst, ST_WARNING, "%s", msg);
}

int model_step(fmu_instance *inst, double h)
{
    /* kernel inputs: R_b, omega_s, omega_b, p, v, p_ref, v_ref, a_ref, dt (BB_GC_IN) */
    double in[BB_GC_IN], *y = &V(tau);
    memcpy(in, &V(R_b), 9 * sizeof(double));
    memcpy(in + 9, &V(omega_s), 3 * sizeof(double));
    memcpy(in + 12, &V(omega_b), 3 * sizeof(double));
    memcpy(in + 15, &V(p), 2 * sizeof(double));
    memcpy(in + 17, &V(v), 2 * sizeof(double));
    memcpy(in + 19, &V(p_ref), 6 * sizeof(double));
    in[25] = h;
    double t = inst->d.time, tau_sat = V(tau_sat);
    int flags = bb_geometric_sample(&inst->c.model, &inst->c.g, tau_sat, in, inst->d.m.integral, y);
    if (flags & BB_GC_INPUT_NONFINITE) {   /* the kernel refused: name the input (nothing was computed) */
        if (fmu_finite_inputs(inst, V_R_b, 9 + 3 + 3 + 2 + 2) && fmu_finite_inputs(inst, V_p_ref, 6))
            fmu_error(inst, "a non-finite input at t = %g s", t);   /* not reached: dt = h is checked */
        return 0;
    }
    if (flags & BB_GC_OVERFLOW)
        return fmu_error(inst, "the attitude law overflowed at t = %g s: an input is beyond the range of the model", t),
               0;
    V(out_of_domain) = (flags & BB_GC_OUT_OF_DOMAIN) != 0;
    V(saturated) = (flags & BB_GC_SATURATED) != 0;
    if (flags & BB_GC_NOT_ROTATION) {
        warn_once(inst, WARN_ROTATION,
                  "input 'R_b' is not a rotation (R^T R = I to 1e-6, det > 0): [%.6g, %.6g, "
                  "%.6g, %.6g, %.6g, %.6g, %.6g, %.6g, %.6g] at t = %g s; torque 0 and out_of_domain raised",
                  in[0], in[1], in[2], in[3], in[4], in[5], in[6], in[7], in[8], t);
        return 1;
    }
    if (!(in[8] > 0.0))
        warn_once(inst, WARN_DOMAIN,
                  "b3z = %.3f <= 0 at t = %g s: outside the domain of Lemma 1; the torque is kept "
                  "finite and within tau_sat, and the flag out_of_domain is raised",
                  in[8], t);
    if (flags & BB_GC_ZEROED)
        warn_once(inst, WARN_NONFINITE,
                  "the attitude law gave a non-finite result outside the domain of Lemma 1 "
                  "(g2 singular) at t = %g s; the torque and the non-finite diagnostics are set to 0",
                  t);
    if (flags & BB_GC_SATURATED)
        warn_once(inst, WARN_SATURATED, "torque clipped at tau_sat = %g N.m (t = %g s; warned once)", tau_sat, t);
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    (void)phase;
    if (!(isfinite(m->integral[0]) && isfinite(m->integral[1]))) return "a non-finite integral state";
    return NULL;
}
