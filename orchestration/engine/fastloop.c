/* forklift-cosim: the master's tick loop in C (engine/compiled.py builds and drives it).
 *
 * It runs the same steps as Master.run's Python loop (docs/architecture.md, "Master
 * semantics"), for systems whose every component is an FMI 2.0 co-simulation FMU with numeric
 * inputs (and numeric or String outputs): per tick, each due component in order gathers its inputs from the slots,
 * adds its biases, sets them (Reals always; Integers and Booleans when they changed), steps,
 * gets its outputs, checks that they are finite and publishes them (or holds them one step when
 * delayed); then the Jacobi transfers due at the next tick. The FMI functions are called
 * through the pointers the host's FMI layer resolved, with the same arguments in the same order,
 * so the results are bit-identical to the Python loop's.
 *
 * What the loop does not do itself it leaves to Python: the observers' calls (it appends each
 * observed step to `captures`), the scenario actions (a segment ends before an action's tick),
 * the interpretation of a failed call (it stops and says which call of which component), and
 * signals (Python's handler sets *stop; the loop stops before the next tick).
 *
 * Plain C99, no Python headers: it is loaded with ctypes.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int (*SetReal)(void *, const unsigned int *, size_t, const double *);
typedef int (*SetInt)(void *, const unsigned int *, size_t, const int *);
typedef int (*GetReal)(void *, const unsigned int *, size_t, double *);
typedef int (*GetInt)(void *, const unsigned int *, size_t, int *);
typedef int (*GetString)(void *, const unsigned int *, size_t, const char **);
typedef int (*DoStep)(void *, double, double, int);

enum { REAL = 0, INTEGER = 1, BOOLEAN = 2, STRING = 3 }; /* STRING: outputs only */
enum { DO_STEP_CALL = -1, NON_FINITE = -2, CAPTURES_FULL = -3 };

typedef struct {
    int32_t type;             /* REAL, INTEGER (Enumerations too: FMI 2.0 passes them as Integers), BOOLEAN */
    int32_t call;             /* the call's index in the component's list of call names (error reports) */
    void *function;           /* fmi2Set... for inputs, fmi2Get... for outputs */
    const unsigned int *vrs;
    int64_t n;
    const int32_t *positions; /* index of each value in the component's inputs (outputs) */
    double *reals;            /* n values, REAL */
    int32_t *ints;            /* n values, INTEGER and BOOLEAN */
    int32_t *last;            /* inputs: the values sent last (held inputs are sent when they change); NULL: always */
    int32_t has_last;         /* 0: send at the next step whatever the value */
    const char **strings;     /* STRING outputs: what fmi2GetString gave (valid until the FMU's next call) */
    int64_t *captured;        /* STRING outputs: offset of the text captured last in the segment (-1: none) */
} Group;

typedef struct {
    char *data;               /* the captured steps' String outputs, each ended by NUL */
    int64_t size, capacity;
} Strings;

typedef struct {
    void *component;
    DoStep do_step;
    int64_t factor;    /* period in base ticks */
    int64_t period_ns;
    double fixed_h;    /* > 0: the FMU cannot vary its step, every step is this h */
    int32_t n_inputs;
    int32_t n_biases;
    const int64_t *input_slots;
    const int32_t *bias_inputs;
    const double *bias_values;
    int32_t n_in_groups;
    int32_t n_out_groups;
    Group *in_groups;
    Group *out_groups;
    int32_t n_outputs;
    int32_t delayed;
    int64_t first_slot;
    int32_t has_pending;
    int32_t n_every;
    double *pending;        /* delayed: the outputs to publish at the next step */
    const int64_t *every;   /* the observers' decimations: a step is captured when one is due */
    int64_t steps;          /* observed components: steps taken, as Master.run counts them */
    double last_time;       /* t of the last doStep (the FMI layer's error reports use it) */
    double *inputs;         /* scratch, n_inputs */
    double *outputs;        /* scratch, n_outputs */
    int64_t next_due;       /* the next tick it steps at (a multiple of factor) */
} Component;

typedef struct {
    int64_t destination, source, period; /* Jacobi: copied when tick + 1 is a multiple of period */
} Transfer;

typedef struct {
    int32_t n_components;
    int32_t n_transfers;
    Component *components;  /* in stepping order */
    Transfer *transfers;
    double *slots;
    int64_t base_ns;
    double *captures;       /* per observed step, capture_width doubles: index, tick, steps, inputs, outputs, padding */
    int64_t capture_width;  /* 3 + the largest inputs + outputs of an observed component: rows of one width */
    int64_t capture_capacity;
    int64_t n_captures;     /* doubles written */
    volatile int32_t *stop; /* set by the signal handler: stop before the next tick */
    Strings *strings;       /* a captured String output is its offset here (in its value's place) */
    /* the outcome of fcs_run */
    int64_t tick;           /* the first tick not completed */
    int32_t failed;         /* index into components of the component that failed, -1: none */
    int32_t failed_call;    /* its call index, DO_STEP_CALL or NON_FINITE */
    int32_t status;         /* the FMI status of the failed call */
    int32_t failed_output;  /* NON_FINITE: the output's index */
} Plan;

static int fail(Plan *plan, int32_t component, int32_t call, int32_t status, int64_t tick) {
    plan->failed = component;
    plan->failed_call = call;
    plan->status = status;
    plan->tick = tick;
    return 1;
}

static int set_inputs(Component *c, const double *inputs, int32_t *call, int *status) {
    for (int32_t g = 0; g < c->n_in_groups; g++) {
        Group *group = &c->in_groups[g];
        if (group->type == REAL) {
            for (int64_t j = 0; j < group->n; j++) group->reals[j] = inputs[group->positions[j]];
            *status = ((SetReal)group->function)(c->component, group->vrs, (size_t)group->n, group->reals);
        } else {
            for (int64_t j = 0; j < group->n; j++) {
                double value = inputs[group->positions[j]];
                group->ints[j] = group->type == BOOLEAN ? (value != 0.0) : (int32_t)value;
            }
            if (group->last) {
                size_t bytes = (size_t)group->n * sizeof(int32_t);
                if (group->has_last && memcmp(group->last, group->ints, bytes) == 0) continue;
                memcpy(group->last, group->ints, bytes);
                group->has_last = 1;
            }
            *status = ((SetInt)group->function)(c->component, group->vrs, (size_t)group->n, group->ints);
        }
        if (*status > 1) {
            *call = group->call;
            return 1;
        }
    }
    return 0;
}

/* The step's String outputs copied into plan->strings, each one's offset in its value's place. 1: no memory. */
static int capture_strings(Plan *plan, const Component *c, double *values) {
    for (int32_t g = 0; g < c->n_out_groups; g++) {
        const Group *group = &c->out_groups[g];
        if (group->type != STRING) continue;
        for (int64_t j = 0; j < group->n; j++) {
            const char *text = group->strings[j] ? group->strings[j] : "";
            Strings *strings = plan->strings;
            int64_t last = group->captured[j];
            if (last >= 0 && strcmp(strings->data + last, text) == 0) { /* unchanged (a tracker's path): once */
                values[group->positions[j]] = (double)last;
                continue;
            }
            int64_t length = (int64_t)strlen(text) + 1;
            if (strings->size + length > strings->capacity) {
                int64_t capacity = strings->capacity ? strings->capacity : 4096;
                while (capacity < strings->size + length) capacity *= 2;
                char *grown = realloc(strings->data, (size_t)capacity);
                if (!grown) return 1;
                strings->data = grown;
                strings->capacity = capacity;
            }
            memcpy(strings->data + strings->size, text, (size_t)length);
            values[group->positions[j]] = (double)strings->size;
            group->captured[j] = strings->size;
            strings->size += length;
        }
    }
    return 0;
}

Strings *fcs_strings_new(void) { return calloc(1, sizeof(Strings)); }

void fcs_strings_free(Strings *strings) {
    if (strings) free(strings->data);
    free(strings);
}

/* A segment's start: its captures empty, each component's next tick, no String captured yet. */
static void start_segment(Plan *plan, int64_t tick) {
    plan->n_captures = 0;
    plan->strings->size = 0;
    plan->failed = -1;
    for (int32_t k = 0; k < plan->n_components; k++) {
        Component *c = &plan->components[k];
        c->next_due = (tick + c->factor - 1) / c->factor * c->factor;
        for (int32_t g = 0; g < c->n_out_groups; g++)
            if (c->out_groups[g].type == STRING)
                for (int64_t j = 0; j < c->out_groups[g].n; j++) c->out_groups[g].captured[j] = -1;
    }
}

/* The component's outputs, one batched get per type, in output order. 1: a call failed (*call, *status). */
static int get_outputs(Component *c, double *outputs, int32_t *call, int *status) {
    for (int32_t g = 0; g < c->n_out_groups; g++) {
        Group *group = &c->out_groups[g];
        if (group->type == REAL) {
            *status = ((GetReal)group->function)(c->component, group->vrs, (size_t)group->n, group->reals);
            if (*status <= 1)
                for (int64_t j = 0; j < group->n; j++) outputs[group->positions[j]] = group->reals[j];
        } else if (group->type == STRING) {
            *status = ((GetString)group->function)(c->component, group->vrs, (size_t)group->n, group->strings);
            if (*status <= 1)
                for (int64_t j = 0; j < group->n; j++) outputs[group->positions[j]] = 0.0; /* a stand-in */
        } else {
            *status = ((GetInt)group->function)(c->component, group->vrs, (size_t)group->n, group->ints);
            if (*status <= 1)
                for (int64_t j = 0; j < group->n; j++)
                    outputs[group->positions[j]] =
                        group->type == BOOLEAN ? (double)(group->ints[j] != 0) : (double)group->ints[j];
        }
        if (*status > 1) {
            *call = group->call;
            return 1;
        }
    }
    return 0;
}

/* The step counted, and captured when an observer's decimation is due. 1: no room (the host sizes the
 * buffer for the segment) or no memory for its Strings. */
static int capture(Plan *plan, Component *c, int32_t k, int64_t tick) {
    c->steps++;
    int due = 0;
    for (int32_t e = 0; e < c->n_every; e++) due |= c->steps % c->every[e] == 0;
    if (!due) return 0;
    const int64_t size = plan->capture_width;
    if (plan->n_captures + size > plan->capture_capacity) return 1;
    double *record = plan->captures + plan->n_captures;
    record[0] = (double)k; /* its position in components */
    record[1] = (double)tick;
    record[2] = (double)c->steps;
    memcpy(record + 3, c->inputs, (size_t)c->n_inputs * sizeof(double));
    memcpy(record + 3 + c->n_inputs, c->outputs, (size_t)c->n_outputs * sizeof(double));
    for (int64_t p = 3 + c->n_inputs + c->n_outputs; p < size; p++) record[p] = 0.0;
    if (capture_strings(plan, c, record + 3 + c->n_inputs)) return 1;
    plan->n_captures += size;
    return 0;
}

/* Steps ticks [tick, end). 0: done or stopped by *stop (plan->tick says where); 1: a call failed
 * or an output was not finite (plan->failed and the rest say which; no later call was made). */
int fcs_run(Plan *plan, int64_t tick, int64_t end) {
    start_segment(plan, tick);
    for (; tick < end; tick++) {
        if (*plan->stop) break;
        const int64_t t_ns = tick * plan->base_ns;
        const double t = (double)t_ns / 1e9;
        for (int32_t k = 0; k < plan->n_components; k++) {
            Component *c = &plan->components[k];
            if (tick != c->next_due) continue;
            c->next_due += c->factor;
            double *inputs = c->inputs, *outputs = c->outputs;
            for (int32_t i = 0; i < c->n_inputs; i++) inputs[i] = plan->slots[c->input_slots[i]];
            for (int32_t b = 0; b < c->n_biases; b++) inputs[c->bias_inputs[b]] += c->bias_values[b];
            int32_t call = 0;
            int status = 0;
            if (set_inputs(c, inputs, &call, &status)) return fail(plan, k, call, status, tick);
            /* libcosim's arithmetic, as the Python loop: t = n/1e9, h = (n + d)/1e9 - t */
            const double step = c->fixed_h > 0.0 ? c->fixed_h : (double)(t_ns + c->period_ns) / 1e9 - t;
            c->last_time = t;
            status = c->do_step(c->component, t, step, 1);
            if (status > 1) return fail(plan, k, DO_STEP_CALL, status, tick);
            if (get_outputs(c, outputs, &call, &status)) return fail(plan, k, call, status, tick);
            for (int32_t j = 0; j < c->n_outputs; j++) {
                if (!isfinite(outputs[j])) {
                    plan->failed_output = j;
                    return fail(plan, k, NON_FINITE, 0, tick);
                }
            }
            double *published = plan->slots + c->first_slot;
            size_t bytes = (size_t)c->n_outputs * sizeof(double);
            if (c->delayed) {
                if (c->has_pending) memcpy(published, c->pending, bytes);
                memcpy(c->pending, outputs, bytes);
                c->has_pending = 1;
            } else {
                memcpy(published, outputs, bytes);
            }
            if (c->n_every && capture(plan, c, k, tick)) return fail(plan, k, CAPTURES_FULL, 0, tick);
        }
        for (int32_t x = 0; x < plan->n_transfers; x++) {
            const Transfer *transfer = &plan->transfers[x];
            if ((tick + 1) % transfer->period == 0) plan->slots[transfer->destination] = plan->slots[transfer->source];
        }
    }
    plan->tick = tick;
    return 0;
}
