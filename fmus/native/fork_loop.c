/* The native ForkLoop FMU: controllers/fork_loop.py's law (the reference, with the hydraulics it
 * inverts) in C99, and fmus/fork_loop.py's FMU around it. The plant constants it reads (FORK_PLANT_*)
 * and its fixed settings (FORK_RATE_FILTER_TIME, ...) are generated from PlantParams() and the law's
 * defaults at build time: the FMU cannot set them. */
#include <math.h>

#include "fmu_framework.h"

enum { FORK_LIFT = 1, FORK_LOWER = -1 };

static double load_pressure(double payload_mass) {
    return (FORK_PLANT_CARRIAGE_MASS + payload_mass) * FORK_PLANT_GRAVITY / FORK_PLANT_CYLINDER_AREA;
}

static int use_payload(ModelState *law, double payload_mass, LawError *error) {
    char text[32];
    if (!(payload_mass >= 0.0))
        return law_error(error, "ForkLoop.step: payload_mass must be >= 0 kg, got %s", law_repr(payload_mass, text));
    /* flow_gains */
    double pressure = load_pressure(payload_mass);
    double empty = load_pressure(0.0);
    double g_lift = PY_MAX(FORK_PLANT_LIFT_SPEED_MAX * sqrt(PY_MAX(FORK_PLANT_SUPPLY_PRESSURE - pressure, 0.0)
                                                            / (FORK_PLANT_SUPPLY_PRESSURE - empty)),
                           1e-9);
    double g_lower = FORK_PLANT_LOWER_SPEED_MAX * sqrt(pressure / empty);
    double lower_open_max = PY_MIN(1.0, FORK_PLANT_LOWER_SPEED_LIMIT / g_lower);
    double droop = FORK_PLANT_CYLINDER_LEAKAGE * pressure;
    law->payload = payload_mass;
    law->g_lift = g_lift, law->g_lower = g_lower;
    law->droop_ff = law->gravity_ff ? droop : 0.0;
    return pid_set_limits(&law->pid, -g_lower * lower_open_max - law->droop_ff, g_lift - law->droop_ff, error);
}

static int check_non_negative(const char *name, double value, LawError *error) {
    char text[32];
    if (law_isfinite(value) && value >= 0) return 0;
    return law_parameter_error(error, name, law_repr(value, text), "a finite value >= 0");
}

int model_initialize(Instance *instance) {
    const ModelValues *v = &instance->state.values;
    ModelState *law = &instance->state.model;
    LawError error;
    const char *names[6] = {"kp_up", "ki_up", "kd_up", "kp_down", "ki_down", "kd_down"};
    double gains[6] = {v->kp_up, v->ki_up, v->kd_up, v->kp_down, v->ki_down, v->kd_down};
    for (int k = 0; k < 6; k++)
        if (check_non_negative(names[k], gains[k], &error)) return fmu_fail(instance, "%s", error.text);
    for (int k = 0; k < 3; k++) law->gains_up[k] = gains[k], law->gains_down[k] = gains[3 + k];
    law->dead_zone_jump = v->dead_zone_compensation ? FORK_DEAD_ZONE : 0.0;
    law->gravity_ff = v->gravity_ff != 0;
    law->rate_ff = v->rate_ff != 0;
    if (pid_init(&law->pid, gains[0], gains[1], gains[2], -INFINITY, INFINITY, v->antiwindup - 1, 0, 0.0,
                 PID_DEFAULT_DERIVATIVE_FILTER, 0, &error))
        return fmu_fail(instance, "%s", error.text);
    /* reset() */
    pid_reset(&law->pid);
    if (pid_set_gains(&law->pid, gains[0], gains[1], gains[2], &error)) return fmu_fail(instance, "%s", error.text);
    law->direction = FORK_LIFT;
    law->payload = NAN;
    law->ref_prev = 0.0, law->ref_rate = 0.0, law->started = 0;
    law->velocity_demand = 0.0, law->opening = 0.0, law->valve_cmd = 0.0;
    return 0;
}

int model_parameters_changed(Instance *instance, fmi2Real t) {
    (void)instance, (void)t; /* no tunable parameters */
    return 0;
}

/* _through_dead_zone */
static double through_dead_zone(const ModelState *law, double opening) {
    if (opening == 0.0) return 0.0;
    double jump = law->dead_zone_jump;
    return copysign(jump + (1.0 - jump) * fabs(opening), opening);
}

/* ForkLoop.step */
static int law_step(ModelState *law, double height_ref, double height, double payload_mass, double dt, double *out,
                    LawError *error) {
    char text[32];
    if (!(dt > 0.0)) return law_error(error, "ForkLoop.step: dt must be > 0 s, got %s", law_repr(dt, text));
    if (payload_mass != law->payload && use_payload(law, payload_mass, error)) return -1;
    double ref = PY_MIN(PY_MAX(height_ref, FORK_PLANT_FORK_HEIGHT_MIN), FORK_PLANT_FORK_HEIGHT_MAX);
    if (law->started) {
        double tf = FORK_RATE_FILTER_TIME;
        law->ref_rate = (tf * law->ref_rate + (ref - law->ref_prev)) / (tf + dt);
    }
    law->ref_prev = ref;
    law->started = 1;

    double err = ref - height;
    int direction = err > FORK_SWITCH_BAND ? FORK_LIFT : (err < -FORK_SWITCH_BAND ? FORK_LOWER : law->direction);
    if (direction != law->direction) {
        const double *gains = direction == FORK_LIFT ? law->gains_up : law->gains_down;
        if (pid_set_gains(&law->pid, gains[0], gains[1], gains[2], error)) return -1;
        law->direction = direction;
    }

    double ff = law->rate_ff ? law->ref_rate : 0.0;
    double velocity;
    if (pid_step(&law->pid, ref, height, ff, dt, &velocity, error)) return -1;
    double valve_velocity = velocity + law->droop_ff;
    double opening = valve_velocity / (valve_velocity >= 0.0 ? law->g_lift : law->g_lower);
    opening = PY_MIN(PY_MAX(opening, -1.0), 1.0);
    law->velocity_demand = velocity;
    law->opening = opening;
    law->valve_cmd = through_dead_zone(law, opening);
    *out = law->valve_cmd;
    return 0;
}

int model_step(Instance *instance, fmi2Real t, fmi2Real h) {
    ModelValues *v = &instance->state.values;
    LawError error;
    double valve;
    if (law_step(&instance->state.model, v->height_ref, v->height, v->payload_mass, h, &valve, &error))
        return fmu_fail_step(instance, t, &error);
    v->valve_cmd = valve;
    v->height_error = v->height_ref - v->height;
    return 0;
}
