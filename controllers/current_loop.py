"""Motor current loop: PI on the winding current with back-EMF feedforward (article §8, FOC layer).

The plant is the winding L di/dt = V - R i - k_e w. The loop is the PID of pid.py in PI form,
    V = kp (i_ref - i) + I + k_e w,    |V| <= v_bus,    back-calculation anti-windup,
so a sagging battery saturates it gracefully. The feedforward k_e w removes the back-EMF, leaving
the RL circuit 1/(L s + R); pole-zero cancellation kp = L wc, ki = R wc then makes the open loop
wc/s and the closed loop a first-order lag of bandwidth wc.

Default bandwidth, from the sampled loop (controller output held for one period Ts, exact ZOH of
the RL circuit, zero computational delay):
    i[k+1] = a i[k] + (1 - a)/R (V[k] - k_e w),  a = exp(-R Ts / L)
With the backward-rectangle PI the characteristic polynomial is
    z^2 - (1 + a - b (kp + ki Ts)) z + (a - b kp),  b = (1 - a)/R.
At 100 Hz (wc Ts = 0.63 at 1 kHz) both motors of PlantParams have real, stable roots from 1 kHz to
20 kHz and a step response without overshoot; it stays under 5 % overshoot with L off by +-30 %
and R by +50 % (hot winding). 150-200 Hz already overshoots 10-50 % at 1 kHz, so 100 Hz is the
fastest bandwidth that is safe over the whole 1-20 kHz range users sweep. It is still 6x faster
than the 100 Hz speed and steer loops it serves.
"""

from __future__ import annotations

import math

from forklift_cosim.controllers.pid import PID
from forklift_cosim.plant.params import ParameterError, PlantParams

DEFAULT_BANDWIDTH_HZ = 100.0


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(name, value, "a finite value > 0")


class CurrentLoop:
    """PI current controller of one motor: step(i_ref [A], i_meas [A], omega [rad/s], v_bus [V], dt [s]) -> V."""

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
    ):
        """resistance [ohm], inductance [H], motor_constant k_e [V s/rad], bandwidth_hz [Hz];
        kp [V/A] and ki [V/(A s)] override the pole-zero-cancellation defaults L*wc and R*wc."""
        _check_positive("resistance", resistance)
        _check_positive("inductance", inductance)
        _check_positive("motor_constant", motor_constant)
        bandwidth_hz = DEFAULT_BANDWIDTH_HZ if bandwidth_hz is None else bandwidth_hz
        _check_positive("bandwidth_hz", bandwidth_hz)
        if backemf_feedforward not in (True, False):  # FMU hosts may hand over 0/1
            raise ParameterError("backemf_feedforward", backemf_feedforward, "True or False")
        crossover = 2.0 * math.pi * bandwidth_hz  # rad/s
        self.resistance = float(resistance)
        self.inductance = float(inductance)
        self.motor_constant = float(motor_constant)
        self.bandwidth_hz = float(bandwidth_hz)
        self.backemf_feedforward = bool(backemf_feedforward)
        self._pi = PID(
            kp=inductance * crossover if kp is None else kp,
            ki=resistance * crossover if ki is None else ki,
            antiwindup="backcalc",
            tracking_time=tracking_time,
        )
        self.reset()

    @classmethod
    def for_drive_motor(cls, params: PlantParams, **kw) -> "CurrentLoop":
        return cls(params.drive_resistance, params.drive_inductance, params.drive_motor_constant, **kw)

    @classmethod
    def for_steer_motor(cls, params: PlantParams, **kw) -> "CurrentLoop":
        return cls(params.steer_resistance, params.steer_inductance, params.steer_motor_constant, **kw)

    @property
    def kp(self) -> float:
        return self._pi.kp

    @property
    def ki(self) -> float:
        return self._pi.ki

    def reset(self) -> None:
        self._pi.reset()
        self._v_bus = math.nan  # limits are set from the first v_bus seen
        self.voltage = 0.0
        self.saturated = False

    def step(self, i_ref: float, i_meas: float, omega: float, v_bus: float, dt: float) -> float:
        """Winding voltage [V] for the next period, within +-v_bus."""
        if not v_bus >= 0.0:  # also rejects NaN
            raise ValueError(f"CurrentLoop.step: v_bus must be >= 0 V, got {v_bus!r}")
        pi = self._pi
        if v_bus != self._v_bus:
            pi.set_limits(-v_bus, v_bus)
            self._v_bus = v_bus
        back_emf = self.motor_constant * omega if self.backemf_feedforward else 0.0
        voltage = pi.step(i_ref, i_meas, back_emf, dt)
        self.voltage = voltage
        self.saturated = pi.saturated
        return voltage

    def get_state(self) -> dict:
        return self._pi.get_state()

    def set_state(self, state: dict) -> None:
        self._pi.set_state(state)
        self.voltage = self._pi.u
