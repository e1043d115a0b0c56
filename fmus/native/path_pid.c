/* The native PathPID FMU: controllers/path_pid.py's PathPIDTracker (two pid_law.c PIDs on the path errors)
 * and fmus/path_pid.py's FMU around it. Each expression keeps Python's evaluation order. */
#include <math.h>
#include <stdio.h>

#include "fmu_framework.h"

/* PathPIDSettings.validate, in its order */
static int validate(const ModelValues *v, LawError *error) {
    const char *gains[] = {"lateral_kp", "lateral_ki", "lateral_kd", "heading_kp", "heading_ki", "heading_kd"};
    const double gain_values[] = {v->lateral_kp, v->lateral_ki, v->lateral_kd, v->heading_kp, v->heading_ki,
                                  v->heading_kd};
    const char *positive[] = {"goal_tolerance", "stop_speed", "stop_time", "derivative_filter"};
    const double positive_values[] = {v->goal_tolerance, v->stop_speed, v->stop_time, v->derivative_filter};
    const char *plant_or_none[] = {"steer_angle_max"};
    const double plant_or_none_values[] = {v->steer_angle_max};
    if (tracker_check_finite(gains, gain_values, 6, 0, "a finite gain >= 0", error)
        || tracker_check_finite(positive, positive_values, 4, 1, NULL, error)
        || tracker_check_positive_or_none(plant_or_none, plant_or_none_values, 1, error))
        return -1;
    return 0;
}

int model_initialize(Instance *instance) {
    ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    LawError error;
    /* PID(kp, ki, kd, antiwindup="conditional", derivative_on="error", derivative_filter), no limits */
    if (validate(v, &error) || TRACKER_CORE_INIT(&m->core, v, &error)
        || pid_init(&m->lateral, v->lateral_kp, v->lateral_ki, v->lateral_kd, -INFINITY, INFINITY, PID_CONDITIONAL, 0,
                    0.0, v->derivative_filter, 1, &error)
        || pid_init(&m->heading, v->heading_kp, v->heading_ki, v->heading_kd, -INFINITY, INFINITY, PID_CONDITIONAL, 0,
                    0.0, v->derivative_filter, 1, &error))
        return fmu_fail(instance, "%s", error.text);
    m->core.held_steer_set = 1, m->core.held_steer = 0.0; /* straight ahead until the first command, as PathPIDTracker */
    return 0;
}

int model_parameters_changed(Instance *instance, fmi2Real t) {
    (void)instance, (void)t; /* no tunable parameters */
    return 0;
}

int model_step(Instance *instance, fmi2Real t, fmi2Real h) {
    ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    LawError error;
    Tracking track = TRACKER_TRACK(&m->core, v);
    TRACKER_REPORT(v, track);
    if (track.done) {
        TRACKER_STOPPED(v, track);
        return 0;
    }
    double L = TRACKER_PLANT_WHEELBASE;
    int sigma = track.sigma;
    double steer_ff = v->use_feedforward ? -atan(sigma * L * track.projection.curvature) : 0.0;
    double lateral, heading; /* PID.step(ref = e, meas = 0) acts on +e */
    if (pid_step(&m->lateral, track.e_y, 0.0, 0.0, h, &lateral, &error)
        || pid_step(&m->heading, track.e_theta, 0.0, 0.0, h, &heading, &error))
        return fmu_fail_step(instance, t, &error);
    double steer = steer_ff + lateral + sigma * heading;
    double limit = PY_MIN(m->core.steer_angle_max, path_steer_bound(&m->core.path, v->v, L));
    double steer_ref = PY_MAX(-limit, PY_MIN(limit, steer));
    m->core.held_steer = steer_ref;
    v->steer_ref = steer_ref;
    v->speed_ref = path_speed_command(&m->core.path, &track.projection, v->speed_lookahead + fabs(v->v) * h, v->stop_time);
    v->steer_ff = steer_ff;
    v->done = fmi2False;
    return 0;
}
