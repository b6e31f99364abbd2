/*
 * A plain fixed-step FMI 2.0 co-simulation master in C: it couples unzipped FMUs as a job file says
 * and steps them in Gauss-Seidel order (each FMU's inputs are set from the latest outputs, then it
 * steps), with nothing but the FMUs' binaries (no Python, no preload), on Linux, macOS and Windows.
 *
 *   cc -O2 -o run_loop run_loop.c -ldl                                  (Linux; macOS without -ldl)
 *   python -m ziglang cc -target x86_64-windows-gnu -O2 -o run_loop.exe run_loop.c   (Windows)
 *   ./run_loop JOB STEP STOP EVERY
 *
 * JOB is a text file, one line each (values after the first four words of "set S" to the end):
 *   fmu NAME UNZIPPED_DIR MODEL_IDENTIFIER GUID     in stepping order (at most 16)
 *   set NAME R|I|B|S VR VALUE                       a start value, set before initialisation
 *   connect SRC VR DST VR                           a Real output into a Real input
 *   record NAME VR                                  a Real printed after every EVERY steps
 * Prints "t v..." lines and, last, "loop seconds per step: S" (the stepping loop alone, the
 * prints excluded); exit code 0, 2 for a bad job, 3 for an FMI error (the FMU's message on stderr).
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#    include <windows.h>
#    define PLATFORM "win64"
#    define EXT ".dll"
typedef HMODULE library;
static library load(const char *path) { return LoadLibraryA(path); }
static void *symbol(library lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void unload(library lib) { FreeLibrary(lib); }
static double now(void)
{
    LARGE_INTEGER c, f;
    QueryPerformanceCounter(&c);
    QueryPerformanceFrequency(&f);
    return (double)c.QuadPart / (double)f.QuadPart;
}
#else
#    include <dlfcn.h>
#    include <time.h>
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
static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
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
    vfprintf(stderr, message, ap); /* the message is a printf format (FMI 2.0, 2.1.5) */
    va_end(ap);
    fputc('\n', stderr);
}

typedef struct {
    char name[64];
    library lib;
    fmi2Component c;
    fmi2Component (*instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int,
                                 int);
    fmi2Status (*setup)(fmi2Component, int, double, double, int, double);
    fmi2Status (*enter_init)(fmi2Component);
    fmi2Status (*exit_init)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference *, size_t, double *);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
    fmi2Status (*set_boolean)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
    fmi2Status (*set_string)(fmi2Component, const fmi2ValueReference *, size_t, const char *const *);
    fmi2Status (*do_step)(fmi2Component, double, double, int);
    void (*free_instance)(fmi2Component);
} fmu;

typedef struct {
    int src, dst;
    fmi2ValueReference svr, dvr;
} link;
typedef struct {
    int fmu;
    fmi2ValueReference vr;
} record;

#define MAX_FMUS 16
#define MAX_ITEMS 512
static fmu fmus[MAX_FMUS];
static link links[MAX_ITEMS];
static record records[MAX_ITEMS];
static int n_fmus, n_links, n_records;

static int find(const char *name)
{
    for (int k = 0; k < n_fmus; k++)
        if (strcmp(fmus[k].name, name) == 0) return k;
    fprintf(stderr, "run_loop: no fmu '%s' before this line\n", name);
    return -1;
}

#define SYM(f, field, name) ((*(void **)&(f)->field = symbol((f)->lib, name)) != NULL)

static int open_fmu(fmu *f, const char *name, const char *dir, const char *id, const char *guid)
{
    static const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    char path[4400], resources[4400];
    snprintf(f->name, sizeof f->name, "%s", name);
    snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s" EXT, dir, id);
    snprintf(resources, sizeof resources, "file:///%s/resources", dir);
    if (!(f->lib = load(path))) return fprintf(stderr, "run_loop: cannot load %s\n", path), 0;
    if (!SYM(f, instantiate, "fmi2Instantiate") || !SYM(f, setup, "fmi2SetupExperiment") ||
        !SYM(f, enter_init, "fmi2EnterInitializationMode") || !SYM(f, exit_init, "fmi2ExitInitializationMode") ||
        !SYM(f, terminate, "fmi2Terminate") || !SYM(f, set_real, "fmi2SetReal") || !SYM(f, get_real, "fmi2GetReal") ||
        !SYM(f, set_integer, "fmi2SetInteger") || !SYM(f, set_boolean, "fmi2SetBoolean") ||
        !SYM(f, set_string, "fmi2SetString") || !SYM(f, do_step, "fmi2DoStep") ||
        !SYM(f, free_instance, "fmi2FreeInstance"))
        return fprintf(stderr, "run_loop: %s lacks an FMI 2.0 function\n", path), 0;
    f->c = f->instantiate(name, 1, guid, resources, &cb, 0, 0);
    if (!f->c) return fprintf(stderr, "run_loop: fmi2Instantiate of %s failed\n", name), 0;
    return f->setup(f->c, 0, 0.0, 0.0, 0, 0.0) <= 1 && f->enter_init(f->c) <= 1;
}

static int set_value(fmu *f, char type, fmi2ValueReference vr, const char *value)
{
    double r = atof(value);
    int i = atoi(value);
    switch (type) {
        case 'R': return f->set_real(f->c, &vr, 1, &r) <= 1;
        case 'I': return f->set_integer(f->c, &vr, 1, &i) <= 1;
        case 'B':
            i = strcmp(value, "true") == 0 || strcmp(value, "1") == 0;
            return f->set_boolean(f->c, &vr, 1, &i) <= 1;
        case 'S': return f->set_string(f->c, &vr, 1, &value) <= 1;
        default: return fprintf(stderr, "run_loop: unknown type %c\n", type), 0;
    }
}

static int read_job(const char *path)
{
    char line[8192], a[64], b[4096], c[256], d[4], e[256];
    unsigned v1, v2;
    FILE *f = fopen(path, "r");
    if (!f) return fprintf(stderr, "run_loop: cannot read %s\n", path), 2;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        int k, m;
        if (sscanf(line, "fmu %63s %4095s %255s %255s", a, b, c, e) == 4) {
            if (n_fmus == MAX_FMUS || !open_fmu(&fmus[n_fmus], a, b, c, e)) return fclose(f), 3;
            n_fmus++;
        } else if (sscanf(line, "set %63s %3s %u %n", a, d, &v1, &m) == 3) {
            if ((k = find(a)) < 0) return fclose(f), 2;
            if (!set_value(&fmus[k], d[0], v1, line + m)) return fclose(f), 3;
        } else if (sscanf(line, "connect %63s %u %63s %u", a, &v1, c, &v2) == 4) {
            int s = find(a), t = find(c);
            if (s < 0 || t < 0 || n_links == MAX_ITEMS) return fclose(f), 2;
            links[n_links++] = (link){s, t, v1, v2};
        } else if (sscanf(line, "record %63s %u", a, &v1) == 2) {
            if ((k = find(a)) < 0 || n_records == MAX_ITEMS) return fclose(f), 2;
            records[n_records++] = (record){k, v1};
        } else if (line[0]) {
            fclose(f);
            return fprintf(stderr, "run_loop: cannot read the line '%s'\n", line), 2;
        }
    }
    fclose(f);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: %s JOB STEP STOP EVERY\n", argv[0]);
        return 2;
    }
    double h = atof(argv[2]), stop = atof(argv[3]);
    long every = atol(argv[4]), steps = (long)(stop / h + 0.5);
    if (!(h > 0.0) || steps < 1 || every < 1) return fprintf(stderr, "run_loop: bad STEP, STOP or EVERY\n"), 2;
    int rc = read_job(argv[1]);
    for (int k = 0; rc == 0 && k < n_fmus; k++)
        if (fmus[k].exit_init(fmus[k].c) > 1) rc = 3;
    double *row = calloc((size_t)n_records + 1, sizeof(double)), busy = 0.0;
    for (long step = 0; rc == 0 && step < steps; step++) {
        double t0 = now(), t = (double)step * h;
        for (int k = 0; rc == 0 && k < n_fmus; k++) {
            for (int j = 0; j < n_links; j++) {
                if (links[j].dst != k) continue;
                double x;
                if (fmus[links[j].src].get_real(fmus[links[j].src].c, &links[j].svr, 1, &x) > 1 ||
                    fmus[k].set_real(fmus[k].c, &links[j].dvr, 1, &x) > 1)
                    rc = 3;
            }
            if (rc == 0 && fmus[k].do_step(fmus[k].c, t, h, 1) > 1) rc = 3;
        }
        busy += now() - t0;
        if (rc == 0 && (step + 1) % every == 0) {
            for (int j = 0; j < n_records; j++)
                if (fmus[records[j].fmu].get_real(fmus[records[j].fmu].c, &records[j].vr, 1, &row[j]) > 1) rc = 3;
            printf("%.17g", (double)(step + 1) * h);
            for (int j = 0; j < n_records; j++) printf(" %.17g", row[j]);
            printf("\n");
        }
    }
    if (rc == 0) printf("loop seconds per step: %.6g\n", busy / (double)steps);
    for (int k = n_fmus - 1; k >= 0; k--) {
        if (fmus[k].c) {
            if (rc == 0) fmus[k].terminate(fmus[k].c);
            fmus[k].free_instance(fmus[k].c);
        }
        if (fmus[k].lib) unload(fmus[k].lib);
    }
    free(row);
    return rc;
}
