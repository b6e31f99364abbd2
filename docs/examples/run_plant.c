/*
 * A minimal FMI 2.0 co-simulation host in C: it runs the native plant FMU with nothing but the
 * unzipped .fmu (no Python, no preload), on Linux, macOS and Windows.
 *
 *   cc -o run_plant run_plant.c -ldl                                   (Linux; macOS without -ldl)
 *   python -m ziglang cc -target x86_64-windows-gnu -o run_plant.exe run_plant.c   (Windows)
 *   ./run_plant <unzipped FMU folder> <guid> <vr of theta0[1]> <vr of b3[3]> <theta0[1]> <seconds>
 *
 * It loads binaries/<platform>/BallbotPlant.{so,dylib,dll}, sets theta0[1], steps the plant with
 * zero torques at 1 ms, prints "t b3z" every 10 ms and "b3z <value>" at the end, frees the
 * instance, unloads the library and returns 0 (non-zero on any FMI error).
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#ifdef _WIN32
#    include <windows.h>
#    define PLATFORM "win64"
#    define EXT ".dll"
typedef HMODULE library;
static library load(const char *path) { return LoadLibraryA(path); }
static void *symbol(library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void unload(library lib) { FreeLibrary(lib); }
#else
#    include <dlfcn.h>
#    ifdef __APPLE__
#        define PLATFORM "darwin64"
#        define EXT ".dylib"
#    else
#        define PLATFORM "linux64"
#        define EXT ".so"
#    endif
typedef void *library;
static library load(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(library lib, const char *name) { return dlsym(lib, name); }
static void unload(library lib) { dlclose(lib); }
#endif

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
    va_list ap;
    (void)env;
    (void)category;
    fprintf(stderr, "[%s status %d] ", name, status);
    va_start(ap, message);
    vfprintf(stderr, message, ap);      /* the message is a printf format (FMI 2.0, 2.1.5) */
    va_end(ap);
    fputc('\n', stderr);
}

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int,
                                     int);
typedef fmi2Status (*SetupExperiment)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*Call)(fmi2Component);
typedef fmi2Status (*RealIO)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*DoStep)(fmi2Component, double, double, int);
typedef void (*FreeInstance)(fmi2Component);

int main(int argc, char **argv)
{
    if (argc != 7) {
        fprintf(stderr, "usage: %s fmu_dir guid vr_theta0_1 vr_b3z theta0_1 seconds\n", argv[0]);
        return 2;
    }
    char path[4096], resources[4200];
    snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/BallbotPlant" EXT, argv[1]);
    snprintf(resources, sizeof resources, "file:///%s/resources", argv[1]);
    library lib = load(path);
    if (!lib) {
        fprintf(stderr, "cannot load %s\n", path);
        return 2;
    }
    Instantiate instantiate = (Instantiate)symbol(lib, "fmi2Instantiate");
    SetupExperiment setup = (SetupExperiment)symbol(lib, "fmi2SetupExperiment");
    Call enter = (Call)symbol(lib, "fmi2EnterInitializationMode"),
         exit_init = (Call)symbol(lib, "fmi2ExitInitializationMode");
    Call terminate = (Call)symbol(lib, "fmi2Terminate");
    RealIO set_real = (RealIO)symbol(lib, "fmi2SetReal"), get_real = (RealIO)symbol(lib, "fmi2GetReal");
    DoStep do_step = (DoStep)symbol(lib, "fmi2DoStep");
    FreeInstance free_instance = (FreeInstance)symbol(lib, "fmi2FreeInstance");
    if (!instantiate || !setup || !enter || !exit_init || !terminate || !set_real || !get_real || !do_step ||
        !free_instance) {
        fprintf(stderr, "missing FMI functions in %s\n", path);
        return 2;
    }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("plant", 1 /* co-simulation */, argv[2], resources, &cb, 0, 0);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 1;
    }
    fmi2ValueReference vr_theta = (fmi2ValueReference)atoi(argv[3]), vr_b3z = (fmi2ValueReference)atoi(argv[4]);
    double theta = atof(argv[5]), b3z = 0.0, h = 1e-3;
    int n = (int)(atof(argv[6]) / h + 0.5), status = 0;
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) > 1 || enter(c) > 1 || set_real(c, &vr_theta, 1, &theta) > 1 || exit_init(c) > 1)
        status = 1;
    for (int k = 0; k < n && !status; k++) {
        if (do_step(c, k * h, h, 1) > 1) {
            fprintf(stderr, "doStep failed at step %d\n", k);
            status = 1;
        } else if ((k + 1) % 10 == 0 && get_real(c, &vr_b3z, 1, &b3z) <= 1)
            printf("%.3f %.17g\n", (k + 1) * h, b3z);
    }
    if (!status && get_real(c, &vr_b3z, 1, &b3z) <= 1) printf("b3z %.17g\n", b3z);
    if (!status && terminate(c) > 1) status = 1;
    free_instance(c);
    unload(lib);
    return status;
}
