/* The model part of the native TrajectoryController: the path, the planner's and the tracker's
 * parameters and the model as the kernel's bb_traj_params and bb_model (checked by
 * bb_traj_check and the core), the plan made at the first step from the inputs (the robot's
 * state then; a host's R_b that is no rotation yet defers it, with no torque) and kept in the
 * cache, one bb_traj_track per step (controller/csrc/trajectory.c). */
#define CONFIG_MODEL_DATA
#include "fmu.h"

#include <math.h>
#include <string.h>
#include <time.h>

#include "ballbot_params.h"
#include "reference_params.h"

#define NU 3

static size_t plan_doubles(int n) { return (size_t)(n + 1) * BB_TRAJ_NS + (size_t)n * (NU + NU * BB_TRAJ_NA + 1); }

/* the plan's arrays in its block of plan_doubles(n): samples xs, torques us, gains K, headings psi */
typedef struct {
    double *xs, *us, *K, *psi;
} plan_arrays;

static plan_arrays arrays_of(double *plan, int n)
{
    plan_arrays a = {plan, NULL, NULL, NULL};
    a.us = a.xs + (size_t)(n + 1) * BB_TRAJ_NS;
    a.K = a.us + (size_t)n * NU;
    a.psi = a.K + (size_t)n * NU * BB_TRAJ_NA;
    return a;
}

void model_release(fmu_instance *inst)
{
    if (inst->c.plan) inst->release(inst->alloc_env, inst->c.plan);
    inst->c.plan = NULL;
}

/* the plan's step: the parameter sample_period, or (0) the communication step h of the first
 * step, the plan's own once it is made; before that (h = 0) the default step, to check the rest */
static double plan_step(fmu_instance *inst, double h)
{
    return V(sample_period) != 0.0 ? V(sample_period) : inst->d.m.h > 0.0 ? inst->d.m.h : h > 0.0 ? h : 1e-3;
}

static int params(fmu_instance *inst, double h, bb_traj_params *tp)
{
    char msg[256];
    memset(tp, 0, sizeof *tp);
    if (!fmu_reference(inst, &tp->path)) return 0;
    tp->lead_in = V(lead_in);
    tp->h = plan_step(inst, h);
    tp->h_int = V(h_int);
    double n = floor(V(horizon) / tp->h + 0.5);
    tp->n = n >= 0.0 && n <= BB_TRAJ_MAX_N ? (int32_t)n : -1;     /* outside: refused by bb_traj_check */
    tp->jacobian_stride = (int32_t)V(jacobian_stride);
    tp->max_iter = (int32_t)V(max_iter);
    tp->use_friction = V(use_friction) != 0.0;
    tp->tol = V(tol);
    tp->q_p = V(q_p), tp->q_v = V(q_v), tp->q_w = V(q_w), tp->r = V(r);
    tp->max_tilt = V(max_tilt), tp->max_torque = V(max_torque), tp->w_limit = V(w_limit);
    tp->k_theta = V(k_theta), tp->k_omega_b = V(k_omega_b), tp->k_omega_s = V(k_omega_s);
    tp->k_p = V(k_p), tp->k_i = V(k_i), tp->k_u = V(k_u), tp->v_min = V(v_min), tp->tau_sat = V(tau_sat);
    if (!bb_traj_check(tp, NU, msg, sizeof msg)) return fmu_error(inst, "%s", msg), 0;
    return 1;
}

/* the plan of (tp, m) from the state x0 in the cache: kept when the cache already holds it, else
 * made anew; on failure (logged) the cache is left as it was */
static int make_plan(fmu_instance *inst, const bb_traj_params *tp, const bb_model *m, const double *x0)
{
    model_cache *c = &inst->c;
    if (c->plan && !memcmp(c->from, x0, sizeof c->from) && !memcmp(&c->from_model, m, sizeof *m) &&
        !memcmp(&c->from_tp, tp, sizeof *tp))
        return 1;
    int n = tp->n;
    double *plan = (double *)inst->alloc(inst->alloc_env, plan_doubles(n), sizeof(double));
    double *work = plan ? (double *)inst->alloc(inst->alloc_env, bb_traj_workspace(n, NU), sizeof(double)) : NULL;
    if (!work) {
        if (plan) inst->release(inst->alloc_env, plan);
        return fmu_error(inst, "out of memory for a plan of %d samples (parameter 'horizon')", n), 0;
    }
    double info[BB_TRAJ_INFO];
    plan_arrays a = arrays_of(plan, n);
    clock_t t0 = clock();
    int st = bb_traj_plan(m, tp, x0, work, a.xs, a.us, a.K, a.psi, info);
    double secs = (double)(clock() - t0) / CLOCKS_PER_SEC;
    inst->release(inst->alloc_env, work);
    if (st & BB_PLAN_FAILED) {
        inst->release(inst->alloc_env, plan);
        return fmu_error(inst,
                         "the planner found no rollout that stays upright from the state at t = %g s: the path "
                         "is beyond the limits (max_tilt %g rad, max_torque %g N.m)",
                         inst->d.time, tp->max_tilt, tp->max_torque),
               0;
    }
    model_release(inst);
    c->plan = plan;
    memcpy(c->from, x0, sizeof c->from);
    c->from_model = *m;
    c->from_tp = *tp;
    fmu_log(inst, st & (BB_PLAN_TILT | BB_PLAN_NOT_CONVERGED) ? ST_WARNING : ST_OK,
            "planned %g s in %.2f s CPU: %.0f iterations%s%s, max tilt %.2f deg, max torque %.3g N.m, plan against "
            "the path after the lead-in %.3g m RMS",
            n * tp->h, secs, info[BB_TRAJ_INFO_ITERATIONS], st & BB_PLAN_NOT_CONVERGED ? ", not converged" : "",
            st & BB_PLAN_TILT ? ", beyond max_tilt" : "", info[BB_TRAJ_INFO_MAX_TILT] * 180.0 / BB_PI,
            info[BB_TRAJ_INFO_MAX_TORQUE], info[BB_TRAJ_INFO_RMS_ERROR]);
    return 1;
}

/* the parameters and the model into the cache, and for a state that has planned (a restored one)
 * its plan; nothing in the cache changes on failure (logged) */
int model_build(fmu_instance *inst)
{
    bb_traj_params tp;
    bb_model m;
    if (!params(inst, 0.0, &tp) || !fmu_ballbot_model(inst, &m, 0, NU, NULL, NULL)) return 0;
    if (inst->d.m.planned && !make_plan(inst, &tp, &m, inst->d.m.x0)) return 0;
    inst->c.tp = tp;
    inst->c.model = m;
    return 1;
}

int model_initialise(fmu_instance *inst)
{
    memset(&inst->d.m, 0, sizeof inst->d.m);
    if (!model_build(inst)) return 0;
    inst->d.warned = 0;
    memset(&V(tau), 0, BB_TRAJ_OUT(NU) * sizeof(double));
    double *R = &V(R_b_plan);
    R[0] = R[4] = R[8] = 1.0;                           /* before the first sample: no torque */
    return 1;
}

enum { WARN_HORIZON = 1, WARN_NOT_ROTATION = 2, WARN_CLIPPED = 4 };

int model_step(fmu_instance *inst, double h)
{
    if (!fmu_finite_inputs(inst, V_R_b, BB_TRAJ_NS)) return 0;   /* R_b, omega_b, omega_s, p */
    if (!inst->d.m.planned) {
        if (bb_rotation_problem(&V(R_b))) {               /* a host's inputs before its first exchange */
            if (!(inst->d.warned & WARN_NOT_ROTATION))
                fmu_log(inst, ST_WARNING,
                        "input 'R_b' is not a rotation at t = %g s: no torque, and the plan is made "
                        "at the first sample whose R_b is one",
                        inst->d.time);
            inst->d.warned |= WARN_NOT_ROTATION;
            return 1;
        }
        bb_traj_params tp;                                /* with the plan's step known now */
        if (!params(inst, h, &tp) || !make_plan(inst, &tp, &inst->c.model, &V(R_b))) return 0;
        inst->c.tp = tp;
        memcpy(inst->d.m.x0, &V(R_b), sizeof inst->d.m.x0);
        inst->d.m.t0 = inst->d.time;
        inst->d.m.h = tp.h;
        inst->d.m.planned = 1;
    }
    if (!inst->c.plan) return fmu_error(inst, "no plan (an earlier planning failed)"), 0;
    if (fabs(h - inst->c.tp.h) > 1e-9 * inst->c.tp.h)
        return fmu_error(inst,
                         "the communication step %g s is not the plan's sample period %g s (parameter "
                         "'sample_period', 0: the first communication step)",
                         h, inst->c.tp.h),
               0;
    const bb_traj_params *tp = &inst->c.tp;
    int n = tp->n;
    plan_arrays a = arrays_of(inst->c.plan, n);
    double t = inst->d.time - inst->d.m.t0;
    int st = bb_traj_track(tp, NU, a.xs, a.us, a.K, a.psi, t, &V(R_b), inst->d.m.z, &V(tau));
    if (st & BB_TRACK_NONFINITE)
        return fmu_error(inst, "the torque is not finite at t = %g s: an input is beyond the range of the model",
                         inst->d.time),
               0;
    if ((st & BB_TRACK_BEYOND) && !(inst->d.warned & WARN_HORIZON))
        fmu_log(inst, ST_WARNING,
                "t = %g s is beyond the plan's horizon %g s from its start: its last sample is "
                "held (warned once)",
                inst->d.time, n * tp->h);
    if ((st & BB_TRACK_CLIPPED) && !(inst->d.warned & WARN_CLIPPED))
        fmu_log(inst, ST_WARNING, "torque clipped at tau_sat = %g N.m (t = %g s; warned once)", tp->tau_sat,
                inst->d.time);
    inst->d.warned |= (st & BB_TRACK_BEYOND ? WARN_HORIZON : 0) | (st & BB_TRACK_CLIPPED ? WARN_CLIPPED : 0);
    return 1;
}

const char *model_state_problem(const model_state *m, int phase)
{
    (void)phase;
    if (!(isfinite(m->z[0]) && isfinite(m->z[1]) && isfinite(m->t0) && isfinite(m->h) && m->h >= 0.0))
        return "a non-finite integral state, plan time or step";
    if (m->planned && bb_rotation_problem(m->x0)) return "a planning state whose R_b is not a rotation";
    return NULL;
}
