"""The plant's operating point: what depends on the slowly varying inputs payload, slope and friction.

Folded once per change of those inputs (ForkliftPlantModel._set_operating_point), not per step.
"""

from __future__ import annotations

import math

from forklift_cosim.plant.params import GRAVITY, PlantParams

PUMP_EFFICIENCY = 0.7  # hydraulic pump + motor, while lifting


class OperatingPoint:
    """Quantities that depend on the slowly varying inputs payload, slope and friction scale."""

    def __init__(self, p: PlantParams, payload: float, slope: float, friction_scale: float) -> None:
        self.payload = payload
        self.slope = slope
        self.friction_scale = friction_scale
        mass = p.mass_total(payload)
        self.mass = mass
        self.cg_x = p.cg_x(payload)  # behind the front axle
        self.yaw_inertia = p.yaw_inertia(payload)  # about the combined CoG
        weight = mass * GRAVITY * math.cos(slope)
        self.weight = weight
        self.grade_force = mass * GRAVITY * math.sin(slope)  # along -body x
        self.rolling_force = p.rolling_resistance * weight
        self.steer_viscous = friction_scale * p.steer_viscous_friction
        # Steer-wheel load = static_rear + transfer_per_height_accel * h * (accel + g sin slope),
        # floored at 0 and at most the weight (PlantParams.axle_loads, per step).
        self.static_rear = weight * self.cg_x / p.wheelbase
        self.transfer_per_height = mass / p.wheelbase
        self.grade_accel = GRAVITY * math.sin(slope)
        self.scrub_per_newton = friction_scale * p.steer_coulomb_per_newton
        # Fork hydraulics: opening-to-velocity gains with the 1/(1 - dz) of the opening folded in.
        pressure = p.load_pressure(payload)
        empty_pressure = p.load_pressure(0.0)
        per_opening = 1.0 / (1.0 - p.valve_dead_zone)
        headroom = max(p.supply_pressure - pressure, 0.0) / (p.supply_pressure - empty_pressure)
        self.load_pressure = pressure
        self.lift_gain = per_opening * p.lift_speed_max * math.sqrt(headroom)
        self.lower_gain = per_opening * p.lower_speed_max * math.sqrt(pressure / empty_pressure)
        self.droop = p.cylinder_leakage * pressure
        self.pump_power_per_speed = pressure * p.cylinder_area / PUMP_EFFICIENCY  # W per m/s lifted
        # CoG height h = (h_moment + lifted_mass * fork_height) / mass, with the carriage at
        # fork_height_min inside cg_empty_z ("forks lowered").
        self.height_moment = (p.mass_empty * p.cg_empty_z - p.carriage_mass * p.fork_height_min
                              + payload * p.payload_cg_z)
        self.lifted_mass = p.carriage_mass + payload
        # Stability triangle: the edges from a front wheel's contact point (0, +-track/2) to the
        # steer wheel's (L, 0), and the front axle. The diagonal edges are yawed by
        # atan(track/2 / L) (17 deg) from the truck's axis; d is the CoG's distance to them.
        half_track = 0.5 * p.track_front
        edge = math.hypot(p.wheelbase, half_track)
        self.tip_distance = half_track * (p.wheelbase - self.cg_x) / edge
        self.tip_lateral_share = p.wheelbase / edge  # cos 17 deg: a lateral force's share normal to the edge
        self.tip_longitudinal_share = half_track / edge  # sin 17 deg: a longitudinal force's share
