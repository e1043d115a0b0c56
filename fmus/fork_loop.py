"""ForkLoop: the fork height loop, article §15 (law in forklift_cosim.controllers.fork_loop)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Sequence

from forklift_cosim.controllers.fork_loop import ForkLoop as ForkLoopLaw
from forklift_cosim.controllers.pid import ANTIWINDUP_SCHEMES
from forklift_cosim.fmus.base import INPUT, OUTPUT, PARAMETER, FmuBase, Var, real
from forklift_cosim.fmus.pid import ANTIWINDUP_DESCRIPTIONS


class ForkLoop(FmuBase):
    description = ("Fork height PID with separate lift and lower gains, gravity feedforward from the payload, "
                   "valve dead-zone compensation and height-rate feedforward; output limited to [-1, 1]")
    step_size = 0.01
    variables = (
        real("kp_up", PARAMETER, 8.0, "1/s", "lifting: proportional gain, height error -> fork speed", min=0.0),
        real("ki_up", PARAMETER, 1.0, "1/s2", "lifting: integral gain", min=0.0),
        real("kd_up", PARAMETER, 0.0, "1", "lifting: derivative gain", min=0.0),
        real("kp_down", PARAMETER, 6.0, "1/s", "lowering: proportional gain", min=0.0),
        real("ki_down", PARAMETER, 0.5, "1/s2", "lowering: integral gain", min=0.0),
        real("kd_down", PARAMETER, 0.0, "1", "lowering: derivative gain", min=0.0),
        Var("antiwindup", PARAMETER, "conditional", description="anti-windup scheme of both PIDs (article §2.3)",
            items=ANTIWINDUP_SCHEMES, item_descriptions=ANTIWINDUP_DESCRIPTIONS),
        Var("gravity_ff", PARAMETER, True, description="feedforward of the opening that holds the load"),
        Var("rate_ff", PARAMETER, True, description="feedforward of the height reference's rate"),
        Var("dead_zone_compensation", PARAMETER, True, description="jump over the valve dead zone"),
        real("height_ref", INPUT, 0.1, "m", "fork height reference"),
        real("height", INPUT, 0.1, "m", "measured fork height"),
        real("payload_mass", INPUT, 0.0, "kg", "mass on the forks", min=0.0),
        real("valve_cmd", OUTPUT, 0.0, "1", "valve command, -1 (lower) .. 1 (lift)", min=-1.0, max=1.0),
        real("height_error", OUTPUT, 0.0, "m", "height_ref - height"),
    )

    def initialize(self, p: SimpleNamespace) -> None:
        self.law = ForkLoopLaw(kp_up=p.kp_up, ki_up=p.ki_up, kd_up=p.kd_up, kp_down=p.kp_down,
                               ki_down=p.ki_down, kd_down=p.kd_down, antiwindup=p.antiwindup,
                               gravity_ff=p.gravity_ff, rate_ff=p.rate_ff,
                               dead_zone_compensation=p.dead_zone_compensation)

    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        height_ref, height, payload_mass = inputs
        valve = self.law.step(height_ref, height, payload_mass, h)
        return [valve, height_ref - height]

    def law_state(self) -> Any:
        return self.law.get_state()

    def restore_law_state(self, state: Any) -> None:
        self.law.set_state(state)
