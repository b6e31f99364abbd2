/* Version-neutral FMI layer: state machine, argument checks, variables, logging, FMU state.
 * Every illegal call or argument returns ST_ERROR with a log message naming the call and the
 * reason, leaves the instance as it was and keeps it answering; a failure of the model itself
 * (invalid parameters, non-finite input or state) moves it to the error phase, from which
 * reset, a stored FMU state, the getters and free lead on. */
#define CONFIG_START_VALUES
#include "fmu.h"

#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

const char *fmu_phase_name(int phase)
{
    switch (phase) {
        case PH_INSTANTIATED: return "instantiated";
        case PH_CONFIGURATION: return "configuration";
        case PH_INIT: return "initialization";
        case PH_STEP: return "step";
        case PH_TERMINATED: return "terminated";
        case PH_ERROR: return "error (after an earlier error)";
        default: return "unknown";
    }
}

#define CATEGORY_STATUS(status, name, doc) status,
#define CATEGORY_NAME(status, name, doc) name,
static const int CATEGORY_STATUS[] = {FMU_LOG_CATEGORIES(CATEGORY_STATUS)};
static const char *const CATEGORY_NAME[] = {FMU_LOG_CATEGORIES(CATEGORY_NAME)};
#define N_CATEGORIES (sizeof CATEGORY_NAME / sizeof CATEGORY_NAME[0])

/* the category of the messages of a status (the FMUs log no other statuses than those listed) */
static const char *category_of(int status)
{
    for (size_t k = 0; k < N_CATEGORIES; k++)
        if (CATEGORY_STATUS[k] == status) return CATEGORY_NAME[k];
    return CATEGORY_NAME[N_CATEGORIES - 1];
}

static void vlog(fmu_instance *inst, int status, const char *fmt, va_list ap)
{
    char buf[1024];
    if (!inst->log || !inst->log_cb || (status == ST_OK && !inst->logging_on)) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    inst->log(inst, status, category_of(status), buf);
}

int fmu_set_debug_logging(fmu_instance *inst, const char *call, int on, size_t n, const char *const categories[])
{
    for (size_t i = 0; i < n; i++) {
        int ok = 0;
        for (size_t k = 0; k < N_CATEGORIES; k++)
            ok |= categories && categories[i] && strcmp(categories[i], CATEGORY_NAME[k]) == 0;
        if (!ok)
            return fmu_error(inst, "%s: unknown log category '%s'", call,
                             categories && categories[i] ? categories[i] : "(null)");
    }
    inst->logging_on = on;
    return ST_OK;
}

void fmu_log(fmu_instance *inst, int status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, fmt, ap);
    va_end(ap);
}

int fmu_error(fmu_instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, ST_ERROR, fmt, ap);
    va_end(ap);
    inst->d.v[V_fmu_error] = 1.0;
    return ST_ERROR;
}

int fmu_valid(const fmu_instance *inst) { return inst != NULL && inst->magic == FMU_MAGIC; }

int fmu_allowed(fmu_instance *inst, const char *call, int phases)
{
    if (inst->d.phase & phases) return 1;
    fmu_error(inst, "%s is not allowed in %s mode", call, fmu_phase_name(inst->d.phase));
    return 0;
}

int fmu_finite_inputs(fmu_instance *inst, int offset, int n)
{
    for (int i = offset; i < offset + n; i++) {
        if (isfinite(inst->d.v[i])) continue;
        const char *name = "?";
        for (size_t k = 0; k < inst->n_vars; k++) {
            const fmu_var *v = &inst->vars[k];
            if (v->type != T_STRING && v->causality != C_INDEPENDENT && i >= v->offset && i < v->offset + v->count)
                name = v->name;
        }
        fmu_error(inst, "input '%s' is not finite: %g (doStep at t = %g s)", name, inst->d.v[i], inst->d.time);
        return 0;
    }
    return 1;
}

int fmu_choice(fmu_instance *inst, int offset, const char *name, const char *const *allowed, int n)
{
    const char *s = inst->d.str[offset];
    char list[256] = "";
    for (int k = 0; k < n; k++) {
        if (strcmp(s, allowed[k]) == 0) return k;
        snprintf(list + strlen(list), sizeof list - strlen(list), "%s%s", k ? ", " : "", allowed[k]);
    }
    fmu_error(inst, "parameter '%s' must be one of %s, got '%s'", name, list, s);
    return -1;
}

int fmu_positive(fmu_instance *inst, int offset, int n, const char *name)
{
    for (int i = 0; i < n; i++)
        if (!(inst->d.v[offset + i] > 0.0)) {
            if (n == 1)
                fmu_error(inst, "parameter '%s' must be > 0, got %g", name, inst->d.v[offset]);
            else
                fmu_error(inst, "parameter '%s' must be > 0, got element %d = %g", name, i + 1, inst->d.v[offset + i]);
            return 0;
        }
    return 1;
}

static void start(fmu_instance *inst)
{
    memset(&inst->d, 0, sizeof inst->d);
    memcpy(inst->d.v, START_VALUES, sizeof START_VALUES);
#if N_STRINGS > 0
    for (int i = 0; i < N_STRINGS; i++) strcpy(inst->d.str[i], START_STRINGS[i]);
#endif
    inst->d.phase = PH_INSTANTIATED;
    inst->d.dirty = 1;
}

fmu_instance *fmu_instantiate(int fmi_version, const char *name, const char *token, const fmu_var *vars, size_t n_vars,
                              fmu_log_fn *log, void (*log_cb)(void), void *log_env,
                              void *(*alloc)(void *, size_t, size_t), void (*release)(void *, void *), void *alloc_env,
                              int logging_on)
{
    fmu_instance tmp;                       /* for messages before the instance exists */
    memset(&tmp, 0, sizeof tmp);
    tmp.log = log;
    tmp.log_cb = log_cb;
    tmp.log_env = log_env;
    snprintf(tmp.name, sizeof tmp.name, "%s", name ? name : "?");
    if (!name || !name[0]) {
        fmu_log(&tmp, ST_ERROR, "instantiate: the instance name must be a non-empty string");
        return NULL;
    }
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        fmu_log(&tmp, ST_ERROR,
                "instantiate: the GUID / instantiation token '%s' is not this FMU's (%s): "
                "the model description and the binary do not belong together",
                token ? token : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if (!alloc || !release) {
        fmu_log(&tmp, ST_ERROR, "instantiate: the memory callbacks allocateMemory and freeMemory are required");
        return NULL;
    }
    fmu_instance *inst = (fmu_instance *)alloc(alloc_env, 1, sizeof(fmu_instance));
    if (!inst) {
        fmu_log(&tmp, ST_ERROR, "instantiate: out of memory");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->magic = FMU_MAGIC;
    inst->fmi_version = fmi_version;
    inst->vars = vars;
    inst->n_vars = n_vars;
    memcpy(inst->name, tmp.name, sizeof inst->name);
    inst->log = log;
    inst->log_cb = log_cb;
    inst->log_env = log_env;
    inst->alloc = alloc;
    inst->release = release;
    inst->alloc_env = alloc_env;
    inst->logging_on = logging_on;
    start(inst);
    return inst;
}

void fmu_free(fmu_instance *inst)
{
#ifdef MODEL_RELEASE
    model_release(inst);
#endif
    inst->magic = 0;
    inst->release(inst->alloc_env, inst);
}

/* 1, or 0 with an error naming the first Real output (or calculated parameter) that is not finite
 * after `what`: a finite input or parameter beyond what the model can represent is an error there,
 * never an OK status with inf or NaN */
static int outputs_finite(fmu_instance *inst, const char *what)
{
    for (size_t k = 0; k < inst->n_vars; k++) {
        const fmu_var *v = &inst->vars[k];
        if (v->type != T_REAL || (v->causality != C_OUTPUT && v->causality != C_CALCULATED)) continue;
        for (int e = 0; e < v->count; e++)
            if (!isfinite(inst->d.v[v->offset + e])) {
                fmu_error(inst,
                          "output '%s' is %g after %s: an input or parameter is beyond what the model can "
                          "represent",
                          v->name, inst->d.v[v->offset + e], what);
                return 0;
            }
    }
    return 1;
}

/* the model from the parameters, its initial state and outputs; clean until a parameter is set */
static int initialise(fmu_instance *inst)
{
    if (!model_initialise(inst) || !outputs_finite(inst, "initialisation")) return 0;
    inst->d.dirty = 0;
    return 1;
}

int fmu_setup(fmu_instance *inst, const char *call, double start_time, int stop_defined, double stop_time)
{
    if (!fmu_allowed(inst, call, PH_INSTANTIATED)) return ST_ERROR;
    if (!isfinite(start_time)) return fmu_error(inst, "%s: the start time must be finite, got %g", call, start_time);
    if (stop_defined && !(isfinite(stop_time) && stop_time >= start_time))
        return fmu_error(inst, "%s: the stop time %g s must be finite and not before the start time %g s", call,
                         stop_time, start_time);
    inst->d.start_time = inst->d.time = start_time;
    inst->d.stop_defined = stop_defined;
    inst->d.stop_time = stop_defined ? stop_time : 0.0;
    return ST_OK;
}

int fmu_enter_init(fmu_instance *inst, const char *call)
{
    if (!fmu_allowed(inst, call, PH_INSTANTIATED)) return ST_ERROR;
    inst->d.phase = PH_INIT;
    return ST_OK;
}

int fmu_exit_init(fmu_instance *inst, const char *call)
{
    if (!fmu_allowed(inst, call, PH_INIT)) return ST_ERROR;
    if (inst->d.dirty && !initialise(inst)) {
        inst->d.phase = PH_ERROR;
        return ST_ERROR;
    }
    inst->d.time = inst->d.start_time;
    inst->d.phase = PH_STEP;
    return ST_OK;
}

int fmu_do_step(fmu_instance *inst, const char *call, double t, double h)
{
    if (!fmu_allowed(inst, call, PH_STEP)) return ST_ERROR;
    if (!(isfinite(t) && isfinite(h)))
        return fmu_error(inst,
                         "%s: the communication point %g s and step %g s must "
                         "be finite",
                         call, t, h);
    if (!(h > 0.0)) return fmu_error(inst, "%s: the communication step size must be > 0, got %g s", call, h);
    double tol = 1e-9 * fmax(1.0, fabs(t));
    if (fabs(t - inst->d.time) > tol)
        return fmu_error(inst,
                         "%s: the communication point t = %.17g s does not continue from the FMU's time "
                         "%.17g s (steps go forward from the last one; restore an FMU state to go back)",
                         call, t, inst->d.time);
    if (inst->d.stop_defined && t + h > inst->d.stop_time + 1e-9 * fmax(1.0, fabs(inst->d.stop_time)))
        return fmu_error(inst, "%s: the step to %.17g s goes beyond the stop time %.17g s", call, t + h,
                         inst->d.stop_time);
    fmu_data keep = inst->d;              /* a failed step leaves the last valid values */
    inst->d.time = t;                     /* the host's communication point, as the model part sees it */
    if (!model_step(inst, h) || !outputs_finite(inst, "the step")) {
        inst->d = keep;
        inst->d.v[V_fmu_error] = 1.0;
        inst->d.phase = PH_ERROR;
        return ST_ERROR;
    }
    inst->d.time = t + h;
    return ST_OK;
}

int fmu_terminate(fmu_instance *inst, const char *call)
{
    if (!fmu_allowed(inst, call, PH_STEP)) return ST_ERROR;
    inst->d.phase = PH_TERMINATED;
    return ST_OK;
}

int fmu_reset(fmu_instance *inst, const char *call)
{
    if (!fmu_allowed(inst, call, PH_ANY)) return ST_ERROR;
    start(inst);
    return ST_OK;
}

/* --- variables ----------------------------------------------------------------------------- */
static const char *type_name(int fmi_version, int type)
{
    static const char *n2[] = {"Real", "Integer", "Boolean", "String"};
    static const char *n3[] = {"Float64", "Int32", "Boolean", "String"};
    return fmi_version == 3 ? n3[type] : n2[type];
}

static const fmu_var *lookup(fmu_instance *inst, const char *call, uint32_t vr, int type)
{
    if (vr >= inst->n_vars || inst->vars[vr].vr != vr) {
        fmu_error(inst, "%s: unknown value reference %u", call, (unsigned)vr);
        return NULL;
    }
    const fmu_var *v = &inst->vars[vr];
    if (v->type != type) {
        fmu_error(inst, "%s: variable '%s' (value reference %u) is of type %s, not %s", call, v->name, (unsigned)vr,
                  type_name(inst->fmi_version, v->type), type_name(inst->fmi_version, type));
        return NULL;
    }
    return v;
}

int fmu_get(fmu_instance *inst, const char *call, int type, const uint32_t *vr, size_t nvr, void *values,
            size_t nvalues)
{
    if (!fmu_allowed(inst, call, PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)) return ST_ERROR;
    if (nvr > 0 && (!vr || !values)) return fmu_error(inst, "%s: null value-reference or value array", call);
    size_t total = 0;
    int outputs = 0;
    for (size_t k = 0; k < nvr; k++) {
        const fmu_var *v = lookup(inst, call, vr[k], type);
        if (!v) return ST_ERROR;
        total += (size_t)v->count;
        outputs |= v->causality == C_OUTPUT || v->causality == C_CALCULATED;
    }
    if (total != nvalues) return fmu_error(inst, "%s: %zu values for variables holding %zu", call, nvalues, total);
    if (outputs && inst->d.phase == PH_INIT && inst->d.dirty && !initialise(inst))
        return ST_ERROR;                  /* outputs in initialization mode follow the parameters */
    size_t j = 0;
    for (size_t k = 0; k < nvr; k++) {
        const fmu_var *v = &inst->vars[vr[k]];
        for (int e = 0; e < v->count; e++, j++) {
            if (v->causality == C_INDEPENDENT) {
                ((double *)values)[j] = inst->d.time;
                continue;
            }
            double x = inst->d.v[v->offset + e];
            switch (type) {
                case T_REAL: ((double *)values)[j] = x; break;
                case T_INT: ((int32_t *)values)[j] = (int32_t)x; break;
                case T_BOOL:
                    if (inst->fmi_version == 3)
                        ((bool *)values)[j] = x != 0.0;
                    else
                        ((int *)values)[j] = x != 0.0;
                    break;
                default: ((const char **)values)[j] = inst->d.str[v->offset + e]; break;
            }
        }
    }
    return ST_OK;
}

int fmu_set(fmu_instance *inst, const char *call, int type, const uint32_t *vr, size_t nvr, const void *values,
            size_t nvalues)
{
    if (!fmu_allowed(inst, call, PH_INSTANTIATED | PH_INIT | PH_STEP)) return ST_ERROR;
    if (nvr > 0 && (!vr || !values)) return fmu_error(inst, "%s: null value-reference or value array", call);
    size_t total = 0, j = 0;
    for (size_t k = 0; k < nvr; k++) {               /* check everything before changing anything */
        const fmu_var *v = lookup(inst, call, vr[k], type);
        if (!v) return ST_ERROR;
        if (v->causality != C_PARAMETER && v->causality != C_INPUT)
            return fmu_error(inst, "%s: variable '%s' is %s and cannot be set", call, v->name,
                             v->causality == C_OUTPUT       ? "an output"
                             : v->causality == C_LOCAL      ? "a local variable"
                             : v->causality == C_CALCULATED ? "a calculated parameter"
                                                            : "the independent variable");
        if (v->causality == C_PARAMETER && !(inst->d.phase & (PH_INSTANTIATED | PH_INIT)))
            return fmu_error(inst, "%s: parameter '%s' is fixed and cannot be set after initialisation", call, v->name);
        total += (size_t)v->count;
        if (total > nvalues) break;
        for (int e = 0; e < v->count; e++, j++) {
            if (type == T_REAL && !isfinite(((const double *)values)[j]))
                return fmu_error(inst, "%s: the value %g of '%s' is not finite", call, ((const double *)values)[j],
                                 v->name);
            if (type == T_BOOL && inst->fmi_version == 2 && ((const int *)values)[j] != 0 &&
                ((const int *)values)[j] != 1)
                return fmu_error(inst, "%s: the value %d for '%s' is neither fmi2True (1) nor fmi2False (0)", call,
                                 ((const int *)values)[j], v->name);
            if (type == T_STRING) {
                const char *s = ((const char *const *)values)[j];
                if (!s) return fmu_error(inst, "%s: a null string for '%s'", call, v->name);
                if (strlen(s) >= FMU_STRLEN)
                    return fmu_error(inst, "%s: the value of '%s' is longer than %d characters", call, v->name,
                                     FMU_STRLEN - 1);
            }
        }
    }
    if (total != nvalues) return fmu_error(inst, "%s: %zu values for variables holding %zu", call, nvalues, total);
    j = 0;
    for (size_t k = 0; k < nvr; k++) {
        const fmu_var *v = &inst->vars[vr[k]];
        for (int e = 0; e < v->count; e++, j++) {
            switch (type) {
                case T_REAL: inst->d.v[v->offset + e] = ((const double *)values)[j]; break;
                case T_INT: inst->d.v[v->offset + e] = (double)((const int32_t *)values)[j]; break;
                case T_BOOL:
                    inst->d.v[v->offset + e] = inst->fmi_version == 3 ? (double)((const bool *)values)[j]
                                                                      : (double)(((const int *)values)[j] != 0);
                    break;
                default: snprintf(inst->d.str[v->offset + e], FMU_STRLEN, "%s", ((const char *const *)values)[j]);
            }
        }
        /* the initial outputs follow the parameters, and in initialization mode the inputs too */
        if (v->causality == C_PARAMETER || inst->d.phase == PH_INIT) inst->d.dirty = 1;
    }
    return ST_OK;
}

/* --- FMU state ------------------------------------------------------------------------------ */
typedef struct {
    uint32_t magic, token_hash;
    fmu_data d;
} fmu_state;

#define STATE_MAGIC 0x42425354u          /* "BBST" */
#define FORMAT_VERSION 1u

typedef struct {
    char tag[8];                          /* "BBFMUST" */
    uint32_t format, core, data_size, n_store;
    double byte_order;                    /* 1 + 2^-40: a foreign layout or byte order fails */
    char token[64];
} state_header;

static uint32_t token_hash(void)
{
    uint32_t h = 2166136261u;             /* FNV-1a of the instantiation token */
    for (const char *c = INSTANTIATION_TOKEN; *c; c++) h = (h ^ (uint8_t)*c) * 16777619u;
    return h;
}

static fmu_state *as_state(fmu_instance *inst, const char *call, const void *p)
{
    const fmu_state *s = (const fmu_state *)p;
    if (!s) {
        fmu_error(inst, "%s: the FMU state is null", call);
        return NULL;
    }
    if (s->magic != STATE_MAGIC || s->token_hash != token_hash()) {
        fmu_error(inst, "%s: the FMU state was not made by this FMU (or was freed)", call);
        return NULL;
    }
    return (fmu_state *)s;
}

int fmu_get_state(fmu_instance *inst, const char *call, void **state)
{
    if (!fmu_allowed(inst, call, PH_ANY)) return ST_ERROR;
    if (!state) return fmu_error(inst, "%s: null FMU state pointer", call);
    fmu_state *s = (fmu_state *)*state;
    if (s) {
        if (!as_state(inst, call, s)) return ST_ERROR;
    } else {
        s = (fmu_state *)inst->alloc(inst->alloc_env, 1, sizeof(fmu_state));
        if (!s) return fmu_error(inst, "%s: out of memory", call);
    }
    s->magic = STATE_MAGIC;
    s->token_hash = token_hash();
    s->d = inst->d;
    *state = s;
    return ST_OK;
}

int fmu_set_state(fmu_instance *inst, const char *call, const void *state)
{
    if (!fmu_allowed(inst, call, PH_ANY)) return ST_ERROR;
    const fmu_state *s = as_state(inst, call, state);
    if (!s) return ST_ERROR;
    fmu_data keep = inst->d;
    inst->d = s->d;
    if (inst->d.phase & (PH_INSTANTIATED | PH_INIT))
        inst->d.dirty = 1;        /* the model is built from the restored parameters at exitInitializationMode */
    if ((inst->d.phase & (PH_STEP | PH_TERMINATED)) && !model_build(inst)) {
        inst->d = keep;
        return ST_ERROR;
    }
    return ST_OK;
}

int fmu_free_state(fmu_instance *inst, const char *call, void **state)
{
    if (!state) return fmu_error(inst, "%s: null FMU state pointer", call);
    if (!*state) return ST_OK;                                      /* FMI: freeing NULL is a no-op */
    fmu_state *s = as_state(inst, call, *state);
    if (!s) return ST_ERROR;
    s->magic = 0;
    inst->release(inst->alloc_env, s);
    *state = NULL;
    return ST_OK;
}

size_t fmu_serialized_size(void) { return sizeof(state_header) + sizeof(fmu_data); }

static void header(state_header *h)
{
    memset(h, 0, sizeof *h);
    memcpy(h->tag, "BBFMUST", 8);
    h->format = FORMAT_VERSION;
    h->core = BB_VERSION;
    h->data_size = (uint32_t)sizeof(fmu_data);
    h->n_store = N_STORE;
    h->byte_order = 1.0 + ldexp(1.0, -40);
    snprintf(h->token, sizeof h->token, "%s", INSTANTIATION_TOKEN);
}

int fmu_serialize(fmu_instance *inst, const char *call, const void *state, char *bytes, size_t size)
{
    if (!fmu_allowed(inst, call, PH_ANY)) return ST_ERROR;
    const fmu_state *s = as_state(inst, call, state);
    if (!s) return ST_ERROR;
    if (!bytes || size != fmu_serialized_size())
        return fmu_error(inst, "%s: the buffer must hold %zu bytes, got %zu", call, fmu_serialized_size(), size);
    state_header h;
    header(&h);
    memcpy(bytes, &h, sizeof h);
    memcpy(bytes + sizeof h, &s->d, sizeof s->d);
    return ST_OK;
}

static const char *check_data(fmu_instance *inst, const fmu_data *d)
{
    static const int phases[] = {PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED, PH_ERROR};
    int ok = 0;
    for (size_t k = 0; k < sizeof phases / sizeof phases[0]; k++) ok |= d->phase == phases[k];
    if (!ok) return "an unknown phase";
    for (size_t k = 0; k < inst->n_vars; k++) {
        const fmu_var *v = &inst->vars[k];
        for (int e = 0; e < v->count && v->causality != C_INDEPENDENT; e++) {
            if (v->type == T_STRING) {
                if (!memchr(d->str[v->offset + e], 0, FMU_STRLEN)) return "an unterminated string";
                continue;
            }
            double x = d->v[v->offset + e];
            if (!isfinite(x)) return "a non-finite variable value";
            if (v->type == T_BOOL && x != 0.0 && x != 1.0) return "a Boolean that is neither true nor false";
            if (v->type == T_INT && (x != floor(x) || fabs(x) > 2147483647.0)) return "an Integer out of range";
        }
    }
    const char *why = model_state_problem(&d->m, d->phase);
    if (why) return why;
    if (!(isfinite(d->time) && isfinite(d->start_time) && isfinite(d->stop_time))) return "a non-finite time";
    if ((d->stop_defined | d->dirty) & ~1) return "invalid flags";
    return NULL;
}

int fmu_deserialize(fmu_instance *inst, const char *call, const char *bytes, size_t size, void **state)
{
    if (!fmu_allowed(inst, call, PH_ANY)) return ST_ERROR;
    if (!state) return fmu_error(inst, "%s: null FMU state pointer", call);
    if (!bytes) return fmu_error(inst, "%s: null serialized state", call);
    if (size != fmu_serialized_size())
        return fmu_error(inst, "%s: a serialized state of this FMU has %zu bytes, got %zu", call, fmu_serialized_size(),
                         size);
    state_header h, want;
    memcpy(&h, bytes, sizeof h);
    header(&want);
    if (memcmp(h.tag, want.tag, 8) != 0) return fmu_error(inst, "%s: not a ballbot-fmi FMU state", call);
    if (h.format != want.format || h.core != want.core || h.data_size != want.data_size || h.n_store != want.n_store ||
        h.byte_order != want.byte_order)
        return fmu_error(inst,
                         "%s: the state has format %u, model core %u, %u bytes of data; this FMU has %u, "
                         "%u, %u (or another byte order)",
                         call, h.format, h.core, h.data_size, want.format, want.core, want.data_size);
    if (memcmp(h.token, want.token, sizeof h.token) != 0)
        return fmu_error(inst, "%s: the state belongs to another FMU (token %.63s, this FMU %s)", call, h.token,
                         INSTANTIATION_TOKEN);
    fmu_data d;
    memcpy(&d, bytes + sizeof h, sizeof d);
    const char *bad = check_data(inst, &d);
    if (bad) return fmu_error(inst, "%s: the serialized state holds %s", call, bad);
    fmu_state *s = (fmu_state *)inst->alloc(inst->alloc_env, 1, sizeof(fmu_state));
    if (!s) return fmu_error(inst, "%s: out of memory", call);
    s->magic = STATE_MAGIC;
    s->token_hash = token_hash();
    s->d = d;
    *state = s;
    return ST_OK;
}
