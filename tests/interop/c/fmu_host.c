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
 * error, 2 on bad arguments or a missing binary. Compile with:
 *   gcc -I fmus/native/fmi2 -I tests/c -o fmu_host tests/interop/c/fmu_host.c -ldl
 * It needs no environment: a forklift-cosim FMU starts its own Python (docs/c-hosts.md).
 */
#include <unistd.h>

static const char *const host_name = "fmu_host";
#include "fmi2_host.h" /* tests/c: the FMI 2.0 types, logger, resolve, check, load */

#define MAX_VALUES 64

static void check(fmi2Status status, const char *call) { host_check(status, NULL, call); }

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

    char resources[PATH_MAX + 16];
    void *library = host_load(fmu_dir, model, mode, resources);
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)host_resolve(library, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)host_resolve(library, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init =
        (fmi2EnterInitializationModeTYPE *)host_resolve(library, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init =
        (fmi2ExitInitializationModeTYPE *)host_resolve(library, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)host_resolve(library, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)host_resolve(library, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)host_resolve(library, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)host_resolve(library, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)host_resolve(library, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {host_logger, calloc, free, NULL, NULL};
    fmi2Component fmu = instantiate("c_host", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
    if (!fmu) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 1;
    }
    check(setup(fmu, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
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
