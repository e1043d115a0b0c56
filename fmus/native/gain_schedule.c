/* controllers/lqr.py's GainSchedule.gain_values and bracket in C99 (gain_schedule.h). */
#include "gain_schedule.h"

#include "law_support.h"

/* bracket: index i and weight w so value ~ (1 - w) grid[i] + w grid[i + 1], held outside the grid */
static int bracket(const double *grid, int n, double value, double *w) {
    if (n == 1 || value <= grid[0]) {
        *w = 0.0;
        return 0;
    }
    if (value >= grid[n - 1]) {
        *w = 1.0;
        return n - 2;
    }
    int i = 0; /* bisect_right(grid, value) - 1: the last grid point <= value */
    while (i + 1 < n && grid[i + 1] <= value) i++;
    *w = (value - grid[i]) / (grid[i + 1] - grid[i]);
    return i;
}

void gain_schedule_values(const GainSchedule *schedule, double speed_floor, double v, double m, double gains[]) {
    const double *grid, *table;
    int n;
    size_t row = (size_t)schedule->n_payloads * (size_t)schedule->n_gains; /* one speed's gains */
    if (v >= 0.0) {
        grid = schedule->forward_speeds, n = schedule->n_forward;
        table = schedule->gains + (size_t)schedule->n_reverse * row;
        v = PY_MAX(v, speed_floor);
    } else {
        grid = schedule->reverse_speeds, n = schedule->n_reverse;
        table = schedule->gains;
        v = PY_MIN(v, -speed_floor);
    }
    double wv, wm;
    int i = bracket(grid, n, v, &wv);
    int j = bracket(schedule->payloads, schedule->n_payloads, m, &wm);
    const double *row_lo = table + (size_t)i * row, *row_hi = table + (size_t)PY_MIN(i + 1, n - 1) * row;
    int j_hi = PY_MIN(j + 1, schedule->n_payloads - 1);
    double w00 = (1.0 - wv) * (1.0 - wm), w01 = (1.0 - wv) * wm;
    double w10 = wv * (1.0 - wm), w11 = wv * wm;
    int k_n = schedule->n_gains;
    for (int k = 0; k < k_n; k++) {
        double a = row_lo[j * k_n + k], b = row_lo[j_hi * k_n + k], c = row_hi[j * k_n + k], d = row_hi[j_hi * k_n + k];
        gains[k] = w00 * a + w01 * b + w10 * c + w11 * d;
    }
}
