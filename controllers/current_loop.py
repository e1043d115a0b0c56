"""Motor current loop: PI on the winding current with back-EMF feedforward (article §8, FOC layer).

The plant is the winding L di/dt = V - R i - k_e w. The loop is the PID of pid.py in PI form,
    V = kp (i_ref - i) + I + k_e w,    |V| <= v_bus,    back-calculation anti-windup,
so a sagging battery saturates it gracefully. The feedforward k_e w removes the back-EMF.

Discrete design (the loop is sampled at f_s = 1/Ts; Ts is the dt the law is stepped with)
-----------------------------------------------------------------------------------------
Plant: exact zero-order hold of the RL circuit, plus the one-sample computational delay of a
PWM update (the voltage computed from the current sampled at k is applied from k+1):
    G(z) = b / (z (z - a)),    a = exp(-R Ts / L),    b = (1 - a) / R.
Controller: pid.py's backward-rectangle PI, C(z) = kp + ki Ts z/(z - 1) = K (z - c)/(z - 1) with
K = kp + ki Ts and zero c = kp / K. Placing the zero on the plant pole (c = a):
    kp = K a,    ki = K (1 - a) / Ts,
leaves the open loop L(z) = g / (z (z - 1)), g = K b, and the closed loop
    T(z) = g / (z^2 - z + g)          (stable iff 0 < g < 1).
The gain g is chosen for a closed-loop -3 dB bandwidth f_bw (theta = 2 pi f_bw Ts): |T| = 1/sqrt(2)
at theta gives g^2 - 2 g c2 - (2 - 2 cos theta) = 0, c2 = cos 2theta - cos theta, so
    g = c2 + sqrt(c2^2 + 2 - 2 cos theta).
Crossover |L| = 1 at 2 sin(theta_c/2) = g; phase margin PM = pi/2 - 3/2 theta_c.

Default bandwidth ("auto", encoded as bandwidth = 0 in the FMU): f_bw = min(f_s/10, 2 kHz).
f_s/10 gives g = 0.295, PM = 64.6 deg and 0.9 % step overshoot at every rate, independent of the
motor (the design is normalised by the cancellation); at 10 kHz that is a 1 kHz loop, the middle of
a FOC drive's typical 0.5-2 kHz. The 2 kHz cap keeps a fast-sampled loop within what the current
sensing and PWM of a forklift inverter support. The design holds for R and L exactly; with the
zero off the pole (a hot winding) the response gets a slow tail but stays stable. The loop is
stable up to f_bw = 0.28 f_s (g = 1, where the margin reaches 0).

The PWM delay is part of the law (pwm_delay, default on): step() returns the voltage computed at
the previous sample, as an inverter applies a duty cycle from the next PWM period. The master's
Gauss-Seidel order gives the controller zero delay of its own, so with pwm_delay the co-simulated
loop is exactly this design. With pwm_delay off (a host that adds the delay itself, or a study
without it) the design is redone for L(z) = g/(z - 1): T(z) = g/(z - 1 + g) with
g = -c + sqrt(c^2 + 2c), c = 1 - cos theta (PM = pi/2 - theta_c/2, no overshoot).
check_stable() checks the closed-loop poles of the loop as configured, and of the other one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from forklift_cosim.controllers.pid import PID
from forklift_cosim.plant.params import ParameterError, PlantParams

AUTO_BANDWIDTH_FRACTION = 0.1  # auto bandwidth = this fraction of the sampling rate ...
AUTO_BANDWIDTH_CAP_HZ = 2000.0  # ... but at most this


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(name, value, "a finite value > 0")


def auto_bandwidth(sample_rate_hz: float) -> float:
    """Default closed-loop bandwidth [Hz] at a sampling rate [Hz]: min(f_s/10, 2 kHz)."""
    return min(AUTO_BANDWIDTH_FRACTION * sample_rate_hz, AUTO_BANDWIDTH_CAP_HZ)


def loop_gain_for_bandwidth(bandwidth_hz: float, ts: float, delay: bool = True) -> float:
    """Normalised loop gain g = K b whose closed loop, T(z) = g/(z^2 - z + g) with the one-sample
    delay or g/(z - 1 + g) without, has its -3 dB frequency at bandwidth_hz."""
    theta = 2.0 * math.pi * bandwidth_hz * ts
    if not delay:
        c = 1.0 - math.cos(theta)
        return -c + math.sqrt(c * c + 2.0 * c)
    c2 = math.cos(2.0 * theta) - math.cos(theta)
    return c2 + math.sqrt(c2 * c2 + 2.0 - 2.0 * math.cos(theta))


def phase_margin_deg(g: float, delay: bool = True) -> float:
    """Phase margin [deg] of L(z) = g/(z (z - 1)) (or g/(z - 1) without the delay); nan without a crossover."""
    if not 0.0 < g < 2.0:
        return math.nan
    theta_c = 2.0 * math.asin(0.5 * g)
    return math.degrees(0.5 * math.pi - (1.5 if delay else 0.5) * theta_c)


# A step that differs from the designed period by less than this (relative) keeps the design: the
# master's h = (n + d)/1e9 - n/1e9 takes values some ulps apart from step to step (1e-9 relative at
# t = 1000 s, h = 0.1 ms), which are one rate, not many. A real rate change is percent-sized.
RATE_TOLERANCE = 1e-6


def closed_loop_poles(resistance: float, inductance: float, kp: float, ki: float, ts: float,
                      delay: bool = True) -> np.ndarray:
    """Poles of the sampled loop: PI C(z) on the ZOH RL circuit, with or without the one-sample delay."""
    a = math.exp(-resistance * ts / inductance)
    b = (1.0 - a) / resistance
    k = kp + ki * ts
    # (z - 1)(z - a) [z] + b (k z - kp) = 0
    base = np.polymul([1.0, -1.0], [1.0, -a])
    if delay:
        base = np.polymul(base, [1.0, 0.0])
    return np.roots(np.polyadd(base, b * np.array([k, -kp])))


class CurrentLoop:
    """PI current controller of one motor: step(i_ref [A], i_meas [A], omega [rad/s], v_bus [V], dt [s]) -> V.

    With pwm_delay (default) the returned voltage is the one computed at the previous call.

    bandwidth_hz None (or 0) = auto_bandwidth(f_s), redesigned whenever the rate changes (dt beyond RATE_TOLERANCE); kp [V/A] and
    ki [V/(A s)], when given, replace the design (both fixed, whatever dt).
    """

    def __init__(
        self,
        resistance: float,
        inductance: float,
        motor_constant: float,
        bandwidth_hz: float | None = None,
        kp: float | None = None,
        ki: float | None = None,
        tracking_time: float | None = None,
        backemf_feedforward: bool = True,
        sample_time: float = 1e-4,
        pwm_delay: bool = True,
    ):
        """resistance [ohm], inductance [H], motor_constant k_e [V s/rad], bandwidth_hz [Hz] (None/0 = auto),
        sample_time [s]: the rate designed for until step() is called at another rate."""
        _check_positive("resistance", resistance)
        _check_positive("inductance", inductance)
        _check_positive("motor_constant", motor_constant)
        if bandwidth_hz == 0:
            bandwidth_hz = None
        if bandwidth_hz is not None:
            _check_positive("bandwidth", bandwidth_hz)
        for name, gain in (("kp", kp), ("ki", ki)):
            if gain is not None:
                _check_positive(name, gain)
        _check_positive("sample_time", sample_time)
        if backemf_feedforward not in (True, False):  # FMU hosts may hand over 0/1
            raise ParameterError("backemf_feedforward", backemf_feedforward, "True or False")
        if pwm_delay not in (True, False):
            raise ParameterError("pwm_delay", pwm_delay, "True or False")
        self.pwm_delay = bool(pwm_delay)
        self.resistance = float(resistance)
        self.inductance = float(inductance)
        self.motor_constant = float(motor_constant)
        self.bandwidth_setting = None if bandwidth_hz is None else float(bandwidth_hz)
        self._kp_given, self._ki_given = kp, ki
        self.backemf_feedforward = bool(backemf_feedforward)
        self._tracking_time = tracking_time
        self._pi = PID(kp=1.0, ki=1.0, antiwindup="backcalc", tracking_time=tracking_time)
        self._design_dt = math.nan
        self.design(sample_time)
        self.reset()

    @classmethod
    def for_drive_motor(cls, params: PlantParams, **kw: Any) -> "CurrentLoop":
        return cls(params.drive_resistance, params.drive_inductance, params.drive_motor_constant, **kw)

    @classmethod
    def for_steer_motor(cls, params: PlantParams, **kw: Any) -> "CurrentLoop":
        return cls(params.steer_resistance, params.steer_inductance, params.steer_motor_constant, **kw)

    # --- design ---------------------------------------------------------------------------
    def design(self, ts: float) -> None:
        """(Re)design the gains for the sample time ts [s] (see the module docstring)."""
        _check_positive("sample_time", ts)
        self.sample_rate_hz = 1.0 / ts
        self.bandwidth_hz = (auto_bandwidth(self.sample_rate_hz) if self.bandwidth_setting is None
                             else self.bandwidth_setting)
        a = math.exp(-self.resistance * ts / self.inductance)
        b = (1.0 - a) / self.resistance
        # Beyond the Nyquist rate the closed form is meaningless: mark the design unstable.
        nyquist = self.bandwidth_hz * ts >= 0.5
        self.loop_gain = math.inf if nyquist else loop_gain_for_bandwidth(self.bandwidth_hz, ts, self.pwm_delay)
        gain = self.loop_gain / b
        kp = gain * a if self._kp_given is None else self._kp_given
        ki = gain * (1.0 - a) / ts if self._ki_given is None else self._ki_given
        if not (math.isfinite(kp) and math.isfinite(ki)):
            kp, ki = 1.0, 1.0  # placeholder gains of a design check_stable() rejects
        self._pi.set_gains(kp=kp, ki=ki, tracking_time=self._tracking_time)
        self._design_dt = ts

    def phase_margin_deg(self) -> float:
        """Designed phase margin [deg] of the loop as configured (pole-zero cancellation design)."""
        return phase_margin_deg(self.loop_gain, self.pwm_delay)

    def poles(self, delay: bool | None = None) -> np.ndarray:
        """Closed-loop poles at the design rate; delay None = as configured (pwm_delay)."""
        delay = self.pwm_delay if delay is None else delay
        return closed_loop_poles(self.resistance, self.inductance, self.kp, self.ki, self._design_dt, delay)

    def check_stable(self) -> None:
        """Raise ParameterError('bandwidth', ...) naming the rate if the loop's poles are not inside the unit circle."""
        unstable = not math.isfinite(self.loop_gain) or any(
            np.max(np.abs(self.poles(delay))) >= 1.0 for delay in (True, False))
        if unstable:
            setting = "auto" if self.bandwidth_setting is None else f"{self.bandwidth_setting:g} Hz"
            raise ParameterError(
                "bandwidth", setting,
                f"a bandwidth whose sampled loop is stable at {self.sample_rate_hz:g} Hz: "
                f"{self.bandwidth_hz:g} Hz puts closed-loop poles on or outside the unit circle "
                f"({'with' if self.pwm_delay else 'without'} the one-sample PWM delay); the default "
                f"(bandwidth 0 = auto) is {auto_bandwidth(self.sample_rate_hz):g} Hz at this rate")

    @property
    def kp(self) -> float:
        return self._pi.kp

    @property
    def ki(self) -> float:
        return self._pi.ki

    # --- running --------------------------------------------------------------------------
    def reset(self) -> None:
        self._pi.reset()
        self._v_bus = math.nan  # limits are set from the first v_bus seen
        self.voltage = 0.0
        self._pending = 0.0  # computed, applied from the next sample (pwm_delay)
        self.saturated = False

    def step(self, i_ref: float, i_meas: float, omega: float, v_bus: float, dt: float) -> float:
        """Winding voltage [V] for the next period, within +-v_bus."""
        if not v_bus >= 0.0:  # also rejects NaN
            raise ValueError(f"CurrentLoop.step: v_bus must be >= 0 V, got {v_bus!r}")
        if not abs(dt - self._design_dt) <= RATE_TOLERANCE * dt:  # also true at the first step (NaN)
            if not dt > 0.0:
                raise ValueError(f"CurrentLoop.step: dt must be > 0 s, got {dt!r}")
            self.design(dt)
            self.check_stable()  # ~0.3 ms: once per rate
        pi = self._pi
        if v_bus != self._v_bus:
            pi.set_limits(-v_bus, v_bus)
            self._v_bus = v_bus
        back_emf = self.motor_constant * omega if self.backemf_feedforward else 0.0
        voltage = pi.step(i_ref, i_meas, back_emf, dt)
        self.saturated = pi.saturated
        if self.pwm_delay:  # applied now, within the bus as it is now
            voltage, self._pending = self._pending, voltage
            voltage = -v_bus if voltage < -v_bus else (v_bus if voltage > v_bus else voltage)
        self.voltage = voltage
        return voltage

    def get_state(self) -> dict:
        return {"pi": self._pi.get_state(), "pending": self._pending, "voltage": self.voltage}

    def set_state(self, state: dict) -> None:
        self._pi.set_state(state["pi"])
        self._pending = state["pending"]
        self.voltage = state["voltage"]
