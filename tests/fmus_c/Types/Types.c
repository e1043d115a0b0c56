/* Types: one input, one parameter and one output of every FMI 2.0 type, and faults on demand.
 *
 * Each step [t, t+h] computes the outputs from the inputs set before it:
 *   x += gain * r_in * h     r_out = gain * r_in       (Real; units through declaredType)
 *   i_out = i_in + offset    steps = number of steps    (Integer)
 *   b_out = b_in XOR invert                              (Boolean)
 *   s_out = prefix + s_in                                (String)
 *   e_out = e_in (mode pass) or the next Color (mode rotate: red -> green -> blue -> red)
 * The Enumeration input `fault` makes fmi2DoStep return fmi2Error (2), fmi2Fatal (3) or fmi2Discard
 * without termination (4).
 */
#define MODEL_GUID "{6d1c3e0a-6f2b-4c55-9a57-3c1f00000001}"
#define NR 4
#define NI 8
#define NB 3
#define NS 3
/* Real: r_in gain x r_out */
#define R_KIND "itoo"
/* Integer: i_in offset i_out steps e_in mode e_out fault */
#define I_KIND "ipooipoi"
/* Boolean: b_in invert b_out */
#define B_KIND "ipo"
/* String: s_in prefix s_out */
#define S_KIND "ipo"
#define MODEL_FIELDS

#include "fmu_frame.h"

enum { R_IN, GAIN, X, R_OUT };
enum { I_IN, OFFSET, I_OUT, STEPS, E_IN, MODE, E_OUT, FAULT };
enum { B_IN, INVERT, B_OUT };
enum { S_IN, PREFIX, S_OUT };
enum { PASS = 1, ROTATE = 2 };

static void model_start(Instance *m) {
    m->r[GAIN] = 2.0;
    m->i[OFFSET] = 1;
    m->i[E_IN] = 1;
    m->i[MODE] = PASS;
    m->i[FAULT] = FAULT_NONE;
    strcpy(m->s[PREFIX], "id:");
}

static fmi2Status model_outputs_checked(Instance *m) {
    long long sum = (long long)m->i[I_IN] + m->i[OFFSET];
    if (sum > 2147483647LL || sum < -2147483648LL) {
        say(m, fmi2Error, "i_in + offset = %lld does not fit a 32-bit Integer", sum);
        return fmi2Error;
    }
    if (m->i[E_IN] < 1 || m->i[E_IN] > 3) {
        say(m, fmi2Error, "e_in = %d is no Color item (1..3)", m->i[E_IN]);
        return fmi2Error;
    }
    m->r[R_OUT] = m->r[GAIN] * m->r[R_IN];
    m->i[I_OUT] = (fmi2Integer)sum;
    m->b[B_OUT] = (m->b[B_IN] != m->b[INVERT]) ? fmi2True : fmi2False;
    size_t head = strlen(m->s[PREFIX]), tail = strlen(m->s[S_IN]);
    if (head + tail >= STRING_CAPACITY) {
        say(m, fmi2Error, "prefix + s_in has %zu characters, at most %d", head + tail, STRING_CAPACITY - 1);
        return fmi2Error;
    }
    memcpy(m->s[S_OUT], m->s[PREFIX], head);
    memcpy(m->s[S_OUT] + head, m->s[S_IN], tail + 1);
    m->i[E_OUT] = m->i[MODE] == ROTATE ? m->i[E_IN] % 3 + 1 : m->i[E_IN];
    return fmi2OK;
}

static void model_outputs(Instance *m) { (void)model_outputs_checked(m); }

static fmi2Status model_step(Instance *m, fmi2Real t, fmi2Real h) {
    fmi2Status fault = injected_fault(m, m->i[FAULT], t);
    if (fault != fmi2OK) return fault;
    m->r[X] += m->r[GAIN] * m->r[R_IN] * h;
    m->i[STEPS] += 1;
    return model_outputs_checked(m);
}
