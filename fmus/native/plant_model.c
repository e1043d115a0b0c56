/* The forklift plant physics in C99, the twin of forklift_cosim/plant/ (model.py, chassis.py, actuators.py,
 * operating_point.py) and params.py.
 *
 * The module docstring of plant/model.py is the description of the physics; this file repeats
 * none of it. Each function names the Python it twins, and keeps its arithmetic in the same
 * order with the same libm calls (x**2 is pow(x, 2.0) as CPython computes it, math.hypot is
 * CPython's own algorithm), so that on the same libm the results are bit for bit the Python's.
 * The Python's caches (plans per step size, the hot tuple, the reused end-of-step derivative)
 * are speed only: here the plan and the operating point are cached in the state, the rest is
 * recomputed, with the same results.
 * Longer than 600 lines, plant_step and plant_outputs longer than 80: the 10 kHz hot path is kept in one
 * piece and in one file (the Python splits the same step over model.py's _integrate and chassis.py's
 * closures; the arithmetic and its order are the same, and the twin tests hold them equal).
 */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

#include "plant_model.h"

#include "law_support.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.141592653589793
#define GRAVITY 9.81
#define SMOOTH_SIGN_SPEED 0.01
#define SLIP_SPEED_FLOOR 0.3
#define PUMP_EFFICIENCY 0.7
#define RESISTANCE_REFERENCE_TEMPERATURE 20.0

const char *const plant_input_names[PLANT_N_INPUTS] = {
    "drive_voltage", "steer_voltage", "valve_cmd", "payload_mass", "slope", "fork_stuck",
    "steer_friction_scale", "cross_slope", "lateral_force"};

const char *const plant_output_names[PLANT_N_OUTPUTS] = {
    "x", "y", "yaw", "v", "yaw_rate", "steer_angle", "steer_rate", "drive_current", "steer_current",
    "drive_motor_speed", "steer_motor_speed", "fork_height", "fork_velocity", "battery_voltage",
    "tip_margin", "fork_tip_x", "fork_tip_y", "load_transfer_ratio", "lateral_accel", "rear_axle_y",
    "winding_temperature", "steer_wheel_load", "cg_height", "lateral_velocity", "front_slip_angle",
    "rear_slip_angle", "battery_current", "payload_measured"};

/* ---- Python's float repr and x**2 ------------------------------------------------------------ */

/* repr(x) of a Python float: the shortest digits that read back as x, fixed notation for
 * decimal exponents -4 .. 15, else d.ddde+XX. */
static void float_repr(double x, char *out, size_t size) {
    char digits_buf[40];
    char digits[20];
    int precision, exponent, n_digits = 0, decpt, i;
    size_t at = 0;
    char text[64];
    if (isnan(x)) { snprintf(out, size, "nan"); return; }
    if (isinf(x)) { snprintf(out, size, x > 0 ? "inf" : "-inf"); return; }
    if (x == 0.0) { snprintf(out, size, signbit(x) ? "-0.0" : "0.0"); return; }
    for (precision = 1; precision <= 17; precision++) {
        snprintf(digits_buf, sizeof digits_buf, "%.*e", precision - 1, x);
        if (strtod(digits_buf, NULL) == x) break;
    }
    {   /* digits_buf: [-]d[.ddd]e[+-]XX */
        const char *c = digits_buf;
        if (*c == '-') c++;
        for (; *c && *c != 'e'; c++)
            if (*c >= '0' && *c <= '9') digits[n_digits++] = *c;
        exponent = (int)strtol(c + 1, NULL, 10);
    }
    while (n_digits > 1 && digits[n_digits - 1] == '0') n_digits--;
    digits[n_digits] = '\0';
    if (x < 0) text[at++] = '-';
    decpt = exponent + 1;
    if (decpt <= -4 || decpt > 16) {
        text[at++] = digits[0];
        if (n_digits > 1) {
            text[at++] = '.';
            for (i = 1; i < n_digits; i++) text[at++] = digits[i];
        }
        snprintf(text + at, sizeof text - at, "e%c%02d", exponent < 0 ? '-' : '+', exponent < 0 ? -exponent : exponent);
    } else if (decpt <= 0) {
        text[at++] = '0';
        text[at++] = '.';
        for (i = 0; i < -decpt; i++) text[at++] = '0';
        for (i = 0; i < n_digits; i++) text[at++] = digits[i];
        text[at] = '\0';
    } else {
        for (i = 0; i < n_digits || i < decpt; i++) {
            if (i == decpt) text[at++] = '.';
            text[at++] = i < n_digits ? digits[i] : '0';
        }
        if (decpt >= n_digits) { text[at++] = '.'; text[at++] = '0'; }
        text[at] = '\0';
    }
    snprintf(out, size, "%s", text);
}

/* float ** 2 as CPython's float_pow computes it: pow() of the magnitude (law_square: not folded into x * x). */
static double square(double x) { return law_square(x); }

/* math.hypot(x, y): CPython's vector_norm, correctly rounded in all but rare cases (the exact
 * scaled squares, a compensated sum, one differential correction). Inputs finite here. */
static double python_hypot(double a, double b) {
    double vec[2], max, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0, h, x, hi, lo, sum;
    int max_e, i;
    vec[0] = fabs(a);
    vec[1] = fabs(b);
    max = vec[0] > vec[1] ? vec[0] : vec[1];
    if (max == 0.0) return max;
    frexp(max, &max_e);
    if (max_e < -1023) {
        return DBL_MIN * python_hypot(vec[0] / DBL_MIN, vec[1] / DBL_MIN);
    }
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < 2; i++) {
        x = vec[i] * scale;
        hi = x * x;
        lo = fma(x, x, -hi);
        sum = csum + hi;
        frac2 += (csum - sum) + hi;
        csum = sum;
        frac1 += lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    hi = -h * h;
    lo = fma(-h, h, -hi);
    sum = csum + hi;
    frac2 += (csum - sum) + hi;
    csum = sum;
    frac1 += lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

/* ---- CPython's random.Random ---------------------------------------------------------------- */

#define MT_N 624
#define MT_M 397

static void mt_init_genrand(plant_random *r, uint32_t s) {
    int i;
    r->mt[0] = s;
    for (i = 1; i < MT_N; i++) r->mt[i] = 1812433253U * (r->mt[i - 1] ^ (r->mt[i - 1] >> 30)) + (uint32_t)i;
    r->index = MT_N;
}

static void mt_init_by_array(plant_random *r, const uint32_t *key, int length) {
    int i = 1, j = 0, k;
    uint32_t *mt = r->mt;
    mt_init_genrand(r, 19650218U);
    for (k = MT_N > length ? MT_N : length; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1664525U)) + key[j] + (uint32_t)j;
        i++;
        j++;
        if (i >= MT_N) { mt[0] = mt[MT_N - 1]; i = 1; }
        if (j >= length) j = 0;
    }
    for (k = MT_N - 1; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1566083941U)) - (uint32_t)i;
        i++;
        if (i >= MT_N) { mt[0] = mt[MT_N - 1]; i = 1; }
    }
    mt[0] = 0x80000000U;
}

/* random.Random(seed) for an int seed: init_by_array of |seed|'s 32-bit words, no cached gauss. */
static void random_seed(plant_random *r, int seed) {
    uint32_t key[1];
    key[0] = seed < 0 ? (uint32_t)0 - (uint32_t)seed : (uint32_t)seed;
    mt_init_by_array(r, key, 1);
    r->has_gauss_next = 0;
    r->gauss_next = 0.0;
}

static uint32_t mt_next(plant_random *r) {
    static const uint32_t mag01[2] = {0x0U, 0x9908b0dfU};
    uint32_t *mt = r->mt, y;
    int kk;
    if (r->index >= MT_N) {
        for (kk = 0; kk < MT_N - MT_M; kk++) {
            y = (mt[kk] & 0x80000000U) | (mt[kk + 1] & 0x7fffffffU);
            mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        for (; kk < MT_N - 1; kk++) {
            y = (mt[kk] & 0x80000000U) | (mt[kk + 1] & 0x7fffffffU);
            mt[kk] = mt[kk + (MT_M - MT_N)] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        y = (mt[MT_N - 1] & 0x80000000U) | (mt[0] & 0x7fffffffU);
        mt[MT_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ mag01[y & 0x1U];
        r->index = 0;
    }
    y = mt[r->index++];
    y ^= (y >> 11);
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    y ^= (y >> 18);
    return y;
}

/* random(): 53 bits from two draws. */
static double random_random(plant_random *r) {
    uint32_t a = mt_next(r) >> 5, b = mt_next(r) >> 6;
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0);
}

/* Lib/random.py's gauss(mu, sigma): Box-Muller, the second value cached for the next call. */
static double random_gauss(plant_random *r, double mu, double sigma) {
    double z;
    if (r->has_gauss_next) {
        z = r->gauss_next;
        r->has_gauss_next = 0;
    } else {
        double x2pi = random_random(r) * (2.0 * PI);
        double g2rad = sqrt(-2.0 * log(1.0 - random_random(r)));
        z = cos(x2pi) * g2rad;
        r->gauss_next = sin(x2pi) * g2rad;
        r->has_gauss_next = 1;
    }
    return mu + z * sigma;
}

/* ---- PlantParams.validate ------------------------------------------------------------------ */

#define FIELD(name) {#name, offsetof(plant_params, name)}
typedef struct { const char *name; size_t offset; } field;

static const field positive_fields[] = {
    FIELD(wheelbase), FIELD(track_front), FIELD(wheel_radius), FIELD(mass_empty), FIELD(yaw_gyration_radius),
    FIELD(cornering_coefficient_front), FIELD(cornering_coefficient_rear), FIELD(friction_coefficient),
    FIELD(steer_scrub_speed),
    FIELD(drive_gear_ratio), FIELD(drive_resistance), FIELD(drive_inductance), FIELD(drive_motor_constant),
    FIELD(drive_rotor_inertia), FIELD(battery_open_circuit_voltage), FIELD(winding_thermal_capacity),
    FIELD(winding_thermal_resistance), FIELD(steer_gear_ratio), FIELD(steer_resistance), FIELD(steer_inductance),
    FIELD(steer_motor_constant), FIELD(steer_rotor_inertia), FIELD(steer_wheel_inertia),
    FIELD(valve_time_constant), FIELD(cylinder_area), FIELD(supply_pressure), FIELD(lift_speed_max),
    FIELD(lower_speed_max), FIELD(lower_speed_limit), FIELD(fork_length), FIELD(max_step),
    FIELD(carriage_mass)};

static const field non_negative_fields[] = {
    FIELD(payload_rated), FIELD(payload_yaw_extent), FIELD(rolling_resistance), FIELD(drive_viscous_friction),
    FIELD(battery_internal_resistance), FIELD(auxiliary_power), FIELD(copper_temperature_coefficient),
    FIELD(steer_viscous_friction), FIELD(steer_coulomb_per_newton), FIELD(cylinder_leakage),
    FIELD(position_noise_std), FIELD(yaw_noise_std), FIELD(speed_noise_std), FIELD(fork_height_noise_std)};
/* then the int fields steer_encoder_counts, drive_encoder_counts */

static const field finite_fields[] = {
    FIELD(x0), FIELD(y0), FIELD(yaw0), FIELD(v0), FIELD(steer_angle0), FIELD(steer_rate0),
    FIELD(ambient_temperature), FIELD(cg_empty_z), FIELD(carriage_cg_x), FIELD(carriage_cg_z),
    FIELD(payload_cg_x), FIELD(payload_cg_z), FIELD(fork_heel_x), FIELD(fork_height_min)};

#define COUNT(array) ((int)(sizeof(array) / sizeof((array)[0])))

static double field_value(const plant_params *p, const field *f) {
    return *(const double *)(const void *)((const char *)p + f->offset);
}

/* ParameterError's message, for a float value. */
static int bad_float(char *message, size_t size, const char *name, double value, const char *allowed) {
    char text[48];
    float_repr(value, text, sizeof text);
    if (message && size) snprintf(message, size, "parameter '%s' = %s is invalid: allowed %s", name, text, allowed);
    return PLANT_BAD_PARAMETER;
}

static int bad_int(char *message, size_t size, const char *name, int value, const char *allowed) {
    if (message && size) snprintf(message, size, "parameter '%s' = %d is invalid: allowed %s", name, value, allowed);
    return PLANT_BAD_PARAMETER;
}

/* _in_range: [low, high], or (low, high] with open_low. */
static int check_range(char *message, size_t size, const char *name, double value, double low, double high,
                       int open_low) {
    char allowed[80];
    int ok = isfinite(value) && (open_low ? value > low : value >= low) && value <= high;
    if (ok) return PLANT_OK;
    snprintf(allowed, sizeof allowed, "%s%g, %g]", open_low ? "(" : "[", low, high);
    return bad_float(message, size, name, value, allowed);
}

static double cg_x_of(const plant_params *p, double payload_mass) { /* PlantParams.cg_x */
    return (p->mass_empty * p->cg_empty_x + payload_mass * p->payload_cg_x) / (p->mass_empty + payload_mass);
}

static double load_pressure_of(const plant_params *p, double payload_mass) { /* PlantParams.load_pressure */
    return (p->carriage_mass + payload_mass) * GRAVITY / p->cylinder_area;
}

int plant_validate(const plant_params *p, char *message, size_t size) {
    int i, status;
    double limit, value;
    char allowed[96];
    if (p->configuration != PLANT_COUNTERBALANCE && p->configuration != PLANT_STEER_DRIVE)
        return bad_int(message, size, "configuration", p->configuration, "one of counterbalance, steer_drive");
    if (p->model != PLANT_KINEMATIC && p->model != PLANT_DYNAMIC)
        return bad_int(message, size, "model", p->model, "one of kinematic, dynamic");
    for (i = 0; i < COUNT(positive_fields); i++) {
        value = field_value(p, &positive_fields[i]);
        if (!(isfinite(value) && value > 0))
            return bad_float(message, size, positive_fields[i].name, value, "a finite value > 0");
    }
    for (i = 0; i < COUNT(non_negative_fields); i++) {
        value = field_value(p, &non_negative_fields[i]);
        if (!(isfinite(value) && value >= 0))
            return bad_float(message, size, non_negative_fields[i].name, value, "a finite value >= 0");
    }
    if (p->steer_encoder_counts < 0)
        return bad_int(message, size, "steer_encoder_counts", p->steer_encoder_counts, "a finite value >= 0");
    if (p->drive_encoder_counts < 0)
        return bad_int(message, size, "drive_encoder_counts", p->drive_encoder_counts, "a finite value >= 0");
    for (i = 0; i < COUNT(finite_fields); i++) {
        value = field_value(p, &finite_fields[i]);
        if (!isfinite(value)) return bad_float(message, size, finite_fields[i].name, value, "a finite number");
    }
    if (p->thermal_model != 0 && p->thermal_model != 1)
        return bad_int(message, size, "thermal_model", p->thermal_model, "True or False");
    if ((status = check_range(message, size, "cg_empty_x", p->cg_empty_x, 0.0, p->wheelbase, 0))) return status;
    if ((status = check_range(message, size, "valve_dead_zone", p->valve_dead_zone, 0.0, 0.9, 0))) return status;
    if (p->carriage_mass >= p->mass_empty) {
        snprintf(allowed, sizeof allowed, "< mass_empty = %g kg", p->mass_empty);
        return bad_float(message, size, "carriage_mass", p->carriage_mass, allowed);
    }
    /* STEER_LIMIT_BY_CONFIGURATION: math.radians(80.0) = 80.0 * (pi / 180.0), and pi / 2 */
    limit = p->configuration == PLANT_COUNTERBALANCE ? 80.0 * (PI / 180.0) : PI / 2;
    if ((status = check_range(message, size, "steer_angle_max", p->steer_angle_max, 0.0, limit, 1))) return status;
    if ((status = check_range(message, size, "steer_angle0", p->steer_angle0, -p->steer_angle_max,
                              p->steer_angle_max, 0)))
        return status;
    if ((status = check_range(message, size, "fork_height_max", p->fork_height_max, p->fork_height_min, 20.0, 1)))
        return status;
    if ((status = check_range(message, size, "fork_height0", p->fork_height0, p->fork_height_min,
                              p->fork_height_max, 0)))
        return status;
    if (cg_x_of(p, p->payload_rated) <= 0.0) {
        snprintf(allowed, sizeof allowed,
                 "a load that keeps the combined CoG behind the front axle (CoG at %.3g m)", cg_x_of(p, p->payload_rated));
        return bad_float(message, size, "payload_rated", p->payload_rated, allowed);
    }
    if (p->max_step > 0.01) return bad_float(message, size, "max_step", p->max_step, "(0, 0.01] s");
    if (load_pressure_of(p, p->payload_rated) >= p->supply_pressure) {
        snprintf(allowed, sizeof allowed, "> load pressure at rated payload (%.3g Pa)",
                 load_pressure_of(p, p->payload_rated));
        return bad_float(message, size, "supply_pressure", p->supply_pressure, allowed);
    }
    return PLANT_OK;
}

/* ---- the model's pieces --------------------------------------------------------------------- */

/* actuators.rl_decay: exact i' = -a i + s over dt and dt/2: (E(dt), G(dt), E(dt/2), G(dt/2)). */
static void rl_decay(double r_over_l, double dt, double out[4]) {
    int n;
    for (n = 0; n < 2; n++) {
        double t = n == 0 ? dt : 0.5 * dt;
        double x = r_over_l * t;
        out[2 * n] = exp(-x);
        out[2 * n + 1] = x != 0.0 ? -expm1(-x) / r_over_l : t;
    }
}

/* actuators.fork_rate */
static double fork_rate(double spool, double dead_zone, double lift_gain, double lower_gain, double lower_limit,
                        double droop) {
    if (spool > dead_zone) return (spool - dead_zone) * lift_gain - droop;
    if (spool < -dead_zone) {
        double lowering = (spool + dead_zone) * lower_gain;
        return (lowering > -lower_limit ? lowering : -lower_limit) - droop;
    }
    return -droop;
}

static double op_fork_rate(const plant_operating_point *op, const plant_params *p, double spool) {
    return fork_rate(spool, p->valve_dead_zone, op->lift_gain, op->lower_gain, p->lower_speed_limit, op->droop);
}

/* actuators.clamp_to_bus */
static void clamp_to_bus(double *drive_v, double *steer_v, double i_d, double i_s, double other_power, double ocv,
                         double four_r_internal, double bus) {
    double r_internal = 0.25 * four_r_internal, clamped_current = 0.0, rest = other_power, source, discriminant, v;
    if (*drive_v > bus || *drive_v < -bus)
        clamped_current += *drive_v > 0.0 ? i_d : -i_d;
    else
        rest += *drive_v * i_d;
    if (*steer_v > bus || *steer_v < -bus)
        clamped_current += *steer_v > 0.0 ? i_s : -i_s;
    else
        rest += *steer_v * i_s;
    source = ocv - r_internal * clamped_current;
    discriminant = source * source - four_r_internal * rest;
    v = discriminant > 0.0 ? 0.5 * (source + sqrt(discriminant)) : 0.5 * source;
    if (*drive_v > v || *drive_v < -v) *drive_v = *drive_v > 0.0 ? v : -v;
    if (*steer_v > v || *steer_v < -v) *steer_v = *steer_v > 0.0 ? v : -v;
}

/* operating_point.OperatingPoint(p, payload, slope, friction_scale) and _set_operating_point. */
static void set_operating_point(plant_state *s, const plant_params *p, double payload, double slope,
                                double friction_scale) {
    plant_operating_point *op = &s->op;
    double mass, weight, pressure, empty_pressure, per_opening, headroom, half_track, edge, x_cg, truck, load;
    op->payload = payload;
    op->slope = slope;
    op->friction_scale = friction_scale;
    mass = p->mass_empty + payload;
    op->mass = mass;
    op->cg_x = cg_x_of(p, payload);
    x_cg = cg_x_of(p, payload); /* PlantParams.yaw_inertia */
    truck = p->mass_empty * (square(p->yaw_gyration_radius) + square(p->cg_empty_x - x_cg));
    load = payload * (square(p->payload_yaw_extent) + square(p->payload_cg_x - x_cg));
    op->yaw_inertia = truck + load;
    weight = mass * GRAVITY * cos(slope);
    op->weight = weight;
    op->grade_force = mass * GRAVITY * sin(slope);
    op->rolling_force = p->rolling_resistance * weight;
    op->steer_viscous = friction_scale * p->steer_viscous_friction;
    op->static_rear = weight * op->cg_x / p->wheelbase;
    op->transfer_per_height = mass / p->wheelbase;
    op->grade_accel = GRAVITY * sin(slope);
    op->scrub_per_newton = friction_scale * p->steer_coulomb_per_newton;
    pressure = load_pressure_of(p, payload);
    empty_pressure = load_pressure_of(p, 0.0);
    per_opening = 1.0 / (1.0 - p->valve_dead_zone);
    headroom = p->supply_pressure - pressure;
    headroom = (0.0 > headroom ? 0.0 : headroom) / (p->supply_pressure - empty_pressure);
    op->load_pressure = pressure;
    op->lift_gain = per_opening * p->lift_speed_max * sqrt(headroom);
    op->lower_gain = per_opening * p->lower_speed_max * sqrt(pressure / empty_pressure);
    op->droop = p->cylinder_leakage * pressure;
    op->pump_power_per_speed = pressure * p->cylinder_area / PUMP_EFFICIENCY;
    op->height_moment = p->mass_empty * p->cg_empty_z - p->carriage_mass * p->fork_height_min
                        + payload * p->payload_cg_z;
    op->lifted_mass = p->carriage_mass + payload;
    half_track = 0.5 * p->track_front;
    edge = python_hypot(p->wheelbase, half_track);
    op->tip_distance = half_track * (p->wheelbase - op->cg_x) / edge;
    op->tip_lateral_share = p->wheelbase / edge;
    op->tip_longitudinal_share = half_track / edge;
    /* _set_operating_point's chassis numbers */
    op->rotor_mass = s->k.rotor_mass;
    op->drive_mass = mass + op->rotor_mass;
    op->inv_drive_mass = 1.0 / (mass + op->rotor_mass);
    op->yaw_mass = (op->yaw_inertia + mass * square(op->cg_x)) / square(p->wheelbase);
    op->rear_arm = p->wheelbase - op->cg_x;
    op->inv_mass = 1.0 / mass;
    op->inv_yaw_inertia = 1.0 / op->yaw_inertia;
    s->has_args = 0;
}

/* _update_args, with the cross-slope constants of _build_hot and _build_output_constants. */
static void update_args(plant_state *s, const plant_params *p) {
    plant_operating_point *op = &s->op;
    double cross_slope = s->inputs[PLANT_IN_CROSS_SLOPE], lateral_force = s->inputs[PLANT_IN_LATERAL_FORCE];
    double cg_height = (op->height_moment + op->lifted_mass * s->fork_height) / op->mass;
    double tilt = cos(cross_slope), weight = op->weight * tilt, rear, front, u, g_normal;
    rear = op->static_rear * tilt + op->transfer_per_height * cg_height * (s->accel + op->grade_accel);
    rear = rear < 0.0 ? 0.0 : (rear > weight ? weight : rear);
    front = weight - rear;
    s->cg_height = cg_height;
    s->steer_wheel_load = rear;
    u = s->u;
    s->scrub = op->scrub_per_newton * rear / (1.0 + (u > 0.0 ? u : -u) * s->k.inv_scrub_speed);
    s->stiffness_front = p->cornering_coefficient_front * front;
    s->stiffness_rear = p->cornering_coefficient_rear * rear;
    s->f_external = lateral_force - op->mass * GRAVITY * sin(cross_slope);
    s->has_args = 1;
    op->cross_slope = cross_slope;
    op->lateral_force = lateral_force;
    op->weight_tilted = op->weight * tilt;
    op->static_rear_tilted = op->static_rear * tilt;
    g_normal = GRAVITY * cos(op->slope) * cos(cross_slope);
    op->mass_gravity_cross = op->mass * GRAVITY * sin(cross_slope);
    op->tip_distance_g = 1.0 / (g_normal * op->tip_distance);
    op->front_edge_g = 1.0 / (g_normal * op->cg_x);
}

typedef struct { double d_speed, d_lateral, d_yaw_rate, u, r, wheel; } chassis_rates;

/* The chassis closure of chassis.build_chassis. */
static chassis_rates chassis(const plant_state *s, const plant_params *p, double speed, double lateral,
                             double yaw_rate, double i_d, double delta, double delta_rate, double stiffness_front,
                             double stiffness_rear, double f_external) {
    const plant_constants *k = &s->k;
    const plant_operating_point *op = &s->op;
    const double wheelbase = p->wheelbase, third = 1.0 / 3.0, floor_speed = SLIP_SPEED_FLOOR;
    const double inv_smooth = 1.0 / SMOOTH_SIGN_SPEED;
    chassis_rates out;
    double cd = 0.0, sd = 0.0, u = 0.0, rear_lateral, rear_lon = 0.0, rear_lat = 0.0, wheel, f_drive;
    if (k->dynamic) {
        cd = cos(delta);
        sd = sin(delta);
        u = speed;
        rear_lateral = lateral - wheelbase * yaw_rate;
        rear_lon = u * cd + rear_lateral * sd;
        rear_lat = rear_lateral * cd - u * sd;
        wheel = k->steer_drive ? rear_lon : u;
    } else {
        wheel = speed;
    }
    f_drive = k->force_per_amp * i_d - k->viscous_force * wheel - op->rolling_force * tanh(wheel * inv_smooth);
    if (k->dynamic) {
        double den, f_front, f_rear, lim, q, f_x, rear_f_y, r, d_yaw_rate;
        den = u > floor_speed ? u : (u < -floor_speed ? -u : floor_speed);
        f_front = -stiffness_front * lateral / den;
        lim = stiffness_front * k->limit_front;
        if (f_front > lim) {
            f_front = lim * third;
        } else if (f_front < -lim) {
            f_front = -lim * third;
        } else if (f_front != 0.0) {
            q = (f_front > 0.0 ? f_front : -f_front) / lim;
            f_front *= 1.0 - q + q * q * third;
        }
        den = rear_lon > floor_speed ? rear_lon : (rear_lon < -floor_speed ? -rear_lon : floor_speed);
        f_rear = -stiffness_rear * rear_lat / den;
        lim = stiffness_rear * k->limit_rear;
        if (f_rear > lim) {
            f_rear = lim * third;
        } else if (f_rear < -lim) {
            f_rear = -lim * third;
        } else if (f_rear != 0.0) {
            q = (f_rear > 0.0 ? f_rear : -f_rear) / lim;
            f_rear *= 1.0 - q + q * q * third;
        }
        if (k->steer_drive) {
            f_x = f_drive * cd - f_rear * sd;
            rear_f_y = f_rear * cd + f_drive * sd;
        } else {
            f_x = f_drive - f_rear * sd;
            rear_f_y = f_rear * cd;
        }
        r = yaw_rate;
        d_yaw_rate = (op->cg_x * f_front - op->rear_arm * rear_f_y) * op->inv_yaw_inertia;
        out.d_speed = (f_x - op->grade_force + op->mass * (lateral - op->cg_x * r) * r) * op->inv_drive_mass;
        out.d_lateral = (f_front + rear_f_y + f_external) * op->inv_mass - u * r + op->cg_x * d_yaw_rate;
        out.d_yaw_rate = d_yaw_rate;
        out.u = u;
        out.r = r;
        out.wheel = wheel;
        return out;
    }
    {
        double m_eff, half_dm, generalized, r;
        if (k->steer_drive) {
            cd = cos(delta);
            sd = sin(delta);
            u = speed * cd;
            r = -speed * sd * k->inv_wheelbase;
            m_eff = op->rotor_mass + op->mass * cd * cd + op->yaw_mass * sd * sd;
            half_dm = (op->yaw_mass - op->mass) * sd * cd;
            generalized = f_drive - op->grade_force * cd;
        } else {
            double t = tan(delta);
            u = speed;
            r = -speed * t * k->inv_wheelbase;
            m_eff = op->drive_mass + op->yaw_mass * t * t;
            half_dm = op->yaw_mass * t * (1.0 + t * t);
            generalized = f_drive - op->grade_force;
        }
        out.d_speed = (generalized - half_dm * delta_rate * speed) / m_eff;
        out.d_lateral = 0.0;
        out.d_yaw_rate = 0.0;
        out.u = u;
        out.r = r;
        out.wheel = wheel;
        return out;
    }
}

/* _drive_motor_speed */
static double drive_motor_speed(const plant_state *s, const plant_params *p) {
    double speed = s->speed;
    if (s->k.dynamic && s->k.steer_drive) {
        double delta = s->steer_angle;
        speed = speed * cos(delta) + (s->lateral - p->wheelbase * s->yaw_rate) * sin(delta);
    }
    return speed * p->drive_gear_ratio / p->wheel_radius;
}

/* _draw_noise */
static void draw_noise(plant_state *s, const plant_params *p) {
    s->noise[0] = random_gauss(&s->random, 0.0, p->position_noise_std);
    s->noise[1] = random_gauss(&s->random, 0.0, p->position_noise_std);
    s->noise[2] = random_gauss(&s->random, 0.0, p->yaw_noise_std);
    s->noise[3] = random_gauss(&s->random, 0.0, p->speed_noise_std);
    s->noise[4] = random_gauss(&s->random, 0.0, p->fork_height_noise_std);
}

/* _drive_resistance */
static double drive_resistance(const plant_params *p, double temperature) {
    if (!p->thermal_model) return p->drive_resistance;
    return p->drive_resistance * (1.0 + p->copper_temperature_coefficient
                                  * (temperature - RESISTANCE_REFERENCE_TEMPERATURE));
}

/* ---- lifecycle ------------------------------------------------------------------------------ */

/* __init__'s constants and chassis.build_chassis's. */
static void fold_constants(plant_constants *k, const plant_params *p) {
    double gear_per_radius = p->drive_gear_ratio / p->wheel_radius;
    double steer_inertia = p->steer_rotor_inertia * square(p->steer_gear_ratio) + p->steer_wheel_inertia;
    memset(k, 0, sizeof *k);
    k->dynamic = p->model == PLANT_DYNAMIC;
    k->steer_drive = p->configuration == PLANT_STEER_DRIVE;
    k->kinematic_steer_drive = k->steer_drive && !k->dynamic;
    k->fork_tip_ahead = p->fork_length - p->fork_heel_x;
    k->inv_drive_inductance = 1.0 / p->drive_inductance;
    k->nominal_drive_r_over_l = p->drive_resistance * k->inv_drive_inductance;
    k->steer_quantum = p->steer_encoder_counts ? 2.0 * PI / (double)p->steer_encoder_counts : 0.0;
    k->drive_quantum = p->drive_encoder_counts ? 2.0 * PI / (double)p->drive_encoder_counts : 0.0;
    k->noise_on = p->position_noise_std != 0.0 || p->yaw_noise_std != 0.0 || p->speed_noise_std != 0.0
                  || p->fork_height_noise_std != 0.0;
    k->measured = k->noise_on || p->steer_encoder_counts || p->drive_encoder_counts;
    k->inv_scrub_speed = 1.0 / p->steer_scrub_speed;
    k->drive_emf = p->drive_motor_constant * gear_per_radius / p->drive_inductance;
    k->steer_emf = p->steer_motor_constant * p->steer_gear_ratio / p->steer_inductance;
    k->steer_torque = p->steer_motor_constant * p->steer_gear_ratio / steer_inertia;
    k->inv_steer_inertia = 1.0 / steer_inertia;
    k->inv_steer_inductance = 1.0 / p->steer_inductance;
    k->four_r_internal = 4.0 * p->battery_internal_resistance;
    k->gear_per_radius = gear_per_radius;
    k->rotor_mass = p->drive_rotor_inertia * square(gear_per_radius);
    k->inv_wheelbase = 1.0 / p->wheelbase;
    k->force_per_amp = p->drive_motor_constant * gear_per_radius;
    k->viscous_force = p->drive_viscous_friction * square(gear_per_radius);
    k->limit_front = 3.0 * p->friction_coefficient / p->cornering_coefficient_front;
    k->limit_rear = 3.0 * p->friction_coefficient / p->cornering_coefficient_rear;
}

int plant_reset(plant_state *s, const plant_params *p, char *message, size_t size) {
    int status = plant_validate(p, message, size), i;
    double delta, speed, yaw_rate, discriminant;
    if (status) return status;
    memset(s, 0, sizeof *s);
    fold_constants(&s->k, p);
    for (i = 0; i < PLANT_N_INPUTS; i++) s->inputs[i] = 0.0;
    s->inputs[PLANT_IN_STEER_FRICTION_SCALE] = 1.0;
    s->accel = 0.0;
    set_operating_point(s, p, 0.0, 0.0, 1.0);
    delta = p->steer_angle0;
    if (!s->k.dynamic) {
        speed = p->v0;
        yaw_rate = 0.0;
    } else if (s->k.steer_drive) {
        speed = p->v0 * cos(delta);
        yaw_rate = -p->v0 * sin(delta) / p->wheelbase;
    } else {
        speed = p->v0;
        yaw_rate = -p->v0 * tan(delta) / p->wheelbase;
    }
    s->x = p->x0;
    s->y = p->y0;
    s->yaw = p->yaw0;
    s->speed = speed;
    s->lateral = 0.0;
    s->yaw_rate = yaw_rate;
    s->drive_current = 0.0;
    s->steer_angle = delta;
    s->steer_rate = p->steer_rate0;
    s->steer_current = 0.0;
    s->spool = 0.0;
    s->fork_height = p->fork_height0;
    s->u = s->k.kinematic_steer_drive ? speed * cos(delta) : speed;
    s->temperature = p->ambient_temperature;
    s->applied_drive_voltage = s->applied_steer_voltage = 0.0;
    s->pump_power = 0.0;
    /* battery_terminal_voltage(ocv, R_int, auxiliary_power) */
    discriminant = square(p->battery_open_circuit_voltage) - 4.0 * p->battery_internal_resistance * p->auxiliary_power;
    s->battery_voltage = discriminant > 0.0 ? 0.5 * (p->battery_open_circuit_voltage + sqrt(discriminant))
                                            : 0.5 * p->battery_open_circuit_voltage;
    update_args(s, p);
    random_seed(&s->random, p->noise_seed);
    s->motor_angle = 0.0;
    s->true_motor_speed = s->motor_speed_measured = drive_motor_speed(s, p);
    for (i = 0; i < 5; i++) s->noise[i] = 0.0;
    if (s->k.noise_on) draw_noise(s, p);
    s->has_plan = 0;
    return PLANT_OK;
}

/* _make_plan (the time ticks are the FMU's business, not kept here). */
static int make_plan(plant_plan *plan, const plant_params *p, const plant_constants *k, double h, char *message,
                     size_t size) {
    char text[48];
    double decays[4];
    int substeps;
    if (!(isfinite(h) && h >= 0.0)) {
        float_repr(h, text, sizeof text);
        if (message && size) snprintf(message, size, "step size h = %s must be a finite number >= 0", text);
        return PLANT_BAD_STEP;
    }
    if (0.0 < h && h < 0x1p-47) {
        float_repr(h, text, sizeof text);
        if (message && size) snprintf(message, size, "step size h = %s is below 2**-47 s", text);
        return PLANT_BAD_STEP;
    }
    if (h != 0.0) {
        double n = ceil(h / p->max_step * (1.0 - 1e-12));
        substeps = n > 1.0 ? (int)n : 1;
    } else {
        substeps = 0;
    }
    plan->h = h;
    plan->substeps = substeps;
    plan->dt = h != 0.0 ? h / substeps : 0.0;
    plan->inv_dt = plan->dt != 0.0 ? 1.0 / plan->dt : HUGE_VAL;
    plan->half = 0.5 * plan->dt;
    plan->sixth = plan->dt / 6.0;
    plan->spool_decay = exp(-plan->dt / p->valve_time_constant);
    plan->spool_decay_half = exp(-0.5 * plan->dt / p->valve_time_constant);
    rl_decay(p->steer_resistance / p->steer_inductance, plan->dt, decays);
    plan->steer_e = decays[0];
    plan->steer_g = decays[1];
    plan->steer_e_half = decays[2];
    plan->steer_g_half = decays[3];
    rl_decay(k->nominal_drive_r_over_l, plan->dt, decays);
    plan->drive_e = decays[0];
    plan->drive_g = decays[1];
    plan->drive_e_half = decays[2];
    plan->drive_g_half = decays[3];
    return PLANT_OK;
}

/* ForkliftPlantModel.step */
int plant_step(plant_state *s, const plant_params *p, double h, const double in[PLANT_N_INPUTS], char *message,
               size_t size) {
    const plant_constants *k = &s->k;
    const plant_operating_point *op = &s->op;
    double drive_v = in[0], steer_v = in[1], valve = in[2], payload = in[3], slope = in[4], stuck = in[5];
    double friction = in[6], cross_slope = in[7], lateral_force = in[8];
    int i, jammed, n, thermal = p->thermal_model;
    if (!s->has_plan || h != s->plan.h) {
        plant_plan plan;
        int status = make_plan(&plan, p, k, h, message, size);
        if (status) return status;
        s->plan = plan;
        s->has_plan = 1;
    }
    for (i = 0; i < PLANT_N_INPUTS; i++) {
        if (!isfinite(in[i])) {
            char text[48];
            float_repr(in[i], text, sizeof text);
            if (message && size) snprintf(message, size, "input '%s' = %s is not a finite number", plant_input_names[i], text);
            return PLANT_BAD_INPUT;
        }
    }
    valve = valve < -1.0 ? -1.0 : (valve > 1.0 ? 1.0 : valve);
    payload = payload < 0.0 ? 0.0 : payload;
    friction = friction < 0.0 ? 0.0 : friction;
    if (payload != op->payload || slope != op->slope || friction != op->friction_scale)
        set_operating_point(s, p, payload, slope, friction);
    jammed = stuck > 0.5;
    s->inputs[0] = drive_v;
    s->inputs[1] = steer_v;
    s->inputs[2] = valve;
    s->inputs[3] = payload;
    s->inputs[4] = slope;
    s->inputs[5] = jammed ? 1.0 : 0.0;
    s->inputs[6] = friction;
    s->inputs[7] = cross_slope;
    s->inputs[8] = lateral_force;
    if (cross_slope != op->cross_slope || lateral_force != op->lateral_force || !s->has_args) update_args(s, p);
    if (h == 0.0) return PLANT_OK;

    {
        const plant_plan *plan = &s->plan;
        const double delta_max = p->steer_angle_max, fork_min = p->fork_height_min, fork_max = p->fork_height_max;
        const double auxiliary_power = p->auxiliary_power, ocv = p->battery_open_circuit_voltage;
        const double four_r_internal = k->four_r_internal, inv_drive_l = k->inv_drive_inductance;
        const double inv_steer_l = k->inv_steer_inductance, drive_emf = k->drive_emf, steer_emf = k->steer_emf;
        const double steer_torque = k->steer_torque, inv_steer_inertia = k->inv_steer_inertia;
        const double pump_power_per_speed = op->pump_power_per_speed, droop = op->droop;
        const double dead_zone = p->valve_dead_zone, lift_gain = op->lift_gain, lower_gain = op->lower_gain;
        const double lower_limit = p->lower_speed_limit, weight = op->weight_tilted;
        const double static_rear = op->static_rear_tilted, transfer = op->transfer_per_height;
        const double grade_accel = op->grade_accel, height_moment = op->height_moment;
        const double lifted_mass = op->lifted_mass, op_mass = op->mass;
        const double coefficient_front = p->cornering_coefficient_front;
        const double coefficient_rear = p->cornering_coefficient_rear, scrub_per_newton = op->scrub_per_newton;
        const double inv_scrub_speed = k->inv_scrub_speed, steer_viscous = op->steer_viscous;
        const double inv_smooth = 1.0 / SMOOTH_SIGN_SPEED;
        const double dt = plan->dt, inv_dt = plan->inv_dt, half = plan->half, sixth = plan->sixth;
        const double spool_decay = plan->spool_decay, spool_decay_half = plan->spool_decay_half;
        const double steer_e = plan->steer_e, steer_g = plan->steer_g, steer_e_half = plan->steer_e_half;
        const double steer_g_half = plan->steer_g_half;
        double drive_e = plan->drive_e, drive_g = plan->drive_g, drive_e_half = plan->drive_e_half;
        double drive_g_half = plan->drive_g_half;
        double x = s->x, y = s->y, yaw = s->yaw, speed = s->speed, lateral = s->lateral, yaw_rate = s->yaw_rate;
        double i_d = s->drive_current, delta = s->steer_angle, rate = s->steer_rate, i_s = s->steer_current;
        double spool = s->spool, fork = s->fork_height, bus = s->battery_voltage, temperature = s->temperature;
        double c_front = s->stiffness_front, c_rear = s->stiffness_rear, f_external = s->f_external;
        double scrub = s->scrub, u_previous = s->u, accel = s->accel, pump_power = s->pump_power;
        double cg_height = s->cg_height, rear = s->steer_wheel_load;
        double vd = 0.0, vs = 0.0, fork_rate_start = 0.0;
        n = plan->substeps;
        if (!jammed) fork_rate_start = fork_rate(spool, dead_zone, lift_gain, lower_gain, lower_limit, droop);
        for (i = 0; i < n; i++) {
            double drive_source, steer_source, i_start, d_rate, i_d_mid, i_s_mid, yaw_mid, lateral_mid, rate_mid;
            double cy, sy, spool_end, lift_speed, discriminant, u_end;
            chassis_rates c;
            vd = drive_v;
            vs = steer_v;
            if (vd > bus || vd < -bus || vs > bus || vs < -bus)
                clamp_to_bus(&vd, &vs, i_d, i_s, auxiliary_power + pump_power, ocv, four_r_internal, bus);
            drive_source = vd * inv_drive_l;
            steer_source = vs * inv_steer_l;
            if (thermal) {
                double decays[4];
                rl_decay(drive_resistance(p, temperature) * k->inv_drive_inductance, dt, decays);
                drive_e = decays[0];
                drive_g = decays[1];
                drive_e_half = decays[2];
                drive_g_half = decays[3];
            }
            i_start = i_d;
            c = chassis(s, p, speed, lateral, yaw_rate, i_d, delta, rate, c_front, c_rear, f_external);
            d_rate = (steer_torque * i_s - (steer_viscous * rate + scrub * tanh(rate * inv_smooth)) * inv_steer_inertia);
            i_d_mid = drive_e_half * i_d + drive_g_half * (drive_source - drive_emf * c.wheel);
            i_s_mid = steer_e_half * i_s + steer_g_half * (steer_source - steer_emf * rate);
            yaw_mid = yaw + half * c.r;
            lateral_mid = lateral + half * c.d_lateral;
            rate_mid = rate + half * d_rate;
            c = chassis(s, p, speed + half * c.d_speed, lateral_mid, yaw_rate + half * c.d_yaw_rate, i_d_mid,
                        delta + half * rate, rate_mid, c_front, c_rear, f_external);
            d_rate = (steer_torque * i_s_mid
                      - (steer_viscous * rate_mid + scrub * tanh(rate_mid * inv_smooth)) * inv_steer_inertia);
            cy = cos(yaw_mid);
            sy = sin(yaw_mid);
            x += dt * (c.u * cy - lateral_mid * sy);
            y += dt * (c.u * sy + lateral_mid * cy);
            yaw += dt * c.r;
            speed += dt * c.d_speed;
            lateral += dt * c.d_lateral;
            yaw_rate += dt * c.d_yaw_rate;
            i_d = drive_e * i_d + drive_g * (drive_source - drive_emf * c.wheel);
            delta += dt * rate_mid;
            rate += dt * d_rate;
            i_s = steer_e * i_s + steer_g * (steer_source - steer_emf * rate_mid);
            if (delta > delta_max) {
                delta = delta_max;
                if (rate > 0.0) rate = 0.0;
            } else if (delta < -delta_max) {
                delta = -delta_max;
                if (rate < 0.0) rate = 0.0;
            }

            spool_end = valve + (spool - valve) * spool_decay;
            lift_speed = 0.0;
            if (!jammed) {
                double fork_rate_end = fork_rate(spool_end, dead_zone, lift_gain, lower_gain, lower_limit, droop);
                fork += sixth * (fork_rate_start + fork_rate_end
                                 + 4.0 * fork_rate(valve + (spool - valve) * spool_decay_half, dead_zone, lift_gain,
                                                   lower_gain, lower_limit, droop));
                if (fork >= fork_max) {
                    fork = fork_max;
                } else {
                    if (fork_rate_end + droop > 0.0) lift_speed = fork_rate_end + droop;
                    if (fork < fork_min) fork = fork_min;
                }
                fork_rate_start = fork_rate_end;
            }
            spool = spool_end;

            pump_power = lift_speed * pump_power_per_speed;
            discriminant = ocv * ocv - four_r_internal * (vd * i_d + vs * i_s + auxiliary_power + pump_power);
            bus = discriminant > 0.0 ? 0.5 * (ocv + sqrt(discriminant)) : 0.5 * ocv;
            u_end = k->kinematic_steer_drive ? speed * cos(delta) : speed;
            accel = (u_end - u_previous) * inv_dt;
            u_previous = u_end;
            cg_height = (height_moment + lifted_mass * fork) / op_mass;
            rear = static_rear + transfer * cg_height * (accel + grade_accel);
            rear = rear < 0.0 ? 0.0 : (rear > weight ? weight : rear);
            c_front = coefficient_front * (weight - rear);
            c_rear = coefficient_rear * rear;
            scrub = scrub_per_newton * rear / (1.0 + (u_end > 0.0 ? u_end : -u_end) * inv_scrub_speed);
            if (thermal) {
                double loss = 0.5 * drive_resistance(p, temperature) * (i_start * i_start + i_d * i_d);
                temperature += dt * (loss - (temperature - p->ambient_temperature) / p->winding_thermal_resistance)
                               / p->winding_thermal_capacity;
            }
        }
        s->x = x;
        s->y = y;
        s->yaw = yaw;
        s->speed = speed;
        s->lateral = lateral;
        s->yaw_rate = yaw_rate;
        s->drive_current = i_d;
        s->steer_angle = delta;
        s->steer_rate = rate;
        s->steer_current = i_s;
        s->u = u_previous;
        s->accel = accel;
        s->cg_height = cg_height;
        s->steer_wheel_load = rear;
        s->stiffness_front = c_front;
        s->stiffness_rear = c_rear;
        s->f_external = f_external;
        s->scrub = scrub;
        s->spool = spool;
        s->fork_height = fork;
        s->battery_voltage = bus;
        s->temperature = temperature;
        s->applied_drive_voltage = vd;
        s->applied_steer_voltage = vs;
        s->pump_power = pump_power;
    }
    if (k->measured) { /* _measure(h) */
        if (k->drive_quantum != 0.0) {
            double quantum = k->drive_quantum, before = floor(s->motor_angle / quantum);
            double speed = drive_motor_speed(s, p);
            s->motor_angle += 0.5 * h * (s->true_motor_speed + speed);
            s->true_motor_speed = speed;
            s->motor_speed_measured = (floor(s->motor_angle / quantum) - before) * quantum / h;
        }
        if (k->noise_on) draw_noise(s, p);
    }
    return PLANT_OK;
}

/* ForkliftPlantModel.outputs */
void plant_outputs(const plant_state *s, const plant_params *p, double out[PLANT_N_OUTPUTS]) {
    const plant_constants *k = &s->k;
    const plant_operating_point *op = &s->op;
    const double wheelbase = p->wheelbase, cg_x = op->cg_x, tip = k->fork_tip_ahead;
    const double tip_longitudinal = -op->tip_longitudinal_share, tip_lateral = op->tip_lateral_share;
    double x = s->x, y = s->y, yaw = s->yaw, speed = s->speed, lateral = s->lateral, yaw_rate = s->yaw_rate;
    double i_d = s->drive_current, delta = s->steer_angle, rate = s->steer_rate, i_s = s->steer_current;
    double v, wheel, lateral_accel, front_slip, rear_slip, motor_speed, fork, fork_velocity, cg_height, f_x, f_y;
    double across, ltr, front_edge, bus, battery_current, cy, sy;
    if (k->dynamic) {
        chassis_rates d = chassis(s, p, speed, lateral, yaw_rate, i_d, delta, rate, s->stiffness_front,
                                  s->stiffness_rear, s->f_external);
        double rear_lateral, cd, sd, rear_lon;
        v = wheel = speed;
        lateral_accel = d.d_lateral - cg_x * d.d_yaw_rate + speed * yaw_rate;
        front_slip = atan2(lateral, fabs(speed));
        rear_lateral = lateral - wheelbase * yaw_rate;
        cd = cos(delta);
        sd = sin(delta);
        rear_lon = speed * cd + rear_lateral * sd;
        rear_slip = atan2(rear_lateral * cd - speed * sd, fabs(rear_lon));
        if (k->steer_drive) wheel = rear_lon;
    } else {
        wheel = speed;
        if (k->steer_drive) {
            v = speed * cos(delta);
            yaw_rate = -speed * sin(delta) / wheelbase;
        } else {
            v = speed;
            yaw_rate = -speed * tan(delta) / wheelbase;
        }
        lateral_accel = v * yaw_rate;
        front_slip = rear_slip = 0.0;
    }
    motor_speed = wheel * k->gear_per_radius;
    fork = s->fork_height;
    fork_velocity = s->inputs[PLANT_IN_FORK_STUCK] != 0.0 ? 0.0 : op_fork_rate(op, p, s->spool);
    if ((fork >= p->fork_height_max && fork_velocity > 0.0) || (fork <= p->fork_height_min && fork_velocity < 0.0))
        fork_velocity = 0.0;
    cg_height = s->cg_height;
    f_x = -s->accel - op->grade_accel;
    f_y = -lateral_accel + (s->inputs[PLANT_IN_LATERAL_FORCE] - op->mass_gravity_cross) * op->inv_mass;
    across = tip_lateral * f_y;
    ltr = cg_height * op->tip_distance_g * (tip_longitudinal * f_x + (across > 0.0 ? across : -across));
    front_edge = cg_height * f_x * op->front_edge_g;
    if (front_edge > ltr) ltr = front_edge;
    bus = s->battery_voltage;
    battery_current = (s->applied_drive_voltage * i_d + s->applied_steer_voltage * i_s + p->auxiliary_power
                       + s->pump_power) / bus;
    if (k->measured) {
        x = x + s->noise[0];
        y = y + s->noise[1];
        yaw = yaw + s->noise[2];
        v = v + s->noise[3];
        fork = fork + s->noise[4];
        if (k->steer_quantum != 0.0) delta = rint(delta / k->steer_quantum) * k->steer_quantum;
        if (k->drive_quantum != 0.0) motor_speed = s->motor_speed_measured;
    }
    cy = cos(yaw);
    sy = sin(yaw);
    out[PLANT_OUT_X] = x;
    out[PLANT_OUT_Y] = y;
    out[PLANT_OUT_YAW] = yaw;
    out[PLANT_OUT_V] = v;
    out[PLANT_OUT_YAW_RATE] = yaw_rate;
    out[PLANT_OUT_STEER_ANGLE] = delta;
    out[PLANT_OUT_STEER_RATE] = rate;
    out[PLANT_OUT_DRIVE_CURRENT] = i_d;
    out[PLANT_OUT_STEER_CURRENT] = i_s;
    out[PLANT_OUT_DRIVE_MOTOR_SPEED] = motor_speed;
    out[PLANT_OUT_STEER_MOTOR_SPEED] = rate * p->steer_gear_ratio;
    out[PLANT_OUT_FORK_HEIGHT] = fork;
    out[PLANT_OUT_FORK_VELOCITY] = fork_velocity;
    out[PLANT_OUT_BATTERY_VOLTAGE] = bus;
    out[PLANT_OUT_TIP_MARGIN] = 1.0 - ltr;
    out[PLANT_OUT_FORK_TIP_X] = x + tip * cy;
    out[PLANT_OUT_FORK_TIP_Y] = y + tip * sy;
    out[PLANT_OUT_LOAD_TRANSFER_RATIO] = ltr;
    out[PLANT_OUT_LATERAL_ACCEL] = lateral_accel;
    out[PLANT_OUT_REAR_AXLE_Y] = y - wheelbase * sy;
    out[PLANT_OUT_WINDING_TEMPERATURE] = s->temperature;
    out[PLANT_OUT_STEER_WHEEL_LOAD] = s->steer_wheel_load;
    out[PLANT_OUT_CG_HEIGHT] = cg_height;
    out[PLANT_OUT_LATERAL_VELOCITY] = lateral;
    out[PLANT_OUT_FRONT_SLIP_ANGLE] = front_slip;
    out[PLANT_OUT_REAR_SLIP_ANGLE] = rear_slip;
    out[PLANT_OUT_BATTERY_CURRENT] = battery_current;
    out[PLANT_OUT_PAYLOAD_MEASURED] = s->inputs[PLANT_IN_PAYLOAD_MASS];
}
