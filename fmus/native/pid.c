/* The native PID FMU: controllers/pid.py's law (pid_law.c) and fmus/pid.py's FMU around it. */
#include "fmu_framework.h"

int model_initialize(Instance *instance) {
    const ModelValues *v = &instance->state.values;
    LawError error;
    /* `tracking_time or None`; the Enumerations are 1-based items of ANTIWINDUP_SCHEMES, DERIVATIVE_INPUTS */
    if (pid_init(&instance->state.model.pid, v->kp, v->ki, v->kd, v->u_min, v->u_max, v->antiwindup - 1,
                 v->tracking_time != 0.0, v->tracking_time, v->derivative_filter,
                 v->derivative_on == ITEM_DERIVATIVE_ON_ERROR, &error))
        return fmu_fail(instance, "%s", error.text);
    return 0;
}

int model_parameters_changed(Instance *instance, fmi2Real t) {
    const ModelValues *v = &instance->state.values;
    LawError error;
    if (pid_set_gains(&instance->state.model.pid, v->kp, v->ki, v->kd, &error)) return fmu_fail_step(instance, t, &error);
    return 0;
}

int model_step(Instance *instance, fmi2Real t, fmi2Real h) {
    ModelValues *v = &instance->state.values;
    PidLaw *law = &instance->state.model.pid;
    LawError error;
    double u;
    if (pid_step(law, v->ref, v->meas, v->ff, h, &u, &error)) return fmu_fail_step(instance, t, &error);
    v->u = u;
    v->u_unsat = law->u_unsat;
    v->i_term = law->i_term;
    v->saturated = law->saturated ? fmi2True : fmi2False;
    return 0;
}
