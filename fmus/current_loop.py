"""CurrentLoop: the motor current loop, a FOC-rate stand-in (law in forklift_cosim.controllers.current_loop)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Sequence

from forklift_cosim.controllers.current_loop import CurrentLoop as CurrentLoopLaw
from forklift_cosim.fmus.base import INPUT, OUTPUT, PARAMETER, FmuBase, Var, real
from forklift_cosim.plant.params import PlantParams

_PLANT = PlantParams()


class CurrentLoop(FmuBase):
    description = ("PI current loop (discrete design: ZOH R-L + one-sample PWM delay, bandwidth auto = f_s/10 capped at 2 kHz) with back-EMF feedforward, voltage limited to the bus, back-calculation "
                   "anti-windup; defaults tuned for the drive motor (set the motor parameters for the steer motor)")
    step_size = 1e-4
    variables = (
        real("resistance", PARAMETER, _PLANT.drive_resistance, "Ohm", "motor winding resistance", min=0.0),
        real("inductance", PARAMETER, _PLANT.drive_inductance, "H", "motor inductance", min=0.0),
        real("motor_constant", PARAMETER, _PLANT.drive_motor_constant, "V.s/rad", "back-EMF constant", min=0.0),
        real("bandwidth", PARAMETER, 0.0, "Hz",
             "closed-loop -3 dB bandwidth of the discrete design; 0 = auto: min(f_s/10, 2 kHz), f_s = 1/step size",
             min=0.0),
        real("kp", PARAMETER, 0.0, "V/A", "proportional gain (0 = from the discrete design)", min=0.0),
        real("ki", PARAMETER, 0.0, "V/(A.s)", "integral gain (0 = from the discrete design)", min=0.0),
        Var("backemf_feedforward", PARAMETER, True, description="add k_e*omega to the output"),
        Var("pwm_delay", PARAMETER, True,
            description="output the voltage computed at the previous step (PWM update); the design includes it"),
        real("i_ref", INPUT, 0.0, "A", "current reference"),
        real("i_meas", INPUT, 0.0, "A", "measured current"),
        real("omega", INPUT, 0.0, "rad/s", "motor shaft speed, for the back-EMF feedforward"),
        real("v_bus", INPUT, _PLANT.battery_open_circuit_voltage, "V", "bus (battery) voltage: the output limit"),
        real("voltage", OUTPUT, 0.0, "V", "terminal voltage command"),
        Var("saturated", OUTPUT, False, description="true while the voltage is limited by the bus"),
    )

    def initialize(self, p: SimpleNamespace) -> None:
        # Designed (and checked) for the default step here; the law redesigns and re-checks at the
        # first doStep whose h differs, failing with the rate and the bandwidth in the message.
        self.law = CurrentLoopLaw(p.resistance, p.inductance, p.motor_constant,
                                  bandwidth_hz=p.bandwidth or None, kp=p.kp or None, ki=p.ki or None,
                                  backemf_feedforward=p.backemf_feedforward, sample_time=self.step_size,
                                  pwm_delay=p.pwm_delay)
        self.law.check_stable()
        self._law_step, self._saturated_slot = self.law.step, self._index["saturated"]

    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        i_ref, i_meas, omega, v_bus = inputs
        voltage = self._law_step(i_ref, i_meas, omega, v_bus, h)
        self._values[self._saturated_slot] = self.law.saturated  # the Boolean output, beside step()'s Reals
        return [voltage]

    def law_state(self) -> Any:
        return self.law.get_state()

    def restore_law_state(self, state: Any) -> None:
        self.law.set_state(state)
