/* The forklift plant physics in C99: the twin of forklift_cosim/plant/model.py.
 *
 * plant/model.py (ForkliftPlantModel) and plant/params.py (PlantParams) are the reference;
 * this library does the same arithmetic in the same order, with the same libm functions, so
 * that its outputs agree with the Python model's to 1e-9 relative over long runs (bit for bit
 * on the same libm). tests/native/test_plant_twin.py checks it.
 *
 * No FMI and no dependency beyond libm. No defaults live here: PlantParams is their one
 * declaration, and the FMU's generated variable table fills plant_params from it.
 *
 * Compile as ISO C99 (-std=c99), or else with -ffp-contract=off: a fused multiply-add changes
 * the rounding of a*b+c and with it the twinning.
 *
 * Usage:
 *     plant_params p = {...};           every field, as PlantParams holds it
 *     plant_state s;                    plain data: memcpy saves and restores a state exactly
 *     char message[PLANT_MESSAGE_SIZE];
 *     if (plant_reset(&s, &p, message, sizeof message)) -> bad parameter, message says which
 *     plant_step(&s, &p, 0.0, inputs, ...)   take in the start inputs (as the Python FMU does)
 *     plant_outputs(&s, &p, outputs)
 *     each step: if (plant_step(&s, &p, h, inputs, message, sizeof message)) -> error, state unchanged
 *                plant_outputs(&s, &p, outputs)
 * The params must not change between plant_reset and the last plant_step of a run (a state
 * holds constants folded from them).
 */
#ifndef FORKLIFT_PLANT_MODEL_H
#define FORKLIFT_PLANT_MODEL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Enumerations: the FMI Enumeration values (1-based, the order of params.py's CONFIGURATIONS
 * and MODELS), so an fmi2Integer passes straight through. */
enum { PLANT_COUNTERBALANCE = 1, PLANT_STEER_DRIVE = 2 };
enum { PLANT_KINEMATIC = 1, PLANT_DYNAMIC = 2 };

/* Inputs, in plant/model.py's INPUT_NAMES order. */
enum {
    PLANT_IN_DRIVE_VOLTAGE, PLANT_IN_STEER_VOLTAGE, PLANT_IN_VALVE_CMD, PLANT_IN_PAYLOAD_MASS,
    PLANT_IN_SLOPE, PLANT_IN_FORK_STUCK, PLANT_IN_STEER_FRICTION_SCALE, PLANT_IN_CROSS_SLOPE,
    PLANT_IN_LATERAL_FORCE,
    PLANT_N_INPUTS
};

/* Outputs, in plant/model.py's OUTPUT_NAMES order. */
enum {
    PLANT_OUT_X, PLANT_OUT_Y, PLANT_OUT_YAW, PLANT_OUT_V, PLANT_OUT_YAW_RATE, PLANT_OUT_STEER_ANGLE,
    PLANT_OUT_STEER_RATE, PLANT_OUT_DRIVE_CURRENT, PLANT_OUT_STEER_CURRENT, PLANT_OUT_DRIVE_MOTOR_SPEED,
    PLANT_OUT_STEER_MOTOR_SPEED, PLANT_OUT_FORK_HEIGHT, PLANT_OUT_FORK_VELOCITY, PLANT_OUT_BATTERY_VOLTAGE,
    PLANT_OUT_TIP_MARGIN, PLANT_OUT_FORK_TIP_X, PLANT_OUT_FORK_TIP_Y, PLANT_OUT_LOAD_TRANSFER_RATIO,
    PLANT_OUT_LATERAL_ACCEL, PLANT_OUT_REAR_AXLE_Y, PLANT_OUT_WINDING_TEMPERATURE,
    PLANT_OUT_STEER_WHEEL_LOAD, PLANT_OUT_CG_HEIGHT, PLANT_OUT_LATERAL_VELOCITY,
    PLANT_OUT_FRONT_SLIP_ANGLE, PLANT_OUT_REAR_SLIP_ANGLE, PLANT_OUT_BATTERY_CURRENT,
    PLANT_OUT_PAYLOAD_MEASURED,
    PLANT_N_OUTPUTS
};

/* INPUT_NAMES and OUTPUT_NAMES, for hosts and the twin test's order check. */
extern const char *const plant_input_names[PLANT_N_INPUTS];
extern const char *const plant_output_names[PLANT_N_OUTPUTS];

/* Status of plant_reset / plant_validate / plant_step; a nonzero one comes with a message
 * (the Python exception's text). */
enum {
    PLANT_OK = 0,
    PLANT_BAD_PARAMETER = 1, /* PlantParams.validate's ParameterError */
    PLANT_BAD_INPUT = 2,     /* step(): "input 'name' = nan is not a finite number" (ValueError) */
    PLANT_BAD_STEP = 3       /* step(): the step size h is not finite, < 0 or below 2**-47 s (ValueError) */
};
#define PLANT_MESSAGE_SIZE 256

/* PlantParams: every field, same name, same order; units and meanings in plant/params.py.
 * Python bool and int fields are int here, str fields the enumerations above. */
typedef struct {
    int configuration; /* PLANT_COUNTERBALANCE or PLANT_STEER_DRIVE */
    int model;         /* PLANT_KINEMATIC or PLANT_DYNAMIC */
    double wheelbase, track_front, wheel_radius, cg_empty_x, cg_empty_z, carriage_mass, carriage_cg_x,
        carriage_cg_z, payload_cg_x, payload_cg_z, fork_heel_x, fork_length;
    double mass_empty, payload_rated, yaw_gyration_radius, payload_yaw_extent;
    double cornering_coefficient_front, cornering_coefficient_rear, friction_coefficient, rolling_resistance;
    double drive_gear_ratio, drive_resistance, drive_inductance, drive_motor_constant, drive_rotor_inertia,
        drive_viscous_friction;
    double battery_open_circuit_voltage, battery_internal_resistance, auxiliary_power;
    int thermal_model; /* 0 or 1 */
    double ambient_temperature, winding_thermal_capacity, winding_thermal_resistance,
        copper_temperature_coefficient;
    double steer_angle_max, steer_gear_ratio, steer_resistance, steer_inductance, steer_motor_constant,
        steer_rotor_inertia, steer_wheel_inertia, steer_viscous_friction, steer_coulomb_per_newton,
        steer_scrub_speed;
    double fork_height_min, fork_height_max, valve_dead_zone, valve_time_constant, cylinder_area,
        supply_pressure, lift_speed_max, lower_speed_max, lower_speed_limit, cylinder_leakage;
    double max_step;
    double x0, y0, yaw0, v0, steer_angle0, steer_rate0, fork_height0;
    int noise_seed; /* random.Random(noise_seed); a negative seed acts as its absolute value, as in CPython */
    double position_noise_std, yaw_noise_std, speed_noise_std;
    int steer_encoder_counts, drive_encoder_counts;
    double fork_height_noise_std;
} plant_params;

/* CPython's random.Random: MT19937 and gauss()'s cached second value. */
typedef struct {
    uint32_t mt[624];
    int index;
    int has_gauss_next;
    double gauss_next;
} plant_random;

/* Quantities of the slowly varying inputs payload, slope and steer friction scale (the Python
 * operating_point.OperatingPoint plus what _set_operating_point folds), and of the cross slope (_update_args,
 * _build_hot, _build_output_constants). Derived data, kept in the state so that a copied state
 * needs no recomputation. */
typedef struct {
    double payload, slope, friction_scale; /* the inputs these were made for */
    double mass, cg_x, yaw_inertia, weight, grade_force, rolling_force, steer_viscous, static_rear,
        transfer_per_height, grade_accel, scrub_per_newton, load_pressure, lift_gain, lower_gain, droop,
        pump_power_per_speed, height_moment, lifted_mass, tip_distance, tip_lateral_share,
        tip_longitudinal_share;
    double rotor_mass, drive_mass, inv_drive_mass, yaw_mass, rear_arm, inv_mass, inv_yaw_inertia;
    /* cross-slope dependent; valid when has_args */
    double cross_slope, lateral_force;    /* the inputs below were made for */
    double weight_tilted, static_rear_tilted, mass_gravity_cross, tip_distance_g, front_edge_g;
} plant_operating_point;

/* A communication step's internal step plan (Python _make_plan), for the step size h. */
typedef struct {
    double h; /* the step size it was made for; valid when has_plan */
    int substeps;
    double dt, inv_dt, half, sixth, spool_decay, spool_decay_half;
    double steer_e, steer_g, steer_e_half, steer_g_half, drive_e, drive_g, drive_e_half, drive_g_half;
} plant_plan;

/* Constants folded once per parameter set (ForkliftPlantModel.__init__, chassis.build_chassis, _build_hot). */
typedef struct {
    int dynamic, steer_drive, kinematic_steer_drive, noise_on, measured;
    double fork_tip_ahead, inv_drive_inductance, nominal_drive_r_over_l, steer_quantum, drive_quantum,
        inv_scrub_speed, drive_emf, steer_emf, steer_torque, inv_steer_inertia, inv_steer_inductance,
        four_r_internal, gear_per_radius, rotor_mass, inv_wheelbase, force_per_amp, viscous_force,
        limit_front, limit_rear;
} plant_constants;

/* Everything the model keeps. Plain data, no pointers: memcpy is get/set FMU state. */
typedef struct {
    double inputs[PLANT_N_INPUTS]; /* as step() holds them: valve, payload, friction clamped, fork_stuck 0/1 */
    /* the Python _state tuple */
    double x, y, yaw, speed, lateral, yaw_rate, drive_current, steer_angle, steer_rate, steer_current;
    double spool, fork_height, temperature, battery_voltage, pump_power;
    double applied_drive_voltage, applied_steer_voltage;
    double accel, u; /* the front axle's forward acceleration over the last internal step, its speed */
    double cg_height, steer_wheel_load;
    /* the chassis derivative's per-step arguments (Python _args) */
    int has_args;
    double stiffness_front, stiffness_rear, f_external, scrub;
    /* measurement: drive encoder and noise */
    double motor_angle, true_motor_speed, motor_speed_measured;
    double noise[5]; /* x, y, yaw, v, fork_height */
    plant_random random;
    /* derived caches */
    plant_constants k;
    plant_operating_point op;
    int has_plan;
    plant_plan plan;
} plant_state;

/* PlantParams.validate(): PLANT_OK, or PLANT_BAD_PARAMETER and ParameterError's message
 * ("parameter 'wheelbase' = -1.0 is invalid: allowed a finite value > 0"). */
int plant_validate(const plant_params *params, char *message, size_t message_size);

/* ForkliftPlantModel(params) then reset(): validates (as plant_validate), then sets the
 * initial state from x0 .. fork_height0 and seeds the noise. */
int plant_reset(plant_state *state, const plant_params *params, char *message, size_t message_size);

/* ForkliftPlantModel.step(h, inputs): advance exactly h seconds (h = 0: only take in the inputs)
 * with the inputs (PLANT_IN_* order) held. On a nonzero status the state is unchanged. */
int plant_step(plant_state *state, const plant_params *params, double h, const double inputs[PLANT_N_INPUTS],
               char *message, size_t message_size);

/* ForkliftPlantModel.outputs(): the measured outputs in PLANT_OUT_* order. */
void plant_outputs(const plant_state *state, const plant_params *params, double outputs[PLANT_N_OUTPUTS]);

#ifdef __cplusplus
}
#endif

#endif
