/* The model part of the native ReferenceGenerator: the parameters as a bb_reference (checked as
 * controller.reference.Reference checks them), p_ref, v_ref, a_ref at the sample time (the
 * kernel of controller/csrc/reference.c). */
#include "fmu.h"

#include <math.h>

static const char *const KINDS[] = {"setpoint", "circle", "segments"};

int model_build(fmu_instance *inst)
{
    bb_reference *r = &inst->c.r;
    int n = (int)V(n_vertices);
    if (n < 2 || n > MAX_VERTICES)
        return fmu_error(inst, "parameter 'n_vertices' must be 2..%d, got %d", MAX_VERTICES, n), 0;
    int kind = fmu_choice(inst, V_kind, "kind", KINDS, 3);
    if (kind < 0) return 0;
    if (kind == 1 && !fmu_positive(inst, V_radius, 1, "radius")) return 0;
    if (kind == 2 && !fmu_positive(inst, V_t_delta, 1, "t_delta")) return 0;
    r->kind = kind;
    r->n_vertices = n;
    for (int i = 0; i < 2; i++) {
        r->p_d[i] = inst->d.v[V_p_d + i];
        r->center[i] = inst->d.v[V_center + i];
    }
    r->radius = V(radius);
    r->rate = V(rate);
    for (int i = 0; i < 2 * n; i++) r->vertices[i] = inst->d.v[V_vertices + i];   /* rows (x, y) */
    r->t_delta = V(t_delta);
    return 1;
}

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
