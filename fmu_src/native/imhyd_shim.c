/*
 * imhyd_shim.c -- native entry point of the project's FMUs (Linux).
 *
 * Built by build_fmu.py with gcc and shipped as binaries/linux64/<modelIdentifier>.so;
 * pythonfmu's own library travels beside it as binaries/linux64/pythonfmu-export.so.
 *
 * Why it exists (see docs/fmu.md, "Native hosts"):
 *  1. pythonfmu's library has no DT_NEEDED on libpython: the Python C API is left
 *     for the host process to provide.  A native host has none, so the library
 *     cannot even be loaded (or, with libpython forced in by other means, it
 *     initialises an interpreter whose program name is the host executable: that
 *     interpreter does not see the virtual environment that holds numpy, the FMU
 *     module fails to import, fmi2Instantiate returns NULL and a host that does not
 *     check the NULL crashes in fmi2SetupExperiment).
 *     This shim loads libpython RTLD_GLOBAL *before* pythonfmu's library (so that
 *     library and every extension module -- numpy's, scipy's, none of which link
 *     libpython -- resolve the C API against it), initialises the interpreter with
 *     the program name of the Python the FMU was built with (so getpath finds its
 *     pyvenv.cfg and the venv's site-packages), releases the GIL, and only then
 *     loads pythonfmu's library, which finds an interpreter and uses it.
 *     In a Python host (fmpy) the interpreter already exists and none of that runs.
 *  2. pythonfmu returns fmi2OK from every call whose Python method returned, and
 *     fmi2Fatal (after releasing its Python objects: the instance is unusable
 *     afterwards) when a Python exception escaped.  The project's Python side
 *     (fmu_src/fmubase.py) never lets an exception escape and logs problems
 *     instead; this shim watches the log messages of each call and returns the
 *     worst logged status >= fmi2Discard (e.g. fmi2Error from
 *     fmi2ExitInitializationMode for a non-physical parameter).
 *  3. pythonfmu forwards log messages only when the host enabled debug logging and
 *     passes the message text as a printf format.  The shim always enables
 *     pythonfmu's logging, forwards warnings and worse always, the rest only when
 *     the host asked for logging, and passes the text through "%s".
 *  4. pythonfmu's library corrupts the heap at process exit (docs/fmu.md, "Process
 *     exit"): its ELF destructor releases a static std::shared_ptr that the C++
 *     static destructors (run earlier by exit()) have already destroyed.  The shim
 *     releases that pointer itself, in an exit handler that runs first
 *     (release_pystate).  It also keeps pythonfmu from touching freed objects after
 *     a fmi2Fatal (broken instances are never freed) and from logging through its
 *     already-deleted logger in fmi2FreeInstance (pending messages are flushed first).
 *
 * Configuration: resources/imhyd_native.cfg (written at build time) holds
 *   python_executable=<the building Python: venv or not>
 *   libpython=<path of libpython3.X.so of that Python>
 * Environment variables IMHYD_PYTHON and IMHYD_LIBPYTHON override both.
 *
 * The FMI 2.0 types below are declared from the published standard.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* ------------------------------------------------------------------ inner library */

#define INNER_FUNCS(X) \
    X(fmi2GetTypesPlatform) X(fmi2GetVersion) X(fmi2SetDebugLogging) X(fmi2Instantiate) \
    X(fmi2FreeInstance) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode) \
    X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal) \
    X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger) \
    X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) \
    X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) X(fmi2SetRealInputDerivatives) \
    X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) X(fmi2GetStatus) \
    X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

static struct {
#define X(name) void *name;
    INNER_FUNCS(X)
#undef X
} inner;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int inner_loaded = 0;
static char load_error[2 * PATH_MAX + 256];

/* pythonfmu's exported finalizePythonInterpreter(): `pyState = nullptr` on its static
 * std::shared_ptr<PyState> (PySlaveInstance.cpp).  pythonfmu calls it only from its
 * __attribute__((destructor)).  At exit() that destructor runs in _dl_fini, i.e. AFTER
 * the C++ static destructors registered with __cxa_atexit -- among them the one of that
 * same shared_ptr, which deletes the PyState control block (128 bytes) but leaves the
 * pointer in place.  The ELF destructor then decrements the use count inside the freed
 * block (its malloc bk pointer once the chunk sits in an unsorted/small bin) and, when the
 * count reads 1, destroys and deletes the block a second time: "corrupted double-linked
 * list" at the next free that unlinks a neighbouring chunk (measured: 2 of 17 boom runs).
 * release_pystate() is registered with atexit() right after pythonfmu's library is loaded,
 * so it runs before that library's static destructors (exit handlers run in reverse order
 * of registration): the shared_ptr is released once, while it is intact; both later
 * releases then see an empty pointer.  When fmpy dlclose()s this shim, the handler runs
 * at that moment instead (__cxa_finalize): equally safe, pythonfmu re-creates its PyState
 * at the next fmi2Instantiate.  The PyState destructor only joins pythonfmu's helper thread,
 * which has already exited (the interpreter always exists before pythonfmu's first
 * instantiation: a Python host's, or the one ensure_python started) -- it never calls
 * Py_Finalize here. */
typedef void (*void_fn)(void);
static void_fn inner_release = NULL;

static void release_pystate(void)
{
    if (inner_release) inner_release();
}

/* A project FMU instance: pythonfmu's component plus what the shim needs. */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;  /* the host's callbacks */
    fmi2CallbackFunctions mine;  /* handed to pythonfmu (must outlive the instance) */
    int logging_on;
    int worst;                   /* worst status logged during the current call */
    int broken;                  /* pythonfmu returned fmi2Fatal: its Python objects are released */
    char *name;
} Shim;

static void host_log(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status s, fmi2String cat, const char *msg)
{
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, name ? name : "", s, cat ? cat : "logAll", "%s", msg);
}

/* Logger given to pythonfmu: record the status, forward through "%s". */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char stack[1024];
    char *buf = stack;
    /* pythonfmu passes plain text as the format: copy it verbatim, never interpret '%'. */
    size_t n = strlen(message ? message : "");
    if (n >= sizeof stack) {
        buf = malloc(n + 1);
        if (!buf) buf = stack, n = sizeof stack - 1;
    }
    memcpy(buf, message ? message : "", n);
    buf[n] = '\0';
    if (s) {
        if ((int)status > s->worst) s->worst = (int)status;
        if (status >= fmi2Warning || s->logging_on) host_log(&s->host, name, status, category, buf);
    }
    if (buf != stack) free(buf);
}

/* Read key=value from resources/imhyd_native.cfg. */
static int read_cfg(const char *resdir, const char *key, char *out, size_t outlen)
{
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/imhyd_native.cfg", resdir);
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    char line[PATH_MAX + 64];
    size_t klen = strlen(key);
    int found = 0;
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, key, klen) == 0 && line[klen] == '=') {
            char *v = line + klen + 1;
            v[strcspn(v, "\r\n")] = '\0';
            snprintf(out, outlen, "%s", v);
            found = 1;
            break;
        }
    }
    fclose(f);
    return found;
}

/* file:///a%20b/resources -> /a b/resources (also file:/a and plain paths) */
static void uri_to_path(const char *uri, char *out, size_t outlen)
{
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    size_t o = 0;
    while (*p && o + 1 < outlen) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            char *end;
            long c = strtol(hex, &end, 16);
            if (*end == '\0') {
                out[o++] = (char)c;
                p += 3;
                continue;
            }
        }
        out[o++] = *p++;
    }
    out[o] = '\0';
    size_t L = strlen(out);
    while (L > 1 && out[L - 1] == '/') out[--L] = '\0';
}

typedef int (*py_int_void)(void);
typedef void (*py_void_int)(int);
typedef void *(*py_ptr_void)(void);
typedef void (*py_void_wstr)(const wchar_t *);
typedef wchar_t *(*py_decode)(const char *, size_t *);

/* Make sure an initialised interpreter with a released GIL exists in the process.
 * Returns 0 on success; else fills load_error. Called with load_lock held. */
static int ensure_python(const char *resdir)
{
    void *h = RTLD_DEFAULT;
    py_int_void is_init = (py_int_void)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init && is_init()) return 0; /* a Python host (fmpy), or another FMU did it */

    if (!is_init) {
        char lib[PATH_MAX] = "";
        const char *env = getenv("IMHYD_LIBPYTHON");
        if (env && *env) snprintf(lib, sizeof lib, "%s", env);
        else if (!read_cfg(resdir, "libpython", lib, sizeof lib)) {
            snprintf(load_error, sizeof load_error, "no libpython configured (%s/imhyd_native.cfg, IMHYD_LIBPYTHON)", resdir);
            return -1;
        }
        h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
        if (!h) {
            snprintf(load_error, sizeof load_error, "cannot load libpython %s: %s", lib, dlerror());
            return -1;
        }
        is_init = (py_int_void)dlsym(h, "Py_IsInitialized");
        if (!is_init) {
            snprintf(load_error, sizeof load_error, "%s has no Py_IsInitialized", lib);
            return -1;
        }
        if (is_init()) return 0;
    }

    char prog[PATH_MAX] = "";
    const char *env = getenv("IMHYD_PYTHON");
    if (env && *env) snprintf(prog, sizeof prog, "%s", env);
    else read_cfg(resdir, "python_executable", prog, sizeof prog);

    py_void_wstr set_prog = (py_void_wstr)dlsym(h, "Py_SetProgramName");
    py_decode decode = (py_decode)dlsym(h, "Py_DecodeLocale");
    py_void_int init_ex = (py_void_int)dlsym(h, "Py_InitializeEx");
    py_ptr_void save_thread = (py_ptr_void)dlsym(h, "PyEval_SaveThread");
    if (!init_ex || !save_thread) {
        snprintf(load_error, sizeof load_error, "libpython lacks Py_InitializeEx/PyEval_SaveThread");
        return -1;
    }
    if (prog[0] && set_prog && decode) {
        /* getpath derives sys.prefix from the program name: with the venv's python it
         * finds pyvenv.cfg and so the venv's site-packages (numpy, scipy). The decoded
         * string must stay alive for the interpreter's lifetime: never freed. */
        wchar_t *w = decode(prog, NULL);
        if (w) set_prog(w);
    }
    init_ex(0);        /* 0: leave the host's signal handlers alone */
    save_thread();     /* release the GIL: pythonfmu takes it with PyGILState_Ensure */
    return 0;
}

static int load_inner(const char *resdir)
{
    pthread_mutex_lock(&load_lock);
    if (inner_loaded) {
        pthread_mutex_unlock(&load_lock);
        return 0;
    }
    if (ensure_python(resdir) != 0) {
        pthread_mutex_unlock(&load_lock);
        return -1;
    }
    Dl_info info;
    char path[PATH_MAX];
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(load_error, sizeof load_error, "dladdr failed: cannot locate the shim library");
        pthread_mutex_unlock(&load_lock);
        return -1;
    }
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) *(slash + 1) = '\0'; else path[0] = '\0';
    strncat(path, "pythonfmu-export.so", sizeof path - strlen(path) - 1);
    /* NODELETE: pythonfmu's library keeps Python objects and a thread; never unmap it. */
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!h) {
        snprintf(load_error, sizeof load_error, "cannot load %s: %s", path, dlerror());
        pthread_mutex_unlock(&load_lock);
        return -1;
    }
#define X(name) inner.name = dlsym(h, #name); \
    if (!inner.name) { snprintf(load_error, sizeof load_error, "%s lacks %s", path, #name); \
                       pthread_mutex_unlock(&load_lock); return -1; }
    INNER_FUNCS(X)
#undef X
    /* optional (pythonfmu 0.7 exports it); see release_pystate */
    inner_release = (void_fn)dlsym(h, "finalizePythonInterpreter");
    if (inner_release && atexit(release_pystate) != 0) inner_release = NULL;
    inner_loaded = 1;
    pthread_mutex_unlock(&load_lock);
    return 0;
}

static fmi2Status combine(Shim *s, fmi2Status r)
{
    /* pythonfmu returns fmi2Fatal only after a Python exception reached its C++
     * (handle_py_exception): it has then released pClass_/pInstance_/pMessages_ without
     * clearing the pointers, so any further call -- fmi2FreeInstance included, which
     * releases them again -- touches freed objects. */
    if (r == fmi2Fatal) s->broken = 1;
    if (s->worst >= fmi2Discard && s->worst > (int)r) return (fmi2Status)s->worst;
    return r;
}

static fmi2Status refuse_broken(Shim *s)
{
    host_log(&s->host, s->name, fmi2Fatal, "logStatusFatal",
             "instance unusable after an earlier fmi2Fatal (pythonfmu released its Python objects)");
    return fmi2Fatal;
}

#define SHIM(c) Shim *s = (Shim *)(c); if (!s) return fmi2Error; if (s->broken) return refuse_broken(s); \
    s->worst = fmi2OK
#define CALL(type, name, ...) combine(s, ((type)inner.name)(s->inner, __VA_ARGS__))
#define CALL0(type, name) combine(s, ((type)inner.name)(s->inner))

/* Free pythonfmu's component of s (never after fmi2Fatal). */
static void free_inner(Shim *s)
{
    if (!s->inner || s->broken) return; /* broken: leak it -- freeing would release its Python objects twice */
    /* pythonfmu's Fmi2Component deletes its logger before its PySlaveInstance, whose
     * destructor forwards any message still queued on the Python side through that
     * deleted logger.  A zero-length fmi2GetReal drains the queue first (messages
     * logged in __init__ at instantiation or after fmi2Reset, or outside any FMI call). */
    typedef fmi2Status (*get_t)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    fmi2ValueReference vr0 = 0;
    fmi2Real v0 = 0.0;
    if (((get_t)inner.fmi2GetReal)(s->inner, &vr0, 0, &v0) == fmi2Fatal) return;
    typedef void (*free_t)(fmi2Component);
    ((free_t)inner.fmi2FreeInstance)(s->inner);
    s->inner = NULL;
}

/* ------------------------------------------------------------------ FMI 2.0 API */

/* This FMU's GUID from <resources>/../modelDescription.xml (0: found).  FMI 2.0 requires
 * fmi2Instantiate to refuse a GUID that is not the FMU's own (a host mixing up two FMUs). */
static int own_guid(const char *resdir, char *out, size_t outlen)
{
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/../modelDescription.xml", resdir);
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    static char buf[1 << 16]; /* the root element comes first: the head of the file is enough */
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    char *g = strstr(buf, "guid=\"");
    if (!g) return -1;
    g += 6;
    char *e = strchr(g, '"');
    if (!e || (size_t)(e - g) >= outlen) return -1;
    memcpy(out, g, (size_t)(e - g));
    out[e - g] = 0;
    return 0;
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char resdir[PATH_MAX];
    if (!fmuResourceLocation) {
        host_log(functions, instanceName, fmi2Error, "logStatusError", "fmi2Instantiate: fmuResourceLocation is NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        host_log(functions, instanceName, fmi2Error, "logStatusError", "fmi2Instantiate: only co-simulation is supported");
        return NULL;
    }
    uri_to_path(fmuResourceLocation, resdir, sizeof resdir);
    char guid[256];
    if (own_guid(resdir, guid, sizeof guid) == 0 && (!fmuGUID || strcmp(guid, fmuGUID) != 0)) {
        char msg[512];
        snprintf(msg, sizeof msg, "fmi2Instantiate: GUID %s is not this FMU's (%s): the host loaded another "
                 "FMU's modelDescription", fmuGUID ? fmuGUID : "(null)", guid);
        host_log(functions, instanceName, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    if (load_inner(resdir) != 0) {
        host_log(functions, instanceName, fmi2Fatal, "logStatusFatal", load_error);
        return NULL;
    }
    Shim *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    if (functions) s->host = *functions;
    s->mine.logger = shim_logger;
    s->mine.allocateMemory = calloc;
    s->mine.freeMemory = free;
    s->mine.stepFinished = NULL;
    s->mine.componentEnvironment = s;
    s->logging_on = loggingOn ? 1 : 0;
    s->name = strdup(instanceName ? instanceName : "");
    /* pythonfmu strips "file://" itself and decodes only %20: hand it a clean URI */
    char uri[PATH_MAX + 8];
    snprintf(uri, sizeof uri, "file://%s", resdir);
    typedef fmi2Component (*inst_t)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                    fmi2Boolean, fmi2Boolean);
    s->inner = ((inst_t)inner.fmi2Instantiate)(s->name, fmuType, fmuGUID, uri, &s->mine, visible, 1);
    if (!s->inner || s->worst >= fmi2Error) {
        free_inner(s);
        host_log(&s->host, s->name, fmi2Error, "logStatusError", "fmi2Instantiate failed (see the messages above)");
        free(s->name);
        free(s);
        return NULL;
    }
    return s;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Shim *s = (Shim *)c;
    if (!s) return;
    free_inner(s);
    free(s->name);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String cats[])
{
    SHIM(c);
    (void)n; (void)cats;
    s->logging_on = loggingOn ? 1 : 0;  /* pythonfmu's own logging stays on: the shim filters */
    return fmi2OK;
}

typedef fmi2Status (*f_c)(fmi2Component);
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stopDef, fmi2Real stop)
{
    SHIM(c);
    typedef fmi2Status (*t)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    return CALL(t, fmi2SetupExperiment, tolDef, tol, start, stopDef, stop);
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { SHIM(c); return CALL0(f_c, fmi2EnterInitializationMode); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { SHIM(c); return CALL0(f_c, fmi2ExitInitializationMode); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { SHIM(c); return CALL0(f_c, fmi2Terminate); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { SHIM(c); return CALL0(f_c, fmi2Reset); }
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { SHIM(c); return CALL0(f_c, fmi2CancelStep); }

#define GETSET(name, T) \
    EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) \
    { SHIM(c); typedef fmi2Status (*t)(fmi2Component, const fmi2ValueReference *, size_t, T *); \
      return CALL(t, name, vr, nvr, value); }
GETSET(fmi2GetReal, fmi2Real)
GETSET(fmi2GetInteger, fmi2Integer)
GETSET(fmi2GetBoolean, fmi2Boolean)
GETSET(fmi2GetString, fmi2String)
#define SETTER(name, T) \
    EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]) \
    { SHIM(c); typedef fmi2Status (*t)(fmi2Component, const fmi2ValueReference *, size_t, const T *); \
      return CALL(t, name, vr, nvr, value); }
SETTER(fmi2SetReal, fmi2Real)
SETTER(fmi2SetInteger, fmi2Integer)
SETTER(fmi2SetBoolean, fmi2Boolean)
SETTER(fmi2SetString, fmi2String)

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st)
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, fmi2FMUstate *); return CALL(t, fmi2GetFMUstate, st); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st)
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, fmi2FMUstate); return CALL(t, fmi2SetFMUstate, st); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st)
{
    /* pythonfmu Py_DECREFs the state object but leaves the host's pointer set: null it, so a
     * second fmi2FreeFMUstate with the same variable is ignored (FMI 2.0: NULL -> no-op)
     * instead of releasing the object twice. */
    SHIM(c);
    if (!st || !*st) return fmi2OK;
    typedef fmi2Status (*t)(fmi2Component, fmi2FMUstate *);
    fmi2Status r = CALL(t, fmi2FreeFMUstate, st);
    *st = NULL;
    return r;
}
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *size)
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, fmi2FMUstate, size_t *); return CALL(t, fmi2SerializedFMUstateSize, st, size); }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte bytes[], size_t size)
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, fmi2FMUstate, fmi2Byte *, size_t); return CALL(t, fmi2SerializeFMUstate, st, bytes, size); }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *st)
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *); return CALL(t, fmi2DeSerializeFMUstate, bytes, size, st); }

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2ValueReference *, size_t, const fmi2Real *, fmi2Real *);
  return CALL(t, fmi2GetDirectionalDerivative, u, nu, z, nz, dv, dz); }
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *, const fmi2Real *);
  return CALL(t, fmi2SetRealInputDerivatives, vr, nvr, order, value); }
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{ SHIM(c); typedef fmi2Status (*t)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *, fmi2Real *);
  return CALL(t, fmi2GetRealOutputDerivatives, vr, nvr, order, value); }

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{ SHIM(c); typedef fmi2Status (*ty)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean); return CALL(ty, fmi2DoStep, t, h, noSetPrior); }

#define STATUS(name, T) \
    EXPORT fmi2Status name(fmi2Component c, const fmi2StatusKind k, T *value) \
    { SHIM(c); typedef fmi2Status (*t)(fmi2Component, fmi2StatusKind, T *); return CALL(t, name, k, value); }
STATUS(fmi2GetStatus, fmi2Status)
STATUS(fmi2GetRealStatus, fmi2Real)
STATUS(fmi2GetIntegerStatus, fmi2Integer)
STATUS(fmi2GetBooleanStatus, fmi2Boolean)
STATUS(fmi2GetStringStatus, fmi2String)
