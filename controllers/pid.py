"""Discrete PID with filtered derivative, feedforward, output limits and anti-windup (article §2, §14.2).

Control law, evaluated once per sample k with the actual interval dt_k since the last sample (§2.5):

    e_k = ref_k - meas_k
    P_k = kp * e_k
    I_k = I_{k-1} + ki * e_k * dt_k                      (backward rectangle, §2.5)
    D_k = kd * r_k,  r_k = (Tf * r_{k-1} + x_k - x_{k-1}) / (Tf + dt_k)
    u_k = P_k + I_k + D_k + ff_k,   u_sat = clamp(u_k, u_min, u_max)

r is the backward-Euler discretisation of the filtered derivative s / (1 + Tf s) of x, where x = -meas
(derivative on the measurement, no set-point kick, §2.4) or x = e (derivative on the error). The
filter time constant is Tf = Td / N = kd / (kp * N), so D(s) = kd s / (1 + Tf s). The article's
filtered-derivative formula was lost from its text; this is the standard form that its quoted range
N = 8-20 belongs to. The derivative's high-frequency gain is kd / Tf = kp * N; with kp = 0 it is
capped at N itself, i.e. Tf = kd / N. The integrator is stored as the integral TERM I, so a change of ki cannot jump u;
a change of kp or kd moves the P/D change at the last inputs into I (bumpless transfer; while
saturated, only as much as keeps the applied output on its limit).

Anti-windup (§2.3):
- "none":        I integrates regardless of saturation.
- "conditional": the increment is skipped while u is saturated and the error pushes further into
                 the saturation.
- "clamp":       I is clamped to [-I_max, I_max]; I_max defaults to the largest output magnitude.
- "backcalc":    I' = ki*e + (u_sat - u)/T_t. Because I_k already contains e_k (backward rectangle),
                 u_k depends on I_k; the implicit update is solved in closed form: when u_k would
                 exceed a limit, I moves back by dt/(T_t + dt) of the excess. This is the backward
                 Euler step of the tracking ODE, stable for any dt/T_t (the forward form of the §14.2
                 C code rings once dt > T_t and diverges beyond 2 T_t). T_t defaults to sqrt(Ti*Td) = sqrt(kd/ki), or
                 Ti = kp/ki without D (§2.3 "same order as kp/ki").
"""

from __future__ import annotations

import math

from forklift_cosim.plant.params import ParameterError

ANTIWINDUP_SCHEMES = ("none", "conditional", "clamp", "backcalc")
DERIVATIVE_INPUTS = ("measurement", "error")

_NONE, _CONDITIONAL, _CLAMP, _BACKCALC = range(4)
_STATE_KEYS = ("integral", "derivative_rate", "previous_derivative_input", "previous_error", "previous_ff",
               "started", "u_unsat", "u")


def _check_gain(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ParameterError(name, value, "a finite value >= 0")


def _check_positive_or_none(name: str, value: float | None, *, allow_inf: bool = False) -> None:
    if value is None:
        return
    ok = isinstance(value, (int, float)) and value > 0 and (allow_inf or math.isfinite(value))
    if not ok:
        raise ParameterError(name, value, "None or a " + ("" if allow_inf else "finite ") + "value > 0")


def _check_limits(u_min: float, u_max: float, *, allow_equal: bool) -> None:
    # Fast path for the per-step calls of a current loop; NaN fails both comparisons.
    if type(u_min) is float and type(u_max) is float and (u_min < u_max or (allow_equal and u_min == u_max)):
        return
    for name, value in (("u_min", u_min), ("u_max", u_max)):
        if not isinstance(value, (int, float)) or math.isnan(value):
            raise ParameterError(name, value, "a number (may be infinite)")
    if u_min > u_max or (u_min == u_max and not allow_equal):
        relation = "<=" if allow_equal else "<"
        raise ParameterError("u_min", u_min, f"{relation} u_max = {u_max!r}")


class PID:
    """Sampled PID controller; inputs and output in the caller's units, time in seconds.

    step(ref, meas, ff, dt) returns the saturated output. After each step the attributes
    p_term, i_term, d_term, u_unsat (before saturation), u (after) and saturated hold diagnostics.
    """

    # Set by reset(); declared here so that methods above it in the class see their types.
    u: float
    u_unsat: float
    saturated: bool

    def __init__(
        self,
        kp: float,
        ki: float = 0.0,
        kd: float = 0.0,
        u_min: float = -math.inf,
        u_max: float = math.inf,
        antiwindup: str = "backcalc",
        tracking_time: float | None = None,
        derivative_filter: float = 10.0,
        derivative_on: str = "measurement",
        integrator_limit: float | None = None,
    ):
        if antiwindup not in ANTIWINDUP_SCHEMES:
            raise ParameterError("antiwindup", antiwindup, f"one of {', '.join(ANTIWINDUP_SCHEMES)}")
        if derivative_on not in DERIVATIVE_INPUTS:
            raise ParameterError("derivative_on", derivative_on, f"one of {', '.join(DERIVATIVE_INPUTS)}")
        _check_positive_or_none("integrator_limit", integrator_limit, allow_inf=True)
        _check_limits(u_min, u_max, allow_equal=False)
        self.antiwindup = antiwindup
        self.derivative_on = derivative_on
        self._scheme = ANTIWINDUP_SCHEMES.index(antiwindup)
        self._derivative_on_error = derivative_on == "error"
        self._integrator_limit_given = integrator_limit
        self.reset()
        self._apply_gains(kp, ki, kd, tracking_time, derivative_filter)
        self.set_limits(u_min, u_max)

    # --- configuration ---------------------------------------------------------------------------
    def set_gains(
        self,
        kp: float | None = None,
        ki: float | None = None,
        kd: float | None = None,
        *,
        tracking_time: float | None = None,
        derivative_filter: float | None = None,
    ) -> None:
        """Change gains at run time without a jump in u (None leaves a value unchanged).

        The P and D terms at the last inputs change with kp and kd; the difference is moved into the
        integral term, so the output at the last inputs is the same just before and just after the
        change. A tracking time that was never given explicitly follows the new gains.
        """
        kp = self.kp if kp is None else kp
        ki = self.ki if ki is None else ki
        kd = self.kd if kd is None else kd
        tracking_time = self._tracking_time_given if tracking_time is None else tracking_time
        derivative_filter = self.derivative_filter if derivative_filter is None else derivative_filter
        self._apply_gains(kp, ki, kd, tracking_time, derivative_filter)  # validates before any change
        error, rate = self._prev_error, self._rate
        p, d = self.kp * error, self.kd * rate
        u_new = p + d + self._integral + self._prev_ff
        # Keep the applied (saturated) output: the same u_unsat when unsaturated; when saturated, the
        # smallest shift that keeps it saturated on the same side (moving I while P alone saturates
        # would plant a windup the anti-windup scheme then has to remove).
        if not self.saturated:
            shift = self.u - u_new
        elif self.u_unsat > self.u:
            shift = max(self.u - u_new, 0.0)
        else:
            shift = min(self.u - u_new, 0.0)
        self._integral += shift
        self.p_term, self.d_term, self.i_term = p, d, self._integral
        self.u_unsat = u_new + shift

    def _apply_gains(self, kp: float, ki: float, kd: float, tracking_time: float | None,
                     derivative_filter: float) -> None:
        for name, value in (("kp", kp), ("ki", ki), ("kd", kd)):
            _check_gain(name, value)
        _check_positive_or_none("tracking_time", tracking_time)
        if not (isinstance(derivative_filter, (int, float)) and math.isfinite(derivative_filter)
                and derivative_filter > 0):
            raise ParameterError("derivative_filter", derivative_filter, "a finite value > 0")
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.derivative_filter = float(derivative_filter)
        self._tracking_time_given = tracking_time
        self._filter_time = kd / ((kp if kp > 0 else 1.0) * derivative_filter)
        if tracking_time is not None:
            self.tracking_time = float(tracking_time)
        elif ki == 0:
            self.tracking_time = math.inf  # no integral action to track with
        elif kd > 0:
            self.tracking_time = math.sqrt(kd / ki)  # sqrt(Ti*Td), Ti = kp/ki, Td = kd/kp
        else:
            self.tracking_time = kp / ki  # Ti

    def set_limits(self, u_min: float, u_max: float) -> None:
        """Change the output limits (e.g. a sagging bus voltage). u_min == u_max pins the output."""
        if type(u_min) is not float or type(u_max) is not float or not u_min <= u_max:  # a current loop's
            _check_limits(u_min, u_max, allow_equal=True)  # per-step call skips the checks it passes
            u_min, u_max = float(u_min), float(u_max)
        self.u_min, self.u_max = u_min, u_max
        limit = self._integrator_limit_given
        self.integrator_limit = float(limit) if limit is not None else max(abs(u_min), abs(u_max))

    # --- run time ----------------------------------------------------------------------------------
    def reset(self) -> None:
        self._integral = 0.0
        self._rate = 0.0
        self._prev_input = 0.0
        self._prev_error = 0.0
        self._prev_ff = 0.0
        self._started = False
        self.p_term = self.i_term = self.d_term = 0.0
        self.u_unsat = self.u = 0.0
        self.saturated = False

    def step(self, ref: float, meas: float, ff: float, dt: float) -> float:
        """One sample: reference, measurement, feedforward (output units), dt [s] since the last sample."""
        if not dt > 0.0:  # also rejects NaN
            raise ValueError(f"PID.step: dt must be > 0 s, got {dt!r}")
        error = ref - meas
        x = error if self._derivative_on_error else -meas
        if self._started:
            tf = self._filter_time
            rate = (tf * self._rate + (x - self._prev_input)) / (tf + dt)
        else:
            rate = self._rate  # no previous sample: no difference to take
        p = self.kp * error
        d = self.kd * rate
        pd_ff = p + d + ff
        integral = self._integral + self.ki * error * dt
        u = pd_ff + integral
        u_min, u_max = self.u_min, self.u_max

        scheme = self._scheme
        if scheme == _BACKCALC:
            if u > u_max:
                integral -= dt / (self.tracking_time + dt) * (u - u_max)
            elif u < u_min:
                integral -= dt / (self.tracking_time + dt) * (u - u_min)
        elif scheme == _CONDITIONAL:
            if (u > u_max and error > 0.0) or (u < u_min and error < 0.0):
                integral = self._integral
        elif scheme == _CLAMP:
            limit = self.integrator_limit
            integral = limit if integral > limit else (-limit if integral < -limit else integral)
        u = pd_ff + integral
        if not math.isfinite(u):
            raise ValueError(f"PID.step: non-finite output from ref={ref!r}, meas={meas!r}, ff={ff!r}")

        self._integral = integral
        self._rate = rate
        self._prev_input = x
        self._prev_error = error
        self._prev_ff = ff
        self._started = True
        self.p_term, self.i_term, self.d_term, self.u_unsat = p, integral, d, u
        u_sat = u_max if u > u_max else (u_min if u < u_min else u)
        self.saturated = u_sat != u
        self.u = u_sat
        return u_sat

    # --- state save/restore (FMU get/setFMUstate) -----------------------------------------------
    def get_state(self) -> dict:
        """The dynamic state as plain floats."""
        return {
            "integral": self._integral,
            "derivative_rate": self._rate,
            "previous_derivative_input": self._prev_input,
            "previous_error": self._prev_error,
            "previous_ff": self._prev_ff,
            "started": 1.0 if self._started else 0.0,
            "u_unsat": self.u_unsat,
            "u": self.u,
        }

    def set_state(self, state: dict) -> None:
        """Restore a dict from get_state(); the next step continues exactly as the saved one would."""
        missing = [key for key in _STATE_KEYS if key not in state]
        if missing:
            raise ValueError(f"PID.set_state: missing {', '.join(missing)}")
        self._integral = float(state["integral"])
        self._rate = float(state["derivative_rate"])
        self._prev_input = float(state["previous_derivative_input"])
        self._prev_error = float(state["previous_error"])
        self._prev_ff = float(state["previous_ff"])
        self._started = bool(state["started"])
        self.u_unsat = float(state["u_unsat"])
        self.u = float(state["u"])
        self.saturated = self.u != self.u_unsat
        self.i_term = self._integral
