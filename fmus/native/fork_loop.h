/* The native ForkLoop's law state: controllers/fork_loop.py's ForkLoop. */
#ifndef FORK_LOOP_H
#define FORK_LOOP_H

#include "pid_law.h"

typedef struct {
    double gains_up[3], gains_down[3];
    double dead_zone_jump;
    int gravity_ff, rate_ff;
    PidLaw pid;
    int direction; /* FORK_LIFT or FORK_LOWER */
    double payload, g_lift, g_lower, droop_ff;
    double ref_prev, ref_rate;
    int started;
    double velocity_demand, opening, valve_cmd;
} ModelState;

#endif
