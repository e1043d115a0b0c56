/* A bare C co-simulation host for a system of FMI 2.0 FMUs in one process, with no FMI library and
 * no Python: it dlopens each FMU's binaries/linux64/<Model>.so with RTLD_LOCAL, wires outputs to
 * inputs, and steps every FMU at its own multiple of the base step, in the order given (Gauss-Seidel).
 *
 *   system_host BASE_STEP STEPS
 *       fmu UNZIPPED_DIR MODEL_IDENTIFIER GUID EVERY [set VR VALUE]... [seti VR INT]... [sets VR TEXT]...
 *           [get VR]...   (once per FMU)
 *       [connect FROM_FMU FROM_VR TO_FMU TO_VR]...
 *
 * "set" sets a Real in initialization mode, "seti" an Integer (or Enumeration), "sets" a String; "get" names a Real output printed after each base step
 * (every FMU's gets, in order, %.17g); "connect" copies a Real output of FMU FROM_FMU (0-based) to a
 * Real input of TO_FMU before TO_FMU steps. At the end it reads /proc/self/maps and prints to stderr
 * "libpython mappings: N" (N = the number of mapped files whose name holds "libpython"); with
 * --no-python it exits 3 when N > 0. Exit 0 on success, 1 on an FMI error, 2 on bad arguments.
 * Compile with: cc -I fmus/native/fmi2 -I tests/c -o system_host system_host.c -ldl
 */
static const char *const host_name = "system_host";
#include "fmi2_host.h" /* tests/c: the FMI 2.0 types, logger, resolve, check, load, libpython count */

#define MAX_FMUS 16
#define MAX_VALUES 64
#define MAX_CONNECTIONS 128

typedef struct {
    const char *dir, *model, *guid;
    long every;
    fmi2ValueReference set_vr[MAX_VALUES], get_vr[MAX_VALUES];
    double set_value[MAX_VALUES], got[MAX_VALUES];
    size_t n_set, n_get;
    fmi2ValueReference int_vr[MAX_VALUES], text_vr[MAX_VALUES];
    fmi2Integer int_value[MAX_VALUES];
    fmi2String text_value[MAX_VALUES];
    size_t n_int, n_text;
    void *library;
    fmi2Component instance;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

typedef struct {
    int from, to;
    fmi2ValueReference from_vr, to_vr;
} Connection;

static int usage(const char *why) {
    fprintf(stderr, "system_host: %s\nusage: system_host [--no-python] BASE_STEP STEPS fmu DIR MODEL GUID EVERY "
            "[set VR VALUE]... [get VR]... ... [connect FROM VR TO VR]...\n", why);
    return 2;
}

static void start(Fmu *fmu, int index) {
    char resources[PATH_MAX + 16], name[32];
    fmu->library = host_load(fmu->dir, fmu->model, RTLD_LOCAL, resources);
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)host_resolve(fmu->library, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)host_resolve(fmu->library, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init =
        (fmi2EnterInitializationModeTYPE *)host_resolve(fmu->library, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init =
        (fmi2ExitInitializationModeTYPE *)host_resolve(fmu->library, "fmi2ExitInitializationMode");
    fmu->set_real = (fmi2SetRealTYPE *)host_resolve(fmu->library, "fmi2SetReal");
    fmu->get_real = (fmi2GetRealTYPE *)host_resolve(fmu->library, "fmi2GetReal");
    fmu->do_step = (fmi2DoStepTYPE *)host_resolve(fmu->library, "fmi2DoStep");
    fmu->terminate = (fmi2TerminateTYPE *)host_resolve(fmu->library, "fmi2Terminate");
    fmu->free_instance = (fmi2FreeInstanceTYPE *)host_resolve(fmu->library, "fmi2FreeInstance");
    static const fmi2CallbackFunctions callbacks = {host_logger, calloc, free, NULL, NULL};
    snprintf(name, sizeof name, "fmu%d", index);
    fmu->instance = instantiate(name, fmi2CoSimulation, fmu->guid, resources, &callbacks, fmi2False, fmi2False);
    if (!fmu->instance) {
        fprintf(stderr, "system_host: %s: fmi2Instantiate failed\n", fmu->model);
        exit(1);
    }
    host_check(setup(fmu->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmu->model, "fmi2SetupExperiment");
    host_check(enter_init(fmu->instance), fmu->model, "fmi2EnterInitializationMode");
    if (fmu->n_set)
        host_check(fmu->set_real(fmu->instance, fmu->set_vr, fmu->n_set, fmu->set_value), fmu->model, "fmi2SetReal");
    if (fmu->n_int)
        host_check(((fmi2SetIntegerTYPE *)host_resolve(fmu->library, "fmi2SetInteger"))(fmu->instance, fmu->int_vr,
                                                                                       fmu->n_int, fmu->int_value),
                   fmu->model, "fmi2SetInteger");
    if (fmu->n_text)
        host_check(((fmi2SetStringTYPE *)host_resolve(fmu->library, "fmi2SetString"))(fmu->instance, fmu->text_vr,
                                                                                     fmu->n_text, fmu->text_value),
                   fmu->model, "fmi2SetString");
    host_check(exit_init(fmu->instance), fmu->model, "fmi2ExitInitializationMode");
}

int main(int argc, char **argv) {
    static Fmu fmus[MAX_FMUS];
    static Connection connections[MAX_CONNECTIONS];
    int n_fmus = 0, n_connections = 0, no_python = 0, i = 1;
    if (i < argc && strcmp(argv[i], "--no-python") == 0) no_python = 1, i++;
    if (argc - i < 2) return usage("too few arguments");
    double base = strtod(argv[i], NULL);
    long steps = atol(argv[i + 1]);
    for (i += 2; i < argc; i++) {
        if (strcmp(argv[i], "fmu") == 0 && i + 4 < argc && n_fmus < MAX_FMUS) {
            Fmu *f = &fmus[n_fmus++];
            f->dir = argv[i + 1], f->model = argv[i + 2], f->guid = argv[i + 3], f->every = atol(argv[i + 4]);
            if (f->every < 1) return usage("EVERY must be >= 1");
            i += 4;
        } else if (strcmp(argv[i], "set") == 0 && n_fmus && i + 2 < argc && fmus[n_fmus - 1].n_set < MAX_VALUES) {
            Fmu *f = &fmus[n_fmus - 1];
            f->set_vr[f->n_set] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            f->set_value[f->n_set++] = strtod(argv[i + 2], NULL);
            i += 2;
        } else if (strcmp(argv[i], "seti") == 0 && n_fmus && i + 2 < argc && fmus[n_fmus - 1].n_int < MAX_VALUES) {
            Fmu *f = &fmus[n_fmus - 1];
            f->int_vr[f->n_int] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            f->int_value[f->n_int++] = (fmi2Integer)atoi(argv[i + 2]);
            i += 2;
        } else if (strcmp(argv[i], "sets") == 0 && n_fmus && i + 2 < argc && fmus[n_fmus - 1].n_text < MAX_VALUES) {
            Fmu *f = &fmus[n_fmus - 1];
            f->text_vr[f->n_text] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            f->text_value[f->n_text++] = argv[i + 2];
            i += 2;
        } else if (strcmp(argv[i], "get") == 0 && n_fmus && i + 1 < argc && fmus[n_fmus - 1].n_get < MAX_VALUES) {
            Fmu *f = &fmus[n_fmus - 1];
            f->get_vr[f->n_get++] = (fmi2ValueReference)strtoul(argv[++i], NULL, 10);
        } else if (strcmp(argv[i], "connect") == 0 && i + 4 < argc && n_connections < MAX_CONNECTIONS) {
            Connection *c = &connections[n_connections++];
            c->from = atoi(argv[i + 1]), c->from_vr = (fmi2ValueReference)strtoul(argv[i + 2], NULL, 10);
            c->to = atoi(argv[i + 3]), c->to_vr = (fmi2ValueReference)strtoul(argv[i + 4], NULL, 10);
            if (c->from < 0 || c->from >= n_fmus || c->to < 0 || c->to >= n_fmus) return usage("no such FMU");
            i += 4;
        } else {
            return usage(argv[i]);
        }
    }
    if (!n_fmus) return usage("no fmu");
    for (int k = 0; k < n_fmus; k++) start(&fmus[k], k);
    for (long n = 0; n < steps; n++) {
        for (int k = 0; k < n_fmus; k++) {
            Fmu *f = &fmus[k];
            if (n % f->every) continue;
            for (int c = 0; c < n_connections; c++) {
                if (connections[c].to != k) continue;
                double value;
                Fmu *from = &fmus[connections[c].from];
                host_check(from->get_real(from->instance, &connections[c].from_vr, 1, &value), from->model, "fmi2GetReal");
                host_check(f->set_real(f->instance, &connections[c].to_vr, 1, &value), f->model, "fmi2SetReal");
            }
            host_check(f->do_step(f->instance, n * base, f->every * base, 1), f->model, "fmi2DoStep");
        }
        printf("%.17g", (n + 1) * base);
        for (int k = 0; k < n_fmus; k++) {
            Fmu *f = &fmus[k];
            if (f->n_get) host_check(f->get_real(f->instance, f->get_vr, f->n_get, f->got), f->model, "fmi2GetReal");
            for (size_t g = 0; g < f->n_get; g++) printf(" %.17g", f->got[g]);
        }
        putchar('\n');
    }
    for (int k = 0; k < n_fmus; k++) {
        host_check(fmus[k].terminate(fmus[k].instance), fmus[k].model, "fmi2Terminate");
        fmus[k].free_instance(fmus[k].instance);
    }
    int mapped = host_libpython_mappings();
    fprintf(stderr, "libpython mappings: %d\n", mapped);
    return no_python && mapped ? 3 : 0;
}
