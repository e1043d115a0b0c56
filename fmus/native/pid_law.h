/* The port of controllers/pid.py (article §2, §14.2): the same law, float operation for float
 * operation, so that outputs agree with the Python twin to the last bits. The Python module is the
 * reference and documents the law; the comments here only say where C must be careful. */
#ifndef PID_LAW_H
#define PID_LAW_H

#include "law_support.h"

/* pid.py's ANTIWINDUP_SCHEMES, in its order (the FMU's Enumeration value - 1) */
enum { PID_NONE, PID_CONDITIONAL, PID_CLAMP, PID_BACKCALC };

typedef struct {
    /* configuration */
    double kp, ki, kd, derivative_filter, filter_time, tracking_time;
    int tracking_time_given; /* pid.py's _tracking_time_given is not None */
    double tracking_time_setting;
    double u_min, u_max, integrator_limit;
    int scheme, derivative_on_error;
    /* dynamic state */
    double integral, rate, prev_input, prev_error, prev_ff;
    int started;
    /* diagnostics of the last step */
    double p_term, i_term, d_term, u_unsat, u;
    int saturated;
} PidLaw;

/* PID(kp, ki, kd, u_min, u_max, antiwindup, tracking_time, derivative_filter, derivative_on) with no
 * integrator_limit; tracking_time_given 0 is None. 0, or -1 with the ParameterError's text. */
int pid_init(PidLaw *pid, double kp, double ki, double kd, double u_min, double u_max, int scheme,
             int tracking_time_given, double tracking_time, double derivative_filter, int derivative_on_error,
             LawError *error);

/* set_gains(kp, ki, kd): bumpless, tracking time and derivative filter kept. */
int pid_set_gains(PidLaw *pid, double kp, double ki, double kd, LawError *error);

/* set_limits(u_min, u_max), u_min == u_max allowed. */
int pid_set_limits(PidLaw *pid, double u_min, double u_max, LawError *error);

void pid_reset(PidLaw *pid);

/* step(ref, meas, ff, dt) -> the saturated output in *u; -1 with the ValueError's text. */
int pid_step(PidLaw *pid, double ref, double meas, double ff, double dt, double *u, LawError *error);

#endif
