"""The forklift's chassis derivative: planar motion of the kinematic and the dynamic (single-track) model.

Motion (article §7, §10, §11)
-----------------------------
Counterbalance: the front axle drives, the rear wheel steers, yaw_rate = -v tan(delta)/L.
Steer-drive (reach / pallet truck): the rear wheel drives and steers at wheel speed v_s,
v = v_s cos(delta), yaw_rate = -v_s sin(delta)/L, delta up to 90 degrees.

``kinematic``: the wheels do not slide. The speed state is the driven wheel's rolling speed and
its equation comes from the kinetic energy of the whole constrained truck (translation of the
CoG, yaw about it, rotor): M(delta) s' = F - 1/2 dM/ddelta delta' s, where F is the drive force
minus the losses and the grade's share. M(delta) grows with the yaw the steer angle ties to the
speed; this is the exact limit of the dynamic model for infinitely stiff tyres.

``dynamic``: single-track model, states u (front axle, longitudinal), w (front axle, lateral)
and r (yaw rate), Newton-Euler about the combined CoG. Tyre lateral forces follow a brush model
of x = -C * v_lat / |v_lon| (C tan alpha): F = x (1 - q + q^2/3), q = |x| / (3 mu N), and mu N
once q >= 1. C = cornering_coefficient * N: each axle's stiffness is proportional to its load N,
the static load of truck + payload plus the longitudinal transfer m (a_x + g sin slope) h / L
(a_x = the forward acceleration over the previous internal step, h = the CoG height at the
current fork height), so a loaded truck's light steer wheel slides first (§11.1) and braking
unloads it further. External lateral forces at the CoG: the lateral_force disturbance and the
cross slope's -m g sin(cross_slope); the kinematic model's no-slip truck ignores both in its
motion (they still count in its tip margin).
The slip is singular at standstill, so |v_lon| is floored at 0.3 m/s: below it a tyre acts as a
stiff lateral damper (time constant ~5 ms) that pulls the motion onto the kinematic no-slip
constraint, a smooth blend into the kinematic model. Simplification: with steer_drive the drive
rotor's inertia is lumped into the longitudinal mass.

Conventions and the rest of the plant: model.py.
"""

from __future__ import annotations

import math
from typing import Callable

from forklift_cosim.plant.params import PlantParams

SMOOTH_SIGN_SPEED = 0.01  # m/s (rolling) and rad/s (steer): width of the tanh smooth sign
SLIP_SPEED_FLOOR = 0.3  # m/s: below it the dynamic model's tyres become lateral dampers

# (speed', lateral', yaw_rate', u, yaw', wheel): build_chassis's derivative and what it passes on.
ChassisRates = tuple[float, float, float, float, float, float]
Chassis = Callable[[float, float, float, float, float, float, float, float, float], ChassisRates]


def build_chassis(p: PlantParams, k: list[float]) -> Chassis:
    """The chassis derivative as a closure over the parameter constants, built once per model.

    chassis(speed, lateral, yaw_rate, i_d, delta, delta_rate, C_front, C_rear, F_external)
    -> (speed', lateral', yaw_rate', u, yaw', wheel): the accelerations, the front axle's
    forward speed, the yaw rate and the driven wheel's rolling speed (the drive back-EMF's).
    The operating-point numbers are read from the list k (ForkliftPlantModel._chassis_op), which
    the model's _set_operating_point() updates in place: a payload ramp rebuilds no closure.
    The kinematic model ignores the stiffnesses and the external force.
    """
    gear_per_radius = p.drive_gear_ratio / p.wheel_radius  # motor rad/s per m/s of the wheel
    force_per_amp = p.drive_motor_constant * gear_per_radius
    viscous_force = p.drive_viscous_friction * gear_per_radius**2  # N per m/s
    build = _dynamic_chassis if p.model == "dynamic" else _kinematic_chassis
    return build(p, k, force_per_amp, viscous_force)


def _kinematic_chassis(p: PlantParams, k: list[float], force_per_amp: float, viscous_force: float) -> Chassis:
    """No-slip motion: the driven wheel's speed s from M(delta) s' = F - 1/2 dM/ddelta delta' s."""
    steer_drive = p.configuration == "steer_drive"
    inv_wheelbase = 1.0 / p.wheelbase
    inv_smooth = 1.0 / SMOOTH_SIGN_SPEED
    cos, sin, tan, tanh = math.cos, math.sin, math.tan, math.tanh

    def chassis(speed: float, lateral: float, yaw_rate: float, i_d: float, delta: float, delta_rate: float,
                stiffness_front: float, stiffness_rear: float, f_external: float) -> ChassisRates:
        (rolling_force, grade_force, mass, rotor_mass, drive_mass, inv_drive_mass, yaw_mass, cg_x,
         rear_arm, inv_mass, inv_yaw_inertia) = k
        wheel = speed
        f_drive = force_per_amp * i_d - viscous_force * wheel - rolling_force * tanh(wheel * inv_smooth)
        if steer_drive:
            cd, sd = cos(delta), sin(delta)
            u = speed * cd
            r = -speed * sd * inv_wheelbase
            m_eff = rotor_mass + mass * cd * cd + yaw_mass * sd * sd
            half_dm = (yaw_mass - mass) * sd * cd
            generalized = f_drive - grade_force * cd
        else:
            t = tan(delta)
            u = speed
            r = -speed * t * inv_wheelbase
            m_eff = drive_mass + yaw_mass * t * t
            half_dm = yaw_mass * t * (1.0 + t * t)
            generalized = f_drive - grade_force
        return (generalized - half_dm * delta_rate * speed) / m_eff, 0.0, 0.0, u, r, wheel

    return chassis


def _dynamic_chassis(p: PlantParams, k: list[float], force_per_amp: float, viscous_force: float) -> Chassis:
    """Single-track motion with brush tyres: Newton-Euler about the combined CoG."""
    steer_drive = p.configuration == "steer_drive"
    wheelbase = p.wheelbase
    inv_smooth = 1.0 / SMOOTH_SIGN_SPEED
    # Brush-model limits 3 mu N = stiffness * 3 mu / coefficient (stiffness = coefficient * N).
    limit_front = 3.0 * p.friction_coefficient / p.cornering_coefficient_front
    limit_rear = 3.0 * p.friction_coefficient / p.cornering_coefficient_rear
    third = 1.0 / 3.0
    floor = SLIP_SPEED_FLOOR
    cos, sin, tanh = math.cos, math.sin, math.tanh

    def chassis(speed: float, lateral: float, yaw_rate: float, i_d: float, delta: float, delta_rate: float,
                stiffness_front: float, stiffness_rear: float, f_external: float) -> ChassisRates:
        (rolling_force, grade_force, mass, rotor_mass, drive_mass, inv_drive_mass, yaw_mass, cg_x,
         rear_arm, inv_mass, inv_yaw_inertia) = k
        cd, sd = cos(delta), sin(delta)
        u = speed
        rear_lateral = lateral - wheelbase * yaw_rate
        rear_lon = u * cd + rear_lateral * sd  # rear tyre frame
        rear_lat = rear_lateral * cd - u * sd
        wheel = rear_lon if steer_drive else u
        f_drive = force_per_amp * i_d - viscous_force * wheel - rolling_force * tanh(wheel * inv_smooth)
        # Brush tyre: F = x (1 - q + q^2/3), x = C tan(alpha), q = |x| / (3 mu N); mu N past q = 1.
        # Written out for each axle, not called: this runs at every derivative evaluation of the 10 kHz plant.
        den = u if u > floor else (-u if u < -floor else floor)
        f_front = -stiffness_front * lateral / den
        lim = stiffness_front * limit_front
        if f_front > lim:
            f_front = lim * third
        elif f_front < -lim:
            f_front = -lim * third
        elif f_front != 0.0:
            q = (f_front if f_front > 0.0 else -f_front) / lim
            f_front *= 1.0 - q + q * q * third
        den = rear_lon if rear_lon > floor else (-rear_lon if rear_lon < -floor else floor)
        f_rear = -stiffness_rear * rear_lat / den
        lim = stiffness_rear * limit_rear
        if f_rear > lim:
            f_rear = lim * third
        elif f_rear < -lim:
            f_rear = -lim * third
        elif f_rear != 0.0:
            q = (f_rear if f_rear > 0.0 else -f_rear) / lim
            f_rear *= 1.0 - q + q * q * third
        if steer_drive:  # the drive force acts along the steered rear wheel
            f_x = f_drive * cd - f_rear * sd
            rear_f_y = f_rear * cd + f_drive * sd
        else:
            f_x = f_drive - f_rear * sd
            rear_f_y = f_rear * cd
        r = yaw_rate
        d_yaw_rate = (cg_x * f_front - rear_arm * rear_f_y) * inv_yaw_inertia
        return ((f_x - grade_force + mass * (lateral - cg_x * r) * r) * inv_drive_mass,
                (f_front + rear_f_y + f_external) * inv_mass - u * r + cg_x * d_yaw_rate,
                d_yaw_rate, u, r, wheel)

    return chassis
