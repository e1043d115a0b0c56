/* The native CurrentLoop's law state: the port of controllers/current_loop.py's CurrentLoop. */
#ifndef CURRENT_LOOP_H
#define CURRENT_LOOP_H

#include "pid_law.h"

typedef struct {
    double resistance, inductance, motor_constant;
    int bandwidth_given; /* bandwidth_setting is not None */
    double bandwidth_setting;
    int kp_given, ki_given;
    double kp_setting, ki_setting;
    int backemf_feedforward, pwm_delay;
    PidLaw pi;
    double design_dt, sample_rate_hz, bandwidth_hz, loop_gain;
    double v_bus;   /* the v_bus the limits were set from (NaN before the first step) */
    double voltage; /* the last returned voltage */
    double pending; /* computed, applied from the next sample (pwm_delay) */
    int saturated;
} ModelState;

#endif
