/* forklift-cosim FMU loader: the binaries/linux64/<Model>.so of every forklift-cosim FMU.
 *
 * It exports the FMI 2.0 co-simulation functions and forwards each one to pythonfmu's export
 * library, shipped beside it as pythonfmu-export.so. Before the first instance it makes sure
 * the process has a Python interpreter:
 *   - a Python host (fmpy, libcosimpy, ...) already runs one: the FMU uses it and never
 *     finalizes it;
 *   - a C host has none: the loader finds a libpython, its home and the site directories (the
 *     environment variables FORKLIFT_COSIM_LIBPYTHON, FORKLIFT_COSIM_PYTHONHOME and
 *     FORKLIFT_COSIM_PYTHONPATH, then what the build recorded in resources/forklift_cosim_runtime.txt,
 *     then the dynamic linker: find_python.c, docs/python-fmus.md), checks each before Py_Initialize,
 *     loads the libpython RTLD_GLOBAL (so Python's own extension modules find its symbols even when
 *     the host loaded this file with RTLD_LOCAL) and leaves the interpreter running until the process
 *     exits. It never calls Py_Finalize: pythonfmu only finalizes an interpreter it started itself,
 *     and this one it finds running.
 * Any failure to find a usable Python is one FMI log message, and fmi2Instantiate returns NULL.
 *
 * The loader also checks what pythonfmu does not: the GUID given to fmi2Instantiate, and the
 * type of every value reference in a get/set call (a wrong one is fmi2Error, logged, and the
 * instance survives). Forwarding is one indirect call through a pointer resolved once.
 *
 * The hot calls, fmi2Set/GetReal, fmi2Set/GetInteger, fmi2Set/GetBoolean and fmi2DoStep, take a
 * fast path of their own once the
 * Python slave has registered itself (FmuBase calls forklift_cosim_register from its __init__,
 * inside our fmi2Instantiate): set and get read and write the slave's value list directly, and
 * doStep calls its bound do_step with vectorcall. pythonfmu's library would look each method up
 * by name, build argument lists and flush the log buffer on every call; here the log is drained
 * only when a message was logged. A set of a tunable parameter still goes through pythonfmu (the
 * slave must notice the change), and so does everything else.
 *
 * No Python headers are needed: the few Python C-API functions used are looked up by name and
 * their signatures are those of the stable ABI.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#define EXPORT __attribute__((visibility("default")))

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
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ---- the real (pythonfmu) functions, resolved once ------------------------------------- */
#define FMI_FUNCTIONS(X)                                                                                   \
    X(fmi2Component, Instantiate, (fmi2String, fmi2Type, fmi2String, fmi2String,                           \
                                   const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean))               \
    X(void, FreeInstance, (fmi2Component))                                                                 \
    X(fmi2Status, SetDebugLogging, (fmi2Component, fmi2Boolean, size_t, const fmi2String[]))              \
    X(fmi2Status, SetupExperiment, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real)) \
    X(fmi2Status, EnterInitializationMode, (fmi2Component))                                               \
    X(fmi2Status, ExitInitializationMode, (fmi2Component))                                                \
    X(fmi2Status, Terminate, (fmi2Component))                                                              \
    X(fmi2Status, Reset, (fmi2Component))                                                                  \
    X(fmi2Status, GetReal, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]))               \
    X(fmi2Status, GetInteger, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]))         \
    X(fmi2Status, GetBoolean, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]))         \
    X(fmi2Status, GetString, (fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]))           \
    X(fmi2Status, SetReal, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]))         \
    X(fmi2Status, SetInteger, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]))   \
    X(fmi2Status, SetBoolean, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]))   \
    X(fmi2Status, SetString, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]))     \
    X(fmi2Status, GetFMUstate, (fmi2Component, fmi2FMUstate *))                                            \
    X(fmi2Status, SetFMUstate, (fmi2Component, fmi2FMUstate))                                              \
    X(fmi2Status, FreeFMUstate, (fmi2Component, fmi2FMUstate *))                                           \
    X(fmi2Status, SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))                         \
    X(fmi2Status, SerializeFMUstate, (fmi2Component, fmi2FMUstate, fmi2Byte[], size_t))                    \
    X(fmi2Status, DeSerializeFMUstate, (fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *))          \
    X(fmi2Status, GetDirectionalDerivative, (fmi2Component, const fmi2ValueReference[], size_t,            \
                                             const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[])) \
    X(fmi2Status, SetRealInputDerivatives, (fmi2Component, const fmi2ValueReference[], size_t,             \
                                            const fmi2Integer[], const fmi2Real[]))                        \
    X(fmi2Status, GetRealOutputDerivatives, (fmi2Component, const fmi2ValueReference[], size_t,            \
                                             const fmi2Integer[], fmi2Real[]))                             \
    X(fmi2Status, DoStep, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))                                \
    X(fmi2Status, CancelStep, (fmi2Component))                                                             \
    X(fmi2Status, GetStatus, (fmi2Component, const fmi2StatusKind, fmi2Status *))                          \
    X(fmi2Status, GetRealStatus, (fmi2Component, const fmi2StatusKind, fmi2Real *))                        \
    X(fmi2Status, GetIntegerStatus, (fmi2Component, const fmi2StatusKind, fmi2Integer *))                  \
    X(fmi2Status, GetBooleanStatus, (fmi2Component, const fmi2StatusKind, fmi2Boolean *))                  \
    X(fmi2Status, GetStringStatus, (fmi2Component, const fmi2StatusKind, fmi2String *))

#define DECLARE_POINTER(ret, name, args) static ret(*real_##name) args;
FMI_FUNCTIONS(DECLARE_POINTER)

/* ---- what the build recorded, and where this machine's Python is: find_python.c -------------- */
#include "find_python.c"

static void log_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, fmi2Status status,
                   const char *format, ...) __attribute__((format(printf, 5, 6)));

typedef struct {
    fmi2Component real;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    fmi2CallbackFunctions relayed; /* what pythonfmu gets: our relay as logger, this as environment */
    int debug_logging;             /* the host's loggingOn / fmi2SetDebugLogging */
    int reported;                  /* a warning or error was logged during the current call */
    const char *broken;            /* the call after which pythonfmu released the slave (fmi2Fatal) */
    char name[256];
    /* the fast path (forklift_cosim_register), all NULL until the slave registered */
    void *values;       /* PyObject list: the slave's values, index = value reference */
    void *do_step;      /* PyObject: the slave's bound do_step(t, h) -> bool */
    void *log_queue;    /* PyObject list: pythonfmu's log queue of the slave */
    void *drain_log;    /* PyObject: bound method returning [(status, category, message)] and clearing it */
    char *tunable;      /* one flag per value reference: a set goes through pythonfmu */
    size_t n_values;
} Instance;

static void to_host_logger(Instance *instance, fmi2String name, fmi2Status status, fmi2String category,
                           const char *message);

/* pythonfmu drops every message, errors included, while debug logging is off. FMI 2.0 only
 * makes debug messages optional: pythonfmu logs everything to this relay, which passes on
 * warnings and errors always and the rest only with debug logging on. */
static void relay(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                  fmi2String format, ...) {
    Instance *instance = env;
    if (!instance || !instance->logger) return;
    if (status == fmi2OK && !instance->debug_logging) return;
    if (status > fmi2OK) instance->reported = 1;
    char message[4096];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format ? format : "", args);
    va_end(args);
    to_host_logger(instance, name, status, category, message);
}

static const char *status_names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"};

/* Every non-OK status says why: if the call logged nothing itself, say which call it was.
 *
 * An fmi2Fatal from pythonfmu means a Python exception reached it (handle_py_exception). It then
 * has already released the slave's class, instance and log queue (cleanPyObject) but keeps the
 * pointers, and its fmi2FreeInstance (~PySlaveInstance) releases them a second time; so would its
 * fmi2Reset and any other call. The second release decrements freed memory; once glibc reuses it
 * that is a heap corruption, found later as "corrupted double-linked list" (the PathMPPI aborts of
 * long studies: a run whose parameters fail initialization raises FmuFailure from
 * exit_initialization_mode). So the instance is marked broken: every later call is refused with
 * fmi2Error, and fmi2FreeInstance frees only our side, leaving pythonfmu's small C++ wrapper. */
static fmi2Status checked(Instance *instance, fmi2Status status, const char *call) {
    if (status == fmi2Fatal && !instance->broken) instance->broken = call;
    if (status != fmi2OK && !instance->reported && instance->logger) {
        log_to(instance->logger, instance->environment, instance->name, status, "%s returned %s", call,
               status <= fmi2Pending ? status_names[status] : "an unknown status");
    }
    return status;
}

/* A call on an instance that failed fatally: refused, with a reason. */
static int refused(Instance *instance, const char *call) {
    if (!instance->broken) return 0;
    log_to(instance->logger, instance->environment, instance->name, fmi2Error,
           "%s: this instance is unusable since %s failed (fmi2Fatal); only fmi2FreeInstance is allowed", call,
           instance->broken);
    return 1;
}

static void log_to(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, fmi2Status status,
                   const char *format, ...) {
    char message[sizeof setup_error + 512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    if (logger) {
        logger(env, name, status, status == fmi2OK ? "logAll" : "logStatusError", "%s", message);
    } else {
        fprintf(stderr, "[%s] %s\n", name, message);
    }
}


/* pythonfmu 0.7's export library keeps its interpreter state in a namespace-scope
 * std::shared_ptr whose destructor is registered with __cxa_atexit when the library loads, and it
 * also resets that shared_ptr from an ELF destructor (finalizePythonInterpreter, in .fini_array).
 * At exit (or dlclose) the atexit destructor runs first and frees the state; the ELF destructor
 * then releases the dangling pointer again: a read and a decrement inside a freed 128-byte block
 * (valgrind: "Invalid read of size 4 at finalizePythonInterpreter ... inside a block of size 128
 * free'd by __run_exit_handlers"). Once that block is in a small bin the decrement hits its bk
 * link, and glibc aborts with "corrupted double-linked list"; whether it is there depends on
 * earlier frees, hence an abort in some exits only. The fix: reset the shared_ptr ourselves,
 * from an exit handler registered after the library's own (so it runs before both). The two
 * destructors then find it empty. (The state only joins a thread: pythonfmu finds our interpreter
 * running and never finalizes it. Its instances hold no copy of it.) */
static void (*real_finalizePythonInterpreter)(void);

static void release_runtime_state(void) {
    if (real_finalizePythonInterpreter) real_finalizePythonInterpreter();
}

/* This binary's path and model identifier (binaries/linux64/<Model>.so), for pythonfmu's library
 * beside it and for messages. */
static char binary_path[PATH_MAX];
static char model_identifier[256] = "this";

static int identify_self(void) {
    Dl_info self;
    if (!dladdr((void *)&identify_self, &self) || !self.dli_fname) {
        fail("cannot find the FMU binary's own path (dladdr)");
        return -1;
    }
    snprintf(binary_path, sizeof binary_path, "%s", self.dli_fname);
    const char *slash = strrchr(binary_path, '/');
    snprintf(model_identifier, sizeof model_identifier, "%.200s", slash ? slash + 1 : binary_path);
    char *suffix = strstr(model_identifier, ".so");
    if (suffix) *suffix = '\0';
    return 0;
}

static int load_runtime(void) {
    char runtime[PATH_MAX];
    snprintf(runtime, sizeof runtime, "%s", binary_path);
    char *slash = strrchr(runtime, '/');
    size_t dir_length = slash ? (size_t)(slash - runtime + 1) : 0;
    snprintf(runtime + dir_length, sizeof runtime - dir_length, "pythonfmu-export.so");
    void *library = dlopen(runtime, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!library) {
        fail("cannot load the FMU runtime %s: %s (the FMU's binaries/linux64/ is incomplete)", runtime, dlerror());
        return -1;
    }
#define RESOLVE(ret, name, args)                                                                       \
    real_##name = (ret(*) args)dlsym(library, "fmi2" #name);                                          \
    if (!real_##name) {                                                                                \
        fail("the FMU runtime %s lacks fmi2" #name, runtime);                                         \
        return -1;                                                                                     \
    }
    FMI_FUNCTIONS(RESOLVE)
    real_finalizePythonInterpreter = (void (*)(void))dlsym(library, "finalizePythonInterpreter");
    if (!real_finalizePythonInterpreter) {
        fail("the FMU runtime %s lacks finalizePythonInterpreter", runtime);
        return -1;
    }
    atexit(release_runtime_state); /* after the library's own exit handler: runs before it */
    return 0;
}

static void resource_path(const char *location, char *path, size_t size) {
    const char *p = location ? location : "";
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    size_t n = 0;
    for (; *p && n + 1 < size; p++) { /* percent-decoding, e.g. %20 */
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            path[n++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            path[n++] = *p;
        }
    }
    while (n > 1 && path[n - 1] == '/') n--;
    path[n] = '\0';
}

/* The FMU's Python side of the loader, run from its staged package (resources/forklift_cosim/fmus/):
 * runtime_swap.py makes the bundled pythonfmu win over one the host's interpreter imported (it is
 * put in sys.modules for pythonfmu's instantiation, which imports the entry script and checks its
 * class against sys.modules["pythonfmu"]); preflight.py imports the entry module as pythonfmu would
 * and turns a failure into one line. Neither lets an exception reach PyRun_SimpleString. */
typedef int (*GILEnsure)(void);
typedef void (*GILRelease)(int);

static void run_script(const char *resources, const char *script, const char *run_name, const char *init_globals,
                       char *message, size_t size) {
    GILEnsure ensure = (GILEnsure)dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    GILRelease release = (GILRelease)dlsym(RTLD_DEFAULT, "PyGILState_Release");
    if (!ensure || !release) {
        snprintf(message, size, "the process's Python lacks PyGILState_Ensure");
        return;
    }
    char code[PATH_MAX * 2 + 1024];
    snprintf(code, sizeof code,
             "import sys\n"
             "sys._forklift_cosim_message = ''\n"
             "try:\n"
             "    import runpy\n"
             "    runpy.run_path(r'''%s/forklift_cosim/fmus/%s''', init_globals={%s}, run_name='%s')\n"
             "except BaseException as error:\n"
             "    sys._forklift_cosim_message = f'%s failed: {type(error).__name__}: {error}'\n",
             resources, script, init_globals, run_name, script);
    int gil = ensure();
    run_checked(code, message, size);
    release(gil);
}

static void swap_runtime(const char *resources, const char *phase) {
    char ignored[256]; /* a failed swap leaves the host's pythonfmu in place: the entry script then says so */
    run_script(resources, "runtime_swap.py", phase, "", ignored, sizeof ignored);
}

/* One line for the host when the FMU's code cannot be imported (preflight.py); "" when it can. */
static void check_python_side(const char *resources, int verbose, char *message, size_t size) {
    char init_globals[PATH_MAX + 512];
    snprintf(init_globals, sizeof init_globals, "'model': '%s', 'verbose': %d, 'embedded': %d, 'libpython': r'''%s'''",
             model_identifier, verbose ? 1 : 0, embedded, loaded_libpython);
    run_script(resources, "preflight.py", "forklift_cosim_preflight", init_globals, message, size);
}


/* ---- the fast path: fast_path.c ---------------------------------------------------------- */
#include "fast_path.c"

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                                     const fmi2CallbackFunctions *callbacks, fmi2Boolean visible,
                                     fmi2Boolean logging_on) {
    fmi2CallbackLogger logger = callbacks ? callbacks->logger : NULL;
    fmi2ComponentEnvironment env = callbacks ? callbacks->componentEnvironment : NULL;
    const char *who = name ? name : "?";
    char resources[PATH_MAX];
    resource_path(location, resources, sizeof resources);

    pthread_mutex_lock(&setup_lock);
    if (!ready && !setup_error[0]) {
        if (identify_self() == 0 && read_config(resources) == 0 && start_python() == 0 && load_runtime() == 0)
            ready = 1;
    }
    pthread_mutex_unlock(&setup_lock);
    if (!ready) { /* the same message for every instance: the process has no usable Python */
        log_to(logger, env, who, fmi2Fatal, "fmi2Instantiate: %s FMU: %s", model_identifier, setup_error);
        return NULL;
    }
    if (!callbacks) {
        log_to(logger, env, who, fmi2Error, "fmi2Instantiate: no callback functions given");
        return NULL;
    }
    if (type != fmi2CoSimulation) {
        log_to(logger, env, who, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    if (!guid || strcmp(guid, config.guid) != 0) {
        log_to(logger, env, who, fmi2Error,
               "fmi2Instantiate: GUID %s does not match this FMU's %s (modelDescription.xml of another build?)",
               guid ? guid : "(null)", config.guid);
        return NULL;
    }
    Instance *instance = calloc(1, sizeof *instance);
    if (!instance) return NULL;
    instance->logger = logger;
    instance->environment = env;
    instance->debug_logging = logging_on;
    snprintf(instance->name, sizeof instance->name, "%s", who);
    instance->relayed = *callbacks;
    instance->relayed.logger = relay;
    instance->relayed.componentEnvironment = instance;
    swap_runtime(resources, "swap_in");
    char problem[8192];
    check_python_side(resources, logging_on, problem, sizeof problem);
    if (problem[0]) { /* instead of pythonfmu's "Fatal py exception encountered: [ctor] findClass" */
        swap_runtime(resources, "swap_out");
        log_to(logger, env, who, fmi2Error, "fmi2Instantiate: %s", problem);
        free(instance);
        return NULL;
    }
    registering = instance;
    instance->real = real_Instantiate(name, type, guid, location, &instance->relayed, visible, 1);
    registering = NULL;
    swap_runtime(resources, "swap_out");
    if (!instance->real) {
        drop_fast_path(instance);
        free(instance);
        return NULL;
    }
    return instance;
}

#define REAL(c) (((Instance *)(c))->real)
/* Forward one call: reset the "reported" flag, call through the resolved pointer, and make sure a
 * non-OK status was explained. */
#define FORWARD(name, call) \
    Instance *instance = c; \
    if (refused(instance, "fmi2" #name)) return fmi2Error; \
    instance->reported = 0; \
    return checked(instance, real_##name call, "fmi2" #name)

EXPORT void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    drop_fast_path(c);
    if (!((Instance *)c)->broken) real_FreeInstance(REAL(c)); /* broken: see checked() */
    free(c);
}

/* A get or set naming a value reference of another type: fmi2Error, and the instance lives on. */
static int wrong_types(fmi2Component c, const fmi2ValueReference vr[], size_t n, char type, const char *call) {
    const char *types = config.types;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= config.n_types || types[vr[k]] != type) {
            Instance *instance = c;
            static const char *names[] = {['R'] = "Real", ['I'] = "Integer", ['B'] = "Boolean", ['S'] = "String"};
            if (vr[k] >= config.n_types) {
                log_to(instance->logger, instance->environment, instance->name, fmi2Error,
                       "%s: value reference %u does not exist (this FMU has %zu)", call, vr[k], config.n_types);
            } else {
                log_to(instance->logger, instance->environment, instance->name, fmi2Error,
                       "%s: value reference %u is a %s, not a %s", call, vr[k], names[(int)types[vr[k]]],
                       names[(int)type]);
            }
            return 1;
        }
    }
    return 0;
}

#define ACCESS(name, letter, value_type)                                                                     \
    EXPORT fmi2Status fmi2##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, value_type v[]) { \
        if (wrong_types(c, vr, n, letter, "fmi2" #name)) return fmi2Error;                                 \
        FORWARD(name, (instance->real, vr, n, v));                                                           \
    }
ACCESS(GetString, 'S', fmi2String)
ACCESS(SetString, 'S', const fmi2String)

/* Every type takes the fast path once the slave registered; a set naming a tunable goes through
 * pythonfmu (the slave must notice the change). */
#define FAST_GET(name, letter, value_type, fast)                                                       \
    EXPORT fmi2Status fmi2##name(fmi2Component c, const fmi2ValueReference vr[], size_t n, value_type v[]) { \
        if (wrong_types(c, vr, n, letter, "fmi2" #name)) return fmi2Error;                               \
        Instance *instance = c;                                                                        \
        if (refused(instance, "fmi2" #name)) return fmi2Error;                                         \
        instance->reported = 0;                                                                        \
        if (instance->values) return checked(instance, fast, "fmi2" #name);                            \
        return checked(instance, real_##name(instance->real, vr, n, v), "fmi2" #name);                 \
    }
#define FAST_SET(name, letter, value_type, fast)                                                       \
    EXPORT fmi2Status fmi2##name(fmi2Component c, const fmi2ValueReference vr[], size_t n,             \
                                 const value_type v[]) {                                               \
        if (wrong_types(c, vr, n, letter, "fmi2" #name)) return fmi2Error;                               \
        Instance *instance = c;                                                                        \
        if (refused(instance, "fmi2" #name)) return fmi2Error;                                         \
        instance->reported = 0;                                                                        \
        if (instance->values && !any_tunable(instance, vr, n)) return checked(instance, fast, "fmi2" #name); \
        return checked(instance, real_##name(instance->real, vr, n, v), "fmi2" #name);                 \
    }
FAST_GET(GetReal, 'R', fmi2Real, fast_get_real(instance, vr, n, v))
FAST_GET(GetInteger, 'I', fmi2Integer, fast_get_integer(instance, vr, n, v))
FAST_GET(GetBoolean, 'B', fmi2Boolean, fast_get_boolean(instance, vr, n, v))
FAST_SET(SetReal, 'R', fmi2Real, fast_set_real(instance, vr, n, v))
FAST_SET(SetInteger, 'I', fmi2Integer, fast_set_integer(instance, vr, n, v, 0))
FAST_SET(SetBoolean, 'B', fmi2Boolean, fast_set_integer(instance, vr, n, v, 1))

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    ((Instance *)c)->debug_logging = on; /* pythonfmu itself stays on: the relay filters */
    (void)n;
    (void)categories;
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                                      fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    FORWARD(SetupExperiment, (instance->real, tolerance_defined, tolerance, start, stop_defined, stop));
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    FORWARD(EnterInitializationMode, (instance->real));
}
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(ExitInitializationMode, (instance->real)); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(Terminate, (instance->real)); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Instance *instance = c;
    if (refused(instance, "fmi2Reset")) return fmi2Error;
    /* pythonfmu may make a new slave: drop the old one's fast path; a new slave registers again */
    drop_fast_path(c);
    registering = c;
    instance->reported = 0;
    fmi2Status status = real_Reset(instance->real);
    registering = NULL;
    return checked(instance, status, "fmi2Reset");
}
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { FORWARD(GetFMUstate, (instance->real, s)); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { FORWARD(SetFMUstate, (instance->real, s)); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { FORWARD(FreeFMUstate, (instance->real, s)); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    FORWARD(SerializedFMUstateSize, (instance->real, s, size));
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size) {
    FORWARD(SerializeFMUstate, (instance->real, s, bytes, size));
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s) {
    FORWARD(DeSerializeFMUstate, (instance->real, bytes, size, s));
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                               fmi2Real dz[]) {
    FORWARD(GetDirectionalDerivative, (instance->real, u, nu, z, nz, du, dz));
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    FORWARD(SetRealInputDerivatives, (instance->real, vr, n, order, value));
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[]) {
    FORWARD(GetRealOutputDerivatives, (instance->real, vr, n, order, value));
}
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    Instance *instance = c;
    if (refused(instance, "fmi2DoStep")) return fmi2Error;
    if (instance->values) {
        instance->reported = 0;
        return checked(instance, fast_do_step(instance, t, h), "fmi2DoStep");
    }
    return checked(instance, real_DoStep(instance->real, t, h, no_prior_state), "fmi2DoStep");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(CancelStep, (instance->real)); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    FORWARD(GetStatus, (instance->real, k, v));
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    FORWARD(GetRealStatus, (instance->real, k, v));
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    FORWARD(GetIntegerStatus, (instance->real, k, v));
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    FORWARD(GetBooleanStatus, (instance->real, k, v));
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    FORWARD(GetStringStatus, (instance->real, k, v));
}
