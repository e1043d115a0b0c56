/* forklift-cosim FMU loader, part 2 of 2: finding and starting this machine's Python in a C host.
 *
 * Included by fmu_loader.c (one translation unit: everything stays static); not compiled alone.
 * It reads what the build recorded (resources/forklift_cosim_runtime.txt), finds a libpython, its
 * home and the site directories, checks each before Py_Initialize (which exits the process when the
 * standard library is missing), and turns any failure into one message (fail(), setup_error).
 */
/* ---- what the build recorded, and where this machine's Python is ---------------------------
 * A C host has no Python: the loader finds one, in this order (docs/python-fmus.md, "Discovery order"):
 *   libpython  FORKLIFT_COSIM_LIBPYTHON; else the recorded file, if it exists; else
 *              libpython3.X.so.1.0 (X: the build's minor version) through the dynamic linker
 *              (LD_LIBRARY_PATH, /etc/ld.so.cache);
 *   home       FORKLIFT_COSIM_PYTHONHOME; else the recorded home, if the recorded libpython is the one
 *              loaded; else the prefix of the loaded libpython (the first ancestor of its real path
 *              holding lib/python3.X/encodings);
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

/* Is the libpython in use the recorded one (the same file)? Then the recorded home belongs to it. */
static int using_recorded_libpython(void) {
    char recorded[PATH_MAX], loaded[PATH_MAX];
    return config.libpython[0] && realpath(config.libpython, recorded) && realpath(loaded_libpython, loaded) &&
           strcmp(recorded, loaded) == 0;
}

/* The Python home: the variable; else the recorded home, if the recorded libpython is in use and the
 * home holds its standard library; else the prefix of the libpython in use (its real path's first
 * ancestor holding lib/python3.X/encodings: /usr for /usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0). */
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
    int recorded = using_recorded_libpython();
    if (recorded && holds_standard_library(config.home, minor)) {
        snprintf(home, size, "%s", config.home);
        return 0;
    }
    char prefix[PATH_MAX];
    char looked[PATH_MAX * 4] = "";
    if (recorded && config.home[0])
        snprintf(looked, sizeof looked, "%s (recorded at build)", config.home);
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
    fail("no standard library of Python 3.%d for the libpython %s: looked for lib/python3.%d/encodings in %s; "
         "set " ENV_HOME " to that Python's prefix (its sys.base_prefix)", minor, loaded_libpython, minor,
         looked[0] ? looked : "(nowhere: the libpython's path cannot be resolved)");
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
