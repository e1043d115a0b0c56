"""The judged results of a campaign: one plain row per run (its settings, status, criteria and
their verdicts, metrics, and whether it did its task), what every report (report.py, report_page.py)
is made from; and a run held to its task, which the studies rank by (analysis.py).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from forklift_cosim.orchestration.campaign.results import Record
from forklift_cosim.orchestration.campaign.spec import Run, judge, run_criteria
from forklift_cosim.orchestration.forklift.metrics import METRICS, metric_of

NOT_RUN = "not run"
Row = dict[str, Any]  # a judged run: id, hash, scenario, seed, settings, status, passed, error, criteria, ...


def is_numeric(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# --- holding a run to its task (issue 17) ---------------------------------------------------------

PROGRESS_DONE = 0.98  # final_progress that counts as the path completed, for a tracker without `done`


def task_failure(status: str, metrics: dict[str, Any]) -> str | None:
    """Why a run did not do its task, or None when it did: a run that failed, or one whose tracker
    did not complete its path (path_done false, or final_progress short of PROGRESS_DONE). A run
    whose tracker records neither (no path task) is held only to its status."""
    if status != "ok":
        return f"the run {status}"
    done, progress = metrics.get("path_done"), metrics.get("final_progress")
    if done is True or (done is None and progress is None):
        return None
    if done is None and isinstance(progress, (int, float)) and progress >= PROGRESS_DONE:
        return None
    shown = f"{100.0 * progress:.1f} %" if isinstance(progress, (int, float)) and math.isfinite(progress) else "?"
    return f"did not complete its path (progress {shown})"


def rank_runs(rows: Sequence[dict[str, Any]], metric: str) -> list[tuple[dict[str, Any], str | None]]:
    """Rows ({"id", "status", "metrics"}) best first by metric (lower is better), each with why it
    fails its task (task_failure) or None. A run that did not do its task ranks after every run
    that did, however small its metric (an error is small when the truck does not move), and a run
    that failed after those."""
    def key(row: dict[str, Any]) -> tuple[int, float]:
        status = row.get("status", "ok")
        tier = 2 if status != "ok" else int(task_failure(status, row.get("metrics", {})) is not None)
        value = row.get("metrics", {}).get(metric)
        value = float(value) if is_numeric(value) and math.isfinite(value) else math.inf
        return (tier, value)

    ordered = sorted(rows, key=key)
    return [(row, task_failure(row.get("status", "ok"), row.get("metrics", {}))) for row in ordered]


def _status(record: Record | None) -> str:
    return record["status"] if record is not None else NOT_RUN


def judged_rows(runs: Sequence[Run], records: dict[str, Record]) -> list[Row]:
    """One plain row per run: its labels, outcome, verdicts and metrics."""
    rows: list[Row] = []
    for run in runs:
        record = records.get(run.id)
        passed, verdicts = judge(run, record)
        rows.append({
            "id": run.id, "hash": run.hash, "scenario": run.point.scenario, "seed": run.point.seed,
            "settings": run.point.labels, "status": _status(record), "passed": passed,
            "error": (record or {}).get("error"),
            "criteria": [{"criterion": c.text, "passed": v.passed, "detail": v.reason}
                         for c, v in zip(run_criteria(run, (record or {}).get("metrics", {})), verdicts)],
            "wall_time": (record or {}).get("wall_time"), "sim_time": (record or {}).get("sim_time"),
            "metrics": (record or {}).get("metrics", {}),
        })
        rows[-1]["task"] = task_failure(rows[-1]["status"], rows[-1]["metrics"]) if record is not None else NOT_RUN
    return rows


def metric_names(rows: Sequence[Row]) -> list[str]:
    """The metric columns the rows have: the run's metrics in the metrics table's order (forklift/
    metrics.py), then the per-component ones and any other by name; not status and errors (no column)."""
    present = {name for row in rows for name in row["metrics"]}
    order = {metric.name: i for i, metric in enumerate(METRICS)}
    columns = [name for name in present if (metric := metric_of(name)) is None or metric.column]
    return sorted(columns, key=lambda name: (order.get(name, len(order)), name))


def setting_names(rows: Sequence[Row]) -> list[str]:
    names: list[str] = []
    for row in rows:
        for key in row["settings"]:
            if key not in names and key not in ("scenario", "seed", "repeat"):
                names.append(key)
    return names


def totals(rows: Sequence[Row]) -> dict[str, int]:
    return {
        "runs": len(rows),
        "passed": sum(r["passed"] for r in rows),
        "failed_criteria": sum(1 for r in rows if r["status"] == "ok" and not r["passed"]),
        "failed_runs": sum(1 for r in rows if r["status"] in ("failed", "crashed")),
        "not_run": sum(1 for r in rows if r["status"] == NOT_RUN),
    }


def failure_text(row: Row) -> str:
    return "; ".join(c["detail"] for c in row["criteria"] if not c["passed"])
