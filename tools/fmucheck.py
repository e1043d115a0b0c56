"""Every FMU through the FMI Compliance Checker (fmuCheck), in an empty environment (`env -i`).

fmuCheck is not shipped here: build it from its public sources (docs/fmi-conformance.md, "FMI Compliance Checker")
and give its path. For each FMU it runs `fmuCheck -l 4 -s STOP -e LOG -o CSV FMU` with no
environment variables at all, as a tool that knows nothing of Python would, and records: the
checker's warnings and errors and the FMU's own (fmuCheck's summary), the warning/error lines,
whether the simulation completed, the exit status (or the signal that ended it) and whether the
last CSV row is there, at the stop time.
Prints a JSON list, one object per FMU; exit status 1 if any FMU has a finding.

Run: .venv/bin/python tools/fmucheck.py /path/to/fmuCheck.linux64 [--fmu-dir build/fmus] [--stop-time 1]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SUMMARY = {  # fmuCheck's closing summary: "FMU reported: N warning(s) and error(s)", "Checker reported: ..."
    "fmu_warnings_and_errors": re.compile(r"FMU reported:\s*(\d+) warning\(s\) and error\(s\)"),
    "checker_warnings": re.compile(r"Checker reported:\s*(\d+) Warning\(s\)"),
    "checker_errors": re.compile(r"Checker reported:\s*\d+ Warning\(s\)\s*(\d+) Error\(s\)"),
}
FINISHED = re.compile(r"Simulation finished successfully at time (\S+)")


def exit_name(code: int) -> str:
    if code < 0:
        try:
            return signal.Signals(-code).name
        except ValueError:
            return f"signal {-code}"
    return f"exit {code}"


def check_fmu(fmucheck: Path, fmu: Path, timeout: float = 600.0, stop_time: float = 1.0) -> dict:
    """One fmuCheck run of one FMU with an empty environment: what it reported and how it ended."""
    with tempfile.TemporaryDirectory(prefix="fmucheck_") as tmp:
        log, csv = Path(tmp) / "log.txt", Path(tmp) / "out.csv"
        command = [str(Path(fmucheck).resolve()), "-l", "4", "-s", repr(stop_time), "-t", tmp, "-e", str(log),
                   "-o", str(csv), str(Path(fmu).resolve())]
        try:
            done = subprocess.run(command, env={}, cwd=tmp, capture_output=True, text=True, timeout=timeout)
            code, stderr = done.returncode, done.stderr
        except subprocess.TimeoutExpired:
            code, stderr = -signal.SIGKILL, f"timed out after {timeout} s"
        text = log.read_text(errors="replace") if log.is_file() else ""
        rows = csv.read_text(errors="replace").splitlines() if csv.is_file() else []
    last_time = None
    if len(rows) > 1:
        try:
            last_time = float(rows[-1].split(",", 1)[0])
        except ValueError:
            pass
    counts = {key: (int(m.group(1)) if (m := pattern.search(text)) else None) for key, pattern in SUMMARY.items()}
    finished = FINISHED.search(text)
    return {
        "fmu": fmu.stem,
        "returncode": code,
        "exit": exit_name(code),
        **counts,
        "messages": [line for line in text.splitlines() if line.startswith(("[WARNING]", "[ERROR]", "[FATAL]"))][:20],
        "simulation_completed": finished is not None,
        "csv_rows": max(0, len(rows) - 1),
        "last_row_time": last_time,
        "last_row_at_stop_time": last_time is not None and abs(last_time - stop_time) <= 1e-9 * max(1.0, stop_time),
        "log_tail": (text + stderr)[-1500:],
    }


def has_finding(result: dict) -> bool:
    return (result["returncode"] != 0 or not result["simulation_completed"] or not result["last_row_at_stop_time"]
            or result["checker_warnings"] != 0 or result["checker_errors"] != 0
            or result["fmu_warnings_and_errors"] != 0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmucheck", type=Path, help="the fmuCheck binary (e.g. fmuCheck.linux64)")
    parser.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("FORKLIFT_COSIM_FMU_DIR",
                                                                            REPO / "build" / "fmus")))
    parser.add_argument("--stop-time", type=float, default=1.0, help="simulated seconds (fmuCheck -s)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per FMU")
    parser.add_argument("--full", action="store_true", help="keep each run's log tail in the JSON")
    args = parser.parse_args()
    if not os.access(args.fmucheck, os.X_OK) or args.fmucheck.is_dir():
        parser.error(f"{args.fmucheck}: not an executable fmuCheck binary")
    fmus = sorted(args.fmu_dir.glob("*.fmu"))
    if not fmus:
        parser.error(f"--fmu-dir {args.fmu_dir}: no .fmu files (run `make fmus`)")
    results = [check_fmu(args.fmucheck, fmu, args.timeout, args.stop_time) for fmu in fmus]
    for result in results:
        if not args.full and not has_finding(result):
            del result["log_tail"]
    print(json.dumps(results, indent=2))
    return 1 if any(has_finding(r) for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
