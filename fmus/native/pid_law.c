/* controllers/pid.py in C99 (pid_law.h). Each expression keeps Python's evaluation order. */
#include "pid_law.h"

#include <math.h>
#include <stdio.h>

static int check_gain(const char *name, double value, LawError *error) {
    char text[32];
    if (law_isfinite(value) && value >= 0) return 0;
    return law_parameter_error(error, name, law_repr(value, text), "a finite value >= 0");
}

/* _check_limits */
static int check_limits(double u_min, double u_max, int allow_equal, LawError *error) {
    char text[32], allowed[96];
    if (u_min < u_max || (allow_equal && u_min == u_max)) return 0;
    if (u_min != u_min) return law_parameter_error(error, "u_min", "nan", "a number (may be infinite)");
    if (u_max != u_max) return law_parameter_error(error, "u_max", "nan", "a number (may be infinite)");
    snprintf(allowed, sizeof allowed, "%s u_max = %s", allow_equal ? "<=" : "<", law_repr(u_max, text));
    return law_parameter_error(error, "u_min", law_repr(u_min, text), allowed);
}

/* _apply_gains */
static int apply_gains(PidLaw *pid, double kp, double ki, double kd, int tracking_time_given, double tracking_time,
                       double derivative_filter, LawError *error) {
    char text[32];
    if (check_gain("kp", kp, error) || check_gain("ki", ki, error) || check_gain("kd", kd, error)) return -1;
    if (tracking_time_given && !(tracking_time > 0 && law_isfinite(tracking_time)))
        return law_parameter_error(error, "tracking_time", law_repr(tracking_time, text), "None or a finite value > 0");
    if (!(law_isfinite(derivative_filter) && derivative_filter > 0))
        return law_parameter_error(error, "derivative_filter", law_repr(derivative_filter, text), "a finite value > 0");
    pid->kp = kp, pid->ki = ki, pid->kd = kd;
    pid->derivative_filter = derivative_filter;
    pid->tracking_time_given = tracking_time_given;
    pid->tracking_time_setting = tracking_time;
    pid->filter_time = kd / ((kp > 0 ? kp : 1.0) * derivative_filter);
    if (tracking_time_given)
        pid->tracking_time = tracking_time;
    else if (ki == 0)
        pid->tracking_time = INFINITY;
    else if (kd > 0)
        pid->tracking_time = sqrt(kd / ki);
    else
        pid->tracking_time = kp / ki;
    return 0;
}

void pid_reset(PidLaw *pid) {
    pid->integral = pid->rate = pid->prev_input = pid->prev_error = pid->prev_ff = 0.0;
    pid->started = 0;
    pid->p_term = pid->i_term = pid->d_term = 0.0;
    pid->u_unsat = pid->u = 0.0;
    pid->saturated = 0;
}

int pid_set_limits(PidLaw *pid, double u_min, double u_max, LawError *error) {
    if (!(u_min <= u_max) && check_limits(u_min, u_max, 1, error)) return -1;
    pid->u_min = u_min, pid->u_max = u_max;
    pid->integrator_limit = PY_MAX(fabs(u_min), fabs(u_max));
    return 0;
}

int pid_init(PidLaw *pid, double kp, double ki, double kd, double u_min, double u_max, int scheme,
             int tracking_time_given, double tracking_time, double derivative_filter, int derivative_on_error,
             LawError *error) {
    if (check_limits(u_min, u_max, 0, error)) return -1;
    pid->scheme = scheme;
    pid->derivative_on_error = derivative_on_error;
    pid_reset(pid);
    if (apply_gains(pid, kp, ki, kd, tracking_time_given, tracking_time, derivative_filter, error)) return -1;
    return pid_set_limits(pid, u_min, u_max, error);
}

int pid_set_gains(PidLaw *pid, double kp, double ki, double kd, LawError *error) {
    if (apply_gains(pid, kp, ki, kd, pid->tracking_time_given, pid->tracking_time_setting, pid->derivative_filter,
                    error))
        return -1;
    double err = pid->prev_error, rate = pid->rate;
    double p = pid->kp * err, d = pid->kd * rate;
    double u_new = p + d + pid->integral + pid->prev_ff;
    double shift;
    if (!pid->saturated)
        shift = pid->u - u_new;
    else if (pid->u_unsat > pid->u)
        shift = PY_MAX(pid->u - u_new, 0.0);
    else
        shift = PY_MIN(pid->u - u_new, 0.0);
    pid->integral += shift;
    pid->p_term = p, pid->d_term = d, pid->i_term = pid->integral;
    pid->u_unsat = u_new + shift;
    return 0;
}

int pid_step(PidLaw *pid, double ref, double meas, double ff, double dt, double *u_out, LawError *error) {
    char a[32], b[32], c[32];
    if (!(dt > 0.0)) return law_error(error, "PID.step: dt must be > 0 s, got %s", law_repr(dt, a));
    double err = ref - meas;
    double x = pid->derivative_on_error ? err : -meas;
    double rate;
    if (pid->started) {
        double tf = pid->filter_time;
        rate = (tf * pid->rate + (x - pid->prev_input)) / (tf + dt);
    } else {
        rate = pid->rate;
    }
    double p = pid->kp * err;
    double d = pid->kd * rate;
    double pd_ff = p + d + ff;
    double integral = pid->integral + pid->ki * err * dt;
    double u = pd_ff + integral;
    double u_min = pid->u_min, u_max = pid->u_max;

    switch (pid->scheme) {
    case PID_BACKCALC:
        if (u > u_max)
            integral -= dt / (pid->tracking_time + dt) * (u - u_max);
        else if (u < u_min)
            integral -= dt / (pid->tracking_time + dt) * (u - u_min);
        break;
    case PID_CONDITIONAL:
        if ((u > u_max && err > 0.0) || (u < u_min && err < 0.0)) integral = pid->integral;
        break;
    case PID_CLAMP: {
        double limit = pid->integrator_limit;
        integral = integral > limit ? limit : (integral < -limit ? -limit : integral);
        break;
    }
    default:
        break;
    }
    u = pd_ff + integral;
    if (!law_isfinite(u))
        return law_error(error, "PID.step: non-finite output from ref=%s, meas=%s, ff=%s", law_repr(ref, a),
                         law_repr(meas, b), law_repr(ff, c));

    pid->integral = integral;
    pid->rate = rate;
    pid->prev_input = x;
    pid->prev_error = err;
    pid->prev_ff = ff;
    pid->started = 1;
    pid->p_term = p, pid->i_term = integral, pid->d_term = d, pid->u_unsat = u;
    double u_sat = u > u_max ? u_max : (u < u_min ? u_min : u);
    pid->saturated = u_sat != u;
    pid->u = u_sat;
    *u_out = u_sat;
    return 0;
}
