/* The FMI 2.0 co-simulation framework shared by every native forklift-cosim FMU.
 *
 * One state machine, get/set, state save/restore and logging for all models, in the shape of the
 * Modelica Reference-FMUs: each model supplies
 *   - model_variables.h, GENERATED at build time from the model's Python variable table
 *     (forklift_cosim.fmus.<module>, fmus/base.py's Var): the ModelValues struct (one member per
 *     variable, in value-reference order), the variable table, MODEL_NAME, MODEL_GUID, and the
 *     constants the model takes from the Python declarations;
 *   - its own header, named by model_variables.h, defining ModelState: the law's internal state;
 *   - the three functions below.
 * Nothing but libm and the FMI 2.0 headers is used. Written from the FMI 2.0.1 standard.
 */
#ifndef FMU_FRAMEWORK_H
#define FMU_FRAMEWORK_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "law_support.h"

typedef enum { FMU_REAL, FMU_INTEGER, FMU_BOOLEAN, FMU_ENUMERATION } FmuType;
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
