"""A campaign's results, written and read here alone.

A run's record is runs/<id>/metrics.json: written atomically by the worker process that ran it
(or by the campaign's side for a run that crashed, timed out or was lost), so that a reader sees
the old file or the new one, never half of one. It is read back by `read_record`, the one reader:
by --resume (runner.py), by the campaign after each worker exits (supervisor.py), and, through
`read_results`, by the studies. The reports (report.py) are made from these records alone and
write summary.json, whose run list `read_results` follows.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forklift_cosim.orchestration.campaign.expand import package_version
from forklift_cosim.orchestration.campaign.protocol import RunTask
from forklift_cosim.orchestration.engine.errors import BadInput

RECORD_FILE = "metrics.json"
TRACE_FILE = "trace.mcap"
LOG_FILE = "worker.log"
SUMMARY_FILE = "summary.json"
REPORT_FILES = ("summary.csv", SUMMARY_FILE, "junit.xml", "report.html")
FILTERED = "filtered"  # the folder of a filtered campaign's reports, beside its runs/

Record = dict[str, Any]  # a metrics.json, as JSON data


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON so a reader sees the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=str))
    os.replace(tmp, path)


def read_record(path: Path) -> Record | None:
    """A run's record (its metrics.json), or None when there is none or it cannot be read."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def run_record(task: RunTask, status: str, error: str | None, **fields: Any) -> Record:
    """The record of one run of `task` (status ok, failed or crashed), with its measured fields."""
    return {"id": task.run_id, "hash": task.hash, "campaign": task.campaign, "scenario": task.scenario,
            "seed": task.seed, "settings": task.labels, "status": status, "error": error,
            "version": package_version(), **fields}


def failed_record(task: RunTask, status: str, error: str, wall_time: float = 0.0) -> Record:
    """The record of a run that produced none of its own (it crashed, timed out or its task failed)."""
    return run_record(task, status, error, wall_time=wall_time, sim_time=0.0, metrics={"status": status},
                      warnings=[])


@dataclass(frozen=True)
class RunRecord:
    """One run of a finished campaign as its outputs record it (what the studies read)."""

    id: str
    scenario: str
    settings: dict[str, Any]
    status: str
    metrics: dict[str, Any]
    trace_path: Path
    error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # the rest of its record (wall_time, warnings, ...)
    passed: bool | None = None  # met every criterion (summary.json), None when not judged
    failures: tuple[str, ...] = ()  # why each criterion it missed failed

    def signals(self, component: str) -> dict[str, Any]:
        """The component's recorded signals: numpy arrays by name, with "t" [s]."""
        from forklift_cosim.orchestration.trace.reader import Trace

        return Trace(self.trace_path).signals(component)


def read_results(out_dir: Path) -> list[RunRecord]:
    """The runs of a finished campaign: those DIR/summary.json lists, each with its record from
    DIR/runs/<id>/metrics.json (a run without one keeps the summary's status, or 'missing')."""
    path = out_dir / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text())
        summary["runs"]
    except FileNotFoundError:
        raise BadInput(f"{path}: no campaign summary here (run the campaign with --out {out_dir} first)") from None
    except (OSError, ValueError, KeyError, TypeError) as error:  # half written, or not a campaign's
        raise BadInput(f"{path}: not a campaign summary ({type(error).__name__}: {error})") from None
    # a filtered campaign's reports are in DIR/filtered, beside its runs in DIR/runs
    runs_dir = out_dir / "runs" if (out_dir / "runs").is_dir() or out_dir.name != FILTERED else out_dir.parent / "runs"
    results = []
    for run in summary["runs"]:
        run_dir = runs_dir / run["id"]
        record = read_record(run_dir / RECORD_FILE) or {}
        extra = {k: v for k, v in record.items() if k not in ("id", "scenario", "settings", "status", "metrics",
                                                              "error")}
        failures = tuple(c.get("detail", "") for c in run.get("criteria", []) if not c.get("passed"))
        results.append(RunRecord(run["id"], run["scenario"], run.get("settings", {}), run.get("status") or "missing",
                                 record.get("metrics", run.get("metrics") or {}), run_dir / TRACE_FILE,
                                 run.get("error"), extra, run.get("passed"), failures))
    return results
