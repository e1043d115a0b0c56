/* The native PathLQR's law state: controllers/path_lqr.py's PathLQRTracker (path_law.h's Path inside). */
#ifndef PATH_LQR_H
#define PATH_LQR_H

#include "path_law.h"

typedef struct {
    PathState path;
    int schedule;            /* index into gain_schedules (the variant of the design settings) */
    int dynamic, lag;        /* the design model is the single-track one; steer_time_constant > 0 */
    double wheelbase, steer_angle_max;
    /* PathLQRTracker's mutable state (get_state) */
    int hint;                /* -1: None */
    double integral;
    int done;
    int held_steer_set, held_ff_set; /* 0: None */
    double held_steer, held_ff;
} ModelState;

#endif
