/* The FMI 2.0 co-simulation state machine shared by the project's small C test FMUs.
 *
 * A model file defines, before including this header:
 *   MODEL_GUID         the guid of its modelDescription.xml
 *   NR, NI, NB, NS     how many Real, Integer (Enumerations included), Boolean and String variables
 *   R_KIND, I_KIND, B_KIND, S_KIND
 *                      one character per value reference: 'i' input, 'p' fixed parameter,
 *                      't' tunable parameter, 'o' output (outputs cannot be set)
 *   MODEL_FIELDS       extra members of the instance (may be empty)
 *   MODEL_ON_SET(m, t) optional: called after each successful fmi2Set<t> call ('R', 'I', 'B', 'S')
 * and after including it:
 *   static void model_start(Instance *m);                 start values
 *   static void model_outputs(Instance *m);               outputs from the inputs (initialization)
 *   static fmi2Status model_step(Instance *m, fmi2Real t, fmi2Real h);
 *
 * Written from the FMI 2.0 standard against the standard's own headers (fmi2Functions.h), which fmpy
 * ships; no other FMU framework was used. Every function the standard names is exported: the ones
 * of capabilities the model description does not claim return fmi2Error.
 */
#ifndef FMU_FRAME_H
#define FMU_FRAME_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef MODEL_ON_SET
#define MODEL_ON_SET(m, type) ((void)(m))
#endif

#define STRING_CAPACITY 256
#define AT_LEAST_ONE(n) ((n) > 0 ? (n) : 1)

typedef enum { INSTANTIATED, INITIALIZING, STEPPING, TERMINATED } Phase;

typedef struct {
    fmi2Real r[AT_LEAST_ONE(NR)];
    fmi2Integer i[AT_LEAST_ONE(NI)];
    fmi2Boolean b[AT_LEAST_ONE(NB)];
    char s[AT_LEAST_ONE(NS)][STRING_CAPACITY];
    fmi2CallbackFunctions callbacks;
    char name[128];
    Phase phase;
    fmi2Boolean terminated;     /* fmi2GetBooleanStatus(fmi2Terminated) */
    fmi2Real last_time;         /* fmi2GetRealStatus(fmi2LastSuccessfulTime) */
    MODEL_FIELDS
} Instance;

static void model_start(Instance *m);
static void model_outputs(Instance *m);
static fmi2Status model_step(Instance *m, fmi2Real t, fmi2Real h);

static void say(Instance *m, fmi2Status status, const char *format, ...) {
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    if (m->callbacks.logger)
        m->callbacks.logger(m->callbacks.componentEnvironment, m->name, status,
                            status == fmi2OK ? "logAll" : "logStatusError", "%s", message);
}

/* The faults a test FMU's Enumeration input `fault` asks of fmi2DoStep (items 2, 3, 4: error,
 * fatal, discard): the status to return, logged; fmi2OK for any other item. */
enum { FAULT_NONE = 1, FAULT_ERROR = 2, FAULT_FATAL = 3, FAULT_DISCARD = 4 };

static inline fmi2Status injected_fault(Instance *m, fmi2Integer fault, fmi2Real t) {
    static const char *const names[] = {"", "", "error", "fatal", "discard"};
    static const fmi2Status statuses[] = {fmi2OK, fmi2OK, fmi2Error, fmi2Fatal, fmi2Discard};
    if (fault < FAULT_ERROR || fault > FAULT_DISCARD) return fmi2OK;
    say(m, statuses[fault], "fault = %s at t = %.17g", names[fault], t);
    return statuses[fault];
}

/* A value reference may be set when it exists and its kind allows it in the current phase. */
static fmi2Status settable(Instance *m, const char *kinds, int count, fmi2ValueReference vr, const char *type) {
    if ((int)vr >= count) {
        say(m, fmi2Error, "no %s variable has value reference %u", type, vr);
        return fmi2Error;
    }
    char kind = kinds[vr];
    if (kind == 'o' || (kind == 'p' && m->phase == STEPPING)) {
        say(m, fmi2Error, "%s variable %u cannot be set %s", type, vr,
            kind == 'o' ? "(an output)" : "after initialization (a fixed parameter)");
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status readable(Instance *m, int count, fmi2ValueReference vr, const char *type) {
    if ((int)vr >= count) {
        say(m, fmi2Error, "no %s variable has value reference %u", type, vr);
        return fmi2Error;
    }
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible,
                              fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, MODEL_GUID) != 0 || !callbacks)
        return NULL;
    Instance *m = calloc(1, sizeof *m);
    if (!m)
        return NULL;
    m->callbacks = *callbacks;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "");
    m->phase = INSTANTIATED;
    model_start(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tolerance_defined; (void)tolerance; (void)stop_defined; (void)stop;
    ((Instance *)c)->last_time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Instance *)c)->phase = INITIALIZING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *m = c;
    model_outputs(m);
    m->phase = STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Instance *)c)->phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *m = c;
    fmi2CallbackFunctions callbacks = m->callbacks;
    char name[sizeof m->name];
    memcpy(name, m->name, sizeof name);
    memset(m, 0, sizeof *m);
    m->callbacks = callbacks;
    memcpy(m->name, name, sizeof name);
    m->phase = INSTANTIATED;
    model_start(m);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (readable(m, NR, vr[k], "Real") != fmi2OK) return fmi2Error;
        value[k] = m->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (readable(m, NI, vr[k], "Integer") != fmi2OK) return fmi2Error;
        value[k] = m->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (readable(m, NB, vr[k], "Boolean") != fmi2OK) return fmi2Error;
        value[k] = m->b[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (readable(m, NS, vr[k], "String") != fmi2OK) return fmi2Error;
        value[k] = m->s[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (settable(m, R_KIND, NR, vr[k], "Real") != fmi2OK) return fmi2Error;
        m->r[vr[k]] = value[k];
    }
    MODEL_ON_SET(m, 'R');
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (settable(m, I_KIND, NI, vr[k], "Integer") != fmi2OK) return fmi2Error;
        m->i[vr[k]] = value[k];
    }
    MODEL_ON_SET(m, 'I');
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (settable(m, B_KIND, NB, vr[k], "Boolean") != fmi2OK) return fmi2Error;
        m->b[vr[k]] = value[k] ? fmi2True : fmi2False;
    }
    MODEL_ON_SET(m, 'B');
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    Instance *m = c;
    for (size_t k = 0; k < n; k++) {
        if (settable(m, S_KIND, NS, vr[k], "String") != fmi2OK) return fmi2Error;
        const char *text = value[k] ? value[k] : "";
        if (strlen(text) >= STRING_CAPACITY) {
            say(m, fmi2Error, "String variable %u: %zu characters, at most %d", vr[k], strlen(text),
                STRING_CAPACITY - 1);
            return fmi2Error;
        }
        strcpy(m->s[vr[k]], text);
    }
    MODEL_ON_SET(m, 'S');
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    Instance *m = c;
    (void)no_prior_state;
    if (m->phase != STEPPING) {
        say(m, fmi2Error, "fmi2DoStep outside step mode");
        return fmi2Error;
    }
    if (m->terminated) {
        say(m, fmi2Error, "fmi2DoStep after the simulation terminated at t = %.17g", m->last_time);
        return fmi2Error;
    }
    fmi2Status status = model_step(m, t, h);
    if (status == fmi2OK || status == fmi2Warning)
        m->last_time = t + h;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value) {
    (void)c; (void)kind;
    *value = fmi2OK;
    return fmi2Discard;         /* nothing is asynchronous */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value) {
    if (kind != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Instance *)c)->last_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value) {
    (void)c; (void)kind; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value) {
    if (kind != fmi2Terminated) return fmi2Discard;
    *value = ((Instance *)c)->terminated;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value) {
    (void)c; (void)kind; (void)value;
    return fmi2Discard;
}

/* Capabilities the model descriptions do not claim. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                        fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value; return fmi2Error;
}

#endif
