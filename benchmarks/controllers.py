"""Cost per step of each controller FMU through fmpy: one set + doStep + get, as the master does it.

Prints JSON, per FMU: microseconds per cycle (median of 5 batches), with the step size of its
design rate and representative inputs. Run: .venv/bin/python benchmarks/controllers.py [--calls N]
"""

from __future__ import annotations

import argparse
import json

from _common import fmu_dir, per_call_us

from forklift_cosim.orchestration.engine.simulators import FmiSimulator

CASES = {
    # model: (step [s], inputs by name, parameters)
    "PID": (0.01, {"ref": 0.3, "meas": 0.1, "ff": 0.0}, {"kp": 200.0, "ki": 150.0, "kd": 25.0}),
    "CurrentLoop": (1e-4, {"i_ref": 50.0, "i_meas": 40.0, "omega": 100.0, "v_bus": 48.0}, {}),
    "ForkLoop": (0.01, {"height_ref": 1.0, "height": 0.5, "payload_mass": 800.0}, {}),
    "PathLQR": (0.02, {"x": 0.5, "y": 0.05, "yaw": 0.01, "v": 1.0, "steer_angle": 0.0, "payload_mass": 0.0},
                {"path": "s_curve"}),
    "PathMPPI": (0.02, {"x": 0.5, "y": 0.05, "yaw": 0.01, "v": 1.0, "steer_angle": 0.0, "payload_mass": 0.0},
                 {"path": "s_curve"}),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    args = parser.parse_args()
    directory = fmu_dir()
    results = {}
    for model, (step, inputs, parameters) in CASES.items():
        path = directory / f"{model}.fmu"
        if not path.exists():
            results[model] = "not built"
            continue
        simulator = FmiSimulator("bench", path)
        outputs = [n for n, v in simulator.variables.items() if v.causality == "output" and v.type == "Real"]
        simulator.configure(list(inputs), outputs)
        simulator.initialize(parameters, {}, 0.0)
        values = list(inputs.values())
        tick = [0]

        def cycle():
            simulator.set_inputs(values)
            simulator.do_step(tick[0] * step, step)
            simulator.get_outputs()
            tick[0] += 1

        calls = args.calls if model != "PathMPPI" else max(20, args.calls // 100)
        results[model] = {"step_s": step, **per_call_us(cycle, calls)}
        simulator.terminate()
    print(json.dumps({"benchmark": "controller_fmus", "results": results}, indent=1))


if __name__ == "__main__":
    main()
