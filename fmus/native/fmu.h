/* Version-neutral FMI layer of every native FMU (after the Modelica Reference-FMUs' shape): one
 * instance type, the state machine, argument checks, get/set by value reference, logging and
 * the FMU state, shared by fmi2.c and fmi3.c. The model lives in a model part per component
 * (plant_fmu.c, controller_fmu.c, ...: the functions at the end of this file) over the C kernels;
 * config.h (written by fmus/native/build.py) holds its variables and names the model part's
 * header (MODEL_HEADER), which defines its model_state (plain data, part of the FMU state) and
 * model_cache (derived from the parameters, rebuilt after a restore).
 */
#ifndef BALLBOT_FMU_H
#define BALLBOT_FMU_H

#include <stddef.h>
#include <stdint.h>

#include "ballbot.h"                      /* BB_VERSION, BB_API: every model part is over the model core */
#include "config.h"
#include MODEL_HEADER

typedef enum { T_REAL = 0, T_INT = 1, T_BOOL = 2, T_STRING = 3 } var_type;
typedef enum {
    C_PARAMETER = 0,
    C_INPUT = 1,
    C_OUTPUT = 2,
    C_LOCAL = 3,
    C_INDEPENDENT = 4,
    C_CALCULATED = 5
} var_causality;

/* one variable of a model description: FMI 2 has one per scalar, FMI 3 one per array */
typedef struct {
    uint32_t vr;
    const char *name;
    uint8_t type, causality;
    int32_t offset;     /* first element in fmu_data.v (T_STRING: the slot in fmu_data.str) */
    int32_t count;      /* number of scalars */
} fmu_var;

/* phases of the co-simulation state machine (bits, so that a call lists where it is allowed) */
enum { PH_INSTANTIATED = 1, PH_CONFIGURATION = 2, PH_INIT = 4, PH_STEP = 8, PH_TERMINATED = 16, PH_ERROR = 32 };
#define PH_ANY (PH_INSTANTIATED | PH_CONFIGURATION | PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)

#define FMU_STRLEN 64
#define FMU_NSTR (N_STRINGS > 0 ? N_STRINGS : 1)

/* Everything that changes during a run: the FMU state (plain data, no pointers). */
typedef struct {
    double v[N_STORE];                    /* variable values by storage offset */
    char str[FMU_NSTR][FMU_STRLEN];       /* String parameters */
    model_state m;                        /* the model part's run-time state */
    double time, start_time, stop_time;
    int32_t stop_defined, phase, warned, dirty;
} fmu_data;

enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 };

#include "log_categories.h"

struct fmu_instance;
typedef void fmu_log_fn(const struct fmu_instance *inst, int status, const char *category, const char *msg);

typedef struct fmu_instance {
    uint32_t magic;
    int fmi_version;                      /* 2 or 3 */
    const fmu_var *vars;
    size_t n_vars;
    char name[128];
    fmu_log_fn *log;
    void *log_env;                        /* the FMI 2 component environment / FMI 3 instance environment */
    void (*log_cb)(void);                 /* the host's logger, called by the version's fmu_log_fn */
    void *(*alloc)(void *env, size_t n, size_t size);
    void (*release)(void *env, void *p);
    void *alloc_env;
    int logging_on;
    fmu_data d;
    model_cache c;                        /* built from the parameters (model_build) */
} fmu_instance;

#define FMU_MAGIC 0x42424650u             /* "BBFP" */

/* --- layer (fmu.c) ------------------------------------------------------------------------ */
fmu_instance *fmu_instantiate(int fmi_version, const char *name, const char *token, const fmu_var *vars, size_t n_vars,
                              fmu_log_fn *log, void (*log_cb)(void), void *log_env,
                              void *(*alloc)(void *, size_t, size_t), void (*release)(void *, void *), void *alloc_env,
                              int logging_on);
void fmu_free(fmu_instance *inst);
int fmu_valid(const fmu_instance *inst);
void fmu_log(fmu_instance *inst, int status, const char *fmt, ...);
int fmu_error(fmu_instance *inst, const char *fmt, ...);
int fmu_allowed(fmu_instance *inst, const char *call, int phases);
/* fmi*SetDebugLogging: logging on or off for the n categories (of log_categories.h; n = 0: all) */
int fmu_set_debug_logging(fmu_instance *inst, const char *call, int on, size_t n, const char *const categories[]);
const char *fmu_phase_name(int phase);

int fmu_setup(fmu_instance *inst, const char *call, double start, int stop_defined, double stop);
int fmu_enter_init(fmu_instance *inst, const char *call);
int fmu_exit_init(fmu_instance *inst, const char *call);
int fmu_do_step(fmu_instance *inst, const char *call, double t, double h);
int fmu_terminate(fmu_instance *inst, const char *call);
int fmu_reset(fmu_instance *inst, const char *call);

/* get/set: nvr value references, values in order (count scalars each); nvalues checked */
int fmu_get(fmu_instance *inst, const char *call, int type, const uint32_t *vr, size_t nvr, void *values,
            size_t nvalues);
int fmu_set(fmu_instance *inst, const char *call, int type, const uint32_t *vr, size_t nvr, const void *values,
            size_t nvalues);

/* FMU state */
int fmu_get_state(fmu_instance *inst, const char *call, void **state);
int fmu_set_state(fmu_instance *inst, const char *call, const void *state);
int fmu_free_state(fmu_instance *inst, const char *call, void **state);
size_t fmu_serialized_size(void);
int fmu_serialize(fmu_instance *inst, const char *call, const void *state, char *bytes, size_t size);
int fmu_deserialize(fmu_instance *inst, const char *call, const char *bytes, size_t size, void **state);

/* --- model part (one per component) --------------------------------------------------------- */
int model_build(fmu_instance *inst);       /* check parameters, fill inst->c: 0 on error (logged) */
int model_initialise(fmu_instance *inst);  /* model_build, initial state, outputs: 0 on error (logged) */
int model_step(fmu_instance *inst, double h);   /* one communication step from d.time: 0 on error */
/* NULL, or why m cannot be this model's state in a phase (a deserialised state is checked) */
const char *model_state_problem(const model_state *m, int phase);
#ifdef MODEL_RELEASE
/* a model part whose cache holds memory from inst->alloc defines MODEL_RELEASE in its header and
 * frees that memory here (called by fmu_free) */
void model_release(fmu_instance *inst);
#endif

/* the storage of variable V_name (a macro of config.h) of the instance */
#define V(name) (inst->d.v[V_##name])
/* fail (logged, return 0) unless every value of the Real variables from offset, n of them, is
 * finite: an input the model cannot use */
int fmu_finite_inputs(fmu_instance *inst, int offset, int n);
/* the index of String parameter `name` (storage slot offset) in allowed[0..n), or -1 (logged) */
int fmu_choice(fmu_instance *inst, int offset, const char *name, const char *const *allowed, int n);
/* 1 if the n Real parameters from offset are > 0, else 0 (logged naming `name`) */
int fmu_positive(fmu_instance *inst, int offset, int n, const char *name);

#endif
