/* controllers/path.py's per-step Path in C99 (path_law.h). Each expression keeps Python's evaluation order. */
#include "path_law.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "path_data.h" /* generated: the shipped paths, PATH_SAMPLED_SPACING, PATH_BUILTIN_NAMES, and Path's and
                          * SpeedProfile's constants (PATH_FAR_DISTANCE, PATH_WINDOW, PATH_TIGHTER, PATH_LOOSER,
                          * PATH_JOIN_BRAKING_TIME) */

const PathData *path_data_of(const PathState *path) { return &path_data[path->path]; }

/* --- PlantParams() (plant/params.py, plant/linearise.py) ------------------------------------------------ */

double tracker_plant_mass_total(double payload_mass) { return TRACKER_PLANT_MASS_EMPTY + payload_mass; }

double tracker_plant_cg_x(double payload_mass) {
    return (TRACKER_PLANT_MASS_EMPTY * TRACKER_PLANT_CG_EMPTY_X + payload_mass * TRACKER_PLANT_PAYLOAD_CG_X)
           / tracker_plant_mass_total(payload_mass);
}

static double plant_cg_height(double payload_mass, double fork_height) {
    double moment = (TRACKER_PLANT_MASS_EMPTY * TRACKER_PLANT_CG_EMPTY_Z
                     + TRACKER_PLANT_CARRIAGE_MASS * (fork_height - TRACKER_PLANT_FORK_HEIGHT_MIN)
                     + payload_mass * (fork_height + TRACKER_PLANT_PAYLOAD_CG_Z));
    return moment / tracker_plant_mass_total(payload_mass);
}

/* axle_loads(payload, fork_height, accel) on flat ground (slope, cross_slope 0) */
static void plant_axle_loads(double payload_mass, double fork_height, double accel, double *front, double *rear) {
    double mass = tracker_plant_mass_total(payload_mass);
    double weight = mass * TRACKER_GRAVITY * cos(0.0) * cos(0.0);
    double transfer = mass * (accel + TRACKER_GRAVITY * sin(0.0)) * plant_cg_height(payload_mass, fork_height);
    double r = (weight * tracker_plant_cg_x(payload_mass) + transfer) / TRACKER_PLANT_WHEELBASE;
    r = PY_MIN(PY_MAX(r, 0.0), weight);
    *front = weight - r;
    *rear = r;
}

void tracker_plant_cornering_stiffness(double payload_mass, double *front, double *rear) {
    double f, r;
    plant_axle_loads(payload_mass, 0.0, 0.0, &f, &r);
    *front = TRACKER_PLANT_CORNERING_COEFFICIENT_FRONT * f;
    *rear = TRACKER_PLANT_CORNERING_COEFFICIENT_REAR * r;
}

double tracker_plant_yaw_inertia(double payload_mass) {
    double x_cg = tracker_plant_cg_x(payload_mass);
    double truck = TRACKER_PLANT_MASS_EMPTY
                   * (law_square(TRACKER_PLANT_YAW_GYRATION_RADIUS) + law_square(TRACKER_PLANT_CG_EMPTY_X - x_cg));
    double load = payload_mass * (law_square(TRACKER_PLANT_PAYLOAD_YAW_EXTENT) + law_square(TRACKER_PLANT_PAYLOAD_CG_X - x_cg));
    return truck + load;
}



/* linearise.tip_lateral_accel */
static double plant_tip_lateral_accel(double payload_mass, double fork_height, double accel) {
    double half_track = 0.5 * TRACKER_PLANT_TRACK_FRONT;
    double edge = hypot(TRACKER_PLANT_WHEELBASE, half_track);
    double d = half_track * (TRACKER_PLANT_WHEELBASE - tracker_plant_cg_x(payload_mass)) / edge;
    double h = plant_cg_height(payload_mass, fork_height);
    return (TRACKER_GRAVITY * d / h - accel * half_track / edge) / (TRACKER_PLANT_WHEELBASE / edge);
}

static double plant_tip_braking_decel(double payload_mass, double fork_height) {
    return TRACKER_GRAVITY * tracker_plant_cg_x(payload_mass) / plant_cg_height(payload_mass, fork_height);
}

static double plant_steer_grip_lateral_accel(double payload_mass, double fork_height, double accel) {
    double front, steer_load;
    plant_axle_loads(payload_mass, fork_height, accel, &front, &steer_load);
    return (TRACKER_PLANT_FRICTION_COEFFICIENT * steer_load * TRACKER_PLANT_WHEELBASE
            / (tracker_plant_mass_total(payload_mass) * tracker_plant_cg_x(payload_mass)));
}

/* path.py's tip_lateral_accel: safety^2 times the plant's limit */
static double tip_lateral_accel(double payload_mass, double fork_height, double longitudinal_accel, double safety) {
    double limit = plant_tip_lateral_accel(payload_mass, fork_height, longitudinal_accel);
    return law_square(safety) * PY_MAX(limit, 0.0);
}

/* --- settings ---------------------------------------------------------------------------------------- */

int tracker_check_finite(const char *const names[], const double values[], int n, int positive, const char *what,
                         LawError *error) {
    char text[32];
    for (int k = 0; k < n; k++)
        if (!(law_isfinite(values[k]) && (positive ? values[k] > 0.0 : values[k] >= 0.0)))
            return law_parameter_error(error, names[k], law_repr(values[k], text),
                                       what ? what : (positive ? "a finite value > 0" : "a finite value >= 0"));
    return 0;
}

int tracker_check_positive_or_none(const char *const names[], const double values[], int n, LawError *error) {
    char text[32];
    for (int k = 0; k < n; k++)
        if (values[k] != 0.0 && !(law_isfinite(values[k]) && values[k] > 0))
            return law_parameter_error(error, names[k], law_repr(values[k], text), "None (the plant's) or a finite value > 0");
    return 0;
}

/* --- the tracker core --------------------------------------------------------------------------------- */

int tracker_core_init(TrackerCore *core, const char *path, const SpeedProfile *settings, double steer_angle_max,
                      char *geometry, size_t size, LawError *error) {
    if (path_load(&core->path, path, settings, error)) return -1;
    snprintf(geometry, size, "%s", path_data_of(&core->path)->geometry);
    core->steer_angle_max = steer_angle_max != 0.0 ? steer_angle_max : TRACKER_PLANT_STEER_ANGLE_MAX;
    core->hint = -1;
    core->done = core->held_steer_set = 0;
    core->held_steer = 0.0;
    return 0;
}

Tracking tracker_track(TrackerCore *core, double x, double y, double yaw, double v, double steer_angle,
                       double payload_mass, double fork_height, double goal_tolerance, double stop_speed) {
    Tracking t;
    t.load_changed = path_update_load(&core->path, payload_mass, fork_height);
    int arrived;
    t.projection = path_follow(&core->path, x, y, v, core->hint, goal_tolerance, stop_speed, &t.crossed, &arrived);
    core->hint = t.projection.index;
    core->done = core->done || arrived;
    if (!core->held_steer_set) {
        core->held_steer = PY_MAX(-core->steer_angle_max, PY_MIN(core->steer_angle_max, steer_angle));
        core->held_steer_set = 1;
    }
    t.sigma = t.projection.direction;
    t.e_y = t.projection.e_y;
    t.e_theta = path_wrap_angle(yaw - t.projection.heading);
    t.progress = path_progress(&core->path, &t.projection);
    t.done = core->done;
    t.held_steer = core->held_steer;
    return t;
}

/* --- the speed profile ---------------------------------------------------------------------------------- */

double path_wrap_angle(double angle) {
    double x = angle + LAW_PI, m = 2.0 * LAW_PI;
    double mod = fmod(x, m); /* CPython's float_rem: the sign of the divisor */
    if (mod != 0.0) {
        if ((m < 0) != (mod < 0)) mod += m;
    } else {
        mod = copysign(0.0, m);
    }
    return mod - LAW_PI;
}

/* np.gradient(curvature[first..last], spacing) at sample i of a segment (uniform spacing, first-order edges) */
static double curvature_gradient(const PathData *data, const PathSegment *seg, int i) {
    const double *f = data->curvature;
    if (i == seg->first) return (f[i + 1] - f[i]) / seg->spacing;
    if (i == seg->last) return (f[i] - f[i - 1]) / seg->spacing;
    return (f[i + 1] - f[i - 1]) / (2. * seg->spacing);
}

/* _speed_envelopes, then _set_lateral_accel's tables */
static void set_lateral_accel(PathState *path, double lateral_accel) {
    const PathData *data = path_data_of(path);
    const SpeedProfile *st = &path->settings;
    double *cap = path->accel; /* the cap, then the acceleration envelope over it */
    path->lateral_accel_limit = lateral_accel;
    for (int i = 0; i < data->n; i++) {
        double kappa = fabs(data->curvature[i]);
        double radius = 1.0 / kappa;
        cap[i] = sqrt(path->lateral_accel_limit * radius);
    }
    for (int k = 0; k < data->n_segments; k++) { /* into a bend the yaw accelerates at v^2 dkappa/ds */
        const PathSegment *seg = &data->segments[k];
        if (seg->last <= seg->first) continue;
        for (int i = seg->first; i <= seg->last; i++) {
            double entry = sqrt(path->yaw_accel_limit / fabs(curvature_gradient(data, seg, i)));
            cap[i] = entry < cap[i] ? entry : cap[i]; /* np.minimum (no NaN here) */
        }
    }
    double approach_from = data->length - st->approach_distance;
    for (int i = 0; i < data->n; i++) {
        double cruise = data->direction[i] > 0 ? st->cruise_speed : st->reverse_speed;
        cap[i] = cruise < cap[i] ? cruise : cap[i];
        if (data->s[i] >= approach_from) cap[i] = st->approach_speed < cap[i] ? st->approach_speed : cap[i];
        path->brake[i] = cap[i];
    }
    for (int k = 0; k < data->n_segments; k++) {
        const PathSegment *seg = &data->segments[k];
        int forward = seg->direction > 0;
        double accel_max = forward ? st->accel_max : PY_MIN(st->accel_max, path->braking_limit);
        double decel_max = forward ? PY_MIN(st->decel_max, path->braking_limit) : st->decel_max;
        double *accel = path->accel, *brake = path->brake;
        accel[seg->first] = 0.0;
        for (int i = seg->first + 1; i <= seg->last; i++)
            accel[i] = PY_MIN(accel[i], sqrt(law_square(accel[i - 1]) + 2.0 * accel_max * seg->spacing));
        brake[seg->last] = 0.0;
        for (int i = seg->last - 1; i >= seg->first; i--)
            brake[i] = PY_MIN(brake[i], sqrt(law_square(brake[i + 1]) + 2.0 * decel_max * seg->spacing));
    }
}

static int unchanged(double current, double limit) {
    return current * (1.0 - PATH_TIGHTER) <= limit && limit <= current * (1.0 + PATH_LOOSER);
}

/* _join_limits: the tail's sway and the steer tyre's yaw authority; returns the yaw acceleration the profile
 * allows into a bend, braking [m/s^2, < 0] there */
static double join_limits(PathState *path, double payload_mass, double fork_height, double braking) {
    double cg_x = tracker_plant_cg_x(payload_mass);
    path->sway_yaw_accel = cg_x > 0.0 ? path->tip_lateral_limit / cg_x : INFINITY;
    double inertia = tracker_plant_yaw_inertia(payload_mass) + tracker_plant_mass_total(payload_mass) * law_square(cg_x);
    double grip = TRACKER_PLANT_FRICTION_COEFFICIENT * TRACKER_PLANT_WHEELBASE / inertia;
    double front, steer_load, braked;
    plant_axle_loads(payload_mass, fork_height, 0.0, &front, &steer_load);
    path->authority_yaw_accel = path->settings.tip_safety * grip * steer_load;
    plant_axle_loads(payload_mass, fork_height, braking, &front, &braked);
    /* floored as the lateral limit is: 0 would give 0/0 on a straight */
    return PY_MAX(PY_MIN(path->sway_yaw_accel, law_square(path->settings.tip_safety) * grip * braked), 1e-3);
}

int path_update_load(PathState *path, double payload_mass, double fork_height) {
    const SpeedProfile *st = &path->settings;
    double margin = PY_MAX(st->accel_max, st->decel_max);
    path->tip_lateral_limit = tip_lateral_accel(payload_mass, fork_height, margin, st->tip_safety);
    double limit = PY_MIN(st->lateral_accel_max, path->tip_lateral_limit);
    double braking = law_square(st->tip_safety) * plant_tip_braking_decel(payload_mass, fork_height);
    double grip = plant_steer_grip_lateral_accel(payload_mass, fork_height, -PY_MIN(st->decel_max, braking));
    limit = PY_MIN(limit, law_square(st->tip_safety) * grip);
    limit = PY_MAX(limit, 1e-3);
    double entry = join_limits(path, payload_mass, fork_height, -PY_MIN(st->decel_max, braking));
    if (unchanged(path->lateral_accel_limit, limit) && unchanged(path->braking_limit, braking)
        && unchanged(path->yaw_accel_limit, entry))
        return 0;
    path->braking_limit = braking;
    path->yaw_accel_limit = entry;
    set_lateral_accel(path, limit);
    return 1;
}

/* SpeedProfileSettings.validate, in its order */
static int validate_profile(const SpeedProfile *st, LawError *error) {
    const char *names[] = {"cruise_speed", "reverse_speed", "lateral_accel_max", "accel_max", "decel_max",
                           "approach_speed", "approach_distance", "tip_safety", "sample_spacing"};
    const double values[] = {st->cruise_speed, st->reverse_speed, st->lateral_accel_max, st->accel_max, st->decel_max,
                             st->approach_speed, st->approach_distance, st->tip_safety, st->sample_spacing};
    char text[32], allowed[96];
    if (tracker_check_finite(names, values, (int)(sizeof values / sizeof values[0]), 1, NULL, error)) return -1;
    if (st->tip_safety > 1.0) return law_parameter_error(error, "tip_safety", law_repr(st->tip_safety, text), "(0, 1]");
    double slowest = PY_MIN(st->cruise_speed, st->reverse_speed);
    if (st->approach_speed > slowest) {
        snprintf(allowed, sizeof allowed, "<= cruise_speed and reverse_speed (%g m/s)", slowest);
        return law_parameter_error(error, "approach_speed", law_repr(st->approach_speed, text), allowed);
    }
    if (!(0.005 <= st->sample_spacing && st->sample_spacing <= 0.2))
        return law_parameter_error(error, "sample_spacing", law_repr(st->sample_spacing, text), "[0.005, 0.2] m");
    return 0;
}

int path_load(PathState *path, const char *name, const SpeedProfile *settings, LawError *error) {
    char quoted[80], allowed[512], text[32];
    memset(path, 0, sizeof *path);
    path->path = -1;
    for (int k = 0; k < PATH_COUNT; k++)
        if (strcmp(name, path_data[k].name) == 0) path->path = k;
    snprintf(quoted, sizeof quoted, "'%.70s'", name);
    if (path->path < 0) {
        snprintf(allowed, sizeof allowed, "a built-in path name (%s) in the native FMU (a waypoint file is "
                 "splined by the Python FMU: `forklift-cosim build --kind python`)", PATH_BUILTIN_NAMES);
        return law_parameter_error(error, "path", quoted, allowed);
    }
    if (validate_profile(settings, error)) return -1;
    if (settings->sample_spacing != PATH_SAMPLED_SPACING) {
        snprintf(allowed, sizeof allowed, "%s m in the native FMU (its paths are sampled at build time; "
                 "`build --kind python` samples any)", law_repr(PATH_SAMPLED_SPACING, text));
        return law_parameter_error(error, "sample_spacing", law_repr(settings->sample_spacing, text), allowed);
    }
    path->settings = *settings;
    path->braking_limit = INFINITY;
    path->tip_lateral_limit = INFINITY;
    path->sway_yaw_accel = path->authority_yaw_accel = INFINITY;
    path->yaw_accel_limit = INFINITY;
    set_lateral_accel(path, settings->lateral_accel_max);
    path_update_load(path, 0.0, TRACKER_PLANT_FORK_HEIGHT_MIN); /* empty, forks lowered until told otherwise */
    return 0;
}

/* --- projection ----------------------------------------------------------------------------------------- */

static int nearest_in(const PathData *data, const PathSegment *seg, double x, double y) {
    int best_index = seg->first;
    double best = 0.0;
    for (int i = seg->first; i <= seg->last; i++) { /* numpy's (x - xs) ** 2: a product; argmin: the first */
        double dx = data->x[i] - x, dy = data->y[i] - y;
        double d = dx * dx + dy * dy;
        if (i == seg->first || d < best) best = d, best_index = i;
    }
    return best_index;
}

static double distance2(const PathData *data, int i, double x, double y) {
    return law_square(data->x[i] - x) + law_square(data->y[i] - y);
}

static double lerp(const double *values, int a, double w) { return values[a] + w * (values[a + 1] - values[a]); }

static Projection foot(const PathState *path, int seg_index, int i, double x, double y) {
    const PathData *data = path_data_of(path);
    const PathSegment *seg = &data->segments[seg_index];
    const double *xs = data->x, *ys = data->y;
    int a = i < seg->last ? i : i - 1;
    double dx = xs[a + 1] - xs[a], dy = ys[a + 1] - ys[a];
    double w = ((x - xs[a]) * dx + (y - ys[a]) * dy) / (dx * dx + dy * dy);
    w = w < 0.0 ? 0.0 : (w > 1.0 ? 1.0 : w);
    int b = a == i ? a - 1 : a + 1;
    if (seg->first <= b && b < seg->last) {
        double bx = xs[b + 1] - xs[b], by = ys[b + 1] - ys[b];
        double u = ((x - xs[b]) * bx + (y - ys[b]) * by) / (bx * bx + by * by);
        u = u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
        if (law_square(xs[b] + u * bx - x) + law_square(ys[b] + u * by - y)
            < law_square(xs[a] + w * dx - x) + law_square(ys[a] + w * dy - y))
            a = b, w = u, dx = bx, dy = by;
    }
    Projection p;
    p.index = i;
    p.heading = data->heading[a] + w * (data->heading[a + 1] - data->heading[a]);
    p.x_ref = xs[a] + w * dx;
    p.y_ref = ys[a] + w * dy;
    double cos_h = cos(p.heading), sin_h = sin(p.heading);
    p.e_y = (y - p.y_ref) * cos_h - (x - p.x_ref) * sin_h;
    p.s = data->s[a] + w * (data->s[a + 1] - data->s[a]);
    double overshoot = 0.0;
    if (w == 1.0 && a + 1 == seg->last)
        overshoot = PY_MAX(seg->direction * ((x - p.x_ref) * cos_h + (y - p.y_ref) * sin_h), 0.0);
    p.distance_to_end = data->length - p.s - (seg_index == data->n_segments - 1 ? overshoot : 0.0);
    p.curvature = data->curvature[a] + w * (data->curvature[a + 1] - data->curvature[a]);
    p.direction = seg->direction;
    p.segment = seg_index;
    p.distance_to_stop = data->s[seg->last] - p.s - overshoot;
    return p;
}

static Projection project(const PathState *path, double x, double y, int hint) {
    const PathData *data = path_data_of(path);
    int seg_index, i;
    if (hint < 0) {
        seg_index = 0;
        i = nearest_in(data, &data->segments[0], x, y);
    } else {
        seg_index = data->segment_of[hint];
        const PathSegment *seg = &data->segments[seg_index];
        i = PY_MIN(PY_MAX(hint, seg->first), seg->last);
        double best = distance2(data, i, x, y), d;
        int walked = 0;
        for (; walked < PATH_WINDOW; walked++) {
            if (i < seg->last && (d = distance2(data, i + 1, x, y)) < best)
                i = i + 1, best = d;
            else if (i > seg->first && (d = distance2(data, i - 1, x, y)) < best)
                i = i - 1, best = d;
            else
                break;
        }
        if (walked == PATH_WINDOW) best = -1.0; /* window exhausted: not a local minimum */
        if (best < 0.0 || best > law_square(PATH_FAR_DISTANCE)) {
            int j = nearest_in(data, seg, x, y);
            if (best < 0.0 || distance2(data, j, x, y) < best) i = j;
        }
    }
    return foot(path, seg_index, i, x, y);
}

Projection path_follow(const PathState *path, double x, double y, double v, int hint, double tolerance,
                       double stop_speed, int *crossed, int *arrived) {
    const PathData *data = path_data_of(path);
    Projection p = project(path, x, y, hint);
    *crossed = p.distance_to_stop < tolerance && fabs(v) < stop_speed && p.segment < data->n_segments - 1;
    if (*crossed) p = project(path, x, y, data->segments[data->segment_of[p.index] + 1].first);
    *arrived = p.segment == data->n_segments - 1 && fabs(p.distance_to_end) < tolerance && fabs(v) < stop_speed;
    return p;
}

double path_progress(const PathState *path, const Projection *p) {
    return PY_MIN(PY_MAX(p->s / path_data_of(path)->length, 0.0), 1.0);
}

/* _locate: sample index and weight of arc length s in a segment (clamped) */
static int locate(const PathSegment *seg, double s, double *w) {
    double u = (s - seg->s_first) / seg->spacing;
    if (u <= 0.0) {
        *w = 0.0;
        return seg->first;
    }
    int a = seg->first + (int)u;
    if (a >= seg->last) {
        *w = 1.0;
        return seg->last - 1;
    }
    *w = u - (a - seg->first);
    return a;
}

double path_curvature_at(const PathState *path, double s, int segment) {
    const PathData *data = path_data_of(path);
    double w;
    int i = locate(&data->segments[segment], s, &w);
    return lerp(data->curvature, i, w);
}

static double reference_speed(const PathState *path, double s, int segment, double lookahead) {
    const PathSegment *seg = &path_data_of(path)->segments[segment];
    double w;
    int i = locate(seg, s + lookahead, &w);
    double accel = lerp(path->accel, i, w);
    i = locate(seg, s, &w);
    accel = PY_MAX(accel, lerp(path->accel, i, w));
    return seg->direction * PY_MIN(accel, lerp(path->brake, i, w));
}

double path_speed_command(const PathState *path, const Projection *p, double lookahead, double stop_time) {
    int sigma = p->direction;
    double profile = sigma * reference_speed(path, p->s, p->segment, lookahead);
    return sigma * PY_MIN(profile, p->distance_to_stop / stop_time);
}

double path_steer_bound(const PathState *path, double v, double wheelbase) {
    return atan(path->tip_lateral_limit * wheelbase / PY_MAX(v * v, 1e-9));
}

static double join_speed(const PathState *path, double steer, double wheelbase, double steer_rate) {
    double sway = path->sway_yaw_accel * wheelbase * law_square(cos(steer)) / steer_rate;
    return PY_MIN(sway, path->authority_yaw_accel * wheelbase / steer_rate);
}

double path_join_speed_command(const PathState *path, double speed_ref, double v, double steer, double wheelbase,
                               double steer_rate) {
    double braking = PY_MIN(path->settings.decel_max, path->braking_limit);
    double floor_ = PY_MAX(fabs(v) - braking * PATH_JOIN_BRAKING_TIME, 0.0);
    double cap = PY_MAX(join_speed(path, steer, wheelbase, steer_rate), floor_);
    return copysign(PY_MIN(fabs(speed_ref), cap), speed_ref);
}
