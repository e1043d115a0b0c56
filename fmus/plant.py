"""ForkliftPlant: the three-wheel electric forklift as an FMU (physics in forklift_cosim.plant)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Sequence

import math
from dataclasses import replace

from forklift_cosim.fmus.base import INPUT, OUTPUT, PARAMETER, FmuBase, Var, real
from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import CONFIGURATIONS, MODELS, STEER_LIMIT_BY_CONFIGURATION, PlantParams

_DEFAULTS = PlantParams()

# (unit, description) of every plant signal; the order of inputs and outputs is the model's.
SIGNALS: dict[str, tuple[str, str]] = {
    "drive_voltage": ("V", "drive motor terminal voltage (q-axis), limited by the battery"),
    "steer_voltage": ("V", "steer motor terminal voltage, limited by the battery"),
    "valve_cmd": ("1", "fork proportional valve command, -1 (lower) .. 1 (lift)"),
    "payload_mass": ("kg", "mass on the forks"),
    "slope": ("rad", "road grade, positive uphill in the driving direction"),
    "fork_stuck": ("", "fault: true jams the mast (the fork cannot move)"),
    "steer_friction_scale": ("1", "fault: multiplies the steer friction (1 = nominal)"),
    "cross_slope": ("rad", "floor's cross slope, positive when the truck's left side is higher (pushes it right)"),
    "lateral_force": ("N", "lateral disturbance force at the CoG, positive to the truck's left (dynamic model)"),
    "x": ("m", "front-axle centre, world x"),
    "y": ("m", "front-axle centre, world y"),
    "yaw": ("rad", "heading of the truck body, CCW positive"),
    "v": ("m/s", "speed of the front-axle centre along the body axis (negative in reverse)"),
    "yaw_rate": ("rad/s", "yaw rate"),
    "steer_angle": ("rad", "rear steer-wheel angle"),
    "steer_rate": ("rad/s", "rear steer-wheel angular rate"),
    "drive_current": ("A", "drive motor current"),
    "steer_current": ("A", "steer motor current"),
    "drive_motor_speed": ("rad/s", "drive motor shaft speed"),
    "steer_motor_speed": ("rad/s", "steer motor shaft speed"),
    "fork_height": ("m", "fork height above the floor"),
    "fork_velocity": ("m/s", "fork vertical velocity"),
    "battery_voltage": ("V", "battery terminal voltage (sags with current)"),
    "tip_margin": ("1", "1 - load_transfer_ratio: 1 = no load transfer, 0 = tipping"),
    "fork_tip_x": ("m", "fork tip, world x"),
    "fork_tip_y": ("m", "fork tip, world y"),
    "load_transfer_ratio": ("1", "overturning / restoring moment about the worst stability-triangle edge "
                            "(article §11.1's a*h/(g*d) on the tilted edge); 1 = tipping"),
    "lateral_accel": ("m/s2", "lateral acceleration at the combined centre of gravity"),
    "rear_axle_y": ("m", "rear-axle centre, world y"),
    "winding_temperature": ("degC", "drive motor winding temperature"),
    "steer_wheel_load": ("N", "normal load on the rear steer wheel"),
    "cg_height": ("m", "height of the combined centre of gravity"),
    "lateral_velocity": ("m/s", "lateral velocity of the front-axle centre (dynamic model)"),
    "front_slip_angle": ("rad", "front axle tyre slip angle (dynamic model)"),
    "rear_slip_angle": ("rad", "steer tyre slip angle (dynamic model)"),
    "battery_current": ("A", "current drawn from the battery"),
    "payload_measured": ("kg", "payload as the lift cylinder's pressure sensor reads it"),
}

# Parameters exposed to users: the contract ones (DESIGN.md) first, then those studies vary.
_PARAMETERS: tuple[tuple[str, str, str], ...] = (
    ("wheelbase", "m", "front axle to steer axle"),
    ("mass_empty", "kg", "truck mass without payload"),
    ("steer_angle_max", "rad", "mechanical steer limit (counterbalance < 80 deg, steer_drive <= 90 deg)"),
    ("payload_rated", "kg", "rated payload"),
    ("track_front", "m", "front wheel track"),
    ("cg_empty_x", "m", "empty CoG behind the front axle"),
    ("cg_empty_z", "m", "empty CoG height"),
    ("payload_cg_x", "m", "payload CoG, negative = ahead of the front axle"),
    ("payload_cg_z", "m", "payload CoG above the fork height"),
    ("fork_length", "m", "fork length"),
    ("cornering_coefficient_front", "1", "front axle cornering stiffness per newton of axle load, per radian"),
    ("cornering_coefficient_rear", "1", "steer tyre cornering stiffness per newton of its load, per radian"),
    ("steer_coulomb_per_newton", "m", "standstill steer scrub torque per newton of steer-wheel load"),
    ("friction_coefficient", "1", "tyre-floor friction coefficient"),
    ("rolling_resistance", "1", "rolling resistance coefficient"),
    ("battery_open_circuit_voltage", "V", "battery open-circuit voltage"),
    ("battery_internal_resistance", "Ohm", "battery internal resistance"),
    ("drive_resistance", "Ohm", "drive motor winding resistance at 20 degC"),
    ("drive_inductance", "H", "drive motor inductance"),
    ("drive_motor_constant", "N.m/A", "drive motor torque constant = back-EMF constant"),
    ("steer_resistance", "Ohm", "steer motor resistance"),
    ("steer_inductance", "H", "steer motor inductance"),
    ("steer_motor_constant", "N.m/A", "steer motor torque constant"),
    ("steer_viscous_friction", "N.m.s/rad", "steer viscous friction at the king pin"),
    ("valve_dead_zone", "1", "valve dead zone"),
    ("valve_time_constant", "s", "valve spool time constant"),
    ("max_step", "s", "largest internal step"),
    ("x0", "m", "initial x"),
    ("y0", "m", "initial y"),
    ("yaw0", "rad", "initial yaw"),
    ("v0", "m/s", "initial speed"),
    ("steer_angle0", "rad", "initial steer angle"),
    ("fork_height0", "m", "initial fork height"),
    ("position_noise_std", "m", "measurement noise on x, y and the fork tip (0 = off)"),
    ("yaw_noise_std", "rad", "measurement noise on yaw"),
    ("speed_noise_std", "m/s", "measurement noise on v"),
    ("fork_height_noise_std", "m", "measurement noise on fork_height"),
)


# Every plant parameter is >= 0 but these, whose ranges say why. x0 and y0 are floor coordinates:
# no physical range exists, so they have none (the model checks that they are finite).
_STEER_LIMIT = max(STEER_LIMIT_BY_CONFIGURATION.values())  # the configuration's own is checked at initialization
_PARAMETER_RANGES: dict[str, dict[str, float]] = {
    "x0": {}, "y0": {},
    "yaw0": {"min": -2 * math.pi, "max": 2 * math.pi},  # a heading either way round; refuses degrees
    "v0": {"min": -10.0, "max": 10.0},  # beyond the 20 km/h class of electric trucks; refuses km/h
    "steer_angle0": {"min": -_STEER_LIMIT, "max": _STEER_LIMIT},
    "steer_angle_max": {"min": 0.0, "max": _STEER_LIMIT},
    # on the forks, ahead of the front axle: at most the fork heel plus the longest (2.4 m) forks away
    "payload_cg_x": {"min": -3.0, "max": 0.0},
    "valve_dead_zone": {"min": 0.0, "max": 0.9},  # as the model checks
}
_INPUT_RANGES = {
    "valve_cmd": {"min": -1.0, "max": 1.0},
    # Ten times the reference truck's 1.5 t rating: far past tipping forwards, still a finite physics
    # (1e308 kg overflowed the axle loads into NaN).
    "payload_mass": {"min": 0.0, "max": 15_000.0},
    "slope": {"min": -math.pi / 2, "max": math.pi / 2},
    "cross_slope": {"min": -math.pi / 2, "max": math.pi / 2},
    "steer_friction_scale": {"min": 0.0},
}


def _variables() -> tuple[Var, ...]:
    table = [
        Var("configuration", PARAMETER, _DEFAULTS.configuration, description="wheel arrangement",
            items=CONFIGURATIONS, item_descriptions=("front drive, rear steer", "the rear wheel drives and steers")),
        Var("model", PARAMETER, _DEFAULTS.model, description="vehicle model",
            items=MODELS, item_descriptions=("rear-steer kinematics, no slip",
                                             "single-track lateral dynamics with tyre saturation")),
        Var("thermal_model", PARAMETER, _DEFAULTS.thermal_model,
            description="winding resistance rises with temperature"),
        Var("noise_seed", PARAMETER, _DEFAULTS.noise_seed, description="seed of the measurement noise", min=0),
        Var("steer_encoder_counts", PARAMETER, _DEFAULTS.steer_encoder_counts,
            description="steer angle quantization, counts per revolution (0 = off)", min=0),
        Var("drive_encoder_counts", PARAMETER, _DEFAULTS.drive_encoder_counts,
            description="drive motor speed quantization, counts per revolution (0 = off)", min=0),
    ]
    table += [real(name, PARAMETER, getattr(_DEFAULTS, name), unit, text, **_PARAMETER_RANGES.get(name, {"min": 0.0}))
              for name, unit, text in _PARAMETERS]
    for name in INPUT_NAMES:
        unit, text = SIGNALS[name]
        if name == "fork_stuck":  # a fault flag: the model reads it as > 0.5
            table.append(Var(name, INPUT, False, description=text))
        else:
            table.append(real(name, INPUT, 1.0 if name == "steer_friction_scale" else 0.0, unit, text,
                              **_INPUT_RANGES.get(name, {})))
    table += [real(name, OUTPUT, 0.0, *SIGNALS[name]) for name in OUTPUT_NAMES]
    return tuple(table)


class ForkliftPlant(FmuBase):
    description = ("Three-wheel electric counterbalance forklift: rear-steer kinematics or single-track "
                   "dynamics, DC/q-axis drive and steer motors, battery sag, hydraulic fork, tip margin")
    step_size = 1e-4
    variables = _variables()

    def initialize(self, params: SimpleNamespace) -> None:
        self.model = ForkliftPlantModel(replace(_DEFAULTS, **vars(params)))
        self.model.reset()
        self._model_step, self._model_outputs = self.model.step, self.model.outputs  # bound once, not per step

    def initial_outputs(self) -> Sequence[float] | None:
        self.model.step(0.0, self.inputs())  # take in the input start values (payload) at t = 0
        return self.model.outputs()

    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        self._model_step(h, inputs)
        return self._model_outputs()

    def law_state(self) -> Any:
        return self.model.get_state()

    def restore_law_state(self, state: Any) -> None:
        self.model.set_state(state)
