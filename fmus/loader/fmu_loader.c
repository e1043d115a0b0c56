/* forklift-cosim FMU loader: the binaries/linux64/<Model>.so of every forklift-cosim FMU.
 *
 * It exports the FMI 2.0 co-simulation functions and forwards each one to pythonfmu's export
 * library, shipped beside it as pythonfmu-export.so. Before the first instance it makes sure
 * the process has a Python interpreter:
 *   - a Python host (fmpy, libcosimpy, ...) already runs one: the FMU uses it and never
 *     finalizes it;
 *   - a C host has none: the loader loads the libpython recorded at build time with
 *     RTLD_GLOBAL (so Python's own extension modules find its symbols even when the host
 *     loaded this file with RTLD_LOCAL), initializes it with the recorded home and
 *     site-packages, and leaves it running until the process exits. It never calls
 *     Py_Finalize: pythonfmu only finalizes an interpreter it started itself, and this one it
 *     finds running.
 * The build records what it found in resources/forklift_cosim_runtime.txt (key=value lines);
 * the environment variables FORKLIFT_COSIM_LIBPYTHON, FORKLIFT_COSIM_PYTHONHOME and
 * FORKLIFT_COSIM_PYTHONPATH override it on another machine.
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

/* ---- what the build recorded, and where this machine's Python is ---------------------------
 * A C host has no Python: the loader finds one, in this order (docs/fmus.md, "C hosts"):
 *   libpython  FORKLIFT_COSIM_LIBPYTHON; else the recorded file, if it exists; else
 *              libpython3.X.so.1.0 (X: the build's minor version) through the dynamic linker
 *              (LD_LIBRARY_PATH, /etc/ld.so.cache);
 *   home       FORKLIFT_COSIM_PYTHONHOME; else the recorded home; else the prefix of the loaded
 *              libpython (the first ancestor of its real path holding lib/python3.X/encodings);
 *   site dirs  FORKLIFT_COSIM_PYTHONPATH (':'-separated; set but empty: none, only the home's own);
 *              else the recorded ones.
 * A variable that is set is used or refused, never passed over. Before Py_Initialize the loader
 * checks that the libpython loads and is one, that its version is the build's (or, with
 * FORKLIFT_COSIM_PYTHONPATH set, at least 3.11), that the home holds that version's standard
 * library (encodings: Py_Initialize exits the process without it) and that every site directory
 * exists. A failure is one message, and fmi2Instantiate returns NULL. */
#define VALUE_MAX 8192
static struct {
    char guid[128];
    char python[16]; /* the build's Python, "3.11" */
    char libpython[PATH_MAX];
    char home[PATH_MAX];
    char path[VALUE_MAX];  /* ':'-separated site directories */
    char types[VALUE_MAX]; /* one letter per value reference: R, I, B, S */
    size_t n_types;
} config;

static pthread_mutex_t setup_lock = PTHREAD_MUTEX_INITIALIZER;
static int ready;             /* the runtime is loaded and every real_* resolved */
static int embedded;          /* the loader started the interpreter (a C host) */
static char loaded_libpython[PATH_MAX]; /* the libpython the loader loaded, for messages */
static char setup_error[VALUE_MAX + 1024];

#define ENV_LIBPYTHON "FORKLIFT_COSIM_LIBPYTHON"
#define ENV_HOME "FORKLIFT_COSIM_PYTHONHOME"
#define ENV_PATH "FORKLIFT_COSIM_PYTHONPATH"
#define MINIMUM_MINOR 11 /* Python 3.11: what the FMU's code needs (pyproject.toml, requires-python) */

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
    instance->logger(instance->environment, name, status, category, "%s", message);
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

static void fail(const char *format, ...) __attribute__((format(printf, 1, 2)));
static void fail(const char *format, ...) {
    if (setup_error[0]) return; /* the first failure is the one to report */
    va_list args;
    va_start(args, format);
    vsnprintf(setup_error, sizeof setup_error, format, args);
    va_end(args);
}

static int read_config(const char *resources) {
    char file[PATH_MAX + 64];
    snprintf(file, sizeof file, "%s/forklift_cosim_runtime.txt", resources);
    FILE *stream = fopen(file, "r");
    if (!stream) {
        fail("cannot read %s: the FMU was not built by forklift-cosim's builder, or its resources/ are incomplete",
             file);
        return -1;
    }
    static char line[VALUE_MAX + 64];
    while (fgets(line, sizeof line, stream)) {
        line[strcspn(line, "\r\n")] = '\0';
        char *value = strchr(line, '=');
        if (!value || line[0] == '#') continue;
        *value++ = '\0';
        struct { const char *key; char *dest; size_t size; } keys[] = {
            {"guid", config.guid, sizeof config.guid},          {"python", config.python, sizeof config.python},
            {"libpython", config.libpython, sizeof config.libpython},
            {"home", config.home, sizeof config.home},          {"path", config.path, sizeof config.path},
            {"types", config.types, sizeof config.types},
        };
        for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++) {
            if (strcmp(line, keys[k].key) == 0) snprintf(keys[k].dest, keys[k].size, "%s", value);
        }
    }
    fclose(stream);
    config.n_types = strlen(config.types);
    return 0;
}

static int is_file(const char *path) {
    struct stat info;
    return path[0] && stat(path, &info) == 0 && S_ISREG(info.st_mode);
}

static int is_directory(const char *path) {
    struct stat info;
    return path[0] && stat(path, &info) == 0 && S_ISDIR(info.st_mode);
}

/* Does home hold the standard library of Python 3.minor (lib/python3.minor/encodings)? */
static int holds_standard_library(const char *home, int minor) {
    char encodings[PATH_MAX + 64];
    snprintf(encodings, sizeof encodings, "%s/lib/python3.%d/encodings/__init__.py", home, minor);
    return is_file(encodings);
}

/* The lib/python3.* folders a home holds, for a message: " (it holds lib/python3.11)" or "". */
static void standard_libraries_in(const char *home, char *out, size_t size) {
    out[0] = '\0';
    size_t used = 0;
    for (int minor = 0; minor < 40; minor++) {
        if (!holds_standard_library(home, minor)) continue;
        int n = snprintf(out + used, size - used, "%slib/python3.%d", used ? ", " : " (it holds ", minor);
        if (n < 0 || (size_t)n >= size - used) break;
        used += (size_t)n;
    }
    if (used && used + 2 < size) strcat(out, ")");
}

/* Python C-API functions, looked up once libpython is in the process. */
typedef int (*IntVoid)(void);
typedef const char *(*StringVoid)(void);
typedef wchar_t *(*DecodeLocale)(const char *, size_t *);
typedef void (*SetWide)(const wchar_t *);
typedef void (*InitializeEx)(int);
typedef int (*RunString)(const char *);
typedef void *(*SaveThread)(void);
typedef void *(*SysGet)(const char *);
typedef int (*SysSet)(const char *, void *);
typedef const char *(*Utf8)(void *);
typedef void (*VoidVoid)(void);

static void *python_symbol(const char *name) {
    void *symbol = dlsym(RTLD_DEFAULT, name);
    if (!symbol)
        fail("the Python C-API function %s is missing from the process's libpython %s", name,
             loaded_libpython[0] ? loaded_libpython : "(the host's)");
    return symbol;
}

/* Run a script that leaves a str in sys._forklift_cosim_message ("": no problem) and never raises;
 * the GIL is held. The message is copied into out (empty: none). */
static void run_checked(const char *script, char *out, size_t size) {
    RunString run = (RunString)dlsym(RTLD_DEFAULT, "PyRun_SimpleString");
    SysGet get = (SysGet)dlsym(RTLD_DEFAULT, "PySys_GetObject");
    SysSet set = (SysSet)dlsym(RTLD_DEFAULT, "PySys_SetObject");
    Utf8 utf8 = (Utf8)dlsym(RTLD_DEFAULT, "PyUnicode_AsUTF8");
    VoidVoid clear = (VoidVoid)dlsym(RTLD_DEFAULT, "PyErr_Clear");
    out[0] = '\0';
    if (!run || !get || !set || !utf8 || !clear) {
        snprintf(out, size, "the process's Python lacks PyRun_SimpleString, PySys_GetObject, PySys_SetObject, "
                            "PyUnicode_AsUTF8 or PyErr_Clear");
        return;
    }
    if (run(script) != 0) {
        snprintf(out, size, "the loader's Python check raised (its traceback is on stderr)");
        return;
    }
    void *message = get("_forklift_cosim_message"); /* borrowed */
    const char *text = message ? utf8(message) : NULL;
    if (!message || !text) {
        clear();
        snprintf(out, size, "the loader's Python check left no message");
    } else if (text[0]) {
        snprintf(out, size, "%s", text);
    }
    if (message) set("_forklift_cosim_message", NULL);
    clear();
}

/* Load a libpython RTLD_GLOBAL (so Python's own extension modules find its symbols even when the
 * host loaded this file RTLD_LOCAL); 0 on success. */
static int load_libpython(void) {
    const char *named = getenv(ENV_LIBPYTHON);
    if (named && !*named) named = NULL;
    char soname[64] = "";
    if (config.python[0]) snprintf(soname, sizeof soname, "libpython%s.so.1.0", config.python);
    const char *candidates[2] = {NULL, NULL};
    char looked[PATH_MAX + 256] = "";
    if (named) {
        candidates[0] = named;
    } else {
        int recorded = is_file(config.libpython);
        candidates[0] = recorded ? config.libpython : NULL;
        candidates[1] = soname[0] ? soname : NULL;
        if (!recorded) candidates[0] = candidates[1], candidates[1] = NULL;
        if (config.libpython[0])
            snprintf(looked, sizeof looked, "%s (recorded at build; %s), then ", config.libpython,
                     recorded ? "it does not load" : "it does not exist");
        size_t used = strlen(looked);
        snprintf(looked + used, sizeof looked - used, "%s through the dynamic linker (LD_LIBRARY_PATH, ld.so.cache)",
                 soname[0] ? soname : "(no version recorded)");
    }
    for (int k = 0; k < 2 && candidates[k]; k++) {
        void *library = dlopen(candidates[k], RTLD_NOW | RTLD_GLOBAL);
        if (!library) {
            if (named) {
                fail("cannot load the libpython %s named by " ENV_LIBPYTHON ": %s; set it to a shared libpython%s "
                     "(<prefix>/lib/libpython%s.so.1.0)", named, dlerror(), config.python, config.python);
                return -1;
            }
            continue;
        }
        void *version = dlsym(library, "Py_GetVersion");
        if (!version || !dlsym(library, "Py_InitializeEx")) {
            fail("%s%s is not a libpython (it has no Py_GetVersion or Py_InitializeEx); set " ENV_LIBPYTHON
                 " to a shared libpython%s", candidates[k], named ? ", named by " ENV_LIBPYTHON "," : "",
                 config.python);
            dlclose(library);
            return -1;
        }
        Dl_info info;
        const char *found = candidates[k];
        if (dladdr(version, &info) && info.dli_fname) found = info.dli_fname;
        snprintf(loaded_libpython, sizeof loaded_libpython, "%s", found);
        return 0;
    }
    fail("no libpython %s found: looked at %s; set " ENV_LIBPYTHON " to a shared libpython%s "
         "(e.g. /usr/lib/x86_64-linux-gnu/libpython%s.so.1.0 or <prefix>/lib/libpython%s.so.1.0)",
         config.python, looked, config.python, config.python, config.python);
    return -1;
}

/* The Python home: the variable, the recorded home, or the loaded libpython's prefix. */
static int find_home(int minor, char *home, size_t size) {
    const char *named = getenv(ENV_HOME);
    char holds[256];
    if (named && *named) {
        if (holds_standard_library(named, minor)) {
            snprintf(home, size, "%s", named);
            return 0;
        }
        standard_libraries_in(named, holds, sizeof holds);
        fail("%s named by " ENV_HOME " does not hold the standard library of Python 3.%d, as the libpython %s needs: "
             "no %s/lib/python3.%d/encodings%s; set " ENV_HOME " to that Python's prefix (its sys.base_prefix)",
             named, minor, loaded_libpython, named, minor, is_directory(named) ? holds : " (it does not exist)");
        return -1;
    }
    if (config.home[0] && holds_standard_library(config.home, minor)) {
        snprintf(home, size, "%s", config.home);
        return 0;
    }
    char prefix[PATH_MAX];
    char looked[PATH_MAX * 4] = "";
    if (realpath(loaded_libpython, prefix)) {
        for (char *slash = strrchr(prefix, '/'); slash && slash != prefix; slash = strrchr(prefix, '/')) {
            *slash = '\0';
            if (holds_standard_library(prefix, minor)) {
                snprintf(home, size, "%s", prefix);
                return 0;
            }
            size_t used = strlen(looked);
            snprintf(looked + used, sizeof looked - used, "%s%s", used ? ", " : "", prefix);
        }
    }
    fail("no standard library of Python 3.%d for the libpython %s: looked for lib/python3.%d/encodings in %s%s%s%s; "
         "set " ENV_HOME " to that Python's prefix (its sys.base_prefix)", minor, loaded_libpython, minor,
         config.home[0] ? config.home : "", config.home[0] ? " (recorded at build)" : "", config.home[0] ? ", " : "",
         looked);
    return -1;
}

/* The site directories: the variable (even empty) or the recorded ones; each must exist. */
static const char *site_directories(const char **origin) {
    const char *named = getenv(ENV_PATH);
    *origin = named ? ENV_PATH : "recorded at build";
    const char *path = named ? named : config.path;
    char missing[VALUE_MAX] = "";
    size_t used = 0;
    for (const char *p = path; *p;) {
        size_t length = strcspn(p, ":");
        char directory[PATH_MAX];
        snprintf(directory, sizeof directory, "%.*s", (int)length, p);
        if (length && !is_directory(directory) && used < sizeof missing) {
            int n = snprintf(missing + used, sizeof missing - used, "%s%s", used ? ", " : "", directory);
            if (n > 0) used += (size_t)n;
        }
        p += length + (p[length] == ':');
    }
    if (used) {
        fail("the site director%s %s (%s) do%s not exist: set " ENV_PATH " to the ':'-separated site directories "
             "holding the FMU's requirements (resources/requirements.txt), or to an empty value for only the Python "
             "home's own", strchr(missing, ',') ? "ies" : "y", missing, *origin, strchr(missing, ',') ? "" : "es");
        return NULL;
    }
    return path;
}

/* Start an interpreter for a host that has none; 0 on success. */
static int start_python(void) {
    IntVoid is_initialized = (IntVoid)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized && is_initialized()) return 0; /* the host's own interpreter: use it */
    if (!is_initialized) {
        if (load_libpython() < 0) return -1;
    } else { /* a libpython is in the process, not started: use that one */
        Dl_info info;
        if (dladdr((void *)is_initialized, &info) && info.dli_fname)
            snprintf(loaded_libpython, sizeof loaded_libpython, "%s", info.dli_fname);
    }
    StringVoid get_version = (StringVoid)python_symbol("Py_GetVersion");
    if (!get_version) return -1;
    int major = 0, minor = 0, built_major = 0, built_minor = 0;
    const char *version = get_version(); /* callable before Py_Initialize */
    if (sscanf(version, "%d.%d", &major, &minor) != 2 || major != 3) {
        fail("the libpython %s reports version '%.40s', not a Python 3; set " ENV_LIBPYTHON " to a shared libpython%s",
             loaded_libpython, version, config.python);
        return -1;
    }
    int known = sscanf(config.python, "%d.%d", &built_major, &built_minor) == 2;
    const char *named_path = getenv(ENV_PATH);
    if (minor < MINIMUM_MINOR || (known && minor != built_minor && !named_path)) {
        fail("the libpython %s is Python %d.%d, but this FMU was built with Python %s%s: set " ENV_LIBPYTHON
             " to a shared libpython%s%s", loaded_libpython, major, minor, config.python,
             minor < MINIMUM_MINOR ? " and its code needs 3.11 or newer"
                                   : ", and its recorded site directories hold packages built for that version",
             config.python,
             minor < MINIMUM_MINOR ? "" : ", or " ENV_PATH " to site directories of this Python holding the FMU's "
                                          "requirements (resources/requirements.txt)");
        return -1;
    }
    static char home[PATH_MAX];
    const char *origin;
    if (find_home(minor, home, sizeof home) < 0) return -1;
    const char *path = site_directories(&origin);
    if (!path) return -1;

    DecodeLocale decode = (DecodeLocale)python_symbol("Py_DecodeLocale");
    SetWide set_home = (SetWide)python_symbol("Py_SetPythonHome");
    InitializeEx initialize = (InitializeEx)python_symbol("Py_InitializeEx");
    SaveThread save_thread = (SaveThread)python_symbol("PyEval_SaveThread");
    if (!(decode && set_home && initialize && save_thread)) return -1;
    static wchar_t *wide_home; /* Py_SetPythonHome keeps the pointer */
    wide_home = decode(home, NULL);
    if (!wide_home) {
        fail("the Python home %s cannot be decoded in this locale", home);
        return -1;
    }
    set_home(wide_home);
    initialize(0); /* 0: leave the host's signal handlers alone */
    embedded = 1;
    /* site.addsitedir also reads the .pth files of the site directories */
    static char script[VALUE_MAX * 2 + 512];
    snprintf(script, sizeof script,
             "import sys\n"
             "sys._forklift_cosim_message = ''\n"
             "try:\n"
             "    import site\n"
             "    for _p in r'''%s'''.split(':'):\n"
             "        _p and site.addsitedir(_p)\n"
             "except BaseException as _e:\n"
             "    sys._forklift_cosim_message = f'adding the site directories failed: {type(_e).__name__}: {_e}'\n",
             path);
    char problem[1024];
    run_checked(script, problem, sizeof problem);
    save_thread(); /* release the GIL: pythonfmu takes it per call (PyGILState_Ensure) */
    if (problem[0]) {
        fail("%s (%s, from %s)", problem, path, origin);
        return -1;
    }
    return 0;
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


/* ---- the fast path ------------------------------------------------------------------------ */
typedef void *PyObj;
static struct {
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    PyObj (*float_from_double)(double);
    double (*float_as_double)(PyObj);
    int (*list_set_item)(PyObj, ptrdiff_t, PyObj); /* steals the item */
    PyObj (*list_get_item)(PyObj, ptrdiff_t);      /* borrowed */
    ptrdiff_t (*list_size)(PyObj);
    PyObj (*vectorcall)(PyObj, PyObj const *, size_t, PyObj);
    PyObj (*call_no_args)(PyObj);
    int (*is_true)(PyObj);
    void (*inc_ref)(PyObj);
    void (*dec_ref)(PyObj);
    PyObj (*err_occurred)(void);
    void (*err_fetch)(PyObj *, PyObj *, PyObj *);
    PyObj (*object_str)(PyObj);
    const char *(*unicode_as_utf8)(PyObj);
    PyObj (*get_attr)(PyObj, const char *);
    PyObj (*tuple_get_item)(PyObj, ptrdiff_t);     /* borrowed */
    ptrdiff_t (*tuple_size)(PyObj);
    char *(*bytes_as_string)(PyObj);
    ptrdiff_t (*bytes_size)(PyObj);
    long (*long_as_long)(PyObj);
    PyObj (*long_from_long)(long);
    PyObj (*bool_from_long)(long);
    int resolved;                                  /* 1 all found, -1 some missing */
} py;

static int resolve_fast_path_api(void) {
    if (py.resolved) return py.resolved;
#define PY_API(field, symbol) if (!(*(void **)&py.field = dlsym(RTLD_DEFAULT, symbol))) { py.resolved = -1; return -1; }
    PY_API(gil_ensure, "PyGILState_Ensure") PY_API(gil_release, "PyGILState_Release")
    PY_API(float_from_double, "PyFloat_FromDouble") PY_API(float_as_double, "PyFloat_AsDouble")
    PY_API(list_set_item, "PyList_SetItem") PY_API(list_get_item, "PyList_GetItem") PY_API(list_size, "PyList_Size")
    PY_API(vectorcall, "PyObject_Vectorcall") PY_API(call_no_args, "PyObject_CallNoArgs")
    PY_API(is_true, "PyObject_IsTrue") PY_API(inc_ref, "Py_IncRef") PY_API(dec_ref, "Py_DecRef")
    PY_API(err_occurred, "PyErr_Occurred") PY_API(err_fetch, "PyErr_Fetch") PY_API(object_str, "PyObject_Str")
    PY_API(unicode_as_utf8, "PyUnicode_AsUTF8") PY_API(get_attr, "PyObject_GetAttrString")
    PY_API(tuple_get_item, "PyTuple_GetItem") PY_API(tuple_size, "PyTuple_Size")
    PY_API(bytes_as_string, "PyBytes_AsString") PY_API(bytes_size, "PyBytes_Size") PY_API(long_as_long, "PyLong_AsLong")
    PY_API(long_from_long, "PyLong_FromLong") PY_API(bool_from_long, "PyBool_FromLong")
#undef PY_API
    py.resolved = 1;
    return 1;
}

/* The instance whose fmi2Instantiate (or fmi2Reset) is running on this thread: the one a
 * registering slave belongs to. */
static __thread Instance *registering;

static void drop_fast_path(Instance *instance) {
    if (!instance->values) return;
    int gil = py.gil_ensure();
    py.dec_ref(instance->values);
    py.dec_ref(instance->do_step);
    py.dec_ref(instance->log_queue);
    py.dec_ref(instance->drain_log);
    py.gil_release(gil);
    free(instance->tunable);
    instance->values = instance->do_step = instance->log_queue = instance->drain_log = NULL;
    instance->tunable = NULL;
}

/* Called by the slave (FmuBase.__init__, through ctypes.PyDLL: the GIL is held) with what
 * FmuBase._fmi_fast_path() returns: (values list, bound do_step, log queue list, bound drain
 * method, bytes of tunable flags). 0: registered; -1: not inside our fmi2Instantiate, or the
 * tuple is not as expected (the slow path stays). */
EXPORT int forklift_cosim_register(PyObj fast) {
    Instance *instance = registering;
    if (!instance || !fast || resolve_fast_path_api() < 0 || py.tuple_size(fast) != 5) return -1;
    PyObj values = py.tuple_get_item(fast, 0), do_step = py.tuple_get_item(fast, 1);
    PyObj log_queue = py.tuple_get_item(fast, 2), drain_log = py.tuple_get_item(fast, 3);
    PyObj tunable = py.tuple_get_item(fast, 4);
    ptrdiff_t n = py.list_size(values);
    if (n < 0 || py.list_size(log_queue) < 0 || py.bytes_size(tunable) != n || (size_t)n != config.n_types) {
        if (py.err_occurred()) { PyObj a, b, c; py.err_fetch(&a, &b, &c); if (a) py.dec_ref(a); if (b) py.dec_ref(b); if (c) py.dec_ref(c); }
        return -1;
    }
    char *flags = malloc((size_t)n + 1);
    if (!flags) return -1;
    memcpy(flags, py.bytes_as_string(tunable), (size_t)n);
    drop_fast_path(instance);
    py.inc_ref(values);
    py.inc_ref(do_step);
    py.inc_ref(log_queue);
    py.inc_ref(drain_log);
    instance->values = values;
    instance->do_step = do_step;
    instance->log_queue = log_queue;
    instance->drain_log = drain_log;
    instance->tunable = flags;
    instance->n_values = (size_t)n;
    return 0;
}

/* The pending Python exception as an fmi2Error message; the GIL is held. */
static void log_python_error(Instance *instance, const char *call) {
    PyObj type = NULL, value = NULL, traceback = NULL;
    py.err_fetch(&type, &value, &traceback);
    PyObj text = value ? py.object_str(value) : NULL;
    const char *message = text ? py.unicode_as_utf8(text) : NULL;
    if (!message && py.err_occurred()) { PyObj a, b, c; py.err_fetch(&a, &b, &c); if (a) py.dec_ref(a); if (b) py.dec_ref(b); if (c) py.dec_ref(c); }
    log_to(instance->logger, instance->environment, instance->name, fmi2Error, "%s: %s", call,
           message ? message : "a Python exception without a message");
    instance->reported = 1;
    if (text) py.dec_ref(text);
    if (type) py.dec_ref(type);
    if (value) py.dec_ref(value);
    if (traceback) py.dec_ref(traceback);
}

/* What the slave logged during the call, to the relay (as pythonfmu's flush would); GIL held. */
static void drain_log(Instance *instance) {
    if (py.list_size(instance->log_queue) <= 0) return;
    PyObj entries = py.call_no_args(instance->drain_log);
    if (!entries) {
        log_python_error(instance, "draining the FMU's log");
        return;
    }
    ptrdiff_t n = py.list_size(entries);
    for (ptrdiff_t k = 0; k < n; k++) {
        PyObj entry = py.list_get_item(entries, k);
        long status = py.long_as_long(py.tuple_get_item(entry, 0));
        const char *category = py.unicode_as_utf8(py.tuple_get_item(entry, 1));
        const char *message = py.unicode_as_utf8(py.tuple_get_item(entry, 2));
        if (category && message && status >= fmi2OK && status <= fmi2Pending)
            relay(instance, instance->name, (fmi2Status)status, category, "%s", message);
    }
    py.dec_ref(entries);
    if (py.err_occurred()) log_python_error(instance, "draining the FMU's log");
}

static fmi2Status fast_set_real(Instance *instance, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj value = py.float_from_double(v[k]);
        if (!value || py.list_set_item(instance->values, (ptrdiff_t)vr[k], value) < 0) {
            log_python_error(instance, "fmi2SetReal");
            status = fmi2Error;
            break;
        }
    }
    py.gil_release(gil);
    return status;
}

static fmi2Status fast_get_real(Instance *instance, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj item = py.list_get_item(instance->values, (ptrdiff_t)vr[k]);
        double value = item ? py.float_as_double(item) : -1.0;
        if (value == -1.0 && py.err_occurred()) {
            log_python_error(instance, "fmi2GetReal");
            status = fmi2Error;
            break;
        }
        v[k] = value;
    }
    py.gil_release(gil);
    return status;
}

/* Integers (and Enumerations) and Booleans as pythonfmu's get_integer/get_boolean would give
 * them (int(value), bool(value)), and set as the Python int or bool its set path would store. */
static fmi2Status fast_get_integer(Instance *instance, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj item = py.list_get_item(instance->values, (ptrdiff_t)vr[k]);
        long value = item ? py.long_as_long(item) : -1;
        if (value == -1 && py.err_occurred()) {
            log_python_error(instance, "fmi2GetInteger");
            status = fmi2Error;
            break;
        }
        if (value > INT_MAX || value < INT_MIN) {
            log_to(instance->logger, instance->environment, instance->name, fmi2Error,
                   "fmi2GetInteger: value reference %u holds %ld, outside fmi2Integer", vr[k], value);
            instance->reported = 1;
            status = fmi2Error;
            break;
        }
        v[k] = (fmi2Integer)value;
    }
    py.gil_release(gil);
    return status;
}

static fmi2Status fast_get_boolean(Instance *instance, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj item = py.list_get_item(instance->values, (ptrdiff_t)vr[k]);
        int truth = item ? py.is_true(item) : -1;
        if (truth < 0) {
            log_python_error(instance, "fmi2GetBoolean");
            status = fmi2Error;
            break;
        }
        v[k] = truth ? 1 : 0; /* fmi2True, fmi2False */
    }
    py.gil_release(gil);
    return status;
}

static fmi2Status fast_set_integer(Instance *instance, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Integer v[], int boolean) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2OK;
    for (size_t k = 0; k < n; k++) {
        PyObj value = boolean ? py.bool_from_long(v[k] != 0) : py.long_from_long(v[k]);
        if (!value || py.list_set_item(instance->values, (ptrdiff_t)vr[k], value) < 0) {
            log_python_error(instance, boolean ? "fmi2SetBoolean" : "fmi2SetInteger");
            status = fmi2Error;
            break;
        }
    }
    py.gil_release(gil);
    return status;
}

static int any_tunable(const Instance *instance, const fmi2ValueReference vr[], size_t n) {
    for (size_t k = 0; k < n; k++)
        if (instance->tunable[vr[k]]) return 1;
    return 0;
}

static fmi2Status fast_do_step(Instance *instance, fmi2Real t, fmi2Real h) {
    int gil = py.gil_ensure();
    fmi2Status status = fmi2Error;
    /* slot 0 is free for the bound method's self (PY_VECTORCALL_ARGUMENTS_OFFSET): no copy */
    PyObj slots[3] = {NULL, py.float_from_double(t), py.float_from_double(h)};
    PyObj *args = slots + 1;
    if (args[0] && args[1]) {
        PyObj result = py.vectorcall(instance->do_step, args, 2 | ((size_t)1 << (8 * sizeof(size_t) - 1)), NULL);
        if (result) {
            int ok = py.is_true(result);
            py.dec_ref(result);
            status = ok > 0 ? fmi2OK : fmi2Discard;
            if (ok < 0) log_python_error(instance, "fmi2DoStep");
        } else {
            log_python_error(instance, "fmi2DoStep");
        }
    } else {
        log_python_error(instance, "fmi2DoStep");
    }
    if (args[0]) py.dec_ref(args[0]);
    if (args[1]) py.dec_ref(args[1]);
    drain_log(instance);
    py.gil_release(gil);
    return status;
}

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
