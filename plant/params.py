"""Physical parameters of the three-wheel electric forklift, with their allowed ranges.

One dataclass holds every constant of the plant. The controllers' design models
(path LQR, current-loop tuning, fork feedforward) read their defaults from here too,
so a tuned controller and the truck it was tuned for can never silently disagree.

Conventions (DESIGN.md): SI units; the pose refers to the centre of the front (drive)
axle; longitudinal positions are measured from the front axle, positive towards the
rear (the steer axle is at +wheelbase), negative towards the forks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

GRAVITY = 9.81  # m/s^2

CONFIGURATIONS = ("counterbalance", "steer_drive")
MODELS = ("kinematic", "dynamic")

# Largest steer angle each configuration allows. The counterbalance truck's yaw
# rate is -v*tan(delta)/L, which is singular at 90 degrees; the steer-drive truck
# (reach truck, pallet truck) turns its drive wheel up to 90 degrees.
STEER_LIMIT_BY_CONFIGURATION = {
    "counterbalance": math.radians(80.0),
    "steer_drive": math.pi / 2,
}


class ParameterError(ValueError):
    """A physical parameter is outside its allowed range.

    Carries the parameter's name, the offending value and the allowed range in words,
    so the FMU can log one precise message instead of a traceback.
    """

    def __init__(self, name: str, value, allowed: str):
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"parameter '{name}' = {value!r} is invalid: allowed {allowed}")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(name, value, "a finite value > 0")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ParameterError(name, value, "a finite value >= 0")


def _finite(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ParameterError(name, value, "a finite number")


def _integer(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(name, value, "an integer")


def _in_range(name: str, value: float, low: float, high: float, *, open_low: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    ok = ok and (value > low if open_low else value >= low) and value <= high
    if not ok:
        bracket = "(" if open_low else "["
        raise ParameterError(name, value, f"{bracket}{low:g}, {high:g}]")


@dataclass
class PlantParams:
    """Every constant of the forklift plant. Defaults: a 2 t counterbalance truck, 1.5 t rated load."""

    # --- structure -------------------------------------------------------------------
    configuration: str = "counterbalance"  # or "steer_drive" (rear wheel drives and steers)
    model: str = "kinematic"  # or "dynamic" (single-track lateral dynamics with tyre saturation)

    # --- geometry [m] ----------------------------------------------------------------
    wheelbase: float = 1.6  # front axle to steer axle (article §14.1)
    track_front: float = 1.0  # distance between the two front wheels
    wheel_radius: float = 0.25  # drive wheel
    cg_empty_x: float = 0.9  # empty truck's centre of gravity behind the front axle
    cg_empty_z: float = 0.6  # empty truck's CoG height with the forks lowered
    carriage_mass: float = 150.0  # kg, forks + carriage: part of mass_empty, rises with the forks
    carriage_cg_x: float = -0.45  # carriage CoG ahead of the front axle
    carriage_cg_z: float = 0.3  # carriage CoG above the fork height
    payload_cg_x: float = -0.85  # payload CoG ahead of the front axle (500 mm load centre)
    payload_cg_z: float = 0.5  # payload CoG above the fork height
    fork_heel_x: float = -0.35  # fork heel (vertical face of the forks) ahead of the front axle
    fork_length: float = 1.2  # the fork tip is at fork_heel_x - fork_length (article §15)

    # --- masses and inertia ------------------------------------------------------------
    mass_empty: float = 2000.0  # kg, the whole truck without payload
    payload_rated: float = 1500.0  # kg, rated load (2 t empty -> 3.5 t loaded)
    yaw_gyration_radius: float = 0.8  # m, empty truck's radius of gyration about its CoG
    payload_yaw_extent: float = 0.5  # m, payload's own radius of gyration about its CoG

    # --- tyres (dynamic model) -----------------------------------------------------------
    cornering_stiffness_front: float = 80_000.0  # N/rad, both front tyres together
    cornering_stiffness_rear: float = 40_000.0  # N/rad, steer tyre
    friction_coefficient: float = 0.8  # mu: lateral force saturates at mu * normal force
    rolling_resistance: float = 0.015  # rolling resistance coefficient

    # --- drive train -----------------------------------------------------------------------
    drive_gear_ratio: float = 20.0  # motor turns per wheel turn
    drive_resistance: float = 0.05  # ohm, at 20 degC
    drive_inductance: float = 0.5e-3  # H
    drive_motor_constant: float = 0.15  # k_t [N m/A] = k_e [V s/rad]
    drive_rotor_inertia: float = 0.05  # kg m^2
    drive_viscous_friction: float = 0.002  # N m s/rad at the motor

    # --- battery ---------------------------------------------------------------------------
    battery_open_circuit_voltage: float = 50.0  # V (full charge; 42 V when low, article §1)
    battery_internal_resistance: float = 0.04  # ohm
    auxiliary_power: float = 200.0  # W drawn by electronics and lights

    # --- winding temperature (optional) ------------------------------------------------------
    thermal_model: bool = False  # when on, winding resistance rises with temperature
    ambient_temperature: float = 25.0  # degC
    winding_thermal_capacity: float = 4000.0  # J/K
    winding_thermal_resistance: float = 0.2  # K/W, winding to ambient
    copper_temperature_coefficient: float = 0.00393  # 1/K

    # --- steer actuator --------------------------------------------------------------------------
    steer_angle_max: float = 1.2  # rad, mechanical limit (Bryson limit of article §4.3)
    steer_gear_ratio: float = 300.0  # motor turns per steer-wheel turn
    steer_resistance: float = 0.4  # ohm
    steer_inductance: float = 0.8e-3  # H
    steer_motor_constant: float = 0.05  # N m/A = V s/rad
    steer_rotor_inertia: float = 2.0e-4  # kg m^2
    steer_wheel_inertia: float = 2.0  # kg m^2, steer wheel and gear about the king pin
    steer_viscous_friction: float = 20.0  # N m s/rad at the king pin
    steer_coulomb_per_newton: float = 0.004  # N m of scrub torque per newton of steer-wheel load

    # --- fork hydraulics (article §15) -----------------------------------------------------------
    fork_height_min: float = 0.0  # m
    fork_height_max: float = 3.0  # m
    valve_dead_zone: float = 0.1  # |spool| below this passes no oil
    valve_time_constant: float = 0.05  # s, first-order spool dynamics
    cylinder_area: float = 2.0e-3  # m^2, effective (chain reeving folded in)
    supply_pressure: float = 18.0e6  # Pa, relief valve setting
    lift_speed_max: float = 0.5  # m/s, empty forks, valve fully open, lifting
    lower_speed_max: float = 0.4  # m/s, empty forks, valve fully open, lowering
    lower_speed_limit: float = 0.6  # m/s, flow-limiting valve caps lowering speed
    cylinder_leakage: float = 6.0e-10  # m/s of droop per Pa of load pressure

    # --- integration ---------------------------------------------------------------------------------
    max_step: float = 1.0e-4  # s, the largest internal RK4 step

    # --- initial state -------------------------------------------------------------------------------
    x0: float = 0.0
    y0: float = 0.0
    yaw0: float = 0.0
    v0: float = 0.0  # m/s, the driven wheel's speed (the front axle's for counterbalance)
    steer_angle0: float = 0.0
    steer_rate0: float = 0.0  # rad/s
    fork_height0: float = 0.1

    # --- measurement noise (off by default) ------------------------------------------------------------
    noise_seed: int = 0
    position_noise_std: float = 0.0  # m, on x, y, fork_tip_x, fork_tip_y
    yaw_noise_std: float = 0.0  # rad
    speed_noise_std: float = 0.0  # m/s, on v
    steer_encoder_counts: int = 0  # counts per steer-wheel revolution; 0 = no quantization
    drive_encoder_counts: int = 0  # counts per motor revolution for drive_motor_speed; 0 = none
    fork_height_noise_std: float = 0.0  # m

    # ------------------------------------------------------------------------------------------------
    @property
    def mass_total_max(self) -> float:
        return self.mass_empty + self.payload_rated

    def validate(self) -> None:
        """Raise ParameterError naming the first parameter outside its allowed range."""
        if self.configuration not in CONFIGURATIONS:
            raise ParameterError("configuration", self.configuration, f"one of {', '.join(CONFIGURATIONS)}")
        if self.model not in MODELS:
            raise ParameterError("model", self.model, f"one of {', '.join(MODELS)}")
        for name in (
            "wheelbase", "track_front", "wheel_radius", "mass_empty", "yaw_gyration_radius",
            "cornering_stiffness_front", "cornering_stiffness_rear", "friction_coefficient",
            "drive_gear_ratio", "drive_resistance", "drive_inductance", "drive_motor_constant",
            "drive_rotor_inertia", "battery_open_circuit_voltage", "winding_thermal_capacity",
            "winding_thermal_resistance", "steer_gear_ratio", "steer_resistance", "steer_inductance",
            "steer_motor_constant", "steer_rotor_inertia", "steer_wheel_inertia",
            "valve_time_constant", "cylinder_area", "supply_pressure", "lift_speed_max",
            "lower_speed_max", "lower_speed_limit", "fork_length", "max_step",
            # The fork hydraulics scale their speeds by the empty-fork pressure, so it must be > 0.
            "carriage_mass",
        ):
            _positive(name, getattr(self, name))
        for name in (
            "payload_rated", "payload_yaw_extent", "rolling_resistance", "drive_viscous_friction",
            "battery_internal_resistance", "auxiliary_power", "copper_temperature_coefficient",
            "steer_viscous_friction", "steer_coulomb_per_newton", "cylinder_leakage",
            "position_noise_std", "yaw_noise_std", "speed_noise_std", "fork_height_noise_std",
            "steer_encoder_counts", "drive_encoder_counts",
        ):
            _non_negative(name, getattr(self, name))
        for name in ("x0", "y0", "yaw0", "v0", "steer_angle0", "steer_rate0", "ambient_temperature",
                     "cg_empty_z", "carriage_cg_x", "carriage_cg_z", "payload_cg_x", "payload_cg_z",
                     "fork_heel_x", "fork_height_min"):
            _finite(name, getattr(self, name))
        for name in ("noise_seed", "steer_encoder_counts", "drive_encoder_counts"):
            _integer(name, getattr(self, name))
        if not isinstance(self.thermal_model, bool):
            raise ParameterError("thermal_model", self.thermal_model, "True or False")
        _in_range("cg_empty_x", self.cg_empty_x, 0.0, self.wheelbase)
        _in_range("valve_dead_zone", self.valve_dead_zone, 0.0, 0.9)
        if self.carriage_mass >= self.mass_empty:
            raise ParameterError("carriage_mass", self.carriage_mass, f"< mass_empty = {self.mass_empty:g} kg")
        limit = STEER_LIMIT_BY_CONFIGURATION[self.configuration]
        _in_range("steer_angle_max", self.steer_angle_max, 0.0, limit, open_low=True)
        _in_range("steer_angle0", self.steer_angle0, -self.steer_angle_max, self.steer_angle_max)
        _in_range("fork_height_max", self.fork_height_max, self.fork_height_min, 20.0, open_low=True)
        _in_range("fork_height0", self.fork_height0, self.fork_height_min, self.fork_height_max)
        # The tip-over geometry (and the truck) needs the loaded CoG behind the front axle.
        if self.cg_x(self.payload_rated) <= 0.0:
            raise ParameterError(
                "payload_rated", self.payload_rated,
                f"a load that keeps the combined CoG behind the front axle (CoG at "
                f"{self.cg_x(self.payload_rated):.3g} m)",
            )
        if self.max_step > 0.01:
            raise ParameterError("max_step", self.max_step, "(0, 0.01] s")
        # Empty-truck pressure must leave the pump something to lift with.
        if self.load_pressure(self.payload_rated) >= self.supply_pressure:
            raise ParameterError(
                "supply_pressure", self.supply_pressure,
                f"> load pressure at rated payload ({self.load_pressure(self.payload_rated):.3g} Pa)",
            )

    # --- derived quantities shared by the plant and the controllers' design models ----------------
    def load_pressure(self, payload_mass: float) -> float:
        """Cylinder pressure [Pa] that holds the carriage and payload."""
        return (self.carriage_mass + payload_mass) * GRAVITY / self.cylinder_area

    def mass_total(self, payload_mass: float) -> float:
        return self.mass_empty + payload_mass

    def cg_x(self, payload_mass: float) -> float:
        """Longitudinal CoG of truck + payload, behind the front axle [m]."""
        return (self.mass_empty * self.cg_empty_x + payload_mass * self.payload_cg_x) / self.mass_total(payload_mass)

    def yaw_inertia(self, payload_mass: float) -> float:
        """Yaw moment of inertia of truck + payload about their joint CoG [kg m^2]."""
        x_cg = self.cg_x(payload_mass)
        truck = self.mass_empty * (self.yaw_gyration_radius**2 + (self.cg_empty_x - x_cg) ** 2)
        load = payload_mass * (self.payload_yaw_extent**2 + (self.payload_cg_x - x_cg) ** 2)
        return truck + load


PARAMETER_NAMES = tuple(f.name for f in fields(PlantParams))
