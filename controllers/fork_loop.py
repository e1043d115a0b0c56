"""Fork height loop: PID + feedforward on the proportional lift valve (article §2.2, §8, §15).

The valve-to-height path is an integrator whose gain depends on direction and payload (§15: lowering
is driven by gravity, lifting by the pump), with a spool dead zone and a leakage droop. The loop
inverts that static map so the PID sees a unit-gain integrator at every payload:

    PID (m/s)  u = kp (r - h) + I - kd h' + r'_f         velocity the fork should move at
    valve      opening = (u + droop) / g_dir              g_dir: flow gain of the direction of u + droop
    dead zone  valve_cmd = sign(o) (dz + (1 - dz) |o|)    so the actual opening equals o

with the plant's hydraulics (PlantParams, load pressure P = (carriage + payload) g / A):
    lifting   g_lift  = lift_speed_max  * sqrt((P_s - P) / (P_s - P_empty))
    lowering  g_lower = lower_speed_max * sqrt(P / P_empty), speed capped at lower_speed_limit
    droop     = cylinder_leakage * P  (always downwards)
- gravity feedforward: "+ droop" is the opening that cancels the leakage at this payload;
- rate feedforward r'_f: the filtered rate of the height reference, so a ramp needs no error
  (the feedback then only handles the constant-level residual, §2.2);
- the PID's output limits are the speeds the valve can reach at this payload and direction
  (opening -1..+1, lowering cap included), so its anti-windup acts on the real actuator limit;
- two gain sets, lifting and lowering (§15: one set cannot serve both directions), chosen by the
  sign of the height error with a hysteresis band and switched bumplessly.

Anti-windup defaults to conditional integration. With the plant's own integrator and the gravity
feedforward, the integral term at rest is ~0; freezing it during a saturated move keeps it there.
Back-calculation with its default T_t = Ti = kp/ki (8 s here) lets it drift towards the saturated
speed instead, and a 1.1 m step then overshoots by ~15 mm instead of ~1.5 mm.
"""

from __future__ import annotations

import math

from forklift_cosim.controllers.pid import ANTIWINDUP_SCHEMES, PID
from forklift_cosim.plant.params import ParameterError, PlantParams

_LIFT, _LOWER = 1, -1


def _check_non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ParameterError(name, value, "a finite value >= 0")


class ForkLoop:
    """Fork height controller: step(height_ref [m], height [m], payload_mass [kg], dt [s]) -> valve_cmd [-1, 1].

    Gains act on the height error in metres and produce a velocity demand in m/s:
    kp [1/s], ki [1/s^2], kd [-] (derivative of the measured height).
    """

    def __init__(
        self,
        params: PlantParams | None = None,
        *,
        kp_up: float = 8.0,
        ki_up: float = 1.0,
        kd_up: float = 0.0,
        kp_down: float = 6.0,
        ki_down: float = 0.5,
        kd_down: float = 0.0,
        dead_zone: float | None = None,
        dead_zone_compensation: bool = True,
        gravity_ff: bool = True,
        rate_ff: bool = True,
        rate_filter_time: float = 0.05,
        switch_band: float = 0.005,
        antiwindup: str = "conditional",
    ):
        """dead_zone: the valve dead zone the loop assumes (None: params.valve_dead_zone);
        dead_zone_compensation, gravity_ff, rate_ff: switch the three compensations on or off;
        rate_filter_time: time constant of the reference-rate filter [s];
        switch_band: height error [m] beyond which the gain set follows its sign."""
        self.params = PlantParams() if params is None else params
        self.params.validate()
        for name, value in (("kp_up", kp_up), ("ki_up", ki_up), ("kd_up", kd_up),
                            ("kp_down", kp_down), ("ki_down", ki_down), ("kd_down", kd_down)):
            _check_non_negative(name, value)  # PID re-checks; named here by direction
        dead_zone = self.params.valve_dead_zone if dead_zone is None else dead_zone
        if not (isinstance(dead_zone, (int, float)) and 0.0 <= dead_zone <= 0.9):
            raise ParameterError("dead_zone", dead_zone, "[0, 0.9]")
        _check_non_negative("rate_filter_time", rate_filter_time)
        _check_non_negative("switch_band", switch_band)
        for name, value in (("dead_zone_compensation", dead_zone_compensation), ("gravity_ff", gravity_ff),
                            ("rate_ff", rate_ff)):
            if value not in (True, False):  # FMU hosts may hand over 0/1
                raise ParameterError(name, value, "True or False")
        if antiwindup not in ANTIWINDUP_SCHEMES:
            raise ParameterError("antiwindup", antiwindup, f"one of {', '.join(ANTIWINDUP_SCHEMES)}")
        self.gains_up = (float(kp_up), float(ki_up), float(kd_up))
        self.gains_down = (float(kp_down), float(ki_down), float(kd_down))
        self.dead_zone = float(dead_zone)
        self.dead_zone_compensation = bool(dead_zone_compensation)
        self._dead_zone_jump = self.dead_zone if self.dead_zone_compensation else 0.0
        self.gravity_ff = bool(gravity_ff)
        self.rate_ff = bool(rate_ff)
        self.rate_filter_time = float(rate_filter_time)
        self.switch_band = float(switch_band)
        self._pid = PID(*self.gains_up, antiwindup=antiwindup)
        self.reset()

    # --- hydraulics seen from the valve (same formulas as the plant) -----------------------------
    def flow_gains(self, payload_mass: float) -> tuple[float, float, float, float]:
        """(g_lift, g_lower [m/s per unit opening], largest useful lowering opening, droop [m/s])."""
        p = self.params
        pressure = p.load_pressure(payload_mass)
        empty = p.load_pressure(0.0)
        # Above supply pressure the pump cannot lift at all; a tiny gain keeps the inverse finite.
        g_lift = max(p.lift_speed_max * math.sqrt(max(p.supply_pressure - pressure, 0.0)
                                                  / (p.supply_pressure - empty)), 1e-9)
        g_lower = p.lower_speed_max * math.sqrt(pressure / empty)
        return g_lift, g_lower, min(1.0, p.lower_speed_limit / g_lower), p.cylinder_leakage * pressure

    def _use_payload(self, payload_mass: float) -> None:
        if not payload_mass >= 0.0:  # also rejects NaN
            raise ValueError(f"ForkLoop.step: payload_mass must be >= 0 kg, got {payload_mass!r}")
        g_lift, g_lower, lower_open_max, droop = self.flow_gains(payload_mass)
        self._payload = payload_mass
        self._g_lift, self._g_lower = g_lift, g_lower
        self._droop_ff = droop if self.gravity_ff else 0.0
        # Velocity demands the valve can deliver (opening +1 and -lower_open_max).
        self._pid.set_limits(-g_lower * lower_open_max - self._droop_ff, g_lift - self._droop_ff)

    # --- run time ----------------------------------------------------------------------------------
    def reset(self) -> None:
        self._pid.reset()
        self._pid.set_gains(*self.gains_up)
        self._direction = _LIFT
        self._payload = math.nan  # flow gains are computed from the first payload seen
        self._ref_prev = 0.0
        self._ref_rate = 0.0
        self._started = False
        self.velocity_demand = 0.0  # m/s, the PID's saturated output
        self.opening = 0.0  # the valve opening the command should produce
        self.valve_cmd = 0.0

    @property
    def pid(self) -> PID:
        """The inner PID in velocity units, for its diagnostics (p_term, i_term, saturated, ...)."""
        return self._pid

    @property
    def direction(self) -> str:
        return "lift" if self._direction == _LIFT else "lower"

    def step(self, height_ref: float, height: float, payload_mass: float, dt: float) -> float:
        if not dt > 0.0:
            raise ValueError(f"ForkLoop.step: dt must be > 0 s, got {dt!r}")
        if payload_mass != self._payload:
            self._use_payload(payload_mass)
        p = self.params
        # The stroke ends the reference: an unreachable height would only wind up the integrator.
        ref = min(max(height_ref, p.fork_height_min), p.fork_height_max)
        if self._started:
            tf = self.rate_filter_time
            self._ref_rate = (tf * self._ref_rate + (ref - self._ref_prev)) / (tf + dt)
        self._ref_prev = ref
        self._started = True

        # Gain set by the sign of the height error, with a hysteresis wider than sensor noise: each
        # switch moves the P difference into the integrator, so switching on noise would ratchet it.
        error = ref - height
        direction = _LIFT if error > self.switch_band else (
            _LOWER if error < -self.switch_band else self._direction)
        if direction != self._direction:
            self._pid.set_gains(*(self.gains_up if direction == _LIFT else self.gains_down))
            self._direction = direction

        ff = self._ref_rate if self.rate_ff else 0.0
        velocity = self._pid.step(ref, height, ff, dt)
        valve_velocity = velocity + self._droop_ff
        opening = valve_velocity / (self._g_lift if valve_velocity >= 0.0 else self._g_lower)
        opening = min(max(opening, -1.0), 1.0)  # rounding guard; the PID limits keep it inside
        self.velocity_demand = velocity
        self.opening = opening
        self.valve_cmd = self._through_dead_zone(opening)
        return self.valve_cmd

    def _through_dead_zone(self, opening: float) -> float:
        """Valve command whose opening, after the spool's dead zone, equals `opening`.

        The inverse jumps by +-dead_zone across zero and the spool's lag smooths the jump. A linear
        band through zero held height no better with sensor noise in simulation, and the residual
        dead zone it leaves swallowed the gravity feedforward of light loads."""
        if opening == 0.0:
            return 0.0
        jump = self._dead_zone_jump
        return math.copysign(jump + (1.0 - jump) * abs(opening), opening)

    # --- state save/restore ------------------------------------------------------------------------
    def get_state(self) -> dict:
        state = {"pid_" + key: value for key, value in self._pid.get_state().items()}
        state.update(
            direction=float(self._direction),
            ref_prev=self._ref_prev,
            ref_rate=self._ref_rate,
            started=1.0 if self._started else 0.0,
            velocity_demand=self.velocity_demand,
        )
        return state

    def set_state(self, state: dict) -> None:
        direction = _LIFT if state["direction"] > 0 else _LOWER
        if direction != self._direction:
            self._pid.set_gains(*(self.gains_up if direction == _LIFT else self.gains_down))
            self._direction = direction
        self._pid.set_state({key[4:]: value for key, value in state.items() if key.startswith("pid_")})
        self._ref_prev = float(state["ref_prev"])
        self._ref_rate = float(state["ref_rate"])
        self._started = bool(state["started"])
        self.velocity_demand = float(state["velocity_demand"])
