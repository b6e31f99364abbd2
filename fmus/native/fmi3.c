/* FMI 3.0 co-simulation interface of every native FMU: argument unpacking over fmu.c.
 * Vectors and matrices are arrays (R_b is one 3x3 Float64); types this model has no variables of,
 * model-exchange, scheduled execution, clocks and event mode return fmi3Error with a message. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu.h"

static const fmu_var VARS[] = FMI3_VARIABLES;
#define N_VARS (sizeof VARS / sizeof VARS[0])

static void log3(const fmu_instance *inst, int status, const char *category, const char *msg)
{
    ((fmi3LogMessageCallback)inst->log_cb)(inst->log_env, (fmi3Status)status, category, msg);
}

static void *alloc3(void *env, size_t n, size_t size)
{
    (void)env;
    return calloc(n, size);
}
static void release3(void *env, void *p)
{
    (void)env;
    free(p);
}

static fmu_instance *instance_of(fmi3Instance c) { return fmu_valid((fmu_instance *)c) ? (fmu_instance *)c : NULL; }

#define INSTANCE(c, call)                \
    fmu_instance *inst = instance_of(c); \
    if (!inst) return fmi3Error;         \
    const char *call_name = call;        \
    (void)call_name

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[])
{
    INSTANCE(c, "fmi3SetDebugLogging");
    return (fmi3Status)fmu_set_debug_logging(inst, call_name, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: this FMU has no event mode and no intermediate variables");
        return NULL;
    }
    return fmu_instantiate(3, instanceName, instantiationToken, VARS, N_VARS, log3, (void (*)(void))logMessage,
                           instanceEnvironment, alloc3, release3, NULL, loggingOn);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    return fmi3InstantiateModelExchange(instanceName, instantiationToken, resourcePath, visible, loggingOn,
                                        instanceEnvironment, logMessage);
}

void fmi3FreeInstance(fmi3Instance c)
{
    fmu_instance *inst = instance_of(c);
    if (inst) fmu_free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    INSTANCE(c, "fmi3EnterInitializationMode");
    (void)toleranceDefined;
    (void)tolerance;
    int st = fmu_setup(inst, call_name, startTime, stopTimeDefined, stopTime);
    return (fmi3Status)(st != ST_OK ? st : fmu_enter_init(inst, call_name));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    INSTANCE(c, "fmi3ExitInitializationMode");
    return (fmi3Status)fmu_exit_init(inst, call_name);
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    INSTANCE(c, "fmi3Terminate");
    return (fmi3Status)fmu_terminate(inst, call_name);
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    INSTANCE(c, "fmi3Reset");
    return (fmi3Status)fmu_reset(inst, call_name);
}

#define GETSET(fn, op, type, ctype)                                                                          \
    fmi3Status fn(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, ctype values[], size_t nValues) \
    {                                                                                                        \
        INSTANCE(c, #fn);                                                                                    \
        return (fmi3Status)op(inst, call_name, type, vr, nvr, values, nValues);                              \
    }
GETSET(fmi3GetFloat64, fmu_get, T_REAL, fmi3Float64)
GETSET(fmi3GetInt32, fmu_get, T_INT, fmi3Int32)
GETSET(fmi3GetBoolean, fmu_get, T_BOOL, fmi3Boolean)
GETSET(fmi3GetString, fmu_get, T_STRING, fmi3String)
GETSET(fmi3SetFloat64, fmu_set, T_REAL, const fmi3Float64)
GETSET(fmi3SetInt32, fmu_set, T_INT, const fmi3Int32)
GETSET(fmi3SetBoolean, fmu_set, T_BOOL, const fmi3Boolean)
GETSET(fmi3SetString, fmu_set, T_STRING, const fmi3String)

/* types without variables in this model */
#define NOTYPE(fn, ctype)                                                                                     \
    fmi3Status fn(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, ctype values[], size_t nValues)  \
    {                                                                                                         \
        INSTANCE(c, #fn);                                                                                     \
        (void)vr;                                                                                             \
        (void)values;                                                                                         \
        (void)nValues;                                                                                        \
        if (nvr == 0) return fmi3OK;                                                                          \
        return (fmi3Status)fmu_error(inst, "%s: this FMU has no variables of that type (value reference %u)", \
                                     call_name, (unsigned)vr[0]);                                             \
    }
NOTYPE(fmi3GetFloat32, fmi3Float32)
NOTYPE(fmi3GetInt8, fmi3Int8)
NOTYPE(fmi3GetUInt8, fmi3UInt8)
NOTYPE(fmi3GetInt16, fmi3Int16)
NOTYPE(fmi3GetUInt16, fmi3UInt16)
NOTYPE(fmi3GetUInt32, fmi3UInt32)
NOTYPE(fmi3GetInt64, fmi3Int64)
NOTYPE(fmi3GetUInt64, fmi3UInt64)
NOTYPE(fmi3SetFloat32, const fmi3Float32)
NOTYPE(fmi3SetInt8, const fmi3Int8)
NOTYPE(fmi3SetUInt8, const fmi3UInt8)
NOTYPE(fmi3SetInt16, const fmi3Int16)
NOTYPE(fmi3SetUInt16, const fmi3UInt16)
NOTYPE(fmi3SetUInt32, const fmi3UInt32)
NOTYPE(fmi3SetInt64, const fmi3Int64)
NOTYPE(fmi3SetUInt64, const fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    INSTANCE(c, "fmi3GetBinary");
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nvr ? (fmi3Status)fmu_error(inst, "%s: this FMU has no Binary variables", call_name) : fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    INSTANCE(c, "fmi3SetBinary");
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nvr ? (fmi3Status)fmu_error(inst, "%s: this FMU has no Binary variables", call_name) : fmi3OK;
}

#define UNSUPPORTED(call, why) \
    INSTANCE(c, call);         \
    return (fmi3Status)fmu_error(inst, "%s: %s", call_name, why)
#define NO_CLOCKS "this FMU has no clocks"

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)vr;
    (void)nvr;
    (void)values;
    UNSUPPORTED("fmi3GetClock", NO_CLOCKS);
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)vr;
    (void)nvr;
    (void)values;
    UNSUPPORTED("fmi3SetClock", NO_CLOCKS);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{
    INSTANCE(c, "fmi3GetNumberOfVariableDependencies");
    if (!n) return (fmi3Status)fmu_error(inst, "%s: null pointer", call_name);
    if (vr >= N_VARS) return (fmi3Status)fmu_error(inst, "%s: unknown value reference %u", call_name, (unsigned)vr);
    *n = 0;                               /* no output depends directly on an input or parameter at run time */
    return fmi3OK;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndices[],
                                       fmi3ValueReference independents[], size_t elementIndicesIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t n)
{
    INSTANCE(c, "fmi3GetVariableDependencies");
    (void)elementIndices;
    (void)independents;
    (void)elementIndicesIndependents;
    (void)dependencyKinds;
    if (dependent >= N_VARS)
        return (fmi3Status)fmu_error(inst, "%s: unknown value reference %u", call_name, (unsigned)dependent);
    return n ? (fmi3Status)fmu_error(inst, "%s: the variable has no dependencies", call_name) : fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s)
{
    INSTANCE(c, "fmi3GetFMUState");
    return (fmi3Status)fmu_get_state(inst, call_name, s);
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s)
{
    INSTANCE(c, "fmi3SetFMUState");
    return (fmi3Status)fmu_set_state(inst, call_name, s);
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s)
{
    INSTANCE(c, "fmi3FreeFMUState");
    return (fmi3Status)fmu_free_state(inst, call_name, s);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *size)
{
    INSTANCE(c, "fmi3SerializedFMUStateSize");
    (void)s;
    if (!size) return (fmi3Status)fmu_error(inst, "%s: null size pointer", call_name);
    *size = fmu_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte bytes[], size_t size)
{
    INSTANCE(c, "fmi3SerializeFMUState");
    return (fmi3Status)fmu_serialize(inst, call_name, s, (char *)bytes, size);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *s)
{
    INSTANCE(c, "fmi3DeserializeFMUState");
    return (fmi3Status)fmu_deserialize(inst, call_name, (const char *)bytes, size, s);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                        fmi3Float64 sens[], size_t nsens)
{
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sens, (void)nsens;
    UNSUPPORTED("fmi3GetDirectionalDerivative", "not provided (providesDirectionalDerivatives = false)");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sens[], size_t nsens)
{
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sens, (void)nsens;
    UNSUPPORTED("fmi3GetAdjointDerivative", "not provided (providesAdjointDerivatives = false)");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    UNSUPPORTED("fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    UNSUPPORTED("fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 i[],
                                  fmi3IntervalQualifier q[])
{
    (void)vr;
    (void)n;
    (void)i;
    (void)q;
    UNSUPPORTED("fmi3GetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 i[],
                                   fmi3UInt64 r[], fmi3IntervalQualifier q[])
{
    (void)vr;
    (void)n;
    (void)i;
    (void)r;
    (void)q;
    UNSUPPORTED("fmi3GetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[])
{
    (void)vr;
    (void)n;
    (void)s;
    UNSUPPORTED("fmi3GetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 s[], fmi3UInt64 r[])
{
    (void)vr;
    (void)n;
    (void)s;
    (void)r;
    UNSUPPORTED("fmi3GetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 i[])
{
    (void)vr;
    (void)n;
    (void)i;
    UNSUPPORTED("fmi3SetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 i[],
                                   const fmi3UInt64 r[])
{
    (void)vr;
    (void)n;
    (void)i;
    (void)r;
    UNSUPPORTED("fmi3SetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[])
{
    (void)vr;
    (void)n;
    (void)s;
    UNSUPPORTED("fmi3SetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 s[],
                                const fmi3UInt64 r[])
{
    (void)vr;
    (void)n;
    (void)s;
    (void)r;
    UNSUPPORTED("fmi3SetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    UNSUPPORTED("fmi3EvaluateDiscreteStates", "this FMU has no event mode");
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d, fmi3Boolean *e,
                                    fmi3Boolean *f, fmi3Float64 *g)
{
    (void)a;
    (void)b;
    (void)d;
    (void)e;
    (void)f;
    (void)g;
    UNSUPPORTED("fmi3UpdateDiscreteStates", "this FMU has no event mode");
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { UNSUPPORTED("fmi3EnterEventMode", "this FMU has no event mode"); }
fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    UNSUPPORTED("fmi3EnterStepMode", "this FMU has no event mode: it is in step mode after initialisation");
}

#define ME_ONLY "model-exchange function; this FMU supports co-simulation only"
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { UNSUPPORTED("fmi3EnterContinuousTimeMode", ME_ONLY); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean n, fmi3Boolean *e, fmi3Boolean *t)
{
    (void)n;
    (void)e;
    (void)t;
    UNSUPPORTED("fmi3CompletedIntegratorStep", ME_ONLY);
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    (void)time;
    UNSUPPORTED("fmi3SetTime", ME_ONLY);
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{
    (void)x;
    (void)n;
    UNSUPPORTED("fmi3SetContinuousStates", ME_ONLY);
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n)
{
    (void)d;
    (void)n;
    UNSUPPORTED("fmi3GetContinuousStateDerivatives", ME_ONLY);
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 e[], size_t n)
{
    (void)e;
    (void)n;
    UNSUPPORTED("fmi3GetEventIndicators", ME_ONLY);
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{
    (void)x;
    (void)n;
    UNSUPPORTED("fmi3GetContinuousStates", ME_ONLY);
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{
    (void)x;
    (void)n;
    UNSUPPORTED("fmi3GetNominalsOfContinuousStates", ME_ONLY);
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{
    (void)n;
    UNSUPPORTED("fmi3GetNumberOfEventIndicators", ME_ONLY);
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{
    (void)n;
    UNSUPPORTED("fmi3GetNumberOfContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 order[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)values;
    (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder = 0)");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    INSTANCE(c, "fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)fmu_error(inst, "%s: null output pointer", call_name);
    int st = fmu_do_step(inst, call_name, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->d.time;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
{
    (void)clock;
    (void)t;
    UNSUPPORTED("fmi3ActivateModelPartition", NO_CLOCKS);
}
