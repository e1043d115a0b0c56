#include "law_support.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int law_error(LawError *error, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vsnprintf(error->text, sizeof error->text, format, args);
    va_end(args);
    error->value_error = 1;
    return -1;
}

int law_parameter_error(LawError *error, const char *name, const char *value, const char *allowed) {
    law_error(error, "parameter '%s' = %s is invalid: allowed %s", name, value, allowed);
    error->value_error = 0;
    return -1;
}

int law_isfinite(double value) { return value - value == 0.0; }

const char *law_repr(double value, char buffer[32]) {
    if (value != value) return strcpy(buffer, "nan");
    if (!law_isfinite(value)) return strcpy(buffer, value > 0 ? "inf" : "-inf");
    /* the shortest of %.1g .. %.17g that reads back as the same double, as Python's repr */
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(buffer, 32, "%.*g", digits, value);
        if (strtod(buffer, NULL) == value) break;
    }
    /* Python writes 1e16 and beyond, and below 1e-4, in exponent form; %g does from its precision on */
    if (!strpbrk(buffer, ".en")) {
        if (fabs(value) < 1e16) {
            strcat(buffer, ".0");
        } else {
            int digits = 1;
            for (; digits <= 17; digits++) {
                snprintf(buffer, 32, "%.*e", digits - 1, value);
                if (strtod(buffer, NULL) == value) break;
            }
        }
    }
    return buffer;
}

double law_square(double x) {
    volatile double two = 2.0; /* not a constant: the call stays pow() */
    return pow(fabs(x), two);
}
