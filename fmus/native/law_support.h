/* What the ported laws share, with no FMI in it: the Python twins' error messages and float helpers. */
#ifndef LAW_SUPPORT_H
#define LAW_SUPPORT_H

#include <stddef.h>

/* Python's math.pi, spelled out: M_PI is not C99. */
#define LAW_PI 3.141592653589793

/* Python's max(a, b) and min(a, b) for floats, NaN included: the first argument unless the second
 * compares greater (less). fmax/fmin differ on NaN. */
#define PY_MAX(a, b) ((b) > (a) ? (b) : (a))
#define PY_MIN(a, b) ((b) < (a) ? (b) : (a))

/* The message of a law's failure: what the Python law raises, as text. */
typedef struct {
    char text[512];
    int value_error; /* a ValueError (a bad input), not a ParameterError */
} LawError;

/* Write the message of a ValueError and return -1. */
int law_error(LawError *error, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* plant/params.py's ParameterError: "parameter 'NAME' = VALUE is invalid: allowed ALLOWED"; -1. */
int law_parameter_error(LawError *error, const char *name, const char *value, const char *allowed);

/* Python's repr() of a float ("1.0", "0.015", "nan", "inf", "-1e+20"), for messages; returns buffer. */
const char *law_repr(double value, char buffer[32]);

int law_isfinite(double value);

/* Python's x ** 2 for a float x: CPython's float_pow calls pow(|x|, 2.0). Not pow(x, 2.0) in line: gcc
 * folds that into x * x (even at -O0 and with -ffp-contract=off), which differs from libm's pow in the
 * last bit for about 1 in 1200 arguments (measured). numpy's array ** 2 is x * x: write that as such. */
double law_square(double x);

#endif
