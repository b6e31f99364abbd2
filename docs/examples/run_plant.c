/*
 * A minimal FMI 2.0 co-simulation host in C, to show that the plant FMU runs outside Python.
 *
 *   cc -o run_plant run_plant.c -ldl
 *   LD_PRELOAD=<libpython3.x.so> PYTHONHOME=<python prefix> PYTHONPATH=<site-packages with numpy, numba> \
 *       ./run_plant <unzipped FMU folder> <guid> <vr of theta0[1]> <vr of b3[3]> <theta0[1]> <seconds>
 *
 * It loads binaries/linux64/BallbotPlant.so, sets theta0[1], steps the plant with zero torques at
 * 1 ms and prints "b3z <value>" at the end. pythonfmu's binary does not link libpython: a host that
 * is not itself a Python process must preload it (docs/other-tools.md). The host ends with _exit:
 * see the comment there.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...)
{
    (void)env; (void)category;
    fprintf(stderr, "[%s status %d] %s\n", name, status, message);
}

#define LOAD(name) name##_t name = (name##_t)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }
typedef fmi2Component (*fmi2Instantiate_t)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
typedef fmi2Status (*fmi2SetupExperiment_t)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*fmi2EnterInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2ExitInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*fmi2GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*fmi2DoStep_t)(fmi2Component, double, double, int);
typedef fmi2Status (*fmi2Terminate_t)(fmi2Component);
typedef void (*fmi2FreeInstance_t)(fmi2Component);

int main(int argc, char **argv)
{
    if (argc != 7) {
        fprintf(stderr, "usage: %s fmu_dir guid vr_theta0_1 vr_b3z theta0_1 seconds\n", argv[0]);
        return 2;
    }
    char path[4096], resources[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/BallbotPlant.so", argv[1]);
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("plant", 1 /* co-simulation */, argv[2], resources, &cb, 0, 1);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    fmi2ValueReference vr_theta = (fmi2ValueReference)atoi(argv[3]), vr_b3z = (fmi2ValueReference)atoi(argv[4]);
    double theta = atof(argv[5]), b3z = 0.0, h = 1e-3;
    int n = (int)(atof(argv[6]) / h + 0.5);
    if (fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) > 1 || fmi2EnterInitializationMode(c) > 1 ||
        fmi2SetReal(c, &vr_theta, 1, &theta) > 1 || fmi2ExitInitializationMode(c) > 1) return 1;
    for (int k = 0; k < n; k++)
        if (fmi2DoStep(c, k * h, h, 1) > 1) { fprintf(stderr, "doStep failed at %d\n", k); return 1; }
    fmi2GetReal(c, &vr_b3z, 1, &b3z);
    printf("b3z %.17g\n", b3z);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    fflush(stdout);
    /* pythonfmu finalises the embedded Python when its library is unloaded at exit; with numba's
       LLVM loaded that finalisation corrupts the heap ("free(): corrupted unsorted chunks").
       Leave without running the libraries' destructors: the instance is already freed. */
    _exit(0);
}
