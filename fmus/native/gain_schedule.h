/* The online half of controllers/lqr.py's GainSchedule: bilinear interpolation over signed speed and
 * payload of gains designed offline (at build time, gain_schedules.h), generic over the grid and the gain
 * vector's length, so a changed design changes only generated data. */
#ifndef GAIN_SCHEDULE_H
#define GAIN_SCHEDULE_H

#define GAIN_SCHEDULE_MAX_GAINS 16

typedef struct {
    int n_reverse, n_forward, n_payloads, n_gains;
    const double *reverse_speeds, *forward_speeds, *payloads; /* each strictly increasing */
    const double *gains; /* [speed][payload][gain], the reverse speeds first */
} GainSchedule;

/* One designed variant: the design choices it holds for, and its table. */
typedef struct {
    int dynamic, use_integral, continuous;
    double sample_time;
    GainSchedule schedule;
} GainScheduleVariant;

/* GainSchedule.gain_values(v, m) into gains[schedule->n_gains]. */
void gain_schedule_values(const GainSchedule *schedule, double speed_floor, double v, double m, double gains[]);

#endif
