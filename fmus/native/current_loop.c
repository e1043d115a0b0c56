/* The native CurrentLoop FMU: controllers/current_loop.py's law (the reference, with its design
 * derivation) in C99, and fmus/current_loop.py's FMU around it. */
#include <math.h>
#include <stdio.h>

#include "fmu_framework.h"

/* auto_bandwidth */
static double auto_bandwidth(double sample_rate_hz) {
    return PY_MIN(CURRENT_LOOP_AUTO_BANDWIDTH_FRACTION * sample_rate_hz, CURRENT_LOOP_AUTO_BANDWIDTH_CAP_HZ);
}

/* loop_gain_for_bandwidth */
static double loop_gain_for_bandwidth(double bandwidth_hz, double ts, int delay) {
    double theta = 2.0 * LAW_PI * bandwidth_hz * ts;
    if (!delay) {
        double c = 1.0 - cos(theta);
        return -c + sqrt(c * c + 2.0 * c);
    }
    double c2 = cos(2.0 * theta) - cos(theta);
    return c2 + sqrt(c2 * c2 + 2.0 - 2.0 * cos(theta));
}

/* Whether every root of the monic z^3 + a2 z^2 + a1 z + a0 (delay) or z^2 + a1 z + a0 lies strictly
 * inside the unit circle (Jury's test): closed_loop_poles' max |pole| < 1 without computing roots. */
static int poles_inside(double resistance, double inductance, double kp, double ki, double ts, int delay) {
    double a = exp(-resistance * ts / inductance);
    double b = (1.0 - a) / resistance;
    double k = kp + ki * ts;
    if (delay) { /* z (z - 1)(z - a) + b (k z - kp) */
        double a2 = -a - 1.0, a1 = a + b * k, a0 = -b * kp;
        double p1 = 1.0 + a2 + a1 + a0, pm1 = -1.0 + a2 - a1 + a0;
        return p1 > 0.0 && -pm1 > 0.0 && fabs(a0) < 1.0 && fabs(a0 * a0 - 1.0) > fabs(a0 * a2 - a1);
    }
    double a1 = -a - 1.0 + b * k, a0 = a - b * kp; /* (z - 1)(z - a) + b (k z - kp) */
    return fabs(a0) < 1.0 && 1.0 + a1 + a0 > 0.0 && 1.0 - a1 + a0 > 0.0;
}

static int check_positive(const char *name, double value, LawError *error) {
    char text[32];
    if (law_isfinite(value) && value > 0) return 0;
    return law_parameter_error(error, name, law_repr(value, text), "a finite value > 0");
}

/* CurrentLoop.design */
static int design(ModelState *law, double ts, LawError *error) {
    if (check_positive("sample_time", ts, error)) return -1;
    law->sample_rate_hz = 1.0 / ts;
    law->bandwidth_hz = law->bandwidth_given ? law->bandwidth_setting : auto_bandwidth(law->sample_rate_hz);
    double a = exp(-law->resistance * ts / law->inductance);
    double b = (1.0 - a) / law->resistance;
    int nyquist = law->bandwidth_hz * ts >= 0.5;
    law->loop_gain = nyquist ? INFINITY : loop_gain_for_bandwidth(law->bandwidth_hz, ts, law->pwm_delay);
    double gain = law->loop_gain / b;
    double kp = law->kp_given ? law->kp_setting : gain * a;
    double ki = law->ki_given ? law->ki_setting : gain * (1.0 - a) / ts;
    if (!(law_isfinite(kp) && law_isfinite(ki))) kp = 1.0, ki = 1.0;
    if (pid_set_gains(&law->pi, kp, ki, law->pi.kd, error)) return -1;
    law->design_dt = ts;
    return 0;
}

/* CurrentLoop.check_stable */
static int check_stable(const ModelState *law, LawError *error) {
    int stable = law_isfinite(law->loop_gain);
    for (int delay = 1; stable && delay >= 0; delay--)
        stable = poles_inside(law->resistance, law->inductance, law->pi.kp, law->pi.ki, law->design_dt, delay);
    if (stable) return 0;
    char setting[48], allowed[400];
    if (law->bandwidth_given)
        snprintf(setting, sizeof setting, "'%g Hz'", law->bandwidth_setting);
    else
        snprintf(setting, sizeof setting, "'auto'");
    snprintf(allowed, sizeof allowed,
             "a bandwidth whose sampled loop is stable at %g Hz: %g Hz puts closed-loop poles on or outside the unit "
             "circle (%s the one-sample PWM delay); the default (bandwidth 0 = auto) is %g Hz at this rate",
             law->sample_rate_hz, law->bandwidth_hz, law->pwm_delay ? "with" : "without",
             auto_bandwidth(law->sample_rate_hz));
    return law_parameter_error(error, "bandwidth", setting, allowed);
}

/* CurrentLoop.__init__ and the FMU's initialize(): designed and checked at the default step */
int model_initialize(Instance *instance) {
    const ModelValues *v = &instance->state.values;
    ModelState *law = &instance->state.model;
    LawError error;
    if (check_positive("resistance", v->resistance, &error) || check_positive("inductance", v->inductance, &error)
        || check_positive("motor_constant", v->motor_constant, &error))
        return fmu_fail(instance, "%s", error.text);
    law->bandwidth_given = v->bandwidth != 0.0; /* the FMU's 0 = auto (None) */
    law->bandwidth_setting = v->bandwidth;
    if (law->bandwidth_given && check_positive("bandwidth", v->bandwidth, &error))
        return fmu_fail(instance, "%s", error.text);
    law->kp_given = v->kp != 0.0, law->kp_setting = v->kp; /* `p.kp or None` */
    law->ki_given = v->ki != 0.0, law->ki_setting = v->ki;
    if ((law->kp_given && check_positive("kp", v->kp, &error)) || (law->ki_given && check_positive("ki", v->ki, &error)))
        return fmu_fail(instance, "%s", error.text);
    law->resistance = v->resistance, law->inductance = v->inductance, law->motor_constant = v->motor_constant;
    law->backemf_feedforward = v->backemf_feedforward != 0;
    law->pwm_delay = v->pwm_delay != 0;
    if (pid_init(&law->pi, 1.0, 1.0, 0.0, -INFINITY, INFINITY, PID_BACKCALC, 0, 0.0, PID_DEFAULT_DERIVATIVE_FILTER,
                 0, &error)
        || design(law, MODEL_DEFAULT_STEP, &error))
        return fmu_fail(instance, "%s", error.text);
    /* reset() */
    pid_reset(&law->pi);
    law->v_bus = NAN;
    law->voltage = 0.0, law->pending = 0.0, law->saturated = 0;
    if (check_stable(law, &error)) return fmu_fail(instance, "%s", error.text);
    return 0;
}

int model_parameters_changed(Instance *instance, fmi2Real t) {
    (void)instance, (void)t; /* no tunable parameters */
    return 0;
}

/* CurrentLoop.step */
static int law_step(ModelState *law, double i_ref, double i_meas, double omega, double v_bus, double dt,
                    double *out, LawError *error) {
    char text[32];
    if (!(v_bus >= 0.0)) return law_error(error, "CurrentLoop.step: v_bus must be >= 0 V, got %s", law_repr(v_bus, text));
    if (!(fabs(dt - law->design_dt) <= CURRENT_LOOP_RATE_TOLERANCE * dt)) {
        if (!(dt > 0.0)) return law_error(error, "CurrentLoop.step: dt must be > 0 s, got %s", law_repr(dt, text));
        if (design(law, dt, error) || check_stable(law, error)) return -1;
    }
    if (v_bus != law->v_bus) {
        if (pid_set_limits(&law->pi, -v_bus, v_bus, error)) return -1;
        law->v_bus = v_bus;
    }
    double back_emf = law->backemf_feedforward ? law->motor_constant * omega : 0.0;
    double voltage;
    if (pid_step(&law->pi, i_ref, i_meas, back_emf, dt, &voltage, error)) return -1;
    law->saturated = law->pi.saturated;
    if (law->pwm_delay) {
        double computed = voltage;
        voltage = law->pending;
        law->pending = computed;
        voltage = voltage < -v_bus ? -v_bus : (voltage > v_bus ? v_bus : voltage);
    }
    law->voltage = voltage;
    *out = voltage;
    return 0;
}

int model_step(Instance *instance, fmi2Real t, fmi2Real h) {
    ModelValues *v = &instance->state.values;
    ModelState *law = &instance->state.model;
    LawError error;
    double voltage;
    if (law_step(law, v->i_ref, v->i_meas, v->omega, v->v_bus, h, &voltage, &error))
        return fmu_fail_step(instance, t, &error);
    v->voltage = voltage;
    v->saturated = law->saturated ? fmi2True : fmi2False;
    return 0;
}
