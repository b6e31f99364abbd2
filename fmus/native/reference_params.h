/* The reference kernel's bb_reference from the Reference variables of a native FMU (the
 * ReferenceGenerator's, and the path of the TrajectoryController), checked as
 * controller.reference.Reference checks them: included by the model parts after fmu.h. */
#ifndef REFERENCE_PARAMS_H
#define REFERENCE_PARAMS_H

#include "fmu.h"
#include "reference.h"

static const char *const REFERENCE_KINDS[] = {"setpoint", "circle", "segments", "figure8"};

/* fill r from the parameters: 0 and an error logged naming the parameter at fault */
static inline int fmu_reference(fmu_instance *inst, bb_reference *r)
{
    int n = (int)V(n_vertices);
    if (n < 2 || n > BB_REF_MAX_VERTICES)
        return fmu_error(inst, "parameter 'n_vertices' must be 2..%d, got %d", BB_REF_MAX_VERTICES, n), 0;
    int kind = fmu_choice(inst, V_kind, "kind", REFERENCE_KINDS, 4);
    if (kind < 0) return 0;
    if ((kind == 1 || kind == 3) && !fmu_positive(inst, V_radius, 1, "radius")) return 0;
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

#endif
