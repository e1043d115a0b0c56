/* The native PathPID's law state: controllers/path_pid.py's PathPIDTracker (path_law.h's Path inside). */
#ifndef PATH_PID_H
#define PATH_PID_H

#include "path_law.h"
#include "pid_law.h"

typedef struct {
    PathState path;
    double steer_angle_max;
    PidLaw lateral, heading;
    /* PathPIDTracker's mutable state (get_state) */
    int hint; /* -1: None */
    int done;
    double held_steer;
} ModelState;

#endif
