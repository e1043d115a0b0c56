"""PID: the steer-angle and speed loops (law in forklift_cosim.controllers.pid)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Sequence

from forklift_cosim.controllers.pid import ANTIWINDUP_SCHEMES, DERIVATIVE_INPUTS
from forklift_cosim.controllers.pid import PID as PIDLaw
from forklift_cosim.fmus.base import INPUT, OUTPUT, PARAMETER, FmuBase, Var, real

# Item descriptions of the antiwindup Enumeration (ANTIWINDUP_SCHEMES' order; the law's docstring, §2.3).
ANTIWINDUP_DESCRIPTIONS = (
    "the integral runs regardless of saturation",
    "no integration while saturated with the error pushing further in",
    "the integral term clamped to the largest output magnitude",
    "back-calculation: the integral tracks u_sat - u with time constant tracking_time",
)


class PID(FmuBase):
    description = ("PID with derivative on the measurement, filtered derivative, feedforward, output "
                   "limits and anti-windup (none, conditional, clamp, backcalc), article §2")
    step_size = 0.01
    # The PID is generic: ref, meas and u carry the units of the loop it closes (rad in, A out for the
    # steer loop; m/s in, A out for the speed loop), which FMI 2.0 cannot parametrize. Those Reals and
    # the gains, whose units follow from them, have no `unit`; each description says how it follows.
    units_by_use = {
        "kp": "[u]/[meas]", "ki": "[u]/([meas].s)", "kd": "[u].s/[meas]", "u_min": "[u]", "u_max": "[u]",
        "ref": "[meas]", "meas": "[meas]", "ff": "[u]", "u": "[u]", "u_unsat": "[u]", "i_term": "[u]",
    }
    variables = (
        real("kp", PARAMETER, 1.0, description="proportional gain [u]/[meas]", min=0.0, tunable=True),
        real("ki", PARAMETER, 0.0, description="integral gain [u]/([meas].s)", min=0.0, tunable=True),
        real("kd", PARAMETER, 0.0, description="derivative gain [u].s/[meas]", min=0.0, tunable=True),
        # +-1e9 is "no limit"; the law also requires u_min < u_max.
        real("u_min", PARAMETER, -1e9, description="lower output limit [u] (-1e9: none)", min=-1e9, max=1e9),
        real("u_max", PARAMETER, 1e9, description="upper output limit [u] (1e9: none)", min=-1e9, max=1e9),
        Var("antiwindup", PARAMETER, "backcalc", description="anti-windup scheme (article §2.3)",
            items=ANTIWINDUP_SCHEMES, item_descriptions=ANTIWINDUP_DESCRIPTIONS),
        real("tracking_time", PARAMETER, 0.0, "s",
             "back-calculation tracking time T_t (0 = automatic: sqrt(Ti*Td), or Ti without D)", min=0.0),
        real("derivative_filter", PARAMETER, 10.0, "1",
             "derivative filter N: Tf = kd/(kp*N), the high-frequency gain of D is capped at kp*N", min=0.1),
        Var("derivative_on", PARAMETER, "measurement", description="what the D term differentiates",
            items=DERIVATIVE_INPUTS, item_descriptions=("-meas: no kick on set-point steps", "ref - meas")),
        real("ref", INPUT, 0.0, description="set point [meas]"),
        real("meas", INPUT, 0.0, description="measurement [meas]"),
        real("ff", INPUT, 0.0, description="feedforward added to the output [u]"),
        real("u", OUTPUT, 0.0, description="saturated controller output [u]"),
        real("u_unsat", OUTPUT, 0.0, description="output before the limits [u]"),
        real("i_term", OUTPUT, 0.0, description="integral term [u]"),
        Var("saturated", OUTPUT, False, description="true while the output is limited"),
    )

    def initialize(self, p: SimpleNamespace) -> None:
        self.law = PIDLaw(p.kp, p.ki, p.kd, u_min=p.u_min, u_max=p.u_max, antiwindup=p.antiwindup,
                          tracking_time=p.tracking_time or None, derivative_filter=p.derivative_filter,
                          derivative_on=p.derivative_on)

    def parameters_changed(self, p: SimpleNamespace) -> None:
        self.law.set_gains(kp=p.kp, ki=p.ki, kd=p.kd)

    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        ref, meas, ff = inputs
        law = self.law
        u = law.step(ref, meas, ff, h)
        self.set_value("saturated", law.saturated)
        return [u, law.u_unsat, law.i_term]

    def law_state(self) -> Any:
        return self.law.get_state()

    def restore_law_state(self, state: Any) -> None:
        self.law.set_state(state)


