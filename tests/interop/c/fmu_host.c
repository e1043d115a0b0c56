/* A plain C co-simulation host for one FMI 2.0 FMU, with no FMI library: it dlopens the
 * FMU's binary, resolves the functions it needs, and steps the FMU with fixed inputs.
 *
 *   fmu_host [--global] [--dlclose] UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEP_SIZE STEPS
 *            [set VR VALUE]... [get VR]...
 *
 * The binary is loaded with RTLD_LOCAL (--global: RTLD_GLOBAL); at the end the process exits
 * normally, running every exit handler and library destructor (--dlclose: after dlclose).
 * "set VR VALUE" sets a Real (parameter or input) in initialization mode; "get VR" names a Real
 * output printed after each step. Each printed line is "time value value ...", %.17g so
 * that a Python reader gets the doubles back exactly. Exit code 0 on success, 1 on an FMI
 * error, 2 on bad arguments or a missing binary. Compile with: gcc -o fmu_host fmu_host.c -ldl
 * It needs no environment: a forklift-cosim FMU starts its own Python (docs/c-hosts.md).
 */
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* The FMI 2.0 types this host uses (fmi2TypesPlatform.h, fmi2FunctionTypes.h). */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*ComponentCall)(fmi2Component);
typedef fmi2Status (*RealAccess)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);

#define MAX_VALUES 64

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    if (status < fmi2Warning) return;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %s %d] ", instance, category, (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static void *resolve(void *library, const char *name) {
    void *symbol = dlsym(library, name);
    if (!symbol) {
        fprintf(stderr, "fmu_host: %s not found: %s\n", name, dlerror());
        exit(2);
    }
    return symbol;
}

static void check(fmi2Status status, const char *call) {
    if (status > fmi2Warning) {
        fprintf(stderr, "fmu_host: %s returned status %d\n", call, (int)status);
        exit(1);
    }
}

int main(int argc, char **argv) {
    int mode = RTLD_LOCAL, unload = 0;
    while (argc > 1 && strncmp(argv[1], "--", 2) == 0) {
        if (strcmp(argv[1], "--global") == 0) {
            mode = RTLD_GLOBAL;
        } else if (strcmp(argv[1], "--dlclose") == 0) {
            unload = 1;
        } else {
            fprintf(stderr, "fmu_host: unknown option %s\n", argv[1]);
            return 2;
        }
        argv++;
        argc--;
    }
    if (argc < 6) {
        fprintf(stderr, "usage: %s FMU_DIR MODEL_IDENTIFIER GUID STEP_SIZE STEPS [set VR VALUE]... [get VR]...\n",
                argv[0]);
        return 2;
    }
    const char *fmu_dir = argv[1], *model = argv[2], *guid = argv[3];
    double step = atof(argv[4]);
    long steps = atol(argv[5]);
    fmi2ValueReference set_vr[MAX_VALUES], get_vr[MAX_VALUES];
    fmi2Real set_value[MAX_VALUES], got[MAX_VALUES];
    size_t n_set = 0, n_get = 0;
    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "set") == 0 && i + 2 < argc && n_set < MAX_VALUES) {
            set_vr[n_set] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            set_value[n_set++] = strtod(argv[i + 2], NULL);
            i += 2;
        } else if (strcmp(argv[i], "get") == 0 && i + 1 < argc && n_get < MAX_VALUES) {
            get_vr[n_get++] = (fmi2ValueReference)strtoul(argv[++i], NULL, 10);
        } else {
            fprintf(stderr, "fmu_host: cannot read argument '%s'\n", argv[i]);
            return 2;
        }
    }

    char binary[PATH_MAX], resources[PATH_MAX + 16];
    snprintf(binary, sizeof binary, "%s/binaries/linux64/%s.so", fmu_dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", fmu_dir);
    void *library = dlopen(binary, RTLD_NOW | mode);
    if (!library) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", binary, dlerror());
        return 2;
    }
    Instantiate instantiate = (Instantiate)resolve(library, "fmi2Instantiate");
    SetupExperiment setup = (SetupExperiment)resolve(library, "fmi2SetupExperiment");
    ComponentCall enter_init = (ComponentCall)resolve(library, "fmi2EnterInitializationMode");
    ComponentCall exit_init = (ComponentCall)resolve(library, "fmi2ExitInitializationMode");
    RealAccess set_real = (RealAccess)resolve(library, "fmi2SetReal");
    RealAccess get_real = (RealAccess)resolve(library, "fmi2GetReal");
    DoStep do_step = (DoStep)resolve(library, "fmi2DoStep");
    ComponentCall terminate = (ComponentCall)resolve(library, "fmi2Terminate");
    FreeInstance free_instance = (FreeInstance)resolve(library, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component fmu = instantiate("c_host", fmi2CoSimulation, guid, resources, &callbacks, 0, 0);
    if (!fmu) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 1;
    }
    check(setup(fmu, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    check(enter_init(fmu), "fmi2EnterInitializationMode");
    if (n_set) check(set_real(fmu, set_vr, n_set, set_value), "fmi2SetReal");
    check(exit_init(fmu), "fmi2ExitInitializationMode");
    for (long n = 0; n < steps; n++) {
        double time = n * step;  /* from the step count, never accumulated */
        check(do_step(fmu, time, step, 1), "fmi2DoStep");
        if (n_get) check(get_real(fmu, get_vr, n_get, got), "fmi2GetReal");
        printf("%.17g", (n + 1) * step);
        for (size_t k = 0; k < n_get; k++) printf(" %.17g", got[k]);
        putchar('\n');
    }
    check(terminate(fmu), "fmi2Terminate");
    free_instance(fmu);
    /* A normal exit that runs every exit handler and library destructor, with or without dlclose. */
    if (unload) dlclose(library);
    return 0;
}
