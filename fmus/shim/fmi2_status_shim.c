/*
 * FMI 2.0 guard over the pythonfmu 0.7 binary of the project's Python FMUs.
 *
 * pythonfmu 0.7 reports every Python exception as fmi2Fatal (and frees its Python object, so a
 * later fmi2FreeInstance double-frees), a do_step returning False as fmi2Discard, and checks no
 * call sequence. This library is installed as binaries/linux64/<modelIdentifier>.so; it loads
 * pythonfmu's binary from <modelIdentifier>.pythonfmu.so beside it and wraps every instance:
 *
 *  - at instantiation: the resources folder, the GUID and the variable table
 *    (resources/fmi_variables.txt, written by fmus/build.py from the model description);
 *  - in a host without Python (a C program, libcosim's C API, a modelling tool): it loads the
 *    Python runtime itself, with global symbols, before pythonfmu's binary (which does not link
 *    libpython), from the interpreter named by BALLBOT_FMU_PYTHON (an interpreter or a libpython;
 *    when set, the only candidate), else the interpreter recorded at build time, else python3 on
 *    PATH; the version must be the build's and the FMU's requirements (resources/requirements.txt)
 *    must import, else fmi2Instantiate returns NULL with one message saying what was looked for,
 *    what was found and how to fix it. The interpreter is started as that interpreter (its venv
 *    and site-packages), without signal handlers, and is never finalised;
 *  - the FMI 2.0 co-simulation state machine, value references, types, causality and
 *    variability, finiteness of Real values, doStep arguments (h > 0, the communication point
 *    continues from the last one): an illegal call is fmi2Error with a log message naming the
 *    call and the reason, and never reaches Python;
 *  - after exitInitializationMode, doStep and the FMU-state calls it reads the Boolean variable
 *    with value reference 0 ("fmu_error", raised by the Python side after logging an error) and
 *    returns fmi2Error when the call raised it; after fmi2SetFMUstate it checks the state's time
 *    against the Python side's ("fmu_time", value reference 1);
 *  - serialised FMU states carry this shim's header (communication time and phase) before the
 *    Python side's bytes; foreign bytes are refused before Python sees them;
 *  - after an fmi2Fatal of the Python side the instance answers every call with fmi2Error and
 *    fmi2FreeInstance frees only the wrapper (pythonfmu has already released its object).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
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
typedef void (*fmi2CallbackLogger)(void *, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;
#define fmi2OK 0
#define fmi2Warning 1
#define fmi2Error 3
#define fmi2Fatal 4
#define EXPORT __attribute__((visibility("default")))

/* --- the pythonfmu binary ------------------------------------------------------------------- */
/* pythonfmu 0.7 keeps its interpreter state in a namespace-scope shared_ptr that its C++ static
   destructor releases and its ELF destructor (onLibraryUnload) releases again: the second release
   decrements a reference count in freed memory whenever the state is still held at unload, and
   glibc later aborts ("corrupted double-linked list"). Its exported finalizePythonInterpreter()
   releases the state once and leaves the pointer empty, which makes both later releases no-ops.
   The guard therefore keeps pythonfmu's binary loaded for the life of the process (RTLD_NODELETE:
   no dlclose from inside a destructor, which glibc handles badly) and calls that function from
   an exit handler registered after the binary's own, so it runs first: at exit, or when the host
   unloads this library. */
static void *inner_lib;
static void (*inner_finalize)(void);
static pthread_once_t once = PTHREAD_ONCE_INIT;

static void finalize_inner(void)
{
    if (inner_finalize) inner_finalize();
    inner_finalize = NULL;
}

static void load_inner(void)
{
    Dl_info info;
    char path[4096];
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return;
    size_t n = strlen(info.dli_fname);
    if (n < 3 || n + 16 >= sizeof path) return;
    memcpy(path, info.dli_fname, n - 3);                 /* strip ".so" */
    strcpy(path + n - 3, ".pythonfmu.so");
    inner_lib = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!inner_lib) {
        fprintf(stderr, "fmi2 shim: cannot load %s: %s\n", path, dlerror());
        return;
    }
    *(void **)&inner_finalize = dlsym(inner_lib, "finalizePythonInterpreter");
    if (inner_finalize) atexit(finalize_inner);
}

static void *sym(const char *name)
{
    pthread_once(&once, load_inner);
    return inner_lib ? dlsym(inner_lib, name) : NULL;
}

/* --- the Python runtime, for a host without one ----------------------------------------------- */
#define PYTHON_ENV "BALLBOT_FMU_PYTHON"
static pthread_mutex_t runtime_lock = PTHREAD_MUTEX_INITIALIZER;
static int runtime_state;                                 /* 0 not tried, 1 ready, -1 failed */
static char runtime_problem[3072];

/* shell-quote s into out ('...' with ' as '\'') */
static void quote(const char *s, char *out, size_t len)
{
    size_t j = 0;
    if (len < 3) return;
    out[j++] = '\'';
    for (; *s && j + 6 < len; s++) {
        if (*s == '\'') {
            memcpy(out + j, "'\\''", 4);
            j += 4;
        } else
            out[j++] = *s;
    }
    out[j++] = '\'';
    out[j] = 0;
}

/* the import names of resources/requirements.txt ("numpy>=1.26" -> numpy), space-separated */
static void requirements(const char *dir, char *out, size_t len)
{
    char path[4200], line[256];
    out[0] = 0;
    snprintf(path, sizeof path, "%s/requirements.txt", dir);
    FILE *f = fopen(path, "r");
    if (!f) return;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "<>=!~;[ \t\r\n#")] = 0;
        for (char *c = line; *c; c++)
            if (*c == '-') *c = '_';
        if (line[0] && strlen(out) + strlen(line) + 2 < len) {
            if (out[0]) strcat(out, " ");
            strcat(out, line);
        }
    }
    fclose(f);
}

/* libpython loaded with global symbols: start it as `program` (NULL: its compiled-in prefix),
 * without signal handlers, check version and imports; 1, or 0 with why in `why` */
static int start_python(void *lib, const char *program, const char *version, const char *mods, char *why, size_t len)
{
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(lib, "Py_GetVersion");
    void *(*decode)(const char *, size_t *) = (void *(*)(const char *, size_t *))dlsym(lib, "Py_DecodeLocale");
    void (*set_program)(const void *) = (void (*)(const void *))dlsym(lib, "Py_SetProgramName");
    void (*init)(int) = (void (*)(int))dlsym(lib, "Py_InitializeEx");
    void *(*import)(const char *) = (void *(*)(const char *))dlsym(lib, "PyImport_ImportModule");
    void (*decref)(void *) = (void (*)(void *))dlsym(lib, "Py_DecRef");
    void (*err_clear)(void) = (void (*)(void))dlsym(lib, "PyErr_Clear");
    void *(*save_thread)(void) = (void *(*)(void))dlsym(lib, "PyEval_SaveThread");
    if (!get_version || !decode || !set_program || !init || !import || !decref || !err_clear || !save_thread)
        return snprintf(why, len, "not a Python runtime (no Py_InitializeEx ...)"), 0;
    char v[16];
    snprintf(v, sizeof v, "%s.", version);
    if (strncmp(get_version(), v, strlen(v)) != 0)
        return snprintf(why, len, "Python %.20s, not the %s the FMU was built for", get_version(), version), 0;
    if (program) {
        void *wide = decode(program, NULL);               /* kept: Python holds the pointer */
        if (wide) set_program(wide);
    }
    init(0);
    char missing[256] = "", list[512];
    snprintf(list, sizeof list, "%s", mods);
    for (char *m = strtok(list, " "); m; m = strtok(NULL, " ")) {
        void *mod = import(m);
        if (mod)
            decref(mod);
        else if (strlen(missing) + strlen(m) + 2 < sizeof missing)
            strcat(strcat(missing, missing[0] ? " " : ""), m);
        err_clear();
    }
    save_thread();                                        /* pythonfmu takes the GIL per call */
    if (missing[0]) return snprintf(why, len, "Python %s without the FMU's requirement(s) %s", version, missing), 0;
    return 1;
}

/* one candidate: an interpreter (asked for its version, libpython and requirements) or a
 * libpython; 1 when Python runs, else 0 with what was found in `why` */
static int try_python(const char *candidate, const char *version, const char *mods, char *why, size_t len)
{
    char q[4300], cmd[6000], v[32] = "", exe[4096] = "", lib[4096] = "", missing[512] = "";
    const char *base = strrchr(candidate, '/');
    base = base ? base + 1 : candidate;
    if (strstr(base, "libpython")) {                      /* a runtime: load and check in-process */
        void *h = dlopen(candidate, RTLD_NOW | RTLD_GLOBAL);
        if (!h) return snprintf(why, len, "cannot load it (%s)", dlerror()), 0;
        return start_python(h, NULL, version, mods, why, len);
    }
    quote(candidate, q, sizeof q);
    snprintf(cmd, sizeof cmd,
             "%s -c 'import importlib, os, sys, sysconfig\n"
             "print(\"%%d.%%d\" %% sys.version_info[:2]); print(sys.executable)\n"
             "d, n = sysconfig.get_config_var(\"LIBDIR\"), sysconfig.get_config_var(\"INSTSONAME\")\n"
             "print(os.path.join(d, n) if d and n and os.path.exists(os.path.join(d, n)) else \"\")\n"
             "m = []\n"
             "for x in sys.argv[1:]:\n"
             "    try: importlib.import_module(x)\n"
             "    except Exception: m.append(x)\n"
             "print(\" \".join(m))' %s 2>/dev/null",
             q, mods);
    FILE *p = popen(cmd, "r");
    if (!p) return snprintf(why, len, "cannot be started"), 0;
    char *lines[4] = {v, exe, lib, missing};
    size_t sizes[4] = {sizeof v, sizeof exe, sizeof lib, sizeof missing};
    for (int k = 0; k < 4; k++)
        if (fgets(lines[k], (int)sizes[k], p)) lines[k][strcspn(lines[k], "\r\n")] = 0;
    int rc = pclose(p);
    if (rc != 0 || !v[0]) return snprintf(why, len, "not found or not a working Python"), 0;
    if (strcmp(v, version) != 0)
        return snprintf(why, len, "Python %s, not the %s the FMU was built for", v, version), 0;
    if (missing[0]) return snprintf(why, len, "Python %s without the FMU's requirement(s) %s", v, missing), 0;
    if (!lib[0]) return snprintf(why, len, "Python %s built without a shared libpython", v), 0;
    void *h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!h) return snprintf(why, len, "its runtime %s cannot be loaded (%s)", lib, dlerror()), 0;
    return start_python(h, exe, version, mods, why, len);
}

/* Python in the process, loaded here if the host has none (see the header); 1, or 0 with the
 * message in runtime_problem */
static int ensure_python(const char *dir, const char *version, const char *built_with)
{
    pthread_mutex_lock(&runtime_lock);
    if (runtime_state == 0 && dlsym(RTLD_DEFAULT, "Py_IsInitialized")) runtime_state = 1;   /* the host's own */
    if (runtime_state == 0) {
        char mods[512], why[1024], tried[2600] = "", path_py[4096] = "";
        requirements(dir, mods, sizeof mods);
        const char *env = getenv(PYTHON_ENV);
        const char *cands[3] = {NULL, NULL, NULL},
                   *what[3] = {PYTHON_ENV, "the interpreter the FMU was built with", "python3 on PATH"};
        if (env && env[0])
            cands[0] = env;
        else {
            cands[1] = built_with[0] ? built_with : NULL;
            FILE *p = popen("command -v python3 2>/dev/null", "r");
            if (p) {
                if (fgets(path_py, sizeof path_py, p)) path_py[strcspn(path_py, "\r\n")] = 0;
                pclose(p);
            }
            cands[2] = path_py[0] ? path_py : NULL;
        }
        runtime_state = -1;
        for (int k = 0; k < 3 && runtime_state < 0; k++) {
            if (!cands[k]) {
                if (k > 0 && !(env && env[0]))
                    snprintf(tried + strlen(tried), sizeof tried - strlen(tried), "%s%s: none", tried[0] ? "; " : "",
                             what[k]);
                continue;
            }
            if (try_python(cands[k], version, mods, why, sizeof why))
                runtime_state = 1;
            else
                snprintf(tried + strlen(tried), sizeof tried - strlen(tried), "%s%s %s: %s", tried[0] ? "; " : "",
                         what[k], cands[k], why);
        }
        if (runtime_state < 0)
            snprintf(runtime_problem, sizeof runtime_problem,
                     "fmi2Instantiate: this FMU's law is Python and the host has no Python in its process; looked "
                     "for a Python %s with %s: %s. Set %s to such an interpreter (a venv's bin/python, or a "
                     "libpython%s.so), e.g. after 'pip install %s'",
                     version, mods[0] ? mods : "no requirements", tried[0] ? tried : "nothing found", PYTHON_ENV,
                     version, mods);
    }
    int ok = runtime_state > 0;
    pthread_mutex_unlock(&runtime_lock);
    return ok;
}

/* --- one instantiation at a time in the process ---------------------------------------------- */
/* pythonfmu imports each FMU's slave module after putting its resources folder first on sys.path;
   two FMUs instantiated at once from two threads import the shared packages of each other's
   folder half-initialised ("partially initialized module"). Every FMU carries its own copy of this
   guard, so the lock that serialises instantiations is a Python RLock kept in sys, created once
   with dict.setdefault under the GIL. Python's C API is looked up in the host; before the
   interpreter exists (a C host's first instantiation) there is nothing to lock. */
#define LOCK_NAME "_fmi2_guard_instantiate_lock"
typedef void PyObject;
typedef struct {
    int (*is_initialized)(void);
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    PyObject *(*add_module)(const char *);
    PyObject *(*module_dict)(PyObject *);
    PyObject *(*dict_get)(PyObject *, const char *);
    PyObject *(*dict_setdefault)(PyObject *, PyObject *, PyObject *);
    PyObject *(*import)(const char *);
    PyObject *(*call_method)(PyObject *, const char *, const char *, ...);
    PyObject *(*unicode)(const char *);
    void (*incref)(PyObject *);
    void (*decref)(PyObject *);
    void (*err_clear)(void);
} python_api;

static int python_api_of_host(python_api *py)
{
    static const char *names[] = {
        "Py_IsInitialized",    "PyGILState_Ensure",    "PyGILState_Release", "PyImport_AddModule",
        "PyModule_GetDict",    "PyDict_GetItemString", "PyDict_SetDefault",  "PyImport_ImportModule",
        "PyObject_CallMethod", "PyUnicode_FromString", "Py_IncRef",          "Py_DecRef",
        "PyErr_Clear"};
    void **slot = (void **)py;
    for (size_t k = 0; k < sizeof names / sizeof *names; k++)
        if (!(slot[k] = dlsym(RTLD_DEFAULT, names[k]))) return 0;
    return py->is_initialized();
}

static PyObject *lock_instantiation(python_api *py)
{
    if (!python_api_of_host(py)) return NULL;
    int gil = py->gil_ensure();
    PyObject *sys_dict = py->module_dict(py->add_module("sys"));
    PyObject *lock = py->dict_get(sys_dict, LOCK_NAME);             /* borrowed */
    if (!lock) {
        PyObject *thread = py->import("_thread");
        PyObject *fresh = thread ? py->call_method(thread, "RLock", NULL) : NULL;
        PyObject *key = py->unicode(LOCK_NAME);
        if (fresh && key) lock = py->dict_setdefault(sys_dict, key, fresh);
        if (key) py->decref(key);
        if (fresh) py->decref(fresh);
        if (thread) py->decref(thread);
    }
    if (lock) {
        py->incref(lock);
        PyObject *r = py->call_method(lock, "acquire", NULL);      /* waits with the GIL released */
        if (r)
            py->decref(r);
        else
            py->decref(lock), lock = NULL;
    }
    py->err_clear();
    py->gil_release(gil);
    return lock;
}

static void unlock_instantiation(python_api *py, PyObject *lock)
{
    if (!lock) return;
    int gil = py->gil_ensure();
    PyObject *r = py->call_method(lock, "release", NULL);
    if (r) py->decref(r);
    py->decref(lock);
    py->err_clear();
    py->gil_release(gil);
}

/* --- wrapper instances ---------------------------------------------------------------------- */
enum { PH_INSTANTIATED = 1, PH_INIT = 2, PH_STEP = 4, PH_TERMINATED = 8, PH_ERROR = 16 };
#define PH_ANY (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)
#define MAGIC 0x42425348u                                 /* "BBSH" */
#define STATE_MAGIC 0x42425353u                           /* "BBSS" */

typedef struct {
    unsigned vr;
    char type, causality, variability;
    char name[64];
} var;

typedef struct {
    uint32_t magic;
    fmi2Component inner;
    int phase, dead;
    double time, start, stop;
    int stop_defined;
    fmi2CallbackLogger logger;
    void *env;
    char name[128];
    char identity[128];
    char python_version[16], python[4096];                /* the build's interpreter (fmi_variables.txt) */
    size_t n_vars;
    var *vars;                                            /* indexed by value reference */
} wrapper;

/* owner: this library copy (each FMU ships its own), so a state of another FMU is refused */
typedef struct {
    uint32_t magic;
    const void *owner;
    fmi2FMUstate inner;
    double time;
    int phase;
} state;
#define OWNER ((const void *)&inner_lib)

static const char *phase_name(int p)
{
    switch (p) {
        case PH_INSTANTIATED: return "instantiated";
        case PH_INIT: return "initialization";
        case PH_STEP: return "step";
        case PH_TERMINATED: return "terminated";
        default: return "error (after an earlier error)";
    }
}

static fmi2Status fail(wrapper *w, const char *fmt, ...)
{
    char buf[1024], esc[2100];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    size_t j = 0;
    for (size_t i = 0; buf[i] && j + 2 < sizeof esc; i++) {      /* the message is a printf format */
        if (buf[i] == '%') esc[j++] = '%';
        esc[j++] = buf[i];
    }
    esc[j] = 0;
    if (w && w->logger) w->logger(w->env, w->name, fmi2Error, "logStatusError", esc);
    return fmi2Error;
}

static wrapper *unwrap(fmi2Component c) { return c && ((wrapper *)c)->magic == MAGIC ? (wrapper *)c : NULL; }

/* the instance, in one of the phases; else an error naming the call */
#define GUARD(call, phases)                                                                                   \
    wrapper *w = unwrap(c);                                                                                   \
    if (!w) return fmi2Error;                                                                                 \
    if (w->dead) return fail(w, "%s: the FMU's Python side failed earlier (fatal); free the instance", call); \
    if (!(w->phase & (phases))) return fail(w, "%s is not allowed in %s mode", call, phase_name(w->phase))

/* a status of the Python side: fatal marks the instance dead */
static fmi2Status inner_status(wrapper *w, fmi2Status s)
{
    if (s == fmi2Fatal) w->dead = 1;
    return s;
}

static int error_flag(wrapper *w)
{
    static fmi2Status (*get)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *);
    const fmi2ValueReference vr = 0;
    fmi2Boolean flag = 0;
    if (!get)
        get = (fmi2Status (*)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *))sym("fmi2GetBoolean");
    if (!get || get(w->inner, &vr, 1, &flag) > fmi2Warning) return 1;
    return flag != 0;
}

/* the Python side's communication time, the Real "fmu_time" with value reference 1 (NaN if unreadable) */
static double model_time(wrapper *w)
{
    static fmi2Status (*get)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    const fmi2ValueReference vr = 1;
    fmi2Real t = NAN;
    if (!get) get = (fmi2Status (*)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *))sym("fmi2GetReal");
    if (!get || get(w->inner, &vr, 1, &t) > fmi2Warning) return NAN;
    return t;
}

/* a call that may raise the Python side's error flag: error if the flag is up after it */
static fmi2Status flagged(wrapper *w, fmi2Status s)
{
    if (s > fmi2Warning) return inner_status(w, s);
    return error_flag(w) ? fmi2Error : s;
}

#define INNER(ret, name, params)           \
    static ret(*f) params;                 \
    if (!f) f = (ret(*) params)sym(#name); \
    if (!f) return fmi2Fatal

/* --- variable table --------------------------------------------------------------------------- */
/* the folder of a resource location (a file:// URI or a path) */
static const char *resource_dir(const char *resources)
{
    const char *dir = resources;
    if (strncmp(dir, "file://", 7) == 0) dir += 7;
    if (strncmp(dir, "localhost/", 10) == 0) dir += 9;
    return dir;
}

static int load_table(wrapper *w, const char *resources, const char *guid)
{
    char path[4200], line[512], file_guid[128] = "";
    const char *dir = resource_dir(resources);
    snprintf(path, sizeof path, "%s/fmi_variables.txt", dir);
    FILE *f = fopen(path, "r");
    if (!f) return fail(w, "fmi2Instantiate: the FMU's resources are missing (no %s)", path), 0;
    size_t cap = 0, n_lines = 0, n_end = 0;
    int ended = 0;
    char missing[160] = "";
    while (fgets(line, sizeof line, f)) {
        unsigned vr;
        char t, c, v, vname[64], package[64];
        if (sscanf(line, "end %zu variables", &n_end) == 1) {
            ended = 1;
            break;
        }
        if (sscanf(line, "guid %127s", file_guid) == 1) continue;
        if (sscanf(line, "package %63s", package) == 1) {    /* else the host's copy would be imported */
            char init[4400];
            FILE *pf;
            snprintf(init, sizeof init, "%s/%s/__init__.py", dir, package);
            if (!(pf = fopen(init, "r")))
                snprintf(missing, sizeof missing, "%s", package);
            else
                fclose(pf);
            continue;
        }
        if (sscanf(line, "identity %127s", w->identity) == 1) continue;
        if (sscanf(line, "python %15s %4095[^\n]", w->python_version, w->python) >= 1) continue;
        if (sscanf(line, "var %u %c %c %c %63s", &vr, &t, &c, &v, vname) != 5) continue;
        if (vr >= cap) {
            size_t ncap = (vr + 1) * 2;
            var *nv = (var *)realloc(w->vars, ncap * sizeof(var));
            if (!nv) break;
            memset(nv + cap, 0, (ncap - cap) * sizeof(var));
            w->vars = nv;
            cap = ncap;
        }
        n_lines++;
        w->vars[vr] = (var){vr, t, c, v, ""};
        snprintf(w->vars[vr].name, sizeof w->vars[vr].name, "%s", vname);
        if (vr + 1 > w->n_vars) w->n_vars = vr + 1;
    }
    fclose(f);
    if (!ended || n_end != n_lines)
        return fail(w, "fmi2Instantiate: the FMU's resources are incomplete: %s is truncated (%zu variables read)",
                    path, n_lines),
               0;
    if (missing[0])
        return fail(w, "fmi2Instantiate: the FMU's resources are incomplete: the package '%s' it ships is missing",
                    missing),
               0;
    if (!w->n_vars) return fail(w, "fmi2Instantiate: %s holds no variables", path), 0;
    /* pythonfmu's binary crashes when its slave module is missing: check it first */
    char module[256] = "", script[4600];
    snprintf(path, sizeof path, "%s/slavemodule.txt", dir);
    f = fopen(path, "r");
    if (f) {
        if (!fgets(module, sizeof module, f)) module[0] = 0;
        fclose(f);
    }
    module[strcspn(module, "\r\n")] = 0;
    snprintf(script, sizeof script, "%s/%s.py", dir, module);
    if (!module[0] || !(f = fopen(script, "r")))
        return fail(w, "fmi2Instantiate: the FMU's resources are incomplete: no slave module (%s)",
                    module[0] ? script : path),
               0;
    fclose(f);
    if (!guid || strcmp(guid, file_guid) != 0)
        return fail(w, "fmi2Instantiate: the GUID '%s' is not this FMU's (%s)", guid ? guid : "(null)", file_guid), 0;
    return 1;
}

static const var *lookup(wrapper *w, const char *call, fmi2ValueReference vr, char type)
{
    static const char *names[] = {"Real", "Integer", "Boolean", "String"};
    const char *types = "RIBS";
    if (vr >= w->n_vars || !w->vars[vr].type) {
        fail(w, "%s: unknown value reference %u", call, vr);
        return NULL;
    }
    const var *v = &w->vars[vr];
    if (v->type != type) {
        fail(w, "%s: variable '%s' (value reference %u) is of type %s, not %s", call, v->name, vr,
             names[strchr(types, v->type) - types], names[strchr(types, type) - types]);
        return NULL;
    }
    return v;
}

static fmi2Status check_get(wrapper *w, const char *call, const fmi2ValueReference vr[], size_t n, const void *values,
                            char type)
{
    if (n && (!vr || !values)) return fail(w, "%s: null value-reference or value array", call);
    for (size_t k = 0; k < n; k++)
        if (!lookup(w, call, vr[k], type)) return fmi2Error;
    return fmi2OK;
}

static int valid_utf8(const char *text)
{
    const unsigned char *p = (const unsigned char *)text;
    if (!p) return 0;
    while (*p) {
        int n = *p < 0x80 ? 0 : (*p & 0xE0) == 0xC0 ? 1 : (*p & 0xF0) == 0xE0 ? 2 : (*p & 0xF8) == 0xF0 ? 3 : -1;
        if (n < 0 || (n == 1 && *p < 0xC2)) return 0;
        for (p++; n > 0; n--, p++)
            if ((*p & 0xC0) != 0x80) return 0;
    }
    return 1;
}

static fmi2Status check_set(wrapper *w, const char *call, const fmi2ValueReference vr[], size_t n, const void *values,
                            char type)
{
    if (n && (!vr || !values)) return fail(w, "%s: null value-reference or value array", call);
    for (size_t k = 0; k < n; k++) {
        const var *v = lookup(w, call, vr[k], type);
        if (!v) return fmi2Error;
        if (v->causality != 'p' && v->causality != 'i')
            return fail(w, "%s: variable '%s' is %s and cannot be set", call, v->name,
                        v->causality == 'o' ? "an output"
                                            : (v->causality == 'c' ? "a calculated parameter" : "a local variable"));
        if (type == 'B' && ((const fmi2Boolean *)values)[k] != 0 && ((const fmi2Boolean *)values)[k] != 1)
            return fail(w, "%s: the value %d for '%s' is neither fmi2True (1) nor fmi2False (0)", call,
                        ((const fmi2Boolean *)values)[k], v->name);
        if (type == 'S' && !valid_utf8(((const fmi2String *)values)[k]))
            return fail(w, "%s: the value for '%s' is %s", call, v->name,
                        ((const fmi2String *)values)[k] ? "not valid UTF-8" : "a null string");
        if (v->causality == 'p' && v->variability == 'f' && !(w->phase & (PH_INSTANTIATED | PH_INIT)))
            return fail(w, "%s: parameter '%s' is fixed and cannot be set after initialisation", call, v->name);
        if (type == 'R' && !isfinite(((const fmi2Real *)values)[k]))
            return fail(w, "%s: the value %g of '%s' is not finite", call, ((const fmi2Real *)values)[k], v->name);
        if (type == 'S' && !((const fmi2String *)values)[k])
            return fail(w, "%s: a null string for '%s'", call, v->name);
    }
    return fmi2OK;
}

/* --- the FMI 2.0 functions ------------------------------------------------------------------------ */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                     const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    wrapper *w = (wrapper *)calloc(1, sizeof(wrapper));
    if (!w) return NULL;
    w->magic = MAGIC;
    w->logger = cb ? cb->logger : NULL;
    w->env = cb ? cb->componentEnvironment : NULL;
    snprintf(w->name, sizeof w->name, "%s", name ? name : "?");
    if (!name || !name[0])
        fail(w, "fmi2Instantiate: the instance name must be a non-empty string");
    else if (type != 1)
        fail(w, "fmi2Instantiate: this FMU supports co-simulation only");
    else if (!cb || !cb->logger || !cb->allocateMemory || !cb->freeMemory)
        fail(w, "fmi2Instantiate: the callbacks logger, allocateMemory and freeMemory are required");
    else if (!resources)
        fail(w, "fmi2Instantiate: no resource location");
    else if (!load_table(w, resources, guid)) {
        /* logged by load_table */
    } else if (!ensure_python(resource_dir(resources), w->python_version, w->python)) {
        fail(w, "%s", runtime_problem);
    } else {
        fmi2Component (*f)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *, fmi2Boolean,
                           fmi2Boolean) =
            (fmi2Component (*)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *, fmi2Boolean,
                               fmi2Boolean))sym("fmi2Instantiate");
        python_api py;
        PyObject *lock = lock_instantiation(&py);
        w->inner = f ? f(name, type, guid, resources, cb, visible, logging) : NULL;
        unlock_instantiation(&py, lock);
        if (w->inner) {
            w->phase = PH_INSTANTIATED;
            return w;
        }
        fail(w, "fmi2Instantiate: the Python side could not be instantiated (see the messages above)");
    }
    free(w->vars);
    w->magic = 0;
    free(w);
    return NULL;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    wrapper *w = unwrap(c);
    if (!w) return;
    void (*f)(fmi2Component) = (void (*)(fmi2Component))sym("fmi2FreeInstance");
    if (f && !w->dead) f(w->inner);                /* after a fatal error pythonfmu has freed it */
    free(w->vars);
    w->magic = 0;
    free(w);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    GUARD("fmi2SetDebugLogging", PH_ANY);
    if (n && !cat) return fail(w, "fmi2SetDebugLogging: null category array");
    INNER(fmi2Status, fmi2SetDebugLogging, (fmi2Component, fmi2Boolean, size_t, const fmi2String[]));
    return inner_status(w, f(w->inner, on, n, cat));
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd,
                                      fmi2Real t1)
{
    GUARD("fmi2SetupExperiment", PH_INSTANTIATED);
    if (!isfinite(t0)) return fail(w, "fmi2SetupExperiment: the start time must be finite, got %g", t0);
    if (sd && !(isfinite(t1) && t1 >= t0))
        return fail(w, "fmi2SetupExperiment: the stop time %g s must be finite and not before the start %g s", t1, t0);
    INNER(fmi2Status, fmi2SetupExperiment, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real));
    fmi2Status s = inner_status(w, f(w->inner, td, tol, t0, sd, t1));
    if (s <= fmi2Warning) {
        w->start = w->time = t0;
        w->stop_defined = sd;
        w->stop = t1;
    }
    return s;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    GUARD("fmi2EnterInitializationMode", PH_INSTANTIATED);
    INNER(fmi2Status, fmi2EnterInitializationMode, (fmi2Component));
    fmi2Status s = inner_status(w, f(w->inner));
    if (s <= fmi2Warning) w->phase = PH_INIT;
    return s;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    GUARD("fmi2ExitInitializationMode", PH_INIT);
    INNER(fmi2Status, fmi2ExitInitializationMode, (fmi2Component));
    fmi2Status s = flagged(w, f(w->inner));
    w->phase = s <= fmi2Warning ? PH_STEP : PH_ERROR;
    w->time = w->start;
    return s;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    GUARD("fmi2Terminate", PH_STEP);
    INNER(fmi2Status, fmi2Terminate, (fmi2Component));
    fmi2Status s = inner_status(w, f(w->inner));
    if (s <= fmi2Warning) w->phase = PH_TERMINATED;
    return s;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    GUARD("fmi2Reset", PH_ANY);
    INNER(fmi2Status, fmi2Reset, (fmi2Component));
    fmi2Status s = inner_status(w, f(w->inner));
    if (s <= fmi2Warning) {
        w->phase = PH_INSTANTIATED;
        w->time = w->start = 0.0;
        w->stop_defined = 0;
    }
    return s;
}

#define GET(fname, ctype, t)                                                                     \
    EXPORT fmi2Status fname(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype v[]) \
    {                                                                                            \
        GUARD(#fname, PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR);                             \
        if (check_get(w, #fname, vr, n, v, t) != fmi2OK) return fmi2Error;                       \
        INNER(fmi2Status, fname, (fmi2Component, const fmi2ValueReference[], size_t, ctype[]));  \
        return inner_status(w, f(w->inner, vr, n, v));                                           \
    }
GET(fmi2GetReal, fmi2Real, 'R')
GET(fmi2GetInteger, fmi2Integer, 'I')
GET(fmi2GetBoolean, fmi2Boolean, 'B')
GET(fmi2GetString, fmi2String, 'S')

#define SET(fname, ctype, t)                                                                           \
    EXPORT fmi2Status fname(fmi2Component c, const fmi2ValueReference vr[], size_t n, const ctype v[]) \
    {                                                                                                  \
        GUARD(#fname, PH_INSTANTIATED | PH_INIT | PH_STEP);                                            \
        if (check_set(w, #fname, vr, n, v, t) != fmi2OK) return fmi2Error;                             \
        INNER(fmi2Status, fname, (fmi2Component, const fmi2ValueReference[], size_t, const ctype[]));  \
        return inner_status(w, f(w->inner, vr, n, v));                                                 \
    }
SET(fmi2SetReal, fmi2Real, 'R')
SET(fmi2SetInteger, fmi2Integer, 'I')
SET(fmi2SetBoolean, fmi2Boolean, 'B')
SET(fmi2SetString, fmi2String, 'S')

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_state)
{
    GUARD("fmi2DoStep", PH_STEP);
    if (!(isfinite(t) && isfinite(h)))
        return fail(w, "fmi2DoStep: the communication point %g s and step %g s must be finite", t, h);
    if (!(h > 0.0)) return fail(w, "fmi2DoStep: the communication step size must be > 0, got %g s", h);
    if (fabs(t - w->time) > 1e-9 * fmax(1.0, fabs(t)))
        return fail(w, "fmi2DoStep: the communication point t = %.17g s does not continue from the FMU's time %.17g s",
                    t, w->time);
    if (w->stop_defined && t + h > w->stop + 1e-9 * fmax(1.0, fabs(w->stop)))
        return fail(w, "fmi2DoStep: the step to %.17g s goes beyond the stop time %.17g s", t + h, w->stop);
    INNER(fmi2Status, fmi2DoStep, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean));
    fmi2Status s = flagged(w, f(w->inner, t, h, no_set_state));
    if (s <= fmi2Warning)
        w->time = t + h;
    else if (s == fmi2Error)
        w->phase = PH_ERROR;
    return s;
}

/* --- FMU state ---------------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *out)
{
    GUARD("fmi2GetFMUstate", PH_ANY);
    if (!out) return fail(w, "fmi2GetFMUstate: null FMU state pointer");
    state *s = (state *)*out;
    if (s && (s->magic != STATE_MAGIC || s->owner != OWNER))
        return fail(w, "fmi2GetFMUstate: the FMU state was not made by this FMU");
    INNER(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *));
    fmi2FMUstate inner = s ? s->inner : NULL;
    fmi2Status st = inner_status(w, f(w->inner, &inner));
    if (st > fmi2Warning) return st;
    if (!s && !(s = (state *)calloc(1, sizeof(state)))) return fail(w, "fmi2GetFMUstate: out of memory");
    *s = (state){STATE_MAGIC, OWNER, inner, w->time, w->phase};
    *out = s;
    return st;
}

static state *as_state(wrapper *w, const char *call, fmi2FMUstate p)
{
    state *s = (state *)p;
    if (!s || s->magic != STATE_MAGIC || s->owner != OWNER) {
        fail(w, "%s: the FMU state is null, freed or not made by this FMU", call);
        return NULL;
    }
    return s;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate p)
{
    GUARD("fmi2SetFMUstate", PH_ANY);
    state *s = as_state(w, "fmi2SetFMUstate", p);
    if (!s) return fmi2Error;
    INNER(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate));
    /* a state taken after an error carries the raised fmu_error flag: restoring it is legal, and
       the instance is then in error mode (the next doStep says so) */
    fmi2Status st = s->phase == PH_ERROR ? inner_status(w, f(w->inner, s->inner)) : flagged(w, f(w->inner, s->inner));
    double body = model_time(w);
    if (st <= fmi2Warning && !(fabs(body - s->time) <= 1e-9 * fmax(1.0, fabs(s->time)))) {
        w->phase = PH_ERROR;             /* the model holds the body now: only an error mode is safe */
        return fail(w, "fmi2SetFMUstate: the state's time %.9g s disagrees with its model's %.9g s", s->time, body);
    }
    if (st <= fmi2Warning) {
        w->time = s->time;
        w->phase = s->phase;
    }
    return st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *p)
{
    GUARD("fmi2FreeFMUstate", PH_ANY);
    if (!p) return fail(w, "fmi2FreeFMUstate: null FMU state pointer");
    if (!*p) return fmi2OK;
    state *s = as_state(w, "fmi2FreeFMUstate", *p);
    if (!s) return fmi2Error;
    INNER(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *));
    fmi2Status st = inner_status(w, f(w->inner, &s->inner));
    s->magic = 0;
    free(s);
    *p = NULL;
    return st;
}

/* serialised: "BBSHIM2\0", time (double), phase (int32), identity (128 bytes), checksum (FNV-1a 64 of
   the time, phase, identity and the Python bytes), Python bytes: altered bytes are refused */
#define HEADER (8 + 8 + 4 + 128 + 8)

static uint64_t checksum(const fmi2Byte *b, size_t n)
{
    uint64_t h = 14695981039346656037ull;          /* FNV-1a 64 offset basis */
    for (size_t k = 8; k < n; k++)
        if (k < HEADER - 8 || k >= HEADER) h = (h ^ (unsigned char)b[k]) * 1099511628211ull;
    return h;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate p, size_t *n)
{
    GUARD("fmi2SerializedFMUstateSize", PH_ANY);
    state *s = as_state(w, "fmi2SerializedFMUstateSize", p);
    if (!s) return fmi2Error;
    if (!n) return fail(w, "fmi2SerializedFMUstateSize: null size pointer");
    INNER(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *));
    fmi2Status st = inner_status(w, f(w->inner, s->inner, n));
    if (st <= fmi2Warning) *n += HEADER;
    return st;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate p, fmi2Byte b[], size_t n)
{
    GUARD("fmi2SerializeFMUstate", PH_ANY);
    state *s = as_state(w, "fmi2SerializeFMUstate", p);
    if (!s) return fmi2Error;
    if (!b || n < HEADER) return fail(w, "fmi2SerializeFMUstate: the buffer of %zu bytes is too small", n);
    memcpy(b, "BBSHIM2", 8);
    memcpy(b + 8, &s->time, 8);
    int32_t ph = s->phase;
    memcpy(b + 16, &ph, 4);
    memset(b + 20, 0, 128);
    snprintf(b + 20, 128, "%s", w->identity);
    INNER(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, fmi2Byte[], size_t));
    fmi2Status st = inner_status(w, f(w->inner, s->inner, b + HEADER, n - HEADER));
    uint64_t sum = checksum(b, n);
    memcpy(b + HEADER - 8, &sum, 8);
    return st;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *out)
{
    GUARD("fmi2DeSerializeFMUstate", PH_ANY);
    if (!out || !b) return fail(w, "fmi2DeSerializeFMUstate: null pointer");
    if (n < HEADER || memcmp(b, "BBSHIM2", 8) != 0)
        return fail(w, "fmi2DeSerializeFMUstate: not a ballbot-fmi FMU state (%zu bytes)", n);
    uint64_t sum;
    memcpy(&sum, b + HEADER - 8, 8);
    if (sum != checksum(b, n))
        return fail(w, "fmi2DeSerializeFMUstate: the state's bytes were altered or truncated (checksum)");
    double t;
    int32_t ph;
    memcpy(&t, b + 8, 8);
    memcpy(&ph, b + 16, 4);
    if (!isfinite(t) ||
        (ph != PH_INSTANTIATED && ph != PH_INIT && ph != PH_STEP && ph != PH_TERMINATED && ph != PH_ERROR))
        return fail(w, "fmi2DeSerializeFMUstate: the state's time or phase is invalid");
    if (strncmp(b + 20, w->identity, 128) != 0)
        return fail(w, "fmi2DeSerializeFMUstate: the state belongs to another FMU (%.127s, this FMU is %s)", b + 20,
                    w->identity);
    INNER(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *));
    fmi2FMUstate inner = NULL;
    fmi2Status st = inner_status(w, f(w->inner, b + HEADER, n - HEADER, &inner));
    if (st > fmi2Warning) return st;
    state *s = (state *)calloc(1, sizeof(state));
    if (!s) return fail(w, "fmi2DeSerializeFMUstate: out of memory");
    *s = (state){STATE_MAGIC, OWNER, inner, t, ph};
    *out = s;
    return st;
}

/* --- not provided ---------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                               fmi2Real du[])
{
    (void)u;
    (void)nu;
    (void)k;
    (void)nk;
    (void)dk;
    (void)du;
    GUARD("fmi2GetDirectionalDerivative", PH_ANY);
    return fail(w, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer o[], const fmi2Real v[])
{
    (void)vr;
    (void)n;
    (void)o;
    (void)v;
    GUARD("fmi2SetRealInputDerivatives", PH_ANY);
    return fail(w, "fmi2SetRealInputDerivatives: inputs are held over a step (canInterpolateInputs = false)");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer o[], fmi2Real v[])
{
    (void)vr;
    (void)n;
    (void)o;
    (void)v;
    GUARD("fmi2GetRealOutputDerivatives", PH_ANY);
    return fail(w, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    GUARD("fmi2CancelStep", PH_ANY);
    return fail(w, "fmi2CancelStep: steps complete synchronously, there is no pending step");
}

#define STATUS(fname, ctype)                                                           \
    EXPORT fmi2Status fname(fmi2Component c, const fmi2StatusKind k, ctype *v)         \
    {                                                                                  \
        (void)k;                                                                       \
        (void)v;                                                                       \
        GUARD(#fname, PH_ANY);                                                         \
        return fail(w, "%s: steps never pend, there is no status to ask for", #fname); \
    }
STATUS(fmi2GetStatus, fmi2Status)
STATUS(fmi2GetRealStatus, fmi2Real)
STATUS(fmi2GetIntegerStatus, fmi2Integer)
STATUS(fmi2GetBooleanStatus, fmi2Boolean)
STATUS(fmi2GetStringStatus, fmi2String)
