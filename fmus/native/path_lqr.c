/* The native PathLQR FMU: controllers/path_lqr.py's PathLQRTracker and fmus/path_lqr.py's FMU around it.
 * The gains are designed at build time by PathLQRTracker itself (gain_schedules.h, scipy's DARE or CARE);
 * design settings other than those a shipped schedule holds for are refused with the parameter's name.
 * Each expression keeps Python's evaluation order. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_framework.h"
#include "gain_schedule.h"
#include "gain_schedules.h" /* generated: gain_schedules[], DESIGN_* */

/* The design settings' values the shipped schedules hold for; the variant picks a table. */
static int pick_schedule(Instance *instance, LawError *error) {
    const ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    const char *names[] = {"lateral_error_max", "heading_error_max", "integral_max", "steer_max", "steer_rate_max",
                           "steer_time_constant"};
    const double given[] = {v->lateral_error_max, v->heading_error_max, v->integral_max, v->steer_max,
                            v->steer_rate_max, v->steer_time_constant};
    const double designed[] = {DESIGN_LATERAL_ERROR_MAX, DESIGN_HEADING_ERROR_MAX, DESIGN_INTEGRAL_MAX,
                               DESIGN_STEER_MAX, DESIGN_STEER_RATE_MAX, DESIGN_STEER_TIME_CONSTANT};
    char text[32], value[32], allowed[300];
    for (int k = 0; k < 6; k++) {
        if (given[k] == designed[k] || (k == 2 && !v->use_integral)) continue; /* no integral: no weight on it */
        snprintf(allowed, sizeof allowed, "%s in the native FMU (its gain schedules are designed at build time; "
                 "`build --kind python` designs any)", law_repr(designed[k], text));
        return law_parameter_error(error, names[k], law_repr(given[k], value), allowed);
    }
    if (v->wheelbase != 0.0 && v->wheelbase != TRACKER_PLANT_WHEELBASE) {
        snprintf(allowed, sizeof allowed, "0 (the plant's, %s m) in the native FMU (its gain schedules are designed "
                 "at build time; `build --kind python` designs any)", law_repr(TRACKER_PLANT_WHEELBASE, text));
        return law_parameter_error(error, "wheelbase", law_repr(v->wheelbase, value), allowed);
    }
    /* Every design combination is shipped at the first sample time (native_trackers._variants): what is not found
     * is a sample time this design is not shipped at. */
    int dynamic = v->model == ITEM_MODEL_DYNAMIC, continuous = v->gain_design == ITEM_GAIN_DESIGN_CONTINUOUS;
    int integral = v->use_integral != fmi2False;
    char shipped[200] = "";
    for (int k = 0; k < SCHEDULE_COUNT; k++) {
        const GainScheduleVariant *s = &gain_schedules[k];
        if (s->dynamic != dynamic || s->use_integral != integral || s->continuous != continuous) continue;
        if (s->sample_time == v->sample_time) {
            m->schedule = k;
            return 0;
        }
        snprintf(shipped + strlen(shipped), sizeof shipped - strlen(shipped), "%s%s", shipped[0] ? ", " : "",
                 law_repr(s->sample_time, text));
    }
    snprintf(allowed, sizeof allowed, "%s s for this design in the native FMU (its gain schedules are designed at "
             "build time; `build --kind python` designs any)", shipped);
    return law_parameter_error(error, "sample_time", law_repr(v->sample_time, value), allowed);
}

/* PathLQRSettings.validate (the Enumerations are checked by the framework), then GainSchedule's grid check */
static int validate(const ModelValues *v, LawError *error) {
    char text[32], grid[200] = "[", allowed[96];
    if (!(law_isfinite(v->fixed_payload_mass) && v->fixed_payload_mass >= 0.0))
        return law_parameter_error(error, "fixed_payload_mass", law_repr(v->fixed_payload_mass, text),
                                   "a finite mass >= 0 kg");
    const char *allowances[] = {"lateral_error_max", "heading_error_max", "integral_max"};
    const double allowance_values[] = {v->lateral_error_max, v->heading_error_max, v->integral_max};
    for (int k = 0; k < 3; k++) /* math.inf is no penalty */
        if (!(allowance_values[k] > 0.0))
            return law_parameter_error(error, allowances[k], law_repr(allowance_values[k], text),
                                       "a value > 0 (math.inf for no penalty)");
    const char *positive[] = {"steer_max", "steer_rate_max", "integral_steer_limit", "approach_angle_max",
                              "sample_time", "speed_floor", "goal_tolerance", "stop_speed", "stop_time"};
    const double positive_values[] = {v->steer_max, v->steer_rate_max, v->integral_steer_limit, v->approach_angle_max,
                                      v->sample_time, v->speed_floor, v->goal_tolerance, v->stop_speed, v->stop_time};
    const char *non_negative[] = {"steer_time_constant", "speed_lookahead"};
    const double non_negative_values[] = {v->steer_time_constant, v->speed_lookahead};
    const char *plant_or_none[] = {"wheelbase", "steer_angle_max"};
    const double plant_or_none_values[] = {v->wheelbase, v->steer_angle_max};
    if (tracker_check_finite(positive, positive_values, 9, 1, NULL, error)
        || tracker_check_finite(non_negative, non_negative_values, 2, 0, NULL, error)
        || tracker_check_positive_or_none(plant_or_none, plant_or_none_values, 2, error))
        return -1;
    if (v->steer_share_max != 0.0 && !(0.0 < v->steer_share_max && v->steer_share_max <= 1.0))
        return law_parameter_error(error, "steer_share_max", law_repr(v->steer_share_max, text),
                                   "None or a fraction in (0, 1]");
    const GainSchedule *s = &gain_schedules[0].schedule;
    int too_slow = 0;
    for (int k = 0; k < s->n_reverse + s->n_forward; k++) {
        double speed = k < s->n_reverse ? s->reverse_speeds[k] : s->forward_speeds[k - s->n_reverse];
        too_slow |= fabs(speed) < v->speed_floor;
        snprintf(grid + strlen(grid), sizeof grid - strlen(grid), "%s%s", k ? ", " : "", law_repr(speed, text));
    }
    if (!too_slow) return 0;
    snprintf(grid + strlen(grid), sizeof grid - strlen(grid), "]");
    snprintf(allowed, sizeof allowed, "speeds with |v| >= speed_floor = %g m/s", v->speed_floor);
    return law_parameter_error(error, "speeds", grid, allowed);
}

int model_initialize(Instance *instance) {
    ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    LawError error;
    if (validate(v, &error) || TRACKER_CORE_INIT(&m->core, v, &error)
        || pick_schedule(instance, &error))
        return fmu_fail(instance, "%s", error.text);
    m->wheelbase = v->wheelbase != 0.0 ? v->wheelbase : TRACKER_PLANT_WHEELBASE;
    m->dynamic = v->model == ITEM_MODEL_DYNAMIC;
    m->lag = v->steer_time_constant > 0.0;
    m->integral = 0.0;
    m->held_ff_set = 0;
    return 0;
}

int model_parameters_changed(Instance *instance, fmi2Real t) {
    (void)instance, (void)t; /* no tunable parameters */
    return 0;
}

/* SteadyTurn: rows 1 and 3 of dynamic_error_model(v, plant, payload) (no steer lag, fork height 0) */
typedef struct {
    double v, a12, a13, b1, a32, a33, b3;
} SteadyTurn;

static int steady_turn(SteadyTurn *turn, double v, double payload_mass, LawError *error) {
    char text[32];
    if (!(law_isfinite(v) && v != 0.0))
        return law_parameter_error(error, "v", law_repr(v, text),
                                   "a finite, non-zero speed (B's steering column vanishes at v = 0)");
    if (!(law_isfinite(payload_mass) && payload_mass >= 0.0))
        return law_parameter_error(error, "payload_mass", law_repr(payload_mass, text), "a finite value >= 0 kg");
    double L = TRACKER_PLANT_WHEELBASE;
    double a = tracker_plant_cg_x(payload_mass);
    double b = L - a;
    double mass = tracker_plant_mass_total(payload_mass);
    double inertia = tracker_plant_yaw_inertia(payload_mass);
    double c_f, c_r;
    tracker_plant_cornering_stiffness(payload_mass, &c_f, &c_r);
    double inv_speed = 1.0 / fabs(v);
    /* the tyre-force rows' entries 2..4 over [e_y, de_y, e_theta, de_theta, delta] */
    double front[3] = {inv_speed * (c_f * v), inv_speed * 0.0, inv_speed * 0.0};
    double rear[3] = {inv_speed * (c_r * v), inv_speed * (c_r * L), inv_speed * (c_r * v)};
    double yaw[3], lateral[3];
    for (int k = 0; k < 3; k++) {
        yaw[k] = (a * front[k] - b * rear[k]) / inertia;
        lateral[k] = (front[k] + rear[k]) / mass + a * yaw[k];
    }
    turn->v = v;
    turn->a12 = lateral[0], turn->a13 = lateral[1], turn->b1 = lateral[2];
    turn->a32 = yaw[0], turn->a33 = yaw[1], turn->b3 = yaw[2];
    return 0;
}

static void steady_cornering(const SteadyTurn *t, double yaw_rate, double *delta, double *theta) {
    double r1 = (t->v - t->a13) * yaw_rate;
    double r3 = -t->a33 * yaw_rate;
    double det = t->a12 * t->b3 - t->b1 * t->a32;
    *delta = (t->a12 * r3 - t->a32 * r1) / det;
    *theta = (r1 * t->b3 - t->b1 * r3) / det;
}

static void steady_slip(const SteadyTurn *t, double delta, double *lateral_velocity, double *yaw_rate) {
    double m12 = t->a13 - t->v;
    double r1 = -t->b1 * delta, r3 = -t->b3 * delta;
    double det = t->a12 * t->a33 - m12 * t->a32;
    double theta = (r1 * t->a33 - m12 * r3) / det;
    *lateral_velocity = -t->v * theta;
    *yaw_rate = (t->a12 * r3 - t->a32 * r1) / det;
}

/* _gain_point's speed and payload */
static void gain_point(const ModelValues *v, double speed, int sigma, double payload_mass, double *gain_speed,
                       double *gain_payload) {
    *gain_speed = fabs(speed) >= v->speed_floor ? speed : sigma * v->speed_floor;
    *gain_payload = payload_mass;
    if (v->gain_design == ITEM_GAIN_DESIGN_FIXED_FORWARD)
        *gain_speed = fabs(*gain_speed);
    else if (v->gain_design == ITEM_GAIN_DESIGN_FIXED_PAYLOAD)
        *gain_payload = v->fixed_payload_mass;
}

/* The steer command of PathLQRTracker.step past its projection (the feedforward, the feedback, the rate
 * limit, the conditional integration); *steer_ff and the held values are updated. */
static int steer_command(Instance *instance, const Projection *proj, double e_theta, double dt, double *steer_ff_out,
                         double *steer_ref_out, LawError *error) {
    const ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    const GainSchedule *schedule = &gain_schedules[m->schedule].schedule;
    int sigma = proj->direction;
    double e_y = proj->e_y, speed = v->v, steer_angle = v->steer_angle, payload = v->payload_mass;
    double limit = m->core.steer_angle_max, L = m->wheelbase, steer_ff = 0.0, theta_ref = 0.0;
    int slip_model = m->dynamic && fabs(speed) >= v->speed_floor, n = schedule->n_gains, have_turn = 0;
    double K[GAIN_SCHEDULE_MAX_GAINS], gain_speed, gain_payload;
    SteadyTurn turn;
    gain_point(v, speed, sigma, payload, &gain_speed, &gain_payload);
    gain_schedule_values(schedule, v->speed_floor, gain_speed, gain_payload, K);
    if (v->use_feedforward) {
        double kappa_ahead = path_curvature_at(&m->core.path, proj->s + fabs(speed) * v->steer_time_constant, proj->segment);
        steer_ff = -atan(sigma * L * kappa_ahead);
        if (slip_model) {
            double delta_linear;
            if (steady_turn(&turn, speed, payload, error)) return -1;
            have_turn = 1;
            steady_cornering(&turn, kappa_ahead * fabs(speed), &delta_linear, &theta_ref);
            steer_ff += delta_linear + sigma * L * kappa_ahead;
        }
    }
    int use_integral = v->use_integral != fmi2False;
    double k_command = K[n - 1];
    double k_steer = k_command + (m->lag ? K[use_integral ? n - 3 : n - 2] : 0.0);
    double k_heading = m->dynamic ? K[2] : K[1];
    double approach_bound = v->approach_angle_max * fabs(k_heading / K[0]);
    double e_y_bound = approach_bound;
    if (v->steer_share_max != 0.0)
        e_y_bound = PY_MIN(e_y_bound, v->steer_share_max * limit * fabs(k_steer / K[0]));
    double e_y_feedback = PY_MAX(-e_y_bound, PY_MIN(e_y_bound, e_y)), feedback, k_integral = 0.0;
    int k;
    if (m->dynamic) {
        double lateral_velocity = 0.0, yaw_rate = -speed * tan(steer_angle) / L;
        if (slip_model) {
            double r_linear;
            if (!have_turn && steady_turn(&turn, speed, payload, error)) return -1;
            steady_slip(&turn, steer_angle, &lateral_velocity, &r_linear);
            yaw_rate += r_linear + speed * steer_angle / L;
        }
        double e_y_rate = speed * sin(e_theta) + lateral_velocity * cos(e_theta);
        double e_theta_rate = yaw_rate - proj->curvature * sigma * speed;
        feedback = (K[0] * e_y_feedback + K[1] * e_y_rate + K[2] * (e_theta - theta_ref) + K[3] * e_theta_rate);
        k = 4;
    } else {
        feedback = K[0] * e_y_feedback + K[1] * e_theta;
        k = 2;
    }
    if (m->lag) feedback += K[k++] * (steer_angle - steer_ff);
    if (use_integral) {
        k_integral = K[k];
        feedback += k_integral * m->integral;
    }
    double command_deviation = m->core.held_steer - (m->held_ff_set ? m->held_ff : steer_ff);
    feedback += k_command * command_deviation;
    double rate = PY_MAX(-v->steer_rate_max, PY_MIN(v->steer_rate_max, -feedback));
    double steer = steer_ff + command_deviation + rate * dt;
    double bound = PY_MIN(limit, path_steer_bound(&m->core.path, speed, L));
    double steer_ref = PY_MAX(-bound, PY_MIN(bound, steer));
    if (use_integral && rate == -feedback && steer_ref == steer && fabs(e_y) <= approach_bound) {
        bound = v->integral_steer_limit * fabs(k_steer) / PY_MAX(fabs(k_integral), 1e-9);
        m->integral = PY_MAX(-bound, PY_MIN(bound, m->integral + e_y * dt));
    }
    m->core.held_steer = steer_ref, m->held_ff = steer_ff, m->held_ff_set = 1;
    *steer_ff_out = steer_ff, *steer_ref_out = steer_ref;
    return 0;
}

int model_step(Instance *instance, fmi2Real t, fmi2Real h) {
    ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    LawError error;
    Tracking track = TRACKER_TRACK(&m->core, v);
    if (track.crossed) m->integral = 0.0; /* past a cusp, a fresh integral */
    TRACKER_REPORT(v, track);
    v->integral = m->integral;
    if (track.done) {
        TRACKER_STOPPED(v, track);
        v->gain_speed = 0.0;
        return 0;
    }
    double steer_ff, steer_ref, gain_speed, gain_payload;
    if (steer_command(instance, &track.projection, track.e_theta, h, &steer_ff, &steer_ref, &error))
        return fmu_fail_step(instance, t, &error);
    gain_point(v, v->v, track.sigma, v->payload_mass, &gain_speed, &gain_payload);
    double speed_ref = path_speed_command(&m->core.path, &track.projection,
                                          v->speed_lookahead + fabs(v->v) * v->sample_time, v->stop_time);
    if (fabs(track.e_theta) > v->heading_error_max) /* joining: no faster than the axis can swing the tail safely */
        speed_ref = path_join_speed_command(&m->core.path, speed_ref, v->v, steer_ref, m->wheelbase, v->steer_rate_max);
    v->steer_ref = steer_ref, v->speed_ref = speed_ref, v->steer_ff = steer_ff, v->integral = m->integral;
    v->gain_speed = gain_speed;
    v->done = fmi2False;
    return 0;
}
