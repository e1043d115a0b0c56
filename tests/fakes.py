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


STEER_LAG = 0.15  # s, the simulated steer loop (the trackers' default model)
SPEED_LAG = 0.3  # s, the simulated speed loop


def kinematic_run(tracker, period: float = 0.02, duration: float = 40.0, substeps: int = 4,
                  pose: tuple[float, float, float] | None = None) -> tuple[list, list]:
    """A tracker on rear-steer kinematics x' = v cos(yaw), y' = v sin(yaw), yaw' = -v tan(delta)/L
    with first-order steer and speed lags, stepped every `period` from `pose` (default: the start
    of its path) until done or `duration` [s]. Returns (log, poses): one (t, x, y, yaw, v, delta,
    output) per control step, and every simulated (x, y, yaw)."""
    from forklift_cosim.plant.params import PlantParams

    wheelbase = PlantParams().wheelbase
    x, y, yaw = pose or tracker.path.pose_at(0.0)
    v = delta = 0.0
    h = period / substeps
    log, poses = [], [(x, y, yaw)]
    for k in range(int(round(duration / period))):
        out = tracker.step(x, y, yaw, v, delta, 0.0, period)
        log.append((k * period, x, y, yaw, v, delta, out))
        if out.done:
            break
        for _ in range(substeps):
            x += h * v * math.cos(yaw)
            y += h * v * math.sin(yaw)
            yaw += h * (-v * math.tan(delta) / wheelbase)
            delta += h * (out.steer_ref - delta) / STEER_LAG
            v += h * (out.speed_ref - v) / SPEED_LAG
            poses.append((x, y, yaw))
    return log, poses


def kinematic_loop(tracker, duration: float = 40.0, substeps: int = 4, period: float = 0.02) -> list:
    """kinematic_run's tracker outputs alone."""
    log, _ = kinematic_run(tracker, period=period, duration=duration, substeps=substeps)
    return [entry[-1] for entry in log]
