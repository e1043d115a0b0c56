"""The forklift's actuators as plain functions: battery, inverter clamp, motor circuits, fork hydraulics.

Drive train, steer actuator, battery
------------------------------------
Both motors are DC / q-axis stand-ins: L di/dt = V - R i - k w_m, torque k i, through a gear.
Rolling resistance and steer Coulomb friction use a smooth sign tanh(speed / 0.01), so a stopped
truck neither chatters nor is pushed backwards. Steer Coulomb (scrub) torque =
steer_coulomb_per_newton * steer-wheel load / (1 + |u| / steer_scrub_speed), times the input
steer_friction_scale (also on the viscous part). The steer
angle has hard stops at +-steer_angle_max (angle clamped, rate into the stop zeroed).

Battery: v_bat = OCV - R_int * P / v_bat, P = V_d i_d + V_s i_s + auxiliary_power + pump
power (pump flow * load pressure / 0.7 while lifting: a load-sensing pump works against the load
pressure). This quadratic is solved exactly after every internal step. A motor command beyond
the previous step's battery voltage is clamped to the terminal voltage the battery has while
feeding that motor directly, solved from the same quadratic with the step's start currents
(the applied voltages are then held over the internal step). Clamping to the previous step's
voltage itself would close a one-step loop that oscillates at the Nyquist rate under heavy load.

Fork (§15)
----------
Spool s' = (cmd - s)/tau, integrated exactly; opening e = sign(s) max(|s| - dz, 0)/(1 - dz).
Lifting: e * lift_speed_max * sqrt((P_s - P)/(P_s - P_empty)); lowering: e * lower_speed_max *
sqrt(P/P_empty), at most lower_speed_limit; always minus the leakage droop cylinder_leakage * P.
The fork has no inertia, so its height is the integral of that velocity (Simpson's rule over the
exact spool trajectory). Height limits stop it;
fork_stuck > 0.5 freezes it.

Conventions and the rest of the plant: model.py.
"""

from __future__ import annotations

import math


def battery_terminal_voltage(open_circuit_voltage: float, internal_resistance: float, power: float) -> float:
    """Terminal voltage [V] at which the battery delivers power [W]: v = OCV - R_int P / v.

    Past its maximum power OCV^2 / (4 R_int) the battery collapses to the maximum-power point OCV/2.
    """
    discriminant = open_circuit_voltage**2 - 4.0 * internal_resistance * power
    return 0.5 * (open_circuit_voltage + math.sqrt(discriminant)) if discriminant > 0.0 else 0.5 * open_circuit_voltage


def clamp_to_bus(drive_v: float, steer_v: float, i_d: float, i_s: float, other_power: float, ocv: float,
                 four_r_internal: float, bus: float) -> tuple[float, float]:
    """The applied motor voltages when a command exceeds the bus (the guess bus): a clamped
    inverter connects its motor to the battery, so its voltage v is the terminal voltage that
    delivers the power at the step's start currents, v = OCV - R_int (v sum(sign i) + rest) / v,
    solved exactly. (Clamping to the previous step's voltage instead makes a one-step loop that
    oscillates at the Nyquist rate under a heavy load.)"""
    r_internal = 0.25 * four_r_internal
    clamped_current, rest = 0.0, other_power
    if drive_v > bus or drive_v < -bus:
        clamped_current += i_d if drive_v > 0.0 else -i_d
    else:
        rest += drive_v * i_d
    if steer_v > bus or steer_v < -bus:
        clamped_current += i_s if steer_v > 0.0 else -i_s
    else:
        rest += steer_v * i_s
    source = ocv - r_internal * clamped_current
    discriminant = source * source - four_r_internal * rest
    v = 0.5 * (source + math.sqrt(discriminant)) if discriminant > 0.0 else 0.5 * source
    if drive_v > v or drive_v < -v:
        drive_v = v if drive_v > 0.0 else -v
    if steer_v > v or steer_v < -v:
        steer_v = v if steer_v > 0.0 else -v
    return drive_v, steer_v


def rl_decay(r_over_l: float, dt: float) -> tuple[float, ...]:
    """Exact solution of i' = -a i + s over dt and dt/2 (a = R/L, s held): i(t) = E i0 + G s with
    E = exp(-a t), G = (1 - E)/a; returns (E(dt), G(dt), E(dt/2), G(dt/2))."""
    out = []
    for t in (dt, 0.5 * dt):
        x = r_over_l * t
        decay = math.exp(-x)
        out += [decay, -math.expm1(-x) / r_over_l if x else t]
    return tuple(out)


def fork_rate(spool: float, dead_zone: float, lift_gain: float, lower_gain: float, lower_limit: float,
              droop: float) -> float:
    """Fork velocity [m/s] at a spool position, the leakage droop included."""
    if spool > dead_zone:
        return (spool - dead_zone) * lift_gain - droop
    if spool < -dead_zone:
        lowering = (spool + dead_zone) * lower_gain
        return (lowering if lowering > -lower_limit else -lower_limit) - droop
    return -droop


# (fork_height_min, fork_height_max, valve_dead_zone, lift gain, lower gain, lower_speed_limit, droop):
# the fork's constants for one operating point.
ForkConstants = tuple[float, float, float, float, float, float, float]


def fork_substep(valve: float, spool: float, fork: float, rate_start: float, spool_decay: float,
                 spool_decay_half: float, sixth: float, k: ForkConstants) -> tuple[float, float, float, float]:
    """One internal step dt of a free fork: the spool's exact lag towards the valve command (decays over
    dt and dt/2), the height by Simpson's rule over that spool trajectory (sixth = dt/6), the height
    limits. Returns (spool, height, velocity at the step's end, lift speed the pump delivers)."""
    fork_min, fork_max, dead_zone, lift_gain, lower_gain, lower_limit, droop = k
    spool_end = valve + (spool - valve) * spool_decay
    rate_end = fork_rate(spool_end, dead_zone, lift_gain, lower_gain, lower_limit, droop)
    fork += sixth * (rate_start + rate_end + 4.0 * fork_rate(
        valve + (spool - valve) * spool_decay_half, dead_zone, lift_gain, lower_gain, lower_limit, droop))
    lift_speed = 0.0
    if fork >= fork_max:
        fork = fork_max
    else:
        if rate_end + droop > 0.0:  # the valve lifts: the pump delivers
            lift_speed = rate_end + droop
        if fork < fork_min:
            fork = fork_min
    return spool_end, fork, rate_end, lift_speed
