/* The FMI 2.0 co-simulation framework shared by every native forklift-cosim FMU.
 *
 * One state machine, get/set, state save/restore and logging for all models, in the shape of the
 * Modelica Reference-FMUs. Nothing but libm and the FMI 2.0 headers is used. Written from the
 * FMI 2.0.1 standard.
 *
 * THE API FOR A MODEL (stable: the ported laws and the plant are written against it)
 *   1. The variable table is the Python FMU's (forklift_cosim.fmus.<module>, fmus/base.py's Var), declared
 *      once there. fmus/native_build.py generates from it model_variables.h with
 *        - ModelValues: one member per variable, named as in Python, in value-reference order
 *          (fmi2Real for Real, fmi2Integer for Integer and Enumeration (1-based items, ITEM_<VAR>_<ITEM>),
 *          fmi2Boolean for Boolean, char[capacity] for String: a value, never a pointer, so a copy of the
 *          state is the state); the framework keeps it at instance->state.values;
 *        - VR_<name>, N_VARIABLES, MODEL_NAME, MODEL_GUID, MODEL_DEFAULT_STEP (the Python step_size);
 *        - the constants the model's NativeSpec.constants() returns, as #defines (numbers; a sequence
 *          becomes NAME {a, b, ...} and NAME_LEN), for values the Python law takes from its own
 *          declarations (defaults, PlantParams()): read in C, never typed twice;
 *        - #include "<law>.h", which defines ModelState.
 *   2. ModelState (in fmus/native/<law>.h): every bit of the law's internal state, plain values only (no
 *      pointers: fmi2GetFMUstate copies it with `=`, fmi2SerializeFMUstate with memcpy). The framework
 *      keeps it at instance->state.model.
 *   3. Three functions (fmus/native/<law>.c): model_initialize, model_parameters_changed, model_step
 *      (below). They read parameters and inputs from instance->state.values and write its outputs;
 *      failures go through fmu_fail / fmu_fail_step, worded as the Python twin words them.
 *   4. A NativeSpec row in fmus/native_build.py (model name, Python module, law file, further sources,
 *      constants) makes the builder build it instead of the Python FMU.
 * The framework checks before the model sees anything: phases, value references, types, causality
 * (outputs are never set, fixed parameters not after initialization), Enumeration ranges; after each
 * step, that every Real output is finite (the Python base's check). A failed step is fmi2Discard and
 * the instance stays failed, as the Python twin.
 */
#ifndef FMU_FRAMEWORK_H
#define FMU_FRAMEWORK_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "law_support.h"

typedef enum { FMU_REAL, FMU_INTEGER, FMU_BOOLEAN, FMU_ENUMERATION, FMU_STRING } FmuType;
typedef enum { FMU_PARAMETER, FMU_INPUT, FMU_OUTPUT } FmuCausality;

/* One row of the generated variable table (index = value reference). */
typedef struct {
    const char *name;
    FmuType type;
    FmuCausality causality;
    int tunable;          /* a parameter that may be set during simulation */
    size_t offset;        /* of the value in ModelValues */
    double start;         /* the FMI start value (an Enumeration's item value, a Boolean's 0/1) */
    const char *items;    /* an Enumeration's items for messages: "none (1), conditional (2), ..." */
    int n_items;          /* an Enumeration's number of items (values 1..n_items) */
    const char *start_string; /* a String's start value (NULL for the other types) */
    size_t capacity;      /* a String's buffer in ModelValues (char[capacity]): its longest value + 1 */
} FmuVariable;

#include "model_variables.h" /* generated: ModelValues, ModelState (via the model's header), the table */

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZING, PHASE_STEPPING, PHASE_TERMINATED } FmuPhase;

/* Everything fmi2GetFMUstate saves, in one plain struct: the FMU state is a copy of it. */
typedef struct {
    fmi2Real time;          /* the end of the last successful step */
    int failed;             /* a step failed: later steps are discarded (the Python base's _failed) */
    int tunable_changed;    /* a tunable parameter was set since the last step */
    ModelValues values;
    ModelState model;
} FmuState;

typedef struct {
    FmuState state;
    FmuPhase phase;
    fmi2CallbackFunctions callbacks;
    int logging_on;
    char name[128];
} Instance;

/* --- what each model implements (the law's port; see the model's .c file) ----------------------- */
/* Call order: fmi2ExitInitializationMode -> model_initialize once (and again after fmi2Reset); each
 * fmi2DoStep -> model_parameters_changed (only if a tunable parameter was set) -> model_step. */

/* Exit of initialization mode: check the parameters in instance->state.values and build the law in
 * instance->state.model. On a bad parameter call fmu_fail() and return -1; 0 when ready. */
int model_initialize(Instance *instance);

/* A tunable parameter was set since the last step (called before the step); -1 after fmu_fail(). */
int model_parameters_changed(Instance *instance, fmi2Real t);

/* One communication step from t to t + h: read the inputs and write the outputs in
 * instance->state.values. -1 after fmu_fail(), 0 otherwise. */
int model_step(Instance *instance, fmi2Real t, fmi2Real h);

/* --- what the framework gives the models -------------------------------------------------------- */

/* Log an error naming the model and instance (as the Python base does) and return -1. */
int fmu_fail(Instance *instance, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* A law's failure during a step, worded as the Python base words it:
 * "<Model> '<instance>' at t=<t> s: <ParameterError>" or "... s: step failed: ValueError: <text>"; -1. */
int fmu_fail_step(Instance *instance, double t, const LawError *error);

#endif
