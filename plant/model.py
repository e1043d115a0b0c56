"""The forklift plant: planar motion, drive train, steer actuator, fork hydraulics, battery.

Everything runs on plain Python floats: the FMU steps this model at 10 kHz, and one numpy
operation on a small array costs more than the whole derivative written with floats. All
constant combinations are folded once per parameter set, and the payload-, slope- and
friction-dependent ones once per change of those inputs (an "operating point").

Conventions (params.py, DESIGN.md): SI units; the pose (x, y, yaw) and v refer to the centre
of the front axle; yaw is counter-clockwise positive and unwrapped; body longitudinal positions
in PlantParams are measured from the front axle, positive towards the rear; a positive steer
angle turns the rear wheel to the left; slope > 0 means the floor rises towards the truck's
front (uphill when driving forward).

Motion (article §7, §10, §11): chassis.py, the kinematic and the dynamic (single-track) model.
Drive train, steer actuator, battery and fork (§15): actuators.py; the operating point (payload,
slope, friction): operating_point.py.

Tip margin (§11.1)
------------------
Stability triangle: the diagonal edges from each front wheel's contact point to the rear wheel's,
yawed by phi = atan(track/2 / L) (17 deg) from the truck's axis, and the front axle. The specific
in-plane force on the CoG, f = -(a_x, a_lat) + gravity's share on slope and cross slope
+ lateral_force / m, tips the truck about an edge when its moment h (f . n_out) exceeds g_n d
(n_out the edge's outward normal, d the CoG's distance to it, g_n = g cos slope cos cross_slope).
LTR = the largest of the three ratios h (f . n_out) / (g_n d): on a diagonal edge
h (|f_y| cos phi - f_x sin phi) / (g_n d), on the front axle h f_x / (g_n cg_x) (braking with a
raised load). A plain steady turn gives the article's a h / (g d) times cos phi.
tip_margin = 1 - LTR (1 = no load transfer, 0 = tipping), load_transfer_ratio = LTR.
a_lat is the CoG's lateral acceleration: v * yaw_rate in the kinematic model (steady turning; the
transient of a steer-rate step is not included), the tyre forces / mass in the dynamic model;
a_x is the front axle's forward acceleration over the last internal step.

Integration: n = ceil(h / max_step) equal internal steps per step(h), hard stops after each, by
the exponential midpoint rule (second order): the mechanics by explicit midpoint (two chassis
derivative evaluations; the dynamic model's first one is the one outputs() already made), each
motor's R-L circuit solved exactly over the step with its voltage held and its back-EMF at the
half-step predictor's state (exp(-R h/L) folded once per plan). The mechanical time constants
(steer electromechanical pole ~2 ms, tyre damper ~5 ms) are >> h = 0.1 ms. The model's own holds
per internal step (loads from the previous step's acceleration, the inverter clamp at the start
currents) are first order, so results converge as O(h) (tests/unit/test_plant_accuracy.py).
A command beyond the bus clamps to the terminal voltage solved with the start currents
(_clamp_to_bus). Time is accumulated exactly (integer multiples of 2**-100 s), so it never drifts.

Outputs (OUTPUT_NAMES order), units:
    x, y [m], yaw [rad], v [m/s], yaw_rate [rad/s], steer_angle [rad], steer_rate [rad/s],
    drive_current, steer_current [A], drive_motor_speed, steer_motor_speed [rad/s],
    fork_height [m], fork_velocity [m/s], battery_voltage [V], tip_margin [1],
    fork_tip_x, fork_tip_y [m], load_transfer_ratio [1], lateral_accel [m/s^2],
    rear_axle_y [m], winding_temperature [degC], steer_wheel_load [N], cg_height [m],
    lateral_velocity [m/s] (front axle, body frame; 0 in the kinematic model),
    front_slip_angle, rear_slip_angle [rad] (0 in the kinematic model), battery_current [A].
Measurement noise and encoder quantization (off by default) corrupt only these outputs.
"""

from __future__ import annotations

import math
import random
from typing import Any, Sequence

from forklift_cosim.plant.actuators import (ForkConstants, battery_terminal_voltage, clamp_to_bus, fork_rate,
                                            fork_substep, rl_decay)
from forklift_cosim.plant.chassis import SMOOTH_SIGN_SPEED, build_chassis
from forklift_cosim.plant.operating_point import OperatingPoint
from forklift_cosim.plant.params import GRAVITY, PARAMETER_NAMES, ParameterError, PlantParams

__all__ = ["INPUT_NAMES", "OUTPUT_NAMES", "ForkliftPlantModel", "battery_terminal_voltage"]

INPUT_NAMES = ("drive_voltage", "steer_voltage", "valve_cmd", "payload_mass", "slope",
               "fork_stuck", "steer_friction_scale", "cross_slope", "lateral_force")
OUTPUT_NAMES = ("x", "y", "yaw", "v", "yaw_rate", "steer_angle", "steer_rate", "drive_current",
                "steer_current", "drive_motor_speed", "steer_motor_speed", "fork_height",
                "fork_velocity", "battery_voltage", "tip_margin", "fork_tip_x", "fork_tip_y",
                "load_transfer_ratio", "lateral_accel", "rear_axle_y", "winding_temperature",
                "steer_wheel_load", "cg_height", "lateral_velocity", "front_slip_angle",
                "rear_slip_angle", "battery_current", "payload_measured")

RESISTANCE_REFERENCE_TEMPERATURE = 20.0  # degC at which drive_resistance is given
_TIME_SCALE = 2.0**100  # time is an integer count of 2**-100 s: every float h >= 2**-47 s is exact

# Indices into the state tuple.
_X, _Y, _YAW, _SPEED, _LATERAL, _YAW_RATE, _DRIVE_I, _DELTA, _DELTA_RATE, _STEER_I = range(10)


class ForkliftPlantModel:
    """Three-wheel electric forklift, stepped with step(h, inputs) and read with outputs().

    Inputs (INPUT_NAMES order): drive_voltage [V], steer_voltage [V], valve_cmd [-1..1],
    payload_mass [kg], slope [rad], fork_stuck (> 0.5 jams the mast), steer_friction_scale [1],
    cross_slope [rad] (> 0: the truck's left side higher), lateral_force [N] (at the CoG, to the left).
    """

    # Caches rebuilt on demand (None until then), declared for the type checker only.
    _plan_h: float | None
    _hot: tuple | None  # _build_hot()
    _output_constants: tuple | None  # _build_output_constants()
    _args: tuple[float, float, float, float] | None  # _update_args(): c_front, c_rear, f_external, scrub
    _args_inputs: tuple[float, float]  # the cross slope and lateral force _args were made for
    _end_rates: tuple[tuple, tuple[float, float, float, float]] | None  # (chassis derivative, its _args)
    _fork_rate_now: float | None
    _cg_height: float
    _steer_wheel_load: float

    def __init__(self, params: PlantParams):
        params.validate()
        self.params = params
        self._dynamic = params.model == "dynamic"
        self._steer_drive = params.configuration == "steer_drive"
        self._kinematic_steer_drive = self._steer_drive and not self._dynamic  # speed state = wheel speed
        self._fork_tip_ahead = params.fork_length - params.fork_heel_x  # > 0: ahead of the front axle
        self._inv_drive_inductance = 1.0 / params.drive_inductance
        self._nominal_drive_r_over_l = params.drive_resistance * self._inv_drive_inductance
        self._steer_quantum = (2.0 * math.pi / params.steer_encoder_counts
                               if params.steer_encoder_counts else 0.0)
        self._drive_quantum = (2.0 * math.pi / params.drive_encoder_counts
                               if params.drive_encoder_counts else 0.0)
        self._noise_on = any((params.position_noise_std, params.yaw_noise_std,
                              params.speed_noise_std, params.fork_height_noise_std))
        self._measured = self._noise_on or bool(params.steer_encoder_counts or params.drive_encoder_counts)
        self._plan_h = None
        self._plans: dict[float, tuple[int, tuple]] = {}
        self._hot = None
        self._output_constants = None
        self._inv_scrub_speed = 1.0 / params.steer_scrub_speed
        gear_per_radius = params.drive_gear_ratio / params.wheel_radius
        steer_inertia = params.steer_rotor_inertia * params.steer_gear_ratio**2 + params.steer_wheel_inertia
        self._electrical = (  # back-EMF per speed over L [A/s per m/s, per rad/s], steer torque per amp / J
            params.drive_motor_constant * gear_per_radius / params.drive_inductance,
            params.steer_motor_constant * params.steer_gear_ratio / params.steer_inductance,
            params.steer_motor_constant * params.steer_gear_ratio / steer_inertia,
            1.0 / steer_inertia)
        self._chassis_op = [0.0] * 11  # operating-point numbers the chassis closure reads
        self._chassis = build_chassis(params, self._chassis_op)
        self.reset()

    @classmethod
    def from_overrides(cls, **overrides: Any) -> ForkliftPlantModel:
        """A model of PlantParams() with the given fields replaced, e.g. from_overrides(model="dynamic")."""
        for name, value in overrides.items():
            if name not in PARAMETER_NAMES:
                raise ParameterError(name, value, "a field of PlantParams")
        return cls(PlantParams(**overrides))

    # --- lifecycle ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Initial state from params x0, y0, yaw0, v0 (driven-wheel speed), steer_angle0,
        steer_rate0, fork_height0; currents zero, spool closed, windings at ambient."""
        p = self.params
        self._ticks = 0
        self._inputs = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
        self._accel = 0.0
        self._args = None
        self._set_operating_point(0.0, 0.0, 1.0)
        delta = p.steer_angle0
        if not self._dynamic:  # the speed state is the driven wheel's; the yaw rate is derived
            speed, yaw_rate = p.v0, 0.0
        elif self._steer_drive:  # the dynamic model starts on the no-slip motion
            speed, yaw_rate = p.v0 * math.cos(delta), -p.v0 * math.sin(delta) / p.wheelbase
        else:
            speed, yaw_rate = p.v0, -p.v0 * math.tan(delta) / p.wheelbase
        self._state = (p.x0, p.y0, p.yaw0, speed, 0.0, yaw_rate, 0.0, delta, p.steer_rate0, 0.0)
        self._spool = 0.0
        self._fork_height = p.fork_height0
        self._u = speed * math.cos(delta) if self._kinematic_steer_drive else speed
        self._temperature = p.ambient_temperature
        self._applied_voltages = (0.0, 0.0)
        self._pump_power = 0.0
        self._battery_voltage = battery_terminal_voltage(
            p.battery_open_circuit_voltage, p.battery_internal_resistance, p.auxiliary_power)
        self._end_rates = None
        self._update_args()
        self._rng = random.Random(p.noise_seed)
        self._motor_angle = 0.0
        self._true_motor_speed = self._motor_speed_measured = self._drive_motor_speed(self._state)
        self._noise = (0.0, 0.0, 0.0, 0.0, 0.0)
        if self._noise_on:
            self._draw_noise()

    @property
    def time(self) -> float:
        """Seconds since reset, exact sum of all step sizes (correctly rounded)."""
        return self._ticks / _TIME_SCALE

    def get_state(self) -> dict:
        """Picklable snapshot of every piece of state, for set_state()."""
        return {
            "ticks": self._ticks, "inputs": self._inputs, "state": self._state, "spool": self._spool,
            "fork_height": self._fork_height, "temperature": self._temperature,
            "applied_voltages": self._applied_voltages, "pump_power": self._pump_power,
            "battery_voltage": self._battery_voltage, "rng": self._rng.getstate(),
            "motor_angle": self._motor_angle, "motor_speed_measured": self._motor_speed_measured,
            "true_motor_speed": self._true_motor_speed, "noise": self._noise,
            "accel": self._accel, "u": self._u,
        }

    def set_state(self, state: dict) -> None:
        """Restore a get_state() snapshot; the following steps reproduce the run bit for bit."""
        self._ticks = state["ticks"]
        self._inputs = state["inputs"]
        self._set_operating_point(*self._inputs[3:5], self._inputs[6])
        self._state = state["state"]
        self._spool = state["spool"]
        self._fork_height = state["fork_height"]
        self._temperature = state["temperature"]
        self._applied_voltages = state["applied_voltages"]
        self._pump_power = state["pump_power"]
        self._battery_voltage = state["battery_voltage"]
        self._rng.setstate(state["rng"])
        self._motor_angle = state["motor_angle"]
        self._motor_speed_measured = state["motor_speed_measured"]
        self._true_motor_speed = state["true_motor_speed"]
        self._noise = state["noise"]
        self._accel = state["accel"]
        self._u = state["u"]
        self._end_rates = None
        self._update_args()

    # --- stepping ------------------------------------------------------------------------------
    def step(self, h: float, inputs: Sequence[float]) -> None:
        """Advance exactly h seconds with the inputs (INPUT_NAMES order) held."""
        if h != self._plan_h:
            self._plan(h)
        drive_v, steer_v, valve, payload, slope, stuck, friction, cross_slope, lateral_force = inputs
        total = drive_v + steer_v + valve + payload + slope + stuck + friction + cross_slope + lateral_force
        if total - total != 0.0:  # NaN or infinity somewhere (or an overflowing sum)
            self._check_finite(inputs)
        valve = -1.0 if valve < -1.0 else (1.0 if valve > 1.0 else float(valve))
        payload = 0.0 if payload < 0.0 else float(payload)
        friction = 0.0 if friction < 0.0 else float(friction)
        if payload != self._op.payload or slope != self._op.slope or friction != self._op.friction_scale:
            self._set_operating_point(payload, float(slope), friction)
        jammed = stuck > 0.5
        self._inputs = (drive_v, steer_v, valve, payload, slope, 1.0 if jammed else 0.0, friction,
                        cross_slope, lateral_force)
        if cross_slope != self._args_inputs[0] or lateral_force != self._args_inputs[1] or self._args is None:
            self._update_args()
        if not h:
            return
        self._integrate(drive_v, steer_v, valve, jammed)
        self._ticks += self._plan_ticks
        if self._measured:
            self._measure(h)

    def _integrate(self, drive_v: float, steer_v: float, valve: float, jammed: bool) -> None:
        """step()'s internal steps by the exponential midpoint rule: explicit midpoint (RK2) on the mechanics,
        each motor's R-L circuit solved exactly with its voltage held and its back-EMF at the midpoint."""
        hot = self._hot if self._hot is not None else self._build_hot()
        (delta_max, thermal, auxiliary_power, ocv, four_r_internal, inv_drive_l, inv_steer_l, drive_emf,
         steer_emf, steer_torque, inv_steer_inertia, chassis, pump_power_per_speed, fork_constants,
         kinematic_steer_drive, loads, scrub_per_newton, inv_scrub_speed, steer_viscous, inv_smooth) = hot
        weight, static_rear, transfer, grade_accel, height_moment, lifted_mass, op_mass, front_k, rear_k = loads
        (n, dt, inv_dt, half, sixth, spool_decay, spool_decay_half, steer_e, steer_g, steer_e_half, steer_g_half,
         drive_e, drive_g, drive_e_half, drive_g_half) = self._step_plan
        x, y, yaw, speed, lateral, yaw_rate, i_d, delta, rate, i_s = self._state
        spool, fork, bus, temperature = self._spool, self._fork_height, self._battery_voltage, self._temperature
        args: tuple[float, float, float, float] = self._args  # type: ignore[assignment]  # step() ran _update_args()
        c_front, c_rear, f_external, scrub = args
        u_previous, accel, pump_power, tanh = self._u, self._accel, self._pump_power, math.tanh
        cg_height, rear = self._cg_height, self._steer_wheel_load
        first, self._end_rates = self._end_rates, None  # the chassis derivative outputs() made at this state, if any
        fork_rate_start = self._fork_rate_now
        if fork_rate_start is None:  # after a change of the operating point (unused while jammed)
            fork_rate_start = 0.0 if jammed else fork_rate(spool, *fork_constants[2:])
        for _ in range(n):
            vd, vs = drive_v, steer_v  # the inverters cannot exceed the bus: a clamped one connects its motor to it
            if vd > bus or vd < -bus or vs > bus or vs < -bus:
                vd, vs = clamp_to_bus(vd, vs, i_d, i_s, auxiliary_power + pump_power, ocv, four_r_internal, bus)
            drive_source, steer_source, i_start = vd * inv_drive_l, vs * inv_steer_l, i_d
            if thermal:
                drive_e, drive_g, drive_e_half, drive_g_half = rl_decay(self._drive_r_over_l(temperature), dt)
            if first is not None and first[1] is args:
                d_speed, d_lateral, d_yaw_rate, u, r, wheel = first[0]
            else:
                d_speed, d_lateral, d_yaw_rate, u, r, wheel = chassis(
                    speed, lateral, yaw_rate, i_d, delta, rate, c_front, c_rear, f_external)
            first = None
            d_rate = (steer_torque * i_s - (steer_viscous * rate + scrub * tanh(rate * inv_smooth))
                      * inv_steer_inertia)
            i_d_mid = drive_e_half * i_d + drive_g_half * (drive_source - drive_emf * wheel)
            i_s_mid = steer_e_half * i_s + steer_g_half * (steer_source - steer_emf * rate)  # the half-step predictor
            yaw_mid, lateral_mid, rate_mid = yaw + half * r, lateral + half * d_lateral, rate + half * d_rate
            d_speed, d_lateral, d_yaw_rate, u, r, wheel = chassis(
                speed + half * d_speed, lateral_mid, yaw_rate + half * d_yaw_rate, i_d_mid,
                delta + half * rate, rate_mid, c_front, c_rear, f_external)
            d_rate = (steer_torque * i_s_mid - (steer_viscous * rate_mid + scrub * tanh(rate_mid * inv_smooth))
                      * inv_steer_inertia)
            cy, sy = math.cos(yaw_mid), math.sin(yaw_mid)
            x, y = x + dt * (u * cy - lateral_mid * sy), y + dt * (u * sy + lateral_mid * cy)
            yaw, speed, lateral, yaw_rate = yaw + dt * r, speed + dt * d_speed, lateral + dt * d_lateral, yaw_rate + dt * d_yaw_rate
            i_d = drive_e * i_d + drive_g * (drive_source - drive_emf * wheel)
            delta, rate = delta + dt * rate_mid, rate + dt * d_rate
            i_s = steer_e * i_s + steer_g * (steer_source - steer_emf * rate_mid)
            if delta > delta_max:  # mechanical steer stops
                delta = delta_max
                if rate > 0.0:
                    rate = 0.0
            elif delta < -delta_max:
                delta = -delta_max
                if rate < 0.0:
                    rate = 0.0
            if jammed:
                spool, lift_speed = valve + (spool - valve) * spool_decay, 0.0
            else:
                spool, fork, fork_rate_start, lift_speed = fork_substep(
                    valve, spool, fork, fork_rate_start, spool_decay, spool_decay_half, sixth, fork_constants)
            pump_power = lift_speed * pump_power_per_speed
            discriminant = ocv * ocv - four_r_internal * (vd * i_d + vs * i_s + auxiliary_power + pump_power)
            bus = 0.5 * (ocv + math.sqrt(discriminant)) if discriminant > 0.0 else 0.5 * ocv  # battery_terminal_voltage()
            u_end = speed * math.cos(delta) if kinematic_steer_drive else speed  # its acceleration loads the next step
            accel, u_previous = (u_end - u_previous) * inv_dt, u_end
            cg_height = (height_moment + lifted_mass * fork) / op_mass
            rear = static_rear + transfer * cg_height * (accel + grade_accel)
            rear = 0.0 if rear < 0.0 else (weight if rear > weight else rear)
            c_front, c_rear = front_k * (weight - rear), rear_k * rear
            scrub = scrub_per_newton * rear / (1.0 + (u_end if u_end > 0.0 else -u_end) * inv_scrub_speed)
            if thermal:
                temperature = self._heated(temperature, i_start, i_d, dt)
        self._state = (x, y, yaw, speed, lateral, yaw_rate, i_d, delta, rate, i_s)
        self._u, self._accel, self._cg_height, self._steer_wheel_load = u_previous, accel, cg_height, rear
        self._args = (c_front, c_rear, f_external, scrub)
        self._spool, self._fork_height, self._battery_voltage, self._temperature = spool, fork, bus, temperature
        self._applied_voltages, self._pump_power = (vd, vs), pump_power
        self._fork_rate_now = None if jammed else fork_rate_start

    def _heated(self, temperature: float, i_start: float, i_end: float, dt: float) -> float:
        """The drive winding's temperature after an internal step: copper loss by the trapezoidal rule
        (the thermal time constant is ~800 s)."""
        p = self.params
        loss = 0.5 * self._drive_resistance(temperature) * (i_start * i_start + i_end * i_end)
        return temperature + dt * (loss - (temperature - p.ambient_temperature)
                                   / p.winding_thermal_resistance) / p.winding_thermal_capacity

    def _plan(self, h: float) -> None:
        """Internal step count, step size and decays for a communication step h, kept per h: a
        master's h = (n + d)/1e9 - n/1e9 takes a few neighbouring doubles in turn."""
        plan = self._plans.get(h)
        if plan is None:
            plan = self._make_plan(h)
            if len(self._plans) >= 16:  # a variable-step host: keep the cache small
                self._plans.clear()
            self._plans[h] = plan
        self._plan_ticks, self._step_plan = plan
        self._plan_h = h

    def _make_plan(self, h: float) -> tuple[int, tuple]:
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h >= 0.0):
            raise ValueError(f"step size h = {h!r} must be a finite number >= 0")
        if 0.0 < h < 2.0**-47:  # below it, h is no whole number of time ticks
            raise ValueError(f"step size h = {h!r} is below 2**-47 s")
        # The small tolerance keeps h = k * max_step (up to rounding) at exactly k steps.
        substeps = max(1, math.ceil(h / self.params.max_step * (1.0 - 1e-12))) if h else 0
        dt = h / substeps if h else 0.0
        tau = self.params.valve_time_constant
        step_plan = (substeps, dt, 1.0 / dt if dt else math.inf, 0.5 * dt, dt / 6.0, math.exp(-dt / tau),
                     math.exp(-0.5 * dt / tau),
                     *rl_decay(self.params.steer_resistance / self.params.steer_inductance, dt),
                     *rl_decay(self._nominal_drive_r_over_l, dt))
        return int(h * _TIME_SCALE), step_plan

    def _build_hot(self) -> tuple:
        """Every constant _integrate() reads, for this parameter set, operating point and cross slope,
        as one tuple (one unpack per step instead of ~50 attribute reads): its layout is _integrate's."""
        p, op = self.params, self._op
        tilt = math.cos(self._inputs[7])
        fork_constants = (p.fork_height_min, p.fork_height_max, *self._fork_constants)
        loads = (op.weight * tilt, op.static_rear * tilt, op.transfer_per_height, op.grade_accel, op.height_moment,
                 op.lifted_mass, op.mass, p.cornering_coefficient_front, p.cornering_coefficient_rear)
        self._hot = (
            p.steer_angle_max, p.thermal_model, p.auxiliary_power, p.battery_open_circuit_voltage,
            4.0 * p.battery_internal_resistance, self._inv_drive_inductance, 1.0 / p.steer_inductance,
            *self._electrical, self._chassis, op.pump_power_per_speed, fork_constants, self._kinematic_steer_drive,
            loads, op.scrub_per_newton, self._inv_scrub_speed, op.steer_viscous, 1.0 / SMOOTH_SIGN_SPEED)
        return self._hot

    def _check_finite(self, inputs: Sequence[float]) -> None:
        for name, value in zip(INPUT_NAMES, inputs):
            if not math.isfinite(value):
                raise ValueError(f"input '{name}' = {value!r} is not a finite number")

    def _drive_r_over_l(self, temperature: float) -> float:
        """R/L [1/s] of the drive winding (the thermal model's exact-decay argument)."""
        if not self.params.thermal_model:
            return self._nominal_drive_r_over_l
        return self._drive_resistance(temperature) * self._inv_drive_inductance

    def _drive_resistance(self, temperature: float) -> float:
        """Drive winding resistance [ohm]: drive_resistance, or with the thermal model at temperature [degC]."""
        p = self.params
        if not p.thermal_model:
            return p.drive_resistance
        return p.drive_resistance * (1.0 + p.copper_temperature_coefficient
                                     * (temperature - RESISTANCE_REFERENCE_TEMPERATURE))

    # --- operating point and the derivative ---------------------------------------------------
    def _set_operating_point(self, payload: float, slope: float, friction_scale: float) -> None:
        p = self.params
        op = self._op = OperatingPoint(p, payload, slope, friction_scale)
        gear_per_radius = p.drive_gear_ratio / p.wheel_radius
        rotor_mass = p.drive_rotor_inertia * gear_per_radius**2  # kg at the wheel
        mass = op.mass
        # Yaw inertia about the front axle over L^2: the kinetic energy of yaw tied to the speed.
        yaw_mass = (op.yaw_inertia + mass * op.cg_x**2) / p.wheelbase**2
        self._chassis_op[:] = (op.rolling_force, op.grade_force, mass, rotor_mass, mass + rotor_mass,
                               1.0 / (mass + rotor_mass), yaw_mass, op.cg_x, p.wheelbase - op.cg_x,
                               1.0 / mass, 1.0 / op.yaw_inertia)
        self._fork_constants = (p.valve_dead_zone, op.lift_gain, op.lower_gain, p.lower_speed_limit, op.droop)
        self._end_rates = None
        self._hot = None
        self._fork_rate_now = None
        self._output_constants = None  # the fork velocity at the present spool, once step() knows it
        self._args = None  # recomputed by step() or reset() from the new operating point

    def _update_args(self) -> tuple[float, float, float, float]:
        """The per-step arguments of the chassis derivative, from the state and the held inputs: cornering
        stiffnesses from the axle loads with the longitudinal load transfer of the last step's
        acceleration, the external lateral force (disturbance + cross slope) and the scrub torque."""
        p, op = self.params, self._op
        cross_slope, lateral_force = self._inputs[7], self._inputs[8]
        cg_height = (op.height_moment + op.lifted_mass * self._fork_height) / op.mass
        tilt = math.cos(cross_slope)
        weight = op.weight * tilt
        rear = op.static_rear * tilt + op.transfer_per_height * cg_height * (self._accel + op.grade_accel)
        rear = 0.0 if rear < 0.0 else (weight if rear > weight else rear)
        front = weight - rear
        self._cg_height, self._steer_wheel_load = cg_height, rear
        u = self._u
        scrub = op.scrub_per_newton * rear / (1.0 + (u if u > 0.0 else -u) * self._inv_scrub_speed)
        self._args = (p.cornering_coefficient_front * front, p.cornering_coefficient_rear * rear,
                      lateral_force - op.mass * GRAVITY * math.sin(cross_slope), scrub)
        self._args_inputs = (cross_slope, lateral_force)
        self._hot = None  # its loads follow the cross slope
        self._output_constants = None
        return self._args

    # --- outputs ------------------------------------------------------------------------------
    def _drive_motor_speed(self, state: tuple[float, ...]) -> float:
        speed = state[_SPEED]
        if self._dynamic and self._steer_drive:  # the rear wheel's rolling speed
            delta = state[_DELTA]
            speed = speed * math.cos(delta) + (state[_LATERAL] - self.params.wheelbase * state[_YAW_RATE]) * math.sin(delta)
        return speed * self.params.drive_gear_ratio / self.params.wheel_radius

    def _measure(self, h: float) -> None:
        """Encoder speed (counts over the step) and fresh measurement noise for the outputs."""
        if self._drive_quantum:
            quantum = self._drive_quantum
            before = math.floor(self._motor_angle / quantum)
            speed = self._drive_motor_speed(self._state)
            # Trapezoidal motor angle: exact enough, the encoder resolves far coarser.
            self._motor_angle += 0.5 * h * (self._true_motor_speed + speed)
            self._true_motor_speed = speed
            self._motor_speed_measured = (math.floor(self._motor_angle / quantum) - before) * quantum / h
        if self._noise_on:
            self._draw_noise()

    def _draw_noise(self) -> None:
        p, gauss = self.params, self._rng.gauss
        self._noise = (gauss(0.0, p.position_noise_std), gauss(0.0, p.position_noise_std),
                       gauss(0.0, p.yaw_noise_std), gauss(0.0, p.speed_noise_std),
                       gauss(0.0, p.fork_height_noise_std))

    def outputs(self) -> list[float]:
        """Measured outputs in OUTPUT_NAMES order (see the module docstring for units)."""
        constants = self._output_constants
        if constants is None:
            constants = self._build_output_constants()
        (wheelbase, cg_x, fork_min, fork_max, gear_per_radius, steer_gear, auxiliary_power, tip,
         mass_gravity_cross, inv_mass, grade_accel, tip_distance_g, tip_longitudinal, tip_lateral,
         front_edge_g) = constants
        x, y, yaw, speed, lateral, yaw_rate, i_d, delta, rate, i_s = self._state
        inputs = self._inputs
        if self._dynamic:
            v = wheel = speed
            # The derivative at this state; the next step reuses it as its first stage.
            args: tuple[float, float, float, float] = self._args  # type: ignore[assignment]  # set by reset()/step()
            d = self._chassis(speed, lateral, yaw_rate, i_d, delta, rate, args[0], args[1], args[2])
            self._end_rates = (d, args)
            lateral_accel = d[1] - cg_x * d[2] + speed * yaw_rate
            front_slip = math.atan2(lateral, abs(speed))
            rear_lateral = lateral - wheelbase * yaw_rate
            cd, sd = math.cos(delta), math.sin(delta)
            rear_lon = speed * cd + rear_lateral * sd
            rear_slip = math.atan2(rear_lateral * cd - speed * sd, abs(rear_lon))
            if self._steer_drive:  # the rear wheel's rolling speed
                wheel = rear_lon
        else:
            wheel = speed
            if self._steer_drive:
                v = speed * math.cos(delta)
                yaw_rate = -speed * math.sin(delta) / wheelbase
            else:
                v = speed
                yaw_rate = -speed * math.tan(delta) / wheelbase
            lateral_accel = v * yaw_rate
            front_slip = rear_slip = 0.0
        motor_speed = wheel * gear_per_radius
        fork = self._fork_height
        fork_velocity = 0.0 if inputs[5] else self._fork_rate_now
        if fork_velocity is None:
            fork_velocity = self._fork_rate_now = fork_rate(self._spool, *self._fork_constants)
        if (fork >= fork_max and fork_velocity > 0.0) or (fork <= fork_min and fork_velocity < 0.0):
            fork_velocity = 0.0
        cg_height = self._cg_height
        # Stability triangle: specific in-plane force on the CoG (inertial + gravity on the
        # slopes + the disturbance), its moment about each edge over gravity's restoring one.
        f_x = -self._accel - grade_accel
        f_y = -lateral_accel + (inputs[8] - mass_gravity_cross) * inv_mass
        across = tip_lateral * f_y
        ltr = cg_height * tip_distance_g * (tip_longitudinal * f_x + (across if across > 0.0 else -across))
        front_edge = cg_height * f_x * front_edge_g
        if front_edge > ltr:
            ltr = front_edge
        bus = self._battery_voltage
        vd, vs = self._applied_voltages
        battery_current = (vd * i_d + vs * i_s + auxiliary_power + self._pump_power) / bus

        if self._measured:
            nx, ny, nyaw, nv, nfork = self._noise
            x, y, yaw, v, fork = x + nx, y + ny, yaw + nyaw, v + nv, fork + nfork
            if self._steer_quantum:
                delta = round(delta / self._steer_quantum) * self._steer_quantum
            if self._drive_quantum:
                motor_speed = self._motor_speed_measured
        cy, sy = math.cos(yaw), math.sin(yaw)
        return [x, y, yaw, v, yaw_rate, delta, rate, i_d, i_s, motor_speed, rate * steer_gear,
                fork, fork_velocity, bus, 1.0 - ltr, x + tip * cy, y + tip * sy, ltr, lateral_accel,
                y - wheelbase * sy, self._temperature, self._steer_wheel_load, cg_height, lateral,
                front_slip, rear_slip, battery_current, inputs[3]]

    def _build_output_constants(self) -> tuple:
        """The constants outputs() reads, for this parameter set, operating point and cross slope."""
        p, op = self.params, self._op
        cross_slope = self._inputs[7]
        g_normal = GRAVITY * math.cos(op.slope) * math.cos(cross_slope)
        self._output_constants = (
            p.wheelbase, op.cg_x, p.fork_height_min, p.fork_height_max, p.drive_gear_ratio / p.wheel_radius,
            p.steer_gear_ratio, p.auxiliary_power, self._fork_tip_ahead,
            op.mass * GRAVITY * math.sin(cross_slope), 1.0 / op.mass, op.grade_accel,
            1.0 / (g_normal * op.tip_distance), -op.tip_longitudinal_share, op.tip_lateral_share,
            1.0 / (g_normal * op.cg_x))
        return self._output_constants
