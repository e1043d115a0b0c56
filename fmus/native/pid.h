/* The native PID's law state: controllers/pid.py's PID (pid_law.h). */
#ifndef PID_H
#define PID_H

#include "pid_law.h"

typedef struct {
    PidLaw pid;
} ModelState;

#endif
