"""The monolithic reference: the same FMU classes stepped in-process, with no FMI between them.

Besides the `build` command, this is the one place the orchestrator imports fmus/
(docs/architecture.md, "Layers"). It runs the very same master algorithm and the very same FMU code as a co-simulation,
minus the C and ctypes layers, so tests can require the two to agree to floating-point
tolerance, and benchmarks can use it as the speed limit of the FMI path.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Sequence

from forklift_cosim.fmus.base import FmuBase
from forklift_cosim.fmus.builder import FMU_SPECS
from forklift_cosim.orchestration.engine.simulators import SimulationError, Simulator, VariableInfo
from forklift_cosim.orchestration.engine.system import BadInput



def fmu_class(model_name: str) -> type[FmuBase]:
    for spec in FMU_SPECS:
        if spec.model_name == model_name:
            module = importlib.import_module(f"forklift_cosim.fmus.{spec.module}")
            return getattr(module, model_name)
    raise BadInput(f"the monolithic reference knows only the built-in models, not '{model_name}'")


class InProcessSimulator(Simulator):
    """An FMU class instantiated directly in this interpreter."""

    supported_types = ("Real",)  # its step moves Reals only, as the monolithic reference needs
    instance: FmuBase  # made by initialize()

    def __init__(self, name: str, model_name: str):
        self.name, self.model_name = name, model_name
        self._class = fmu_class(model_name)
        table = self._class(instance_name=name).table
        self.variables = {
            var.name: VariableInfo(var.name, var.causality, var.fmi_type.__name__, vr, var.fmi_start, var.unit,
                                   var.description, var.variability.name, var.min, var.max, var.enumeration_items,
                                   var.declared_type)
            for vr, var in enumerate(table)
        }

    @classmethod
    def factory(cls, name: str, fmu_path: Path) -> "InProcessSimulator":
        """Execution's simulator_factory: the FMU file name's stem is the model name."""
        return cls(name, Path(fmu_path).stem)

    def configure(self, input_names: Sequence[str], output_names: Sequence[str]) -> None:
        self.input_names, self.output_names = tuple(input_names), tuple(output_names)
        self._in_vr = [self.variables[n].value_reference for n in input_names]
        self._out_vr = [self.variables[n].value_reference for n in output_names]

    def initialize(self, parameters: dict[str, Any], inputs: dict[str, float], start_time: float) -> None:
        self.instance = instance = self._class(instance_name=self.name)
        for name, value in {**parameters, **inputs}.items():
            instance.set_value(name, value)
        try:
            instance.exit_initialization_mode()
        except Exception as error:
            raise SimulationError(self.name, f"initialization failed: {error}") from None

    def set_inputs(self, values: list) -> None:
        self.instance.set_real(self._in_vr, values)

    def do_step(self, time: float, step: float) -> None:
        if not self.instance.do_step(time, step):
            raise SimulationError(self.name, f"doStep failed: {self.instance.failure}", time)

    def get_outputs(self) -> list[float]:
        # Python floats, as fmi2GetReal's C doubles arrive: a law's numpy scalar (np.float64) would
        # otherwise flow on into the other FMUs and make their scalar arithmetic several times slower.
        return list(map(float, self.instance.get_real(self._out_vr)))

    def set_parameter(self, name: str, value: Any) -> None:
        self.instance.set_real([self.variables[name].value_reference], [value])

    def get_string(self, name: str) -> str:
        return str(self.instance.value(name))

    def terminate(self) -> None:
        self.instance = None  # type: ignore[assignment]  # released: nothing steps a terminated simulator


