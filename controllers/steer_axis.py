"""The steer axis as the path trackers see it: steer_ref in, steer_angle out (article §7, §8).

Between a tracker's steer_ref and the steer angle sit the steer-angle PID (100 Hz), the steer motor's
current loop (10 kHz) and the plant's steer axis (motor, 300:1 gear, wheel inertia, viscous and scrub
friction, the battery's voltage). For the trackers' design this cascade is two numbers:

- a first-order lag tau [s]: the response of the closed steer loop to a moderate step (63 % of 0.2 rad:
  well above the scrub torque's breakaway, ~0.04 rad of error at the PID's kp, where smaller steps
  stick until the integral builds, and well below the slew limit);
- a slew limit [rad/s]: the largest rate the axis reaches on a large step, where the current loop
  runs at its voltage limit (the motor's back-EMF k_e*g*rate takes the battery's voltage).

identify_steer_axis() measures both by stepping that cascade itself (the same laws and plant model
the FMUs wrap), rolling at a speed (the scrub torque falls as the wheel rolls). STEER_AXIS holds the
values it measures on the default cascade (forklift.toml's steer PID, the default plant rolling at
1 m/s); the trackers' defaults are those (tests/unit/test_steer_axis.py identifies them again).
voltage_limited_rate() is the closed form of the slew limit from the plant's parameters.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from forklift_cosim.plant.params import PlantParams

from .current_loop import CurrentLoop
from .pid import PID


class SteerAxis(NamedTuple):
    time_constant: float  # s, 63 % of a small step of steer_ref
    rate_max: float  # rad/s, the slew rate of a large step


# Identified on the default cascade by identify_steer_axis() (tests/unit/test_steer_axis.py checks it).
STEER_AXIS = SteerAxis(time_constant=0.156, rate_max=3.0)

# The default system's steer-angle PID (orchestration/forklift/systems/forklift.toml, components.steer_pid).
STEER_PID_DEFAULTS = {"kp": 200.0, "ki": 150.0, "kd": 25.0, "u_min": -60.0, "u_max": 60.0,
                      "derivative_filter": 10.0}


def voltage_limited_rate(plant: PlantParams, speed: float = 1.0, voltage: float | None = None) -> float:
    """The steer axis' steady rate [rad/s] at a constant winding voltage (the open-circuit battery voltage
    by default): k (V - k w)/R = b w + T_scrub, k = k_t*g at the king pin, T_scrub the rolling scrub torque
    of the empty truck's steer wheel at `speed` [m/s]."""
    k = plant.steer_motor_constant * plant.steer_gear_ratio
    volts = plant.battery_open_circuit_voltage if voltage is None else voltage
    steer_load = plant.axle_loads(0.0)[1]
    scrub = plant.steer_coulomb_per_newton * steer_load / (1.0 + abs(speed) / plant.steer_scrub_speed)
    return (k * volts / plant.steer_resistance - scrub) / (k * k / plant.steer_resistance + plant.steer_viscous_friction)


def _step_response(plant: PlantParams, pid_gains: dict, target: float, duration: float, speed: float,
                   pid_period: float, current_period: float) -> tuple[list[float], list[float]]:
    """Times [s] and steer angles [rad] of the cascade after steer_ref steps from 0 to target [rad]."""
    from dataclasses import replace

    from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel

    model = ForkliftPlantModel(replace(plant, v0=speed, x0=0.0, y0=0.0, yaw0=0.0, steer_angle0=0.0,
                                       steer_rate0=0.0))
    pid = PID(pid_gains["kp"], pid_gains["ki"], pid_gains["kd"], u_min=pid_gains["u_min"],
              u_max=pid_gains["u_max"], derivative_filter=pid_gains["derivative_filter"])
    current = CurrentLoop.for_steer_motor(plant, sample_time=current_period)
    out = {name: i for i, name in enumerate(OUTPUT_NAMES)}
    inputs = [0.0] * len(INPUT_NAMES)
    inputs[INPUT_NAMES.index("steer_friction_scale")] = 1.0
    steer_in, drive_in = INPUT_NAMES.index("steer_voltage"), INPUT_NAMES.index("drive_voltage")
    drive_k = plant.drive_motor_constant
    ratio = round(pid_period / current_period)
    i_ref = 0.0
    times, angles = [], []
    y = model.outputs()
    for n in range(round(duration / current_period)):
        if n % ratio == 0:
            i_ref = pid.step(target, y[out["steer_angle"]], 0.0, pid_period)
        inputs[steer_in] = current.step(i_ref, y[out["steer_current"]], y[out["steer_motor_speed"]],
                                        y[out["battery_voltage"]], current_period)
        inputs[drive_in] = drive_k * y[out["drive_motor_speed"]]  # no drive current: the truck coasts
        model.step(current_period, inputs)
        y = model.outputs()
        times.append((n + 1) * current_period)
        angles.append(y[out["steer_angle"]])
    return times, angles


def identify_steer_axis(plant: PlantParams | None = None, pid_gains: dict | None = None, speed: float = 1.0,
                        small_step: float = 0.2, large_step: float = 1.0, pid_period: float = 0.01,
                        current_period: float = 1e-4) -> SteerAxis:
    """tau and the slew limit of the steer cascade (module docstring), rolling at `speed` [m/s].

    tau: the time a small_step [rad] of steer_ref takes to reach 63 % (0.156 s rolling at 1 m/s, 0.22 s at
    0.3 m/s, 0.14 s at 2 m/s); the slew limit: the steepest
    rate over 0.1 s of a large_step [rad] from 0 (the middle of the ramp, the current loop at its
    voltage limit)."""
    plant = plant or PlantParams()
    gains = {**STEER_PID_DEFAULTS, **(pid_gains or {})}
    t, angle = _step_response(plant, gains, small_step, 1.0, speed, pid_period, current_period)
    tau = next(ti for ti, a in zip(t, angle) if a >= (1.0 - math.exp(-1.0)) * small_step)
    t, angle = _step_response(plant, gains, large_step, 1.5, speed, pid_period, current_period)
    window = round(0.1 / current_period)
    rate = max((angle[i + window] - angle[i]) / (t[i + window] - t[i]) for i in range(len(angle) - window))
    return SteerAxis(tau, rate)
