/* Numbers: Real, Integer, Enumeration and Boolean inputs and outputs, no String, and faults on
 * demand: an FMU the compiled master loop steps itself (engine/compiled.py), so that every typed
 * call, held input and failure of that loop is seen against the Python loop.
 *
 * Each step [t, t+h] computes the outputs from the inputs set before it:
 *   r_out = gain * r_in     x += r_in * h                (Real)
 *   i_out = 2 * i_in                                     (Integer)
 *   e_out = the Color after e_in                         (Enumeration)
 *   b_out = not b_in                                     (Boolean)
 *   integer_sets, boolean_sets: fmi2SetInteger and fmi2SetBoolean calls made in step mode, so a
 *   host's sending of held inputs shows in the outputs.
 * The Enumeration input `fault` makes fmi2DoStep return fmi2Error, fmi2Fatal or fmi2Discard, give
 * r_out = NaN, or end the simulation (fmi2Discard with fmi2Terminated true).
 */
#define MODEL_GUID "{8a2f4c1e-5b3d-4e6f-9a17-3c1f00000003}"
#define NR 4
#define NI 7
#define NB 2
#define NS 0
/* Real: r_in gain r_out x */
#define R_KIND "itoo"
/* Integer: i_in i_out e_in e_out fault integer_sets boolean_sets */
#define I_KIND "ioioioo"
/* Boolean: b_in b_out */
#define B_KIND "io"
#define S_KIND ""
#define MODEL_FIELDS
#define MODEL_ON_SET(m, type) count_set(m, type)
static void count_set(void *instance, char type); /* the frame's Instance is defined in the frame */

#include <math.h>

#include "fmu_frame.h"

enum { R_IN, GAIN, R_OUT, X };
enum { I_IN, I_OUT, E_IN, E_OUT, FAULT, INTEGER_SETS, BOOLEAN_SETS };
enum { B_IN, B_OUT };
enum { NAN_FAULT = 5, TERMINATE_FAULT = 6 }; /* beyond the frame's FAULT_ items */

static void count_set(void *instance, char type) {
    Instance *m = instance;
    if (m->phase != STEPPING) return;
    if (type == 'I') m->i[INTEGER_SETS] += 1;
    if (type == 'B') m->i[BOOLEAN_SETS] += 1;
}

static void model_start(Instance *m) {
    m->r[GAIN] = 2.0;
    m->i[E_IN] = 1;
    m->i[FAULT] = FAULT_NONE;
}

static void model_outputs(Instance *m) {
    m->r[R_OUT] = m->r[GAIN] * m->r[R_IN];
    m->i[I_OUT] = 2 * m->i[I_IN];
    m->i[E_OUT] = m->i[E_IN] % 3 + 1;
    m->b[B_OUT] = m->b[B_IN] ? fmi2False : fmi2True;
}

static fmi2Status model_step(Instance *m, fmi2Real t, fmi2Real h) {
    fmi2Status fault = injected_fault(m, m->i[FAULT], t);
    if (fault != fmi2OK) return fault;
    if (m->i[FAULT] == TERMINATE_FAULT) {
        m->terminated = fmi2True;
        say(m, fmi2OK, "fault = terminate at t = %.17g", t);
        return fmi2Discard;
    }
    m->r[X] += m->r[R_IN] * h;
    model_outputs(m);
    if (m->i[FAULT] == NAN_FAULT) m->r[R_OUT] = NAN;
    return fmi2OK;
}
