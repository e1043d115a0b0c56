"""Campaign executors: parallel speedup of local worker processes, and the cost of the Dask path.

The same 8 runs (2 paths x 4 payloads, --stop-time 4 s each, traces recorded) are run, side
by side in one process:
- serial: one local worker process at a time (--workers 1);
- local: two at once (--workers 2), the speedup over serial (aim: >= 1.8 on 2 cores);
- dask: a Dask LocalCluster of 2 single-threaded workers, started and closed inside the
  measurement as `--dask local` does (dask_overhead_s = dask - local; dask_cluster_start_s
  is the start and close of an idle cluster, measured on its own).
Every executor runs each run in a fresh worker process, so the runs' own wall times
(mean_run_wall_s) are alike; the metrics of all three must be identical (metrics_identical).
The machine is shared, so the three are run in turn --rounds times and each figure is the
best round (all rounds are listed under rounds_s).

Prints one JSON object. Run: .venv/bin/python benchmarks/campaign.py [--stop-time S] [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from forklift_cosim.orchestration import campaign as cp
from forklift_cosim.orchestration.engine.execution import fmu_dir_default
from forklift_cosim.orchestration.engine.simulators import FmuArchive

CAMPAIGN = """
[campaign]
name = "bench"
[defaults]
stop_time = {stop_time}
[[scenarios]]
name = "b"
grid = {{ path = ["straight", "s_curve"], payload = [0.0, 500.0, 1000.0, 1500.0] }}
"""


def execute(kind: str, campaign, runs, out: Path, fmu_dir: Path, workers: int) -> tuple[float, dict]:
    records: dict[str, dict] = {}
    tasks = cp.make_tasks(campaign, runs, out / "runs", fmu_dir)
    started = time.perf_counter()
    if kind == "dask":
        cp.run_dask(tasks, "local", workers, lambda task, record: records.__setitem__(task.run_id, record))
    else:
        cp.run_local(tasks, workers, lambda task, record: records.__setitem__(task.run_id, record))
    return time.perf_counter() - started, records


def cluster_start_seconds(workers: int) -> float:
    import logging

    from distributed import Client, LocalCluster

    started = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster):
        pass
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=4.0, help="simulated seconds per run (default 4)")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of the three executors (default 2)")
    args = parser.parse_args()
    fmu_dir = fmu_dir_default().resolve()
    load_before = os.getloadavg()[0]  # other processes on the shared machine limit the speedup
    modes = {"serial": ("local", 1), "local": ("local", 2), "dask": ("dask", 2)}
    times: dict[str, list[float]] = {mode: [] for mode in modes}
    results: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "bench.toml"
        source.write_text(CAMPAIGN.format(stop_time=args.stop_time))
        campaign, runs = cp.prepare(source, fmu_dir=fmu_dir)
        FmuArchive.clear_cache()
        for round_index in range(args.rounds):
            for mode, (kind, workers) in modes.items():
                seconds, records = execute(kind, campaign, runs, Path(tmp) / f"{mode}{round_index}", fmu_dir, workers)
                times[mode].append(seconds)
                results.append(records)
        start = cluster_start_seconds(2)
    best = {mode: min(values) for mode, values in times.items()}
    load_after = os.getloadavg()[0]
    metrics = [{k: r["metrics"] for k, r in records.items()} for records in results]
    print(json.dumps({
        "runs": len(runs),
        "stop_time_s": args.stop_time,
        "cpus": len(os.sched_getaffinity(0)),
        "load_average_1min": [round(load_before, 2), round(load_after, 2)],
        "serial_s": round(best["serial"], 2),
        "local_2_workers_s": round(best["local"], 2),
        "speedup_2_workers": round(best["serial"] / best["local"], 2),
        "dask_local_cluster_2_workers_s": round(best["dask"], 2),
        "dask_overhead_s": round(best["dask"] - best["local"], 2),
        "dask_over_local": round(best["dask"] / best["local"], 2),
        "dask_cluster_start_s": round(start, 2),
        "mean_run_wall_s": round(statistics.mean(r["wall_time"] for records in results for r in records.values()), 2),
        "rounds_s": {mode: [round(v, 2) for v in values] for mode, values in times.items()},
        "all_ok": all(r["status"] == "ok" for records in results for r in records.values()),
        "metrics_identical": all(m == metrics[0] for m in metrics),
    }, indent=2))


if __name__ == "__main__":
    main()
