"""The campaign tests' fake model descriptions: each FMU's variables as a small table, so that a
campaign resolves onto a system without an FMU being read. A module of its own, light to import:
the test of a run's hash in another process imports it alone (a test module brings pytest, ~0.6 s)."""

from __future__ import annotations

from typing import Any

from forklift_cosim.orchestration.engine.simulators import VariableInfo


def _vars(**table: tuple[str, str]) -> dict[str, VariableInfo]:
    return {name: VariableInfo(name, causality, type_, i) for i, (name, (causality, type_)) in enumerate(table.items())}


FAKE_FMUS = {
    "ForkliftPlant": _vars(payload_mass=("input", "Real"), slope=("input", "Real"), drive_voltage=("input", "Real"),
                           noise_seed=("parameter", "Integer"), mass_empty=("parameter", "Real"),
                           x0=("parameter", "Real"), y0=("parameter", "Real"), yaw0=("parameter", "Real"),
                           model=("parameter", "String"), x=("output", "Real")),
    "PathLQR": _vars(path=("parameter", "String"), cruise_speed=("parameter", "Real"),
                     sample_time=("parameter", "Real"), use_integral=("parameter", "Boolean")),
    "PathMPPI": _vars(path=("parameter", "String"), cruise_speed=("parameter", "Real"),
                      sample_time=("parameter", "Real"), seed=("parameter", "Integer")),
    "PID": _vars(kp=("parameter", "Real"), ref=("input", "Real")),
}


def fake_variables(component: Any, system: Any) -> dict[str, VariableInfo]:
    return FAKE_FMUS.get(component.fmu, {})
