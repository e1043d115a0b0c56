/* Counter: counts its steps and ends the simulation itself at end_time, as FMI 2.0 lets a
 * co-simulation slave do: the first step that would start at or after end_time returns fmi2Discard,
 * fmi2GetBooleanStatus(fmi2Terminated) is then true and fmi2LastSuccessfulTime is that step's start.
 *
 * canHandleVariableCommunicationStepSize is false: every step after the first must have the first
 * step's size, to the last bit by default (step_tolerance = 0, relative), or fmi2DoStep returns
 * fmi2Error.
 */
#define MODEL_GUID "{0c7e5b2d-2a41-4f0e-8d3b-3c1f00000002}"
#define NR 4
#define NI 1
#define NB 0
#define NS 0
/* Real: end_time time step_size step_tolerance */
#define R_KIND "poop"
/* Integer: count */
#define I_KIND "o"
#define B_KIND ""
#define S_KIND ""
#define MODEL_FIELDS fmi2Real first_h; int stepped;

#include <math.h>

#include "fmu_frame.h"

enum { END_TIME, TIME, STEP_SIZE, STEP_TOLERANCE };
enum { COUNT };

static void model_start(Instance *m) {
    m->r[END_TIME] = 9.0;
}

static void model_outputs(Instance *m) { (void)m; }

static fmi2Status model_step(Instance *m, fmi2Real t, fmi2Real h) {
    if (m->stepped && fabs(h - m->first_h) > m->r[STEP_TOLERANCE] * fabs(m->first_h)) {
        say(m, fmi2Error, "step size %.17g at t = %.17g differs from the first, %.17g "
            "(canHandleVariableCommunicationStepSize is false)", h, t, m->first_h);
        return fmi2Error;
    }
    if (t + 0.5 * h >= m->r[END_TIME]) {
        m->terminated = fmi2True;
        m->last_time = t;
        say(m, fmi2Discard, "end_time %.17g reached at t = %.17g: terminated", m->r[END_TIME], t);
        return fmi2Discard;
    }
    if (!m->stepped)
        m->first_h = h;
    m->stepped = 1;
    m->i[COUNT] += 1;
    m->r[TIME] = t + h;
    m->r[STEP_SIZE] = h;
    return fmi2OK;
}
