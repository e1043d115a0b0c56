"""Campaign expansion at scale: how long `campaign --list` takes before the first run, per run.

A grid campaign on the default cascade (payload x slope, one scenario) of each --runs size is
prepared as `campaign` does it (parse, expand, resolve and hash, check against the FMUs; the FMUs
are not built: they must be in the FMU directory). Each phase is timed in wall and CPU seconds
(the machine is shared: CPU time is the steadier figure).

Side by side, on the first --sample runs of the largest size, the per-run work as it was done
before (issue 27: 2.5 ms a run) against now:
- hash: canonical_json(describe(system)) per run, against Resolver's shared encodings; the hashes
  must be equal (hashes_equal);
- check: one Execution per run, against one per distinct structure.

Prints one JSON object. Run (after `make fmus`; `make bench` runs it too):
  FORKLIFT_COSIM_FMU_DIR=build/fmus .venv/bin/python benchmarks/campaign_expand.py [--runs 10000 100000]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from forklift_cosim.orchestration.campaign.expand import (Resolver, check_runs, describe, expand, fmu_variables,
                                                          run_hash)
from forklift_cosim.orchestration.campaign.runner import prepare
from forklift_cosim.orchestration.campaign.spec import load_campaign
from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.simulators import FmuArchive
from forklift_cosim.orchestration.forklift.app import fmu_dir_default, load_system

PAYLOADS = 100  # the grid's first axis; the slope axis makes up the size


def campaign_text(runs: int) -> str:
    slopes = ", ".join(f"{i * 1e-4:.4f}" for i in range(runs // PAYLOADS))
    payloads = ", ".join(f"{i * 15.0:.1f}" for i in range(PAYLOADS))
    return (f'[campaign]\nname = "expand{runs}"\n[defaults]\nstop_time = 1.0\n[[scenarios]]\nname = "grid"\n'
            f"[scenarios.grid]\npayload = [{payloads}]\nslope = [{slopes}]\n")


class Clock:
    def __init__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def lap(self) -> dict:
        wall, cpu = time.perf_counter(), time.process_time()
        lap = {"wall_s": round(wall - self.wall, 3), "cpu_s": round(cpu - self.cpu, 3)}
        self.wall, self.cpu = wall, cpu
        return lap


def measure(path: Path, fmu_dir: Path) -> dict:
    clock = Clock()
    campaign = load_campaign(path)
    points = expand(campaign)
    expanded = clock.lap()
    _, runs = prepare(path, fmu_dir=fmu_dir, build=False)
    total = clock.lap()
    return {"runs": len(runs), "expand": expanded, "prepare": total,
            "prepare_cpu_ms_per_run": round(total["cpu_s"] / len(runs) * 1e3, 4), "_runs": runs,
            "_campaign": campaign, "_points": points}


def side_by_side(result: dict, fmu_dir: Path, sample: int) -> dict:
    runs = result["_runs"][:sample]
    sources = (fmu_dir / "SOURCE_DIGEST").read_text().strip()
    clock = Clock()
    before = [run_hash(describe(run.system, run.point.seed, sources)) for run in runs]
    hash_before = clock.lap()
    resolver = Resolver(load_system(result["_campaign"].system), fmu_variables(fmu_dir), sources)
    resolver.run(runs[0].point)  # the FMUs' variables are read once, outside the timing
    clock.lap()
    after = [resolver.run(run.point).hash for run in runs]
    resolve_after = clock.lap()
    for run in runs:
        Execution(run.system, fmu_dir=fmu_dir)
    check_before = clock.lap()
    check_runs(runs, fmu_dir, warn=lambda message: None)
    check_after = clock.lap()
    per_run = lambda lap: round(lap["cpu_s"] / len(runs) * 1e3, 4)  # noqa: E731
    return {
        "sample_runs": len(runs),
        "hashes_equal": before == after == [run.hash for run in runs],
        "hash_by_describe_cpu_ms_per_run": per_run(hash_before),
        "resolve_and_hash_now_cpu_ms_per_run": per_run(resolve_after),
        "check_every_run_cpu_ms_per_run": per_run(check_before),
        "check_per_structure_cpu_ms_per_run": per_run(check_after),
        "check_speedup": round(check_before["cpu_s"] / max(check_after["cpu_s"], 1e-9), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, nargs="+", default=[10_000, 100_000], help="campaign sizes")
    parser.add_argument("--sample", type=int, default=1000, help="runs compared side by side (default 1000)")
    args = parser.parse_args()
    fmu_dir = fmu_dir_default().resolve()
    load_before = os.getloadavg()[0]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.runs:
            path = Path(tmp) / f"expand{size}.toml"
            path.write_text(campaign_text(size))
            results.append(measure(path, fmu_dir))
            FmuArchive.clear_cache()
        compared = side_by_side(results[-1], fmu_dir, args.sample)
    FmuArchive.clear_cache()
    print(json.dumps({
        "cpus": len(os.sched_getaffinity(0)),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "sizes": [{k: v for k, v in r.items() if not k.startswith("_")} for r in results],
        "side_by_side": compared,
    }, indent=2))


if __name__ == "__main__":
    main()
