"""The plant's side of a cascade run, recorded, and a ForkliftPlant FMU driven through fmpy with it.

PlantRecorder (an engine observer) keeps what the master gave the plant at every step: the step's start
and size as the master computes them, the inputs in plant/model.py's INPUT_NAMES order, the outputs, and
the parameters and start inputs in force. PlantFmu replays such a record into any ForkliftPlant FMU
(the Python one or the native one) as the orchestrator drives it, through fmpy's FMI 2.0 calls.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES


@dataclass
class PlantRecord:
    input_names: tuple  # the inputs the master sets, in INPUT_NAMES order (the others keep their start)
    parameters: dict = field(default_factory=dict)  # the system's plant parameters
    start_inputs: list = field(default_factory=list)  # input_names order, as the plant held them at initialization
    steps: list = field(default_factory=list)  # (t, h, inputs, outputs): t and h as the master sends them


class PlantRecorder(Observer):
    """The plant component's start inputs and every step (its inputs and OUTPUT_NAMES outputs)."""

    def __init__(self, component: str = "plant"):
        self.component = component

    def subscriptions(self, run):
        self.plant = next(i for i, c in enumerate(run.components) if c.name == self.component)
        info = run.components[self.plant]
        names = tuple(n for n in INPUT_NAMES if n in info.input_names)
        self.index = [info.input_names.index(n) for n in names]
        self.outputs = [info.output_names.index(n) for n in OUTPUT_NAMES]
        self.period_ns = info.period_ns
        self.record = PlantRecord(names)
        return {self.plant: 1}

    def on_initial(self, component, inputs, outputs):
        self.record.start_inputs = [inputs[i] for i in self.index]

    def on_step(self, component, t_ns, inputs, outputs):
        start = t_ns - self.period_ns
        t, h = start / 1e9, t_ns / 1e9 - start / 1e9  # the master's arithmetic (engine/master.py)
        self.record.steps.append((t, h, [inputs[i] for i in self.index], [outputs[i] for i in self.outputs]))


def record_plant(system, fmu_dir: Path, **execution) -> PlantRecord:
    """Run the system and return its plant's record."""
    recorder = PlantRecorder()
    Execution(system, fmu_dir=fmu_dir, **execution).run(observers=[recorder])
    recorder.record.parameters = dict(system.component(recorder.component).parameters)
    return recorder.record


class PlantFmu:
    """One ForkliftPlant FMU instance as the orchestrator drives it (engine FmiSimulator, fmpy's FMI calls)."""

    def __init__(self, fmu: Path, record: PlantRecord, name: str = "plant"):
        self.simulator = simulator = FmiSimulator(name, fmu)
        simulator.configure(record.input_names, OUTPUT_NAMES)
        simulator.initialize(record.parameters, dict(zip(record.input_names, record.start_inputs)), 0.0)
        self.fmu = simulator._fmu  # fmpy's FMU2Slave, for the FMU state calls

    def outputs(self) -> list[float]:
        return self.simulator.get_outputs()

    def replay(self, steps) -> list[list[float]]:
        """The outputs after each of the recorded steps (a failed step raises SimulationError)."""
        simulator, rows = self.simulator, []
        for t, h, inputs, _ in steps:
            simulator.set_inputs(inputs)
            simulator.do_step(t, h)
            rows.append(simulator.get_outputs())
        return rows

    def close(self) -> None:
        self.simulator.terminate()
