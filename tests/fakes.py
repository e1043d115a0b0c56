"""Shared fakes: a Simulator without an FMU, for the master, the execution and the observers; and a
kinematic truck to close a path tracker's loop without the plant."""

from __future__ import annotations

import math
from typing import Sequence

from forklift_cosim.orchestration.engine.simulators import Simulator, VariableInfo


class FakeSimulator(Simulator):
    """A variable table and a step log instead of an FMU.

    Outputs [own step count, first input + offset, 0, ...] (cut to the number of outputs); from step
    `fail_at` on, the second output is NaN. Every step appends (name, t [ns], inputs) to `log`.
    `terminate_error`: terminate() raises it (a misbehaving FMU).
    """

    def __init__(self, name: str, model_name: str = "Fake", inputs: Sequence[str] = ("in0",),
                 outputs: Sequence[str] = ("count", "echo"), parameters: dict[str, str] | None = None, *,
                 log: list | None = None, offset: float = 0.0, fail_at: int | None = None,
                 terminate_error: Exception | None = None):
        self.name, self.model_name = name, model_name
        self.log = log if log is not None else []
        table = ([(n, "input", "Real") for n in inputs] + [(n, "output", "Real") for n in outputs]
                 + [(n, "parameter", t) for n, t in (parameters or {}).items()])
        self.variables = {n: VariableInfo(n, c, t, i, 0.0, "", "", "tunable") for i, (n, c, t) in enumerate(table)}
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        self.offset, self.fail_at, self.terminate_error = offset, fail_at, terminate_error
        self.count, self.inputs = 0, [0.0] * len(self.input_names)
        self.parameters: dict = {}
        self.terminated = False

    def configure(self, input_names, output_names):
        self.input_names, self.output_names = tuple(input_names), tuple(output_names)
        self.inputs = [0.0] * len(self.input_names)

    def initialize(self, parameters, inputs, start_time):
        self.parameters.update(parameters)

    def set_inputs(self, values):
        self.inputs = list(values)

    def do_step(self, time, step):
        self.log.append((self.name, round(time * 1e9), tuple(self.inputs)))
        self.count += 1

    def get_outputs(self):
        echo = (self.inputs[0] if self.inputs else 0.0) + self.offset
        if self.fail_at is not None and self.count >= self.fail_at:
            echo = math.nan
        return ([float(self.count), echo] + [0.0] * len(self.output_names))[:len(self.output_names)]

    def set_parameter(self, name, value):
        self.parameters[name] = value

    def get_string(self, name):
        return ""

    def terminate(self):
        self.terminated = True
        if self.terminate_error is not None:
            raise self.terminate_error


def factory(models: dict[str, tuple]):
    """An Execution's simulator_factory: the model is the FMU file's stem, looked up in `models`
    (model -> (inputs, outputs, parameters {name: type}))."""

    def make(name, path):
        inputs, outputs, parameters = models[path.stem]
        return FakeSimulator(name, path.stem, inputs, outputs, parameters)

    return make


def kinematic_loop(tracker, duration: float = 40.0, substeps: int = 4, period: float = 0.02) -> list:
    """A tracker's outputs on rear-steer kinematics with first-order steer (0.15 s) and speed (0.3 s)
    lags, from the start of its path until done or `duration` [s]."""
    from forklift_cosim.plant.params import PlantParams

    wheelbase = PlantParams().wheelbase
    x, y, yaw = tracker.path.pose_at(0.0)
    v = delta = 0.0
    h = period / substeps
    log = []
    for _ in range(int(round(duration / period))):
        out = tracker.step(x, y, yaw, v, delta, 0.0, period)
        log.append(out)
        if out.done:
            break
        for _ in range(substeps):
            x += h * v * math.cos(yaw)
            y += h * v * math.sin(yaw)
            yaw += h * (-v * math.tan(delta) / wheelbase)
            delta += h * (out.steer_ref - delta) / 0.15
            v += h * (out.speed_ref - v) / 0.3
    return log
