"""PID: the steer-angle and speed loops (law in forklift_cosim.controllers.pid)."""

from __future__ import annotations


from forklift_cosim.controllers.pid import PID as PIDLaw
from forklift_cosim.fmus.base import INPUT, OUTPUT, PARAMETER, FmuBase, Var, real


class PID(FmuBase):
    description = ("PID with derivative on the measurement, filtered derivative, feedforward, output "
                   "limits and anti-windup (none, conditional, clamp, backcalc), article §2")
    step_size = 0.01
    variables = (
        real("kp", PARAMETER, 1.0, description="proportional gain", min=0.0, tunable=True),
        real("ki", PARAMETER, 0.0, description="integral gain [1/s]", min=0.0, tunable=True),
        real("kd", PARAMETER, 0.0, description="derivative gain [s]", min=0.0, tunable=True),
        real("u_min", PARAMETER, -1e9, description="lower output limit"),
        real("u_max", PARAMETER, 1e9, description="upper output limit"),
        Var("antiwindup", PARAMETER, "backcalc", description="none, conditional, clamp or backcalc"),
        real("tracking_time", PARAMETER, 0.0, "s",
             "back-calculation tracking time T_t (0 = automatic: sqrt(Ti*Td), or Ti without D)", min=0.0),
        real("derivative_filter", PARAMETER, 10.0, "1",
             "derivative filter N: Tf = kd/(kp*N), the high-frequency gain of D is capped at kp*N", min=0.1),
        Var("derivative_on", PARAMETER, "measurement",
            description="measurement (no kick on set-point steps) or error"),
        real("ref", INPUT, 0.0, description="set point"),
        real("meas", INPUT, 0.0, description="measurement"),
        real("ff", INPUT, 0.0, description="feedforward added to the output"),
        real("u", OUTPUT, 0.0, description="saturated controller output"),
        real("u_unsat", OUTPUT, 0.0, description="output before the limits"),
        real("i_term", OUTPUT, 0.0, description="integral term"),
        real("saturated", OUTPUT, 0.0, "1", "1 while the output is limited"),
    )

    def initialize(self, p):
        self.law = PIDLaw(p.kp, p.ki, p.kd, u_min=p.u_min, u_max=p.u_max, antiwindup=p.antiwindup,
                          tracking_time=p.tracking_time or None, derivative_filter=p.derivative_filter,
                          derivative_on=p.derivative_on)

    def parameters_changed(self, p):
        self.law.set_gains(kp=p.kp, ki=p.ki, kd=p.kd)

    def step(self, t, h, inputs):
        ref, meas, ff = inputs
        law = self.law
        u = law.step(ref, meas, ff, h)
        return [u, law.u_unsat, law.i_term, 1.0 if law.saturated else 0.0]

    def law_state(self):
        return self.law.get_state()

    def restore_law_state(self, state):
        self.law.set_state(state)


