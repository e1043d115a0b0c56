"""In-process cost of one plant tick: ForkliftPlantModel.step(1e-4) + outputs(), as the FMU calls them.

Prints a JSON list, one object per (configuration, model):
    {"configuration", "model", "payload", "step_us_median", "step_us_p99", "ticks"}
The truck drives a slalom with the forks lifting, so every branch of the physics is exercised;
payload "ramp" changes the payload every tick (a new operating point per step), "held" keeps 800 kg.
Run: .venv/bin/python benchmarks/plant_inprocess.py [--ticks N]
"""

from __future__ import annotations

import argparse
import json
import math
import time

from forklift_cosim.plant.model import ForkliftPlantModel

TICK = 1e-4  # s, the FMU's 10 kHz rate


def measure(configuration: str, model: str, ticks: int, ramp: bool = False) -> dict:
    plant = ForkliftPlantModel.from_overrides(configuration=configuration, model=model, v0=1.0)
    inputs = [20.0, 0.0, 0.6, 800.0, 0.0, 0.0, 1.0, 0.0, 0.0]  # INPUT_NAMES order
    clock = time.perf_counter_ns
    warmup = ticks // 10
    samples = []
    for k in range(warmup + ticks):
        inputs[1] = 8.0 * math.sin(2.0 * math.pi * 0.5 * k * TICK)  # steer voltage: slalom
        if ramp:
            inputs[3] = 800.0 * k / (warmup + ticks)
        start = clock()
        plant.step(TICK, inputs)
        plant.outputs()
        end = clock()
        if k >= warmup:
            samples.append(end - start)
    samples.sort()
    return {
        "configuration": configuration,
        "model": model,
        "payload": "ramp" if ramp else "held",
        "step_us_median": round(samples[len(samples) // 2] / 1000.0, 3),
        "step_us_p99": round(samples[int(0.99 * len(samples))] / 1000.0, 3),
        "ticks": ticks,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=50_000, help="measured ticks per case")
    args = parser.parse_args()
    results = [measure(configuration, model, args.ticks)
               for configuration in ("counterbalance", "steer_drive")
               for model in ("kinematic", "dynamic")]
    results += [measure("counterbalance", model, args.ticks, ramp=True) for model in ("kinematic", "dynamic")]
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
