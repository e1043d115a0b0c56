"""Cost of one 100 us plant step through fmpy, against the same physics called in-process.

Prints JSON: microseconds per doStep alone, per set+doStep+get (what the master does), and per
in-process model.step()+outputs(), measured interleaved in one run so the ratios are fair on a
shared machine. Run: .venv/bin/python benchmarks/plant_step.py [--calls N]
"""

from __future__ import annotations

import argparse
import json

from _common import fmu_dir, per_call_us

from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import PlantParams

STEP = 1e-4
INPUTS = [20.0, 2.0, 0.3, 500.0, 0.0, False, 1.0, 0.0, 0.0]  # INPUT_NAMES order (fork_stuck is a Boolean)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20_000)
    args = parser.parse_args()
    results = {}
    for model in ("kinematic", "dynamic"):
        plant = FmiSimulator("plant", fmu_dir() / "ForkliftPlant.fmu")
        plant.configure(list(INPUT_NAMES), list(OUTPUT_NAMES))
        plant.initialize({"model": model}, {}, 0.0)
        physics = ForkliftPlantModel(PlantParams(model=model))
        ticks = [0]

        def fmi_step():
            plant.do_step(ticks[0] * STEP, STEP)
            ticks[0] += 1

        def fmi_cycle():
            plant.set_inputs(INPUTS)
            fmi_step()
            plant.get_outputs()

        def in_process():
            physics.step(STEP, INPUTS)
            physics.outputs()

        plant.set_inputs(INPUTS)
        rows = {}
        for name, function in (("in_process", in_process), ("fmi_do_step", fmi_step), ("fmi_cycle", fmi_cycle)):
            rows[name] = per_call_us(function, args.calls)
        plant.terminate()
        rows["ratio_fmi_cycle_to_in_process"] = round(rows["fmi_cycle"]["median_us"] / rows["in_process"]["median_us"], 2)
        rows["ratio_fmi_do_step_to_in_process"] = round(rows["fmi_do_step"]["median_us"] / rows["in_process"]["median_us"], 2)
        results[model] = rows
    print(json.dumps({"benchmark": "plant_step", "step_s": STEP, "calls": args.calls, "results": results}, indent=1))


if __name__ == "__main__":
    main()
