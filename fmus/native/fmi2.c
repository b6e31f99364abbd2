/* FMI 2.0 co-simulation interface of every native FMU: argument unpacking over fmu.c. */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu.h"

static const fmu_var VARS[] = FMI2_VARIABLES;
#define N_VARS (sizeof VARS / sizeof VARS[0])

static void log_fmi2(const fmu_instance *inst, int status, const char *category, const char *msg)
{
    char esc[2048];                        /* the message is a printf format for the host: escape % */
    size_t j = 0;
    for (size_t i = 0; msg[i] && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = 0;
    ((fmi2CallbackLogger)inst->log_cb)(inst->log_env, inst->name, (fmi2Status)status, category, esc);
}

static fmu_instance *instance_of(fmi2Component c) { return fmu_valid((fmu_instance *)c) ? (fmu_instance *)c : NULL; }

#define INSTANCE(c, call)                \
    fmu_instance *inst = instance_of(c); \
    if (!inst) return fmi2Error;         \
    const char *call_name = call;        \
    (void)call_name

/* the host's memory functions, kept in a block of their own (the layer's alloc_env) */
typedef struct {
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
} memory;

static void release2(void *env, void *p) { ((memory *)env)->release(p); }
static void *alloc2(void *env, size_t n, size_t size) { return ((memory *)env)->allocate(n, size); }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    (void)fmuResourceLocation;            /* a native FMU needs no resources */
    if (!functions || !functions->allocateMemory || !functions->freeMemory) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", "fmi2Instantiate: allocateMemory and freeMemory are required");
        return NULL;
    }
    memory *mem = (memory *)functions->allocateMemory(1, sizeof(memory));
    if (!mem) return NULL;
    mem->allocate = functions->allocateMemory;
    mem->release = functions->freeMemory;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", "fmi2Instantiate: this FMU supports co-simulation only");
        functions->freeMemory(mem);
        return NULL;
    }
    fmu_instance *inst =
        fmu_instantiate(2, instanceName, fmuGUID, VARS, N_VARS, log_fmi2, (void (*)(void))functions->logger,
                        functions->componentEnvironment, alloc2, release2, mem, loggingOn);
    if (!inst) functions->freeMemory(mem);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    fmu_instance *inst = instance_of(c);
    if (!inst) return;
    memory *mem = (memory *)inst->alloc_env;
    fmi2CallbackFreeMemory release = mem->release;
    fmu_free(inst);
    release(mem);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    INSTANCE(c, "fmi2SetDebugLogging");
    return (fmi2Status)fmu_set_debug_logging(inst, call_name, loggingOn, nCategories, categories);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    INSTANCE(c, "fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;                     /* fixed-step RKMK4: the step is h_int */
    return (fmi2Status)fmu_setup(inst, call_name, startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE(c, "fmi2EnterInitializationMode");
    return (fmi2Status)fmu_enter_init(inst, call_name);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE(c, "fmi2ExitInitializationMode");
    return (fmi2Status)fmu_exit_init(inst, call_name);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    INSTANCE(c, "fmi2Terminate");
    return (fmi2Status)fmu_terminate(inst, call_name);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE(c, "fmi2Reset");
    return (fmi2Status)fmu_reset(inst, call_name);
}

#define GETSET(fn, op, type, ctype)                                                          \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype value[]) \
    {                                                                                        \
        INSTANCE(c, #fn);                                                                    \
        return (fmi2Status)op(inst, call_name, type, vr, nvr, value, nvr);                   \
    }
GETSET(fmi2GetReal, fmu_get, T_REAL, fmi2Real)
GETSET(fmi2GetInteger, fmu_get, T_INT, fmi2Integer)
GETSET(fmi2GetBoolean, fmu_get, T_BOOL, fmi2Boolean)
GETSET(fmi2GetString, fmu_get, T_STRING, fmi2String)
GETSET(fmi2SetReal, fmu_set, T_REAL, const fmi2Real)
GETSET(fmi2SetInteger, fmu_set, T_INT, const fmi2Integer)
GETSET(fmi2SetBoolean, fmu_set, T_BOOL, const fmi2Boolean)
GETSET(fmi2SetString, fmu_set, T_STRING, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    INSTANCE(c, "fmi2GetFMUstate");
    return (fmi2Status)fmu_get_state(inst, call_name, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    INSTANCE(c, "fmi2SetFMUstate");
    return (fmi2Status)fmu_set_state(inst, call_name, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    INSTANCE(c, "fmi2FreeFMUstate");
    return (fmi2Status)fmu_free_state(inst, call_name, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    INSTANCE(c, "fmi2SerializedFMUstateSize");
    if (!size) return (fmi2Status)fmu_error(inst, "%s: null size pointer", call_name);
    (void)FMUstate;
    *size = fmu_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    INSTANCE(c, "fmi2SerializeFMUstate");
    return (fmi2Status)fmu_serialize(inst, call_name, FMUstate, serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    INSTANCE(c, "fmi2DeSerializeFMUstate");
    return (fmi2Status)fmu_deserialize(inst, call_name, serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    INSTANCE(c, "fmi2GetDirectionalDerivative");
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return (fmi2Status)fmu_error(inst, "%s: not provided (providesDirectionalDerivative = false)", call_name);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    INSTANCE(c, "fmi2SetRealInputDerivatives");
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return (fmi2Status)fmu_error(inst, "%s: inputs are held over a step (canInterpolateInputs = false)", call_name);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    INSTANCE(c, "fmi2GetRealOutputDerivatives");
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return (fmi2Status)fmu_error(inst, "%s: not provided (maxOutputDerivativeOrder = 0)", call_name);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    INSTANCE(c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)fmu_do_step(inst, call_name, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    INSTANCE(c, "fmi2CancelStep");
    return (fmi2Status)fmu_error(inst, "%s: steps complete synchronously, there is no pending step", call_name);
}

static fmi2Status status_query(fmu_instance *inst, const char *call, fmi2StatusKind s, void *value, int kind)
{
    if (!value) return (fmi2Status)fmu_error(inst, "%s: null value pointer", call);
    if (!fmu_allowed(inst, call, PH_STEP | PH_TERMINATED | PH_ERROR)) return fmi2Error;
    if (kind == 'R' && s == fmi2LastSuccessfulTime) {
        *(fmi2Real *)value = inst->d.time;
        return fmi2OK;
    }
    if (kind == 'B' && s == fmi2Terminated) {
        *(fmi2Boolean *)value = fmi2False;
        return fmi2OK;
    }
    return (fmi2Status)fmu_error(inst, "%s: status kind %d is not available (steps never pend)", call, (int)s);
}

#define STATUS(fn, ctype, kind)                                          \
    fmi2Status fn(fmi2Component c, const fmi2StatusKind s, ctype *value) \
    {                                                                    \
        INSTANCE(c, #fn);                                                \
        return status_query(inst, call_name, s, value, kind);            \
    }
STATUS(fmi2GetStatus, fmi2Status, 'S')
STATUS(fmi2GetRealStatus, fmi2Real, 'R')
STATUS(fmi2GetIntegerStatus, fmi2Integer, 'I')
STATUS(fmi2GetBooleanStatus, fmi2Boolean, 'B')
STATUS(fmi2GetStringStatus, fmi2String, 'T')
