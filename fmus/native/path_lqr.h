/* The native PathLQR's law state: controllers/path_lqr.py's PathLQRTracker (path_law.h's Path inside). */
#ifndef PATH_LQR_H
#define PATH_LQR_H

#include "path_law.h"

typedef struct {
    TrackerCore core;        /* the path, the steer limit, hint, done and the held steer */
    int schedule;            /* index into gain_schedules (the variant of the design settings) */
    int dynamic, lag;        /* the design model is the single-track one; steer_time_constant > 0 */
    double wheelbase;
    /* PathLQRTracker's own mutable state (get_state, beside the core's) */
    double integral;
    int held_ff_set; /* 0: None */
    double held_ff;  /* the feedforward the held steer held */
} ModelState;

#endif
