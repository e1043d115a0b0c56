/* The native PathPID's law state: controllers/path_pid.py's PathPIDTracker (path_law.h's Path inside). */
#ifndef PATH_PID_H
#define PATH_PID_H

#include "path_law.h"
#include "pid_law.h"

typedef struct {
    TrackerCore core; /* the path, the steer limit, hint, done and the held steer */
    PidLaw lateral, heading;
} ModelState;

#endif
