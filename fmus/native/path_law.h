/* The port of controllers/path.py's per-step Path (projection with its windowed search, foot point,
 * segment hand-over at cusps) and of its base, controllers/speed_profile.py's SpeedProfile (the envelopes
 * rebuilt when the load changes, speed_command, the join and steer bounds), with the PlantParams() functions its tip-over limit reads (plant/params.py,
 * plant/linearise.py). The Python module is the reference and documents the law; each expression keeps
 * its evaluation order (Python's x ** 2 is pow(x, 2.0), numpy's array ** 2 is x * x).
 *
 * The sampled arrays of the shipped paths are data generated at build time (path_data.h, from
 * controllers/path.py's Path itself): the spline that samples a waypoint path is scipy's. */
#ifndef PATH_LAW_H
#define PATH_LAW_H

#include "law_support.h"
#include "tracker_constants.h" /* generated: PATH_SAMPLES_MAX, TRACKER_PLANT_* */

typedef struct {
    int first, last; /* sample indices, inclusive */
    double s_first, spacing;
    int direction;
} PathSegment;

/* One shipped path: the arrays controllers/path.py's Path holds (read-only, in the binary). */
typedef struct {
    const char *name;
    int n;
    const double *s, *x, *y, *heading, *curvature;
    const int *direction, *segment_of;
    int n_segments;
    const PathSegment *segments;
    double length;
    const char *geometry; /* the path_geometry JSON of the Python FMU */
} PathData;

/* SpeedProfileSettings */
typedef struct {
    double cruise_speed, reverse_speed, lateral_accel_max, accel_max, decel_max, approach_speed, approach_distance,
        tip_safety, sample_spacing;
} SpeedProfile;

/* SpeedProfile from a tracker's ModelValues (every tracker names the nested settings alike) */
#define PATH_SPEED_PROFILE(v)                                                                                   \
    {(v)->cruise_speed, (v)->reverse_speed, (v)->lateral_accel_max, (v)->profile_accel_max, (v)->profile_decel_max, \
     (v)->approach_speed, (v)->approach_distance, (v)->tip_safety, (v)->sample_spacing}

/* The Path's mutable part: plain values (the FMU state is a copy). PATH_SAMPLES_MAX is generated. */
typedef struct {
    int path; /* index into path_data */
    SpeedProfile settings;
    double lateral_accel_limit, braking_limit, tip_lateral_limit, sway_yaw_accel, authority_yaw_accel, yaw_accel_limit;
    double accel[PATH_SAMPLES_MAX], brake[PATH_SAMPLES_MAX];
} PathState;

typedef struct {
    int index;
    double s, e_y, heading, curvature;
    int direction;
    double x_ref, y_ref, distance_to_end;
    int segment;
    double distance_to_stop;
} Projection;

/* load_path(name, settings): the shipped path by name with the load update of an empty truck, forks lowered.
 * -1 with the ParameterError's text when the name is no shipped path (a waypoint file included: the
 * native FMU cannot spline one) or the settings are invalid (SpeedProfileSettings.validate). */
int path_load(PathState *path, const char *name, const SpeedProfile *settings, LawError *error);

const PathData *path_data_of(const PathState *path);

/* Path.update_load(PlantParams(), payload_mass, fork_height): 1 when the profile changed. */
int path_update_load(PathState *path, double payload_mass, double fork_height);

/* Path.follow: the projection, *crossed (moved on past a cusp), *arrived. hint < 0 is None. */
Projection path_follow(const PathState *path, double x, double y, double v, int hint, double tolerance,
                       double stop_speed, int *crossed, int *arrived);

double path_progress(const PathState *path, const Projection *projection);
double path_curvature_at(const PathState *path, double s, int segment);
double path_speed_command(const PathState *path, const Projection *projection, double lookahead, double stop_time);
double path_steer_bound(const PathState *path, double v, double wheelbase);
double path_join_speed_command(const PathState *path, double speed_ref, double v, double steer, double wheelbase,
                               double steer_rate);

/* controllers/tracker_core.py's TrackerCore: what every native tracker does around its law. Plain values
 * inside the tracker's ModelState (the FMU state is a copy). */
typedef struct {
    PathState path;
    double steer_angle_max; /* the setting, or the plant's when it is None */
    int hint;               /* -1: None */
    int done;
    int held_steer_set;     /* 0: None (the measured steer, within the limit, is held before the first step) */
    double held_steer;      /* the command sent last */
} TrackerCore;

/* TrackerCore.track's Tracking: the start of a step. */
typedef struct {
    Projection projection;
    int sigma;
    double e_y, e_theta, progress;
    int crossed, done, load_changed;
    double held_steer;
} Tracking;

/* TrackerCore.__init__ (the path and the steer-limit fallback; the caller validated its settings) and
 * reset(): -1 with the ParameterError's text of path_load. steer_angle_max 0 is None. The path's
 * path_geometry JSON is written into geometry (size bytes). */
int tracker_core_init(TrackerCore *core, const char *path, const SpeedProfile *settings, double steer_angle_max,
                      char *geometry, size_t size, LawError *error);

/* TrackerCore.track: the load updated, the foot point followed from the last one, done latched, the held
 * steer set from the measured one on the first step. */
Tracking tracker_track(TrackerCore *core, double x, double y, double yaw, double v, double steer_angle,
                       double payload_mass, double fork_height, double goal_tolerance, double stop_speed);

/* tracker_core_init and tracker_track from a tracker's ModelValues (every tracker names them alike, as
 * PATH_SPEED_PROFILE reads them). */
#define TRACKER_CORE_INIT(core, v, error)                                                                    \
    tracker_core_init(core, (v)->path, &(SpeedProfile)PATH_SPEED_PROFILE(v), (v)->steer_angle_max,             \
                      (v)->path_geometry, sizeof (v)->path_geometry, error)
#define TRACKER_TRACK(core, v)                                                                               \
    tracker_track(core, (v)->x, (v)->y, (v)->yaw, (v)->v, (v)->steer_angle, (v)->payload_mass, (v)->fork_height, \
                  (v)->goal_tolerance, (v)->stop_speed)

/* The outputs every tracker reports from its Tracking, and TrackerCore.stopped's (held steer, speed 0).
 * Macros: each tracker's ModelValues is its own generated struct with these fields. */
#define TRACKER_REPORT(v, t)                                                                                   \
    ((v)->lateral_error = (t).e_y, (v)->heading_error = (t).e_theta, (v)->progress = (t).progress,            \
     (v)->curvature = (t).projection.curvature)
#define TRACKER_STOPPED(v, t) ((v)->steer_ref = (t).held_steer, (v)->speed_ref = 0.0, (v)->steer_ff = 0.0, (v)->done = fmi2True)

/* tracker_settings.check_finite: each value finite and > 0 (positive) or >= 0, else the ParameterError of
 * the first that is not; what NULL is the default wording. */
int tracker_check_finite(const char *const names[], const double values[], int n, int positive, const char *what,
                         LawError *error);

/* check_positive_or_none: each value 0 (None, the plant's) or finite and > 0. */
int tracker_check_positive_or_none(const char *const names[], const double values[], int n, LawError *error);

/* controllers/path.py's wrap_angle: Python's float modulo. */
double path_wrap_angle(double angle);

/* PlantParams() at a payload [kg]: cg_x, mass_total, yaw_inertia, and cornering_stiffness at fork height 0. */
double tracker_plant_cg_x(double payload_mass);
double tracker_plant_mass_total(double payload_mass);
double tracker_plant_yaw_inertia(double payload_mass);
void tracker_plant_cornering_stiffness(double payload_mass, double *front, double *rear);

#endif
