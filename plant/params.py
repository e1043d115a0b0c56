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

    def __init__(self, name: str, value: object, allowed: str) -> None:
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


def _integer(name: str, value: object) -> None:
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
    """Every constant of the forklift plant.

    Reference truck: a 48 V three-wheel electric counterbalance truck of the 1.5-2 t capacity
    class (front drive axle, one rear steer wheel, 1.5 t rated at a 500 mm load centre). Each
    field's comment gives its value's source: "article" (kept as the article gives it), "class"
    (typical of this truck class's datasheets and components), or the derivation. docs/conventions.md,
    "Plant parameters", has the table.
    """

    # --- structure -------------------------------------------------------------------
    configuration: str = "counterbalance"  # or "steer_drive" (rear wheel drives and steers)
    # kinematic (no slip) or dynamic (single-track, load-dependent saturating brush tyres). The
    # dynamic model is the one to use wherever payload, speed, slopes or lateral forces matter:
    # the kinematic truck's lateral motion ignores them all (they still act on its tip margin).
    model: str = "kinematic"

    # --- geometry [m] ----------------------------------------------------------------
    wheelbase: float = 1.6  # front axle to steer axle (article §14.1; class 1.3-1.6 m)
    track_front: float = 1.0  # distance between the two front wheels (class 0.9-1.0 m, 1.05-1.1 m truck width)
    wheel_radius: float = 0.25  # drive wheel, 18x7-8 superelastic tyre (~0.23-0.25 m loaded radius)
    cg_empty_x: float = 0.9  # empty CoG behind the front axle: 56 % of the empty weight on the steer wheel (class 50-60 %)
    cg_empty_z: float = 0.6  # empty CoG height, forks lowered: low-slung battery + counterweight (class 0.5-0.7 m)
    carriage_mass: float = 150.0  # kg, forks + carriage: part of mass_empty, rises with the forks
    carriage_cg_x: float = -0.45  # carriage CoG ahead of the front axle
    carriage_cg_z: float = 0.3  # carriage CoG above the fork height
    payload_cg_x: float = -0.85  # payload CoG ahead of the front axle (500 mm load centre)
    payload_cg_z: float = 0.5  # payload CoG above the fork height
    fork_heel_x: float = -0.35  # fork heel (vertical face of the forks) ahead of the front axle
    fork_length: float = 1.2  # the fork tip is at fork_heel_x - fork_length (article §15)

    # --- masses and inertia ------------------------------------------------------------
    mass_empty: float = 2000.0  # kg, without payload, battery included; keeps 9 % on the steer wheel at rated load
    payload_rated: float = 1500.0  # kg, rated load at the 500 mm load centre (class 1.5-2 t)
    yaw_gyration_radius: float = 0.8  # m, empty truck about its CoG: a 2.2 m x 1.05 m box has 0.7 m, heavy counterweight at the tail -> 0.8
    payload_yaw_extent: float = 0.5  # m, payload about its own CoG: a 1.2 m x 1.0 m pallet load has 0.45 m

    # --- tyres (dynamic model) -----------------------------------------------------------
    # Cornering stiffness = coefficient * axle load (per radian of slip). Solid/superelastic
    # industrial tyres: 8-12 /rad for the wide drive tyres, less for the narrow steer tyre. The
    # empty truck's axle loads (8.6 kN front, 11.0 kN rear) give 86 and 77 kN/rad, the old
    # constants' class (80/40 kN/rad); at rated load (31 kN front, 3.2 kN rear) 310 and 23 kN/rad.
    cornering_coefficient_front: float = 10.0  # 1/rad, front (drive) axle
    cornering_coefficient_rear: float = 7.0  # 1/rad, steer tyre
    friction_coefficient: float = 0.8  # mu, dry industrial concrete; the brush tyre saturates at mu * N
    rolling_resistance: float = 0.015  # solid tyres on concrete, class 0.01-0.02

    # --- drive train -----------------------------------------------------------------------
    drive_gear_ratio: float = 20.0  # motor turns per wheel turn (class 16-25 in a single-motor drive axle)
    # Drive motor: a 48 V, ~5-6 kW (S2 60 min) traction motor, as a DC / q-axis stand-in.
    drive_resistance: float = 0.015  # ohm, winding at 20 degC (class 10-20 mOhm; audit: was 0.05)
    drive_inductance: float = 0.5e-3  # H (L/R = 33 ms)
    drive_motor_constant: float = 0.15  # k_t [N m/A] = k_e [V s/rad]: 45 N m at 300 A, 2600 rpm at 42 V
    drive_rotor_inertia: float = 0.05  # kg m^2, rotor of a ~25 kg motor
    drive_viscous_friction: float = 0.002  # N m s/rad at the motor: bearings and gear churning, ~2 % at speed

    # --- battery ---------------------------------------------------------------------------
    battery_open_circuit_voltage: float = 50.0  # V, full 48 V lead-acid battery (article §1: 50 V full, 42 V low)
    # 24-cell 48 V traction battery of 500-600 Ah plus cables and contactor (class 8-15 mOhm; audit: was 0.04)
    battery_internal_resistance: float = 0.012  # ohm
    auxiliary_power: float = 200.0  # W drawn by electronics and lights

    # --- winding temperature (optional) ------------------------------------------------------
    thermal_model: bool = False  # when on, winding resistance rises with temperature
    ambient_temperature: float = 25.0  # degC
    winding_thermal_capacity: float = 4000.0  # J/K
    winding_thermal_resistance: float = 0.2  # K/W, winding to ambient
    copper_temperature_coefficient: float = 0.00393  # 1/K

    # --- steer actuator --------------------------------------------------------------------------
    steer_angle_max: float = 1.2  # rad, mechanical limit (Bryson limit of article §4.3)
    steer_gear_ratio: float = 300.0  # motor turns per steer-wheel turn (worm + slew ring)
    # Steer motor: a 48 V, ~0.5 kW EPS motor.
    steer_resistance: float = 0.4  # ohm
    steer_inductance: float = 0.8e-3  # H (L/R = 2 ms)
    steer_motor_constant: float = 0.05  # N m/A = V s/rad: 15 N m/A at the king pin, 900 N m at 60 A
    steer_rotor_inertia: float = 2.0e-4  # kg m^2
    steer_wheel_inertia: float = 2.0  # kg m^2, steer wheel and gear about the king pin
    steer_viscous_friction: float = 20.0  # N m s/rad at the king pin
    # Standstill scrub torque = this * steer-wheel load: a turning contact patch of radius r_c
    # gives 2/3 mu r_c N; a 16x6-8 steer tyre's r_c ~ 56 mm -> 0.03 m, i.e. 330 N m on the empty
    # truck (class: a few hundred N m; audit: was 0.004, 44 N m). It falls as the wheel rolls:
    # times 1 / (1 + |v| / steer_scrub_speed).
    steer_coulomb_per_newton: float = 0.03  # m
    steer_scrub_speed: float = 0.5  # m/s: rolling at it halves the scrub torque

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
    max_step: float = 1.0e-4  # s, the largest internal step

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
            "cornering_coefficient_front", "cornering_coefficient_rear", "friction_coefficient",
            "steer_scrub_speed",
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

    def cg_height(self, payload_mass: float, fork_height: float) -> float:
        """Height of the combined CoG [m]: the carriage and payload rise with the forks
        (the carriage is inside cg_empty_z at fork_height_min)."""
        moment = (self.mass_empty * self.cg_empty_z
                  + self.carriage_mass * (fork_height - self.fork_height_min)
                  + payload_mass * (fork_height + self.payload_cg_z))
        return moment / self.mass_total(payload_mass)

    def axle_loads(self, payload_mass: float, fork_height: float = 0.0, accel: float = 0.0,
                   slope: float = 0.0, cross_slope: float = 0.0) -> tuple[float, float]:
        """(front axle, steer wheel) normal loads [N] with longitudinal load transfer.

        accel [m/s^2] is the body's forward acceleration; the inertial force m*accel and the
        grade's m*g*sin(slope), acting at the CoG height h, move m*(accel + g sin slope)*h/L from
        the front axle to the steer wheel (slope > 0: floor rising ahead). Loads are floored at 0.
        """
        mass = self.mass_total(payload_mass)
        weight = mass * GRAVITY * math.cos(slope) * math.cos(cross_slope)
        transfer = mass * (accel + GRAVITY * math.sin(slope)) * self.cg_height(payload_mass, fork_height)
        rear = (weight * self.cg_x(payload_mass) + transfer) / self.wheelbase
        rear = min(max(rear, 0.0), weight)
        return weight - rear, rear

    def cornering_stiffness(self, payload_mass: float, fork_height: float = 0.0,
                            accel: float = 0.0) -> tuple[float, float]:
        """(front axle, steer tyre) cornering stiffness [N/rad]: coefficient * axle load."""
        front, rear = self.axle_loads(payload_mass, fork_height, accel)
        return self.cornering_coefficient_front * front, self.cornering_coefficient_rear * rear

    def yaw_inertia(self, payload_mass: float) -> float:
        """Yaw moment of inertia of truck + payload about their joint CoG [kg m^2].

        The mast lifts vertically (no tilt is modelled), so the fork height moves no mass along
        or across the truck: the yaw inertia depends on the payload only."""
        x_cg = self.cg_x(payload_mass)
        truck = self.mass_empty * (self.yaw_gyration_radius**2 + (self.cg_empty_x - x_cg) ** 2)
        load = payload_mass * (self.payload_yaw_extent**2 + (self.payload_cg_x - x_cg) ** 2)
        return truck + load


PARAMETER_NAMES = tuple(f.name for f in fields(PlantParams))
