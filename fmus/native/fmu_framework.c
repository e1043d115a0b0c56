/* The FMI 2.0 co-simulation state machine of every native forklift-cosim FMU (fmu_framework.h).
 *
 * Rules kept for the hosts we do not control: no call crashes the host. A NULL instance returns
 * fmi2Error; a call in the wrong phase, a value reference that does not exist or has another type, a
 * set the variable's causality forbids, a foreign or truncated serialized state all return fmi2Error
 * with one logged line naming the call. A failed step is fmi2Discard, as the Python twin's: the
 * master can still restore a saved state. No global state: instances are independent.
 */
#define MODEL_VARIABLES_TABLE /* model_variables.h defines the table here, once */
#include "fmu_framework.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SERIALIZED_MAGIC "forklift-cosim native FMU state"

static const char *const phase_names[] = {"instantiated", "initialization mode", "step mode", "terminated"};

static void vlog(const Instance *instance, fmi2Status status, const char *format, va_list args) {
    if (!instance->callbacks.logger) return;
    if (status == fmi2OK && !instance->logging_on) return;
    static const char *const categories[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                             "logStatusFatal", "logAll"};
    char message[1024];
    vsnprintf(message, sizeof message, format, args);
    /* "%s": the message may hold a '%', which the host's logger would read as a format */
    instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name, status,
                               categories[status], "%s", message);
}

static void say(const Instance *instance, fmi2Status status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(instance, status, format, args);
    va_end(args);
}

int fmu_fail(Instance *instance, const char *format, ...) {
    char message[900];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    say(instance, fmi2Error, "%s '%s': %s", MODEL_NAME, instance->name, message);
    return -1;
}

int fmu_fail_step(Instance *instance, double t, const LawError *error) {
    say(instance, fmi2Error, "%s '%s' at t=%.9g s: %s%s", MODEL_NAME, instance->name, t,
        error->value_error ? "step failed: ValueError: " : "", error->text);
    return -1;
}

/* The phase check of every call: fmi2Error and one line when the call is not allowed now. */
static int allowed(Instance *instance, const char *call, unsigned phases) {
    if (!instance) return 0;
    if (phases & (1u << instance->phase)) return 1;
    say(instance, fmi2Error, "%s: not allowed in %s", call, phase_names[instance->phase]);
    return 0;
}

#define IN(phase) (1u << (phase))
#define ANY_PHASE (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZING) | IN(PHASE_STEPPING) | IN(PHASE_TERMINATED))

static void start_values(Instance *instance) {
    memset(&instance->state, 0, sizeof instance->state);
    char *values = (char *)&instance->state.values;
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        const FmuVariable *v = &model_variables[vr];
        if (v->type == FMU_REAL)
            *(fmi2Real *)(values + v->offset) = v->start;
        else if (v->type == FMU_BOOLEAN)
            *(fmi2Boolean *)(values + v->offset) = v->start != 0.0;
        else if (v->type == FMU_STRING)
            snprintf(values + v->offset, v->capacity, "%s", v->start_string);
        else
            *(fmi2Integer *)(values + v->offset) = (fmi2Integer)v->start;
    }
}

/* --- common functions ---------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging_on) {
    (void)visible;
    (void)location; /* no resources: everything the model needs is in its binary */
    if (!callbacks) return NULL;
    Instance probe; /* for messages before the instance exists */
    memset(&probe, 0, sizeof probe);
    probe.callbacks = *callbacks;
    snprintf(probe.name, sizeof probe.name, "%s", name ? name : "?");
    if (!name || !name[0]) {
        say(&probe, fmi2Error, "fmi2Instantiate: the instance name is empty");
        return NULL;
    }
    if (type != fmi2CoSimulation) {
        say(&probe, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU, it has no model exchange", MODEL_NAME);
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        say(&probe, fmi2Error, "fmi2Instantiate: GUID %s is not this %s's %s (a modelDescription.xml of another build?)",
            guid ? guid : "(null)", MODEL_NAME, MODEL_GUID);
        return NULL;
    }
    Instance *instance = callbacks->allocateMemory ? callbacks->allocateMemory(1, sizeof *instance)
                                                   : calloc(1, sizeof *instance);
    if (!instance) {
        say(&probe, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(instance, 0, sizeof *instance);
    instance->callbacks = *callbacks;
    instance->logging_on = logging_on != 0;
    snprintf(instance->name, sizeof instance->name, "%s", name);
    instance->phase = PHASE_INSTANTIATED;
    start_values(instance);
    return instance;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *instance = c;
    if (!instance) return;
    if (instance->callbacks.freeMemory && instance->callbacks.allocateMemory)
        instance->callbacks.freeMemory(instance);
    else
        free(instance);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean logging_on, size_t n, const fmi2String categories[]) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2SetDebugLogging", ANY_PHASE)) return fmi2Error;
    static const char *const known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                        "logAll"};
    if (n && !categories) {
        say(instance, fmi2Error, "fmi2SetDebugLogging: %zu categories but no array", n);
        return fmi2Error;
    }
    for (size_t k = 0; k < n; k++) {
        int found = 0;
        for (size_t j = 0; j < sizeof known / sizeof known[0]; j++)
            found |= categories[k] && strcmp(categories[k], known[j]) == 0;
        if (!found) {
            say(instance, fmi2Error, "fmi2SetDebugLogging: unknown log category %s",
                categories[k] ? categories[k] : "(null)");
            return fmi2Error;
        }
    }
    instance->logging_on = logging_on != 0;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start_time, fmi2Boolean stop_time_defined, fmi2Real stop_time) {
    Instance *instance = c;
    (void)tolerance_defined, (void)tolerance, (void)stop_time_defined, (void)stop_time;
    if (!allowed(instance, "fmi2SetupExperiment", IN(PHASE_INSTANTIATED))) return fmi2Error;
    instance->state.time = start_time;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2EnterInitializationMode", IN(PHASE_INSTANTIATED))) return fmi2Error;
    instance->phase = PHASE_INITIALIZING;
    return fmi2OK;
}

/* The Enumerations must hold one of their items before the law sees them (the base's law_value). */
static int check_enumerations(Instance *instance) {
    const char *values = (const char *)&instance->state.values;
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        const FmuVariable *v = &model_variables[vr];
        if (v->type != FMU_ENUMERATION) continue;
        fmi2Integer value = *(const fmi2Integer *)(values + v->offset);
        if (value < 1 || value > v->n_items)
            return fmu_fail(instance, "parameter '%s' = %d is invalid: allowed one of %s", v->name, (int)value, v->items);
    }
    return 0;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2ExitInitializationMode", IN(PHASE_INITIALIZING))) return fmi2Error;
    if (check_enumerations(instance) != 0 || model_initialize(instance) != 0) return fmi2Error;
    instance->state.tunable_changed = 0;
    instance->phase = PHASE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2Terminate", IN(PHASE_STEPPING))) return fmi2Error;
    instance->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2Reset", ANY_PHASE)) return fmi2Error;
    instance->phase = PHASE_INSTANTIATED;
    start_values(instance);
    return fmi2OK;
}

/* --- get and set --------------------------------------------------------------------------------- */

static const char *const type_names[] = {"Real", "Integer", "Boolean", "Integer", "String"};

/* The variable of vr if it exists and has the type, else NULL after one logged line. */
static const FmuVariable *variable(Instance *instance, const char *call, fmi2ValueReference vr, FmuType type) {
    if (vr >= N_VARIABLES) {
        say(instance, fmi2Error, "%s: value reference %u does not exist (%s has 0..%u)", call, vr, MODEL_NAME,
            (unsigned)N_VARIABLES - 1);
        return NULL;
    }
    const FmuVariable *v = &model_variables[vr];
    /* Enumerations are reached through fmi2Get/SetInteger */
    FmuType as = v->type == FMU_ENUMERATION ? FMU_INTEGER : v->type;
    if (as != type) {
        say(instance, fmi2Error, "%s: value reference %u (%s) is a%s %s, not a%s %s", call, vr, v->name,
            as == FMU_INTEGER ? "n" : "", type_names[v->type], type == FMU_INTEGER ? "n" : "", type_names[type]);
        return NULL;
    }
    return v;
}

static int arguments_ok(Instance *instance, const char *call, const fmi2ValueReference vr[], size_t n,
                        const void *values) {
    if (n && (!vr || !values)) {
        say(instance, fmi2Error, "%s: %zu values but a NULL array", call, n);
        return 0;
    }
    return 1;
}

/* Whether v may be set now: inputs always, tunable parameters before termination, fixed ones only
 * before initialization ends, outputs never (FMI 2.0, section 4.2.4). */
static int settable(Instance *instance, const char *call, fmi2ValueReference vr, const FmuVariable *v) {
    if (v->causality == FMU_OUTPUT) {
        say(instance, fmi2Error, "%s: %s (value reference %u) is an output: it cannot be set", call, v->name, vr);
        return 0;
    }
    if (v->causality == FMU_PARAMETER && !v->tunable && instance->phase == PHASE_STEPPING) {
        say(instance, fmi2Error, "%s: %s (value reference %u) is a fixed parameter: it cannot be set after "
            "initialization", call, v->name, vr);
        return 0;
    }
    return 1;
}

#define GETTER(Name, CType, Type)                                                                        \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, CType value[]) {  \
        Instance *instance = c;                                                                          \
        if (!allowed(instance, "fmi2Get" #Name, ANY_PHASE)) return fmi2Error;                            \
        if (!arguments_ok(instance, "fmi2Get" #Name, vr, n, value)) return fmi2Error;                    \
        const char *values = (const char *)&instance->state.values;                                      \
        for (size_t k = 0; k < n; k++) {                                                                 \
            const FmuVariable *v = variable(instance, "fmi2Get" #Name, vr[k], Type);                     \
            if (!v) return fmi2Error;                                                                    \
            value[k] = *(const CType *)(values + v->offset);                                             \
        }                                                                                                \
        return fmi2OK;                                                                                   \
    }

#define SETTER(Name, CType, Type, Normalise)                                                                   \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const CType value[]) { \
        Instance *instance = c;                                                                                \
        unsigned phases = IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZING) | IN(PHASE_STEPPING);                \
        if (!allowed(instance, "fmi2Set" #Name, phases)) return fmi2Error;                                     \
        if (!arguments_ok(instance, "fmi2Set" #Name, vr, n, value)) return fmi2Error;                          \
        for (size_t k = 0; k < n; k++) { /* all checked before any is set */                                   \
            const FmuVariable *v = variable(instance, "fmi2Set" #Name, vr[k], Type);                           \
            if (!v || !settable(instance, "fmi2Set" #Name, vr[k], v)) return fmi2Error;                        \
        }                                                                                                      \
        char *values = (char *)&instance->state.values;                                                        \
        for (size_t k = 0; k < n; k++) {                                                                       \
            const FmuVariable *v = &model_variables[vr[k]];                                                    \
            *(CType *)(values + v->offset) = Normalise(value[k]);                                              \
            if (v->tunable && instance->phase == PHASE_STEPPING) instance->state.tunable_changed = 1;          \
        }                                                                                                      \
        return fmi2OK;                                                                                         \
    }

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) ? fmi2True : fmi2False)

GETTER(Real, fmi2Real, FMU_REAL)
GETTER(Integer, fmi2Integer, FMU_INTEGER)
GETTER(Boolean, fmi2Boolean, FMU_BOOLEAN)
SETTER(Real, fmi2Real, FMU_REAL, AS_IS)
SETTER(Integer, fmi2Integer, FMU_INTEGER, AS_IS)
SETTER(Boolean, fmi2Boolean, FMU_BOOLEAN, AS_BOOLEAN)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2GetString", ANY_PHASE)) return fmi2Error;
    if (!arguments_ok(instance, "fmi2GetString", vr, n, value)) return fmi2Error;
    const char *values = (const char *)&instance->state.values;
    for (size_t k = 0; k < n; k++) { /* valid until the instance's next call (FMI 2.0, 2.1.7) */
        const FmuVariable *v = variable(instance, "fmi2GetString", vr[k], FMU_STRING);
        if (!v) return fmi2Error;
        value[k] = values + v->offset;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    Instance *instance = c;
    unsigned phases = IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZING) | IN(PHASE_STEPPING);
    if (!allowed(instance, "fmi2SetString", phases)) return fmi2Error;
    if (!arguments_ok(instance, "fmi2SetString", vr, n, value)) return fmi2Error;
    for (size_t k = 0; k < n; k++) { /* all checked before any is set */
        const FmuVariable *v = variable(instance, "fmi2SetString", vr[k], FMU_STRING);
        if (!v || !settable(instance, "fmi2SetString", vr[k], v)) return fmi2Error;
        if (!value[k] || strlen(value[k]) >= v->capacity) {
            say(instance, fmi2Error, "fmi2SetString: %s (value reference %u) takes a text of at most %zu bytes%s",
                v->name, vr[k], v->capacity - 1, value[k] ? "" : ", not NULL");
            return fmi2Error;
        }
    }
    char *values = (char *)&instance->state.values;
    for (size_t k = 0; k < n; k++) {
        const FmuVariable *v = &model_variables[vr[k]];
        memcpy(values + v->offset, value[k], strlen(value[k]) + 1);
        if (v->tunable && instance->phase == PHASE_STEPPING) instance->state.tunable_changed = 1;
    }
    return fmi2OK;
}

/* --- stepping ------------------------------------------------------------------------------------ */

/* The first non-finite Real output, as the Python base reports it; 0 when all are finite. */
static int check_outputs(Instance *instance, fmi2Real time) {
    const char *values = (const char *)&instance->state.values;
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        const FmuVariable *v = &model_variables[vr];
        if (v->causality != FMU_OUTPUT || v->type != FMU_REAL) continue;
        double value = *(const fmi2Real *)(values + v->offset);
        if (!law_isfinite(value)) {
            char text[32];
            return fmu_fail(instance, "output '%s' = %s at t=%.9g s is not finite", v->name, law_repr(value, text),
                            time);
        }
    }
    return 0;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *instance = c;
    (void)no_set_prior;
    if (!allowed(instance, "fmi2DoStep", IN(PHASE_STEPPING))) return fmi2Error;
    FmuState *state = &instance->state;
    if (state->failed) return fmi2Discard; /* the failure was logged when it happened */
    if (state->tunable_changed) {
        state->tunable_changed = 0;
        if (model_parameters_changed(instance, t) != 0) {
            state->failed = 1;
            return fmi2Discard;
        }
    }
    if (model_step(instance, t, h) != 0 || check_outputs(instance, t + h) != 0) {
        state->failed = 1;
        return fmi2Discard;
    }
    state->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2CancelStep", ANY_PHASE)) return fmi2Error;
    say(instance, fmi2Error, "fmi2CancelStep: %s steps synchronously, there is no step to cancel", MODEL_NAME);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Instance *instance = c;
    (void)vr, (void)n, (void)order, (void)value;
    if (!allowed(instance, "fmi2SetRealInputDerivatives", ANY_PHASE)) return fmi2Error;
    say(instance, fmi2Error, "fmi2SetRealInputDerivatives: %s cannot interpolate inputs", MODEL_NAME);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    Instance *instance = c;
    (void)vr, (void)n, (void)order, (void)value;
    if (!allowed(instance, "fmi2GetRealOutputDerivatives", ANY_PHASE)) return fmi2Error;
    say(instance, fmi2Error, "fmi2GetRealOutputDerivatives: %s provides no output derivatives", MODEL_NAME);
    return fmi2Error;
}

static fmi2Status no_status(Instance *instance, const char *call) {
    if (!allowed(instance, call, ANY_PHASE)) return fmi2Error;
    say(instance, fmi2Discard, "%s: %s never returns fmi2Pending, there is no status to ask for", call, MODEL_NAME);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *instance = c;
    if (s == fmi2LastSuccessfulTime && instance && value) {
        *value = instance->state.time;
        return fmi2OK;
    }
    return no_status(instance, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *instance = c;
    if (s == fmi2Terminated && instance && value) { /* the FMU never ends the simulation itself */
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(instance, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return no_status(c, "fmi2GetStringStatus");
}

/* --- FMU state: a copy of the one FmuState struct ---------------------------------------------------- */

static void *allocate(Instance *instance, size_t size) {
    void *memory = instance->callbacks.allocateMemory ? instance->callbacks.allocateMemory(1, size) : calloc(1, size);
    if (!memory) say(instance, fmi2Error, "out of memory for an FMU state of %zu bytes", size);
    return memory;
}

static void release(Instance *instance, void *memory) {
    if (instance->callbacks.freeMemory && instance->callbacks.allocateMemory)
        instance->callbacks.freeMemory(memory);
    else
        free(memory);
}

/* A saved state carries its owner's GUID: a state of another model or build is refused. */
typedef struct {
    char guid[64];
    FmuState state;
} SavedState;

#define STATE_PHASES (IN(PHASE_STEPPING) | IN(PHASE_INITIALIZING) | IN(PHASE_INSTANTIATED) | IN(PHASE_TERMINATED))

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *saved) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2GetFMUstate", STATE_PHASES)) return fmi2Error;
    if (!saved) {
        say(instance, fmi2Error, "fmi2GetFMUstate: NULL state pointer");
        return fmi2Error;
    }
    SavedState *copy = *saved ? *saved : allocate(instance, sizeof *copy); /* a given state is overwritten */
    if (!copy) return fmi2Error;
    snprintf(copy->guid, sizeof copy->guid, "%s", MODEL_GUID);
    copy->state = instance->state;
    *saved = copy;
    return fmi2OK;
}

static int own_state(Instance *instance, const char *call, const SavedState *saved) {
    if (!saved) {
        say(instance, fmi2Error, "%s: NULL state", call);
        return 0;
    }
    if (strcmp(saved->guid, MODEL_GUID) != 0) {
        say(instance, fmi2Error, "%s: the state is not one of this %s (GUID %.40s)", call, MODEL_NAME, saved->guid);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate saved) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2SetFMUstate", STATE_PHASES)) return fmi2Error;
    if (!own_state(instance, "fmi2SetFMUstate", saved)) return fmi2Error;
    instance->state = ((const SavedState *)saved)->state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *saved) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2FreeFMUstate", ANY_PHASE)) return fmi2Error;
    if (saved && *saved) {
        release(instance, *saved);
        *saved = NULL;
    }
    return fmi2OK;
}

/* Serialized: the magic line, the byte size of the SavedState, the SavedState. A state serialized by
 * another build (sources, platform or compiler layout) is refused, by its GUID and its size. */
#define SERIALIZED_HEADER (sizeof SERIALIZED_MAGIC + sizeof(unsigned long))
#define SERIALIZED_SIZE (SERIALIZED_HEADER + sizeof(SavedState))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate saved, size_t *size) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2SerializedFMUstateSize", ANY_PHASE)) return fmi2Error;
    if (!own_state(instance, "fmi2SerializedFMUstateSize", saved)) return fmi2Error;
    if (!size) {
        say(instance, fmi2Error, "fmi2SerializedFMUstateSize: NULL size pointer");
        return fmi2Error;
    }
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate saved, fmi2Byte bytes[], size_t size) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2SerializeFMUstate", ANY_PHASE)) return fmi2Error;
    if (!own_state(instance, "fmi2SerializeFMUstate", saved)) return fmi2Error;
    if (!bytes || size < SERIALIZED_SIZE) {
        say(instance, fmi2Error, "fmi2SerializeFMUstate: a buffer of %zu bytes for a state of %zu", bytes ? size : 0,
            (size_t)SERIALIZED_SIZE);
        return fmi2Error;
    }
    unsigned long length = (unsigned long)sizeof(SavedState);
    memcpy(bytes, SERIALIZED_MAGIC, sizeof SERIALIZED_MAGIC);
    memcpy(bytes + sizeof SERIALIZED_MAGIC, &length, sizeof length);
    memcpy(bytes + SERIALIZED_HEADER, saved, sizeof(SavedState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *saved) {
    Instance *instance = c;
    if (!allowed(instance, "fmi2DeSerializeFMUstate", ANY_PHASE)) return fmi2Error;
    unsigned long length = 0;
    if (bytes && size >= SERIALIZED_HEADER) memcpy(&length, bytes + sizeof SERIALIZED_MAGIC, sizeof length);
    if (!bytes || !saved || size != SERIALIZED_SIZE || memcmp(bytes, SERIALIZED_MAGIC, sizeof SERIALIZED_MAGIC) != 0
        || length != sizeof(SavedState)) {
        say(instance, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes that are not a serialized %s state of this build",
            bytes ? size : 0, MODEL_NAME);
        return fmi2Error;
    }
    SavedState copy;
    memcpy(&copy, bytes + SERIALIZED_HEADER, sizeof copy);
    copy.guid[sizeof copy.guid - 1] = '\0';
    if (!own_state(instance, "fmi2DeSerializeFMUstate", &copy)) return fmi2Error;
    SavedState *state = *saved ? *saved : allocate(instance, sizeof *state);
    if (!state) return fmi2Error;
    *state = copy;
    *saved = state;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t n_unknown,
                                        const fmi2ValueReference known[], size_t n_known, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[]) {
    Instance *instance = c;
    (void)unknown, (void)n_unknown, (void)known, (void)n_known, (void)dv_known, (void)dv_unknown;
    if (!allowed(instance, "fmi2GetDirectionalDerivative", ANY_PHASE)) return fmi2Error;
    say(instance, fmi2Error, "fmi2GetDirectionalDerivative: %s provides no directional derivatives", MODEL_NAME);
    return fmi2Error;
}
