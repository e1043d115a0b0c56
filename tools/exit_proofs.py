"""Repeat a process many times and count how it exits: the proof runs of issue 12 (no heap corruption).

Cases (each run is a fresh process, run one after another):
  many-instances  every FMU instantiated three times through the orchestrator's simulators
                  (FmiSimulator: configure, initialize, one step, terminate), then the process exits;
                  normal = exit 0 and "done" printed.
  cli-run         `forklift-cosim run --stop-time S` (the built-in cascade, a trace in a temp dir);
                  normal = exit 0 and the trace written.
  fmucheck        every FMU through the FMI Compliance Checker in an empty environment (env -i);
                  normal = exit 0, the last CSV row at the stop time, 0 warnings and 0 errors.
A run that ends by a signal (SIGABRT, SIGSEGV, ...), exits non-zero, or misses its output is abnormal.
Prints one JSON object: runs, normal, abnormal, exit codes and signals seen, the first failures'
stderr tails, wall time. Exit status 1 if any run was abnormal.

Run: nice -n 19 .venv/bin/python tools/exit_proofs.py many-instances --runs 500
     nice -n 19 .venv/bin/python tools/exit_proofs.py cli-run --runs 200 --stop-time 0.2
     nice -n 19 .venv/bin/python tools/exit_proofs.py fmucheck --runs 5 --fmucheck /path/to/fmuCheck.linux64
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmucheck import check_fmu, exit_name, has_finding  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MANY_INSTANCES = Path(__file__).resolve().parent / "many_instances.py"
KEEP_FAILURES = 5


def run_many_instances(fmu_dir: Path, timeout: float) -> tuple[int, bool, str]:
    done = subprocess.run([sys.executable, str(MANY_INSTANCES), str(fmu_dir)], capture_output=True, text=True,
                          timeout=timeout)
    return done.returncode, "done" in done.stdout.split(), done.stderr


def run_cli(fmu_dir: Path, stop_time: float, timeout: float) -> tuple[int, bool, str]:
    cli = Path(sys.executable).with_name("forklift-cosim")
    with tempfile.TemporaryDirectory(prefix="exit_proofs_") as tmp:
        trace = Path(tmp) / "trace.mcap"
        done = subprocess.run([str(cli), "run", "--stop-time", str(stop_time), "--out", str(trace),
                               "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, timeout=timeout)
        return done.returncode, trace.is_file() and trace.stat().st_size > 0, done.stderr


def run_fmucheck(fmucheck: Path, fmu_dir: Path, timeout: float) -> list[tuple[str, int, bool, str]]:
    rows = []
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        result = check_fmu(fmucheck, fmu, timeout)
        rows.append((fmu.stem, result["returncode"], not has_finding(result), result["log_tail"]))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case", choices=("many-instances", "cli-run", "fmucheck"))
    parser.add_argument("--runs", type=int, default=10, help="how many runs (fmucheck: rounds over every FMU)")
    parser.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("FORKLIFT_COSIM_FMU_DIR",
                                                                            REPO / "build" / "fmus")))
    parser.add_argument("--stop-time", type=float, default=0.2, help="cli-run: simulated seconds")
    parser.add_argument("--fmucheck", type=Path, help="fmucheck: the fmuCheck binary")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per process")
    parser.add_argument("--progress", action="store_true", help="one line per run on stderr")
    args = parser.parse_args()
    if not sorted(args.fmu_dir.glob("*.fmu")):
        parser.error(f"--fmu-dir {args.fmu_dir}: no .fmu files (run `make fmus`)")
    if args.case == "fmucheck" and (args.fmucheck is None or not os.access(args.fmucheck, os.X_OK)):
        parser.error("fmucheck needs --fmucheck PATH, an executable fmuCheck binary")

    exits: Counter[str] = Counter()
    normal = abnormal = 0
    failures: list[dict] = []
    started = time.monotonic()
    for index in range(args.runs):
        if args.case == "fmucheck":
            outcomes = [(f"{name} #{index}", *rest) for name, *rest in run_fmucheck(args.fmucheck, args.fmu_dir,
                                                                                     args.timeout)]
        else:
            try:
                if args.case == "many-instances":
                    code, produced, stderr = run_many_instances(args.fmu_dir, args.timeout)
                else:
                    code, produced, stderr = run_cli(args.fmu_dir, args.stop_time, args.timeout)
            except subprocess.TimeoutExpired as timeout:
                code, produced, stderr = -signal.SIGKILL, False, f"timed out after {timeout.timeout} s"
            outcomes = [(f"#{index}", code, produced, stderr)]
        for label, code, produced, stderr in outcomes:
            exits[exit_name(code)] += 1
            if code == 0 and produced:
                normal += 1
            else:
                abnormal += 1
                if len(failures) < KEEP_FAILURES:  # the first ones in full; the counts say how many
                    failures.append({"run": label, "exit": exit_name(code), "output_complete": produced,
                                     "stderr_tail": stderr[-1500:]})
        if args.progress:
            print(f"run {index + 1}/{args.runs}: normal {normal}, abnormal {abnormal}, "
                  f"{time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
    report = {
        "case": args.case, "runs": args.runs, "processes": normal + abnormal, "normal": normal,
        "abnormal": abnormal, "exits": dict(exits),
        "signals": {name: n for name, n in exits.items() if not name.startswith("exit ")},
        "fmu_dir": str(args.fmu_dir), "wall_s": round(time.monotonic() - started, 1), "failures": failures,
    }
    if args.case == "cli-run":
        report["stop_time"] = args.stop_time
    print(json.dumps(report, indent=2))
    return 1 if abnormal else 0


if __name__ == "__main__":
    sys.exit(main())
