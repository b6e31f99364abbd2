/*
 * FMI 2.0 status shim over the pythonfmu 0.7 binary.
 *
 * pythonfmu 0.7 reports every Python exception as fmi2Fatal (and frees the Python object) and a
 * do_step returning False as fmi2Discard, so an FMU written with it cannot return fmi2Error.
 * This library is installed as binaries/linux64/<modelIdentifier>.so; it loads the pythonfmu
 * binary from <modelIdentifier>.pythonfmu.so beside it and forwards every FMI 2.0 function.
 * After fmi2ExitInitializationMode and fmi2DoStep it reads the Boolean variable with value
 * reference 0 ("fmu_error", set by the Python side after logging an error message) and returns
 * fmi2Error when it is true.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status; /* fmi2OK 0, fmi2Warning 1, fmi2Discard 2, fmi2Error 3, fmi2Fatal 4 */
typedef int fmi2Type;
typedef int fmi2StatusKind;
#define fmi2OK 0
#define fmi2Warning 1
#define fmi2Error 3
#define fmi2Fatal 4
#define EXPORT __attribute__((visibility("default")))

static void *inner;
static pthread_once_t once = PTHREAD_ONCE_INIT;

static void load_inner(void)
{
    Dl_info info;
    char path[4096];
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return;
    size_t n = strlen(info.dli_fname);
    if (n < 3 || n + 16 >= sizeof path) return;
    memcpy(path, info.dli_fname, n - 3);                 /* strip ".so" */
    strcpy(path + n - 3, ".pythonfmu.so");
    inner = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner) fprintf(stderr, "fmi2 status shim: cannot load %s: %s\n", path, dlerror());
}

static void *sym(const char *name)
{
    pthread_once(&once, load_inner);
    return inner ? dlsym(inner, name) : NULL;
}

#define FORWARD(ret, fail, name, params, args)          \
    EXPORT ret name params                              \
    {                                                   \
        static ret(*f) params;                          \
        if (!f) f = (ret(*) params)sym(#name);          \
        if (!f) return fail;                            \
        return f args;                                  \
    }

static fmi2Status with_error_flag(fmi2Component c, fmi2Status s)
{
    static fmi2Status (*get)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *);
    const fmi2ValueReference vr = 0;
    fmi2Boolean flag = 0;
    if (s > fmi2Warning) return s;
    if (!get) get = (fmi2Status(*)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *))sym("fmi2GetBoolean");
    if (!get || get(c, &vr, 1, &flag) > fmi2Warning) return fmi2Fatal;
    return flag ? fmi2Error : s;
}

FORWARD(const char *, "default", fmi2GetTypesPlatform, (void), ())
FORWARD(const char *, "2.0", fmi2GetVersion, (void), ())
FORWARD(fmi2Status, fmi2Fatal, fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FORWARD(fmi2Component, NULL, fmi2Instantiate, (fmi2String name, fmi2Type type, fmi2String guid, fmi2String res, const void *cb, fmi2Boolean visible, fmi2Boolean logging), (name, type, guid, res, cb, visible, logging))
EXPORT void fmi2FreeInstance(fmi2Component c)
{
    void (*f)(fmi2Component) = (void (*)(fmi2Component))sym("fmi2FreeInstance");
    if (f) f(c);
}
FORWARD(fmi2Status, fmi2Fatal, fmi2SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1), (c, td, tol, t0, sd, t1))
FORWARD(fmi2Status, fmi2Fatal, fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2Fatal, fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2Fatal, fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2Status, fmi2Fatal, fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2Status, fmi2Fatal, fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2Status, fmi2Fatal, fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n))
FORWARD(fmi2Status, fmi2Fatal, fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n))
FORWARD(fmi2Status, fmi2Fatal, fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), (c, b, n, s))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]), (c, u, nu, k, nk, dk, du))
FORWARD(fmi2Status, fmi2Fatal, fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]), (c, vr, n, o, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]), (c, vr, n, o, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))
FORWARD(fmi2Status, fmi2Fatal, fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    static fmi2Status (*f)(fmi2Component);
    if (!f) f = (fmi2Status(*)(fmi2Component))sym("fmi2ExitInitializationMode");
    if (!f) return fmi2Fatal;
    return with_error_flag(c, f(c));
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_state)
{
    static fmi2Status (*f)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    if (!f) f = (fmi2Status(*)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))sym("fmi2DoStep");
    if (!f) return fmi2Fatal;
    return with_error_flag(c, f(c, t, h, no_set_state));
}
