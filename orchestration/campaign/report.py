"""A campaign's reports, made from its runs and their records (metrics.json) alone:
summary.csv, summary.json, junit.xml (the Ant/Jenkins JUnit shape CI tools read) and a
self-contained report.html (pass/fail table, each metric across the sweep, each run's x-y track).
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import io
import json
import math
import platform
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Sequence

from forklift_cosim.orchestration.campaign.expand import package_version
from forklift_cosim.orchestration.campaign.spec import KNOWN_METRICS, Campaign, Run, judge, run_criteria

NOT_RUN = "not run"
# Criteria-free columns of the pass/fail table, beside the metrics the criteria name.
TABLE_METRICS = ("rms_lateral_error", "max_lateral_error", "min_tip_margin", "final_progress")
_XML_INVALID = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


# --- holding a run to its task (issue 17) ---------------------------------------------------------

PROGRESS_DONE = 0.98  # final_progress that counts as the path completed, for a tracker without `done`


def task_failure(status: str, metrics: dict) -> str | None:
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


def rank_runs(rows: Sequence[dict], metric: str) -> list[tuple[dict, str | None]]:
    """Rows ({"id", "status", "metrics"}) best first by metric (lower is better), each with why it
    fails its task (task_failure) or None. A run that did not do its task ranks after every run
    that did, however small its metric (an error is small when the truck does not move), and a run
    that failed after those."""
    def key(row):
        status = row.get("status", "ok")
        tier = 2 if status != "ok" else (task_failure(status, row.get("metrics", {})) is not None)
        value = row.get("metrics", {}).get(metric)
        value = float(value) if _numeric(value) and math.isfinite(value) else math.inf
        return (tier, value)

    ordered = sorted(rows, key=key)
    return [(row, task_failure(row.get("status", "ok"), row.get("metrics", {}))) for row in ordered]


def _status(record: dict | None) -> str:
    return record["status"] if record is not None else NOT_RUN


def _rows(runs: Sequence[Run], records: dict[str, dict]) -> list[dict]:
    """One plain row per run: its labels, outcome, verdicts and metrics."""
    rows = []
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


def _metric_names(rows: Sequence[dict]) -> list[str]:
    present = {name for row in rows for name in row["metrics"] if name not in ("status", "errors")}
    return [m for m in KNOWN_METRICS if m in present] + sorted(present - set(KNOWN_METRICS))


def _setting_names(rows: Sequence[dict]) -> list[str]:
    names: list[str] = []
    for row in rows:
        for key in row["settings"]:
            if key not in names and key not in ("scenario", "seed", "repeat"):
                names.append(key)
    return names


def _strict(value):
    """JSON without NaN/Infinity (which strict parsers reject): non-finite floats as strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def _failure_text(row: dict) -> str:
    return "; ".join(c["detail"] for c in row["criteria"] if not c["passed"])


def write_csv(rows: Sequence[dict], path: Path) -> None:
    settings, metrics = _setting_names(rows), _metric_names(rows)
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["id", "scenario", "seed", "status", "passed", "failed_criteria", "error", "wall_time",
                         "sim_time", "hash", *settings, *metrics])
        for row in rows:
            writer.writerow([row["id"], row["scenario"], row["seed"], row["status"], row["passed"],
                             _failure_text(row), (row["error"] or "").splitlines()[0] if row["error"] else "",
                             row["wall_time"], row["sim_time"], row["hash"],
                             *[row["settings"].get(k, "") for k in settings],
                             *[row["metrics"].get(m, "") for m in metrics]])


def _totals(rows: Sequence[dict]) -> dict[str, int]:
    return {
        "runs": len(rows),
        "passed": sum(r["passed"] for r in rows),
        "failed_criteria": sum(1 for r in rows if r["status"] == "ok" and not r["passed"]),
        "failed_runs": sum(1 for r in rows if r["status"] in ("failed", "crashed")),
        "not_run": sum(1 for r in rows if r["status"] == NOT_RUN),
    }


def write_json(campaign: Campaign, rows: Sequence[dict], path: Path) -> None:
    data = {"campaign": campaign.name, "description": campaign.description, "source": campaign.source,
            "system": campaign.system, "version": package_version(), "totals": _totals(rows), "runs": rows}
    path.write_text(json.dumps(_strict(data), indent=2, allow_nan=False, default=str))


# --- JUnit ----------------------------------------------------------------------------------------

def _xml_text(text: Any) -> str:
    return _XML_INVALID.sub("", _ANSI.sub("", str(text)))


def _seconds(value) -> str:
    return f"{max(0.0, float(value or 0.0)):.3f}"


def write_junit(campaign: Campaign, rows: Sequence[dict], path: Path) -> None:
    """testsuites > testsuite > testcase per run; a criterion not met is a <failure>, a run that
    failed or crashed an <error>, a run not run <skipped>."""
    failures = sum(1 for r in rows if r["status"] == "ok" and not r["passed"])
    errors = sum(1 for r in rows if r["status"] in ("failed", "crashed"))
    skipped = sum(1 for r in rows if r["status"] == NOT_RUN)
    total_time = _seconds(sum(float(r["wall_time"] or 0.0) for r in rows))
    counts = {"tests": str(len(rows)), "failures": str(failures), "errors": str(errors)}
    suites = ET.Element("testsuites", {"name": f"forklift-cosim campaign {campaign.name}", **counts,
                                       "time": total_time})
    suite = ET.SubElement(suites, "testsuite", {
        "name": campaign.name, **counts, "skipped": str(skipped), "time": total_time,
        "timestamp": datetime.datetime.now().replace(microsecond=0).isoformat(),
        "hostname": platform.node() or "localhost",
    })
    properties = ET.SubElement(suite, "properties")
    for name, value in (("source", campaign.source), ("system", campaign.system), ("version", package_version())):
        ET.SubElement(properties, "property", {"name": name, "value": _xml_text(value)})
    for row in rows:
        case = ET.SubElement(suite, "testcase", {"name": _xml_text(row["id"]),
                                                 "classname": _xml_text(f"{campaign.name}.{row['scenario']}"),
                                                 "time": _seconds(row["wall_time"])})
        if row["status"] == NOT_RUN:
            ET.SubElement(case, "skipped", {"message": "not run (the campaign was interrupted or filtered)"})
        elif row["status"] != "ok":
            error = _xml_text(row["error"] or row["status"])
            element = ET.SubElement(case, "error", {"message": error.splitlines()[0] if error else row["status"],
                                                    "type": row["status"]})
            element.text = error
        elif not row["passed"]:
            failed = [c for c in row["criteria"] if not c["passed"]]
            element = ET.SubElement(case, "failure", {
                "message": _xml_text("criteria not met: " + ", ".join(c["criterion"] for c in failed)),
                "type": "criteria"})
            element.text = _xml_text("\n".join(c["detail"] for c in failed))
        out = ET.SubElement(case, "system-out")
        out.text = _xml_text(json.dumps(_strict({"settings": row["settings"], "metrics": row["metrics"]}),
                                        default=str))
    ET.indent(suites)
    ET.ElementTree(suites).write(path, encoding="UTF-8", xml_declaration=True)


# --- HTML -----------------------------------------------------------------------------------------

def _png(figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _numeric(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _sweep_axis(rows: Sequence[dict]) -> tuple[str | None, list[str]]:
    """The numeric setting to plot metrics against (varies most, set in every run), and the others that vary."""
    varying = []
    for key in _setting_names(rows):
        if key == "events":
            continue
        values = {repr(r["settings"].get(key)) for r in rows}
        if len(values) > 1:
            varying.append(key)
    numeric = [k for k in varying if all(_numeric(r["settings"].get(k)) for r in rows)]
    axis = max(numeric, key=lambda k: len({r["settings"][k] for r in rows}), default=None)
    return axis, [k for k in varying if k != axis]


# One panel per metric, all in one figure (small multiples): one draw and one PNG per report
# instead of one per metric (22 metrics: 1.1 -> 0.5 s of CPU, measured side by side). The panels
# share the x axis, so only the lowest panel of each column carries its tick labels.
PANEL_COLUMNS = 4
PANEL_WIDTH, PANEL_HEIGHT = 2.6, 1.75  # in; the height holds the panel's title and its y tick labels
GROUPS_IN_LEGEND = 8  # more groups than this: no legend (it would hide the panels)


def _plotted_metrics(rows: Sequence[dict]) -> list[tuple[str, dict[str, float]]]:
    """(metric, {run id: finite value}) for each metric at least two runs have: one value is in the
    table already, and a plot of one point says no more."""
    plotted = []
    for metric in _metric_names(rows):
        values = {r["id"]: float(v) for r in rows
                  if _numeric(v := r["metrics"].get(metric)) and math.isfinite(v)}
        if len(values) >= 2:
            plotted.append((metric, values))
    return plotted


def _metric_figure(rows: Sequence[dict]) -> tuple[list[str], str] | None:
    """Each metric across the sweep, one panel per metric (_plotted_metrics): (the metrics in panel
    order, the figure as a PNG data URI), or None when no metric has two values.

    Against the sweep axis (_sweep_axis) each group of the other varying settings is a line, its
    runs o (passed) or a red x (failed); without one, a bar per run, green passed, red failed."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    plotted = _plotted_metrics(rows)
    if not plotted:
        return None
    axis, others = _sweep_axis(rows)
    many_scenarios = len({r["scenario"] for r in rows}) > 1

    def group_of(row) -> str:
        return ", ".join(f"{k}={row['settings'].get(k)}" for k in ["scenario", *others]
                         if k != "scenario" or many_scenarios)

    shown = {run_id for _, values in plotted for run_id in values}
    bars = [r for r in rows if r["id"] in shown]  # the x categories without a sweep axis, in run order
    groups = list(dict.fromkeys(group_of(r) for r in rows)) if axis is not None else []
    color = {group: f"C{i % 10}" for i, group in enumerate(groups)}
    legend = axis is not None and any(groups) and len(groups) <= GROUPS_IN_LEGEND

    columns = min(PANEL_COLUMNS, len(plotted))
    panel_rows = -(-len(plotted) // columns)
    # Margins in inches from what the panels carry, not tight_layout() (which draws the figure
    # twice). A run id rotated by 60 degrees needs ~3.1 pt per character below the axes and reaches
    # ~1.7 pt per character left of its tick.
    longest = 0 if axis is not None else max(len(r["id"]) for r in bars)
    bottom = (30 if axis is not None else 12 + 3.1 * longest) / 72
    top = 0.36 + (0.16 * -(-len(groups) // 3) if legend else 0.0)
    left, right = max(0.5, 1.7 * longest / 72), 0.1
    width = PANEL_WIDTH * columns
    height = PANEL_HEIGHT * panel_rows + bottom + top
    figure = Figure(figsize=(width, height))
    figure.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                           top=1 - top / height, wspace=0.42, hspace=0.5)
    first = figure.add_subplot(panel_rows, columns, 1)
    panels = [first] + [figure.add_subplot(panel_rows, columns, i + 1, sharex=first) for i in range(1, len(plotted))]
    by_id = {r["id"]: r for r in rows}
    handles: dict[str, Any] = {}
    for i, ((metric, values), ax) in enumerate(zip(plotted, panels)):
        if axis is not None:
            lines: dict[str, list] = {}
            for run_id, value in values.items():
                row = by_id[run_id]
                lines.setdefault(group_of(row), []).append((row["settings"][axis], value, row["passed"]))
            for group, points in lines.items():
                points.sort()
                handles[group], = ax.plot([p[0] for p in points], [p[1] for p in points], "-", lw=1,
                                          color=color[group], label=group or None)
                for passed, marker in ((True, "o"), (False, "x")):
                    chosen = [p for p in points if p[2] == passed]
                    if chosen:
                        ax.plot([p[0] for p in chosen], [p[1] for p in chosen], marker, ms=4,
                                color=color[group] if passed else "red")
        else:
            xs = [j for j, r in enumerate(bars) if r["id"] in values]
            ax.bar(xs, [values[bars[j]["id"]] for j in xs],
                   color=["tab:green" if bars[j]["passed"] else "tab:red" for j in xs])
        ax.set_title(metric, fontsize=8, pad=3)  # placed above an offset or exponent of the y axis
        ax.tick_params(labelsize=6)
        ax.yaxis.set_major_locator(MaxNLocator(4))  # a tick costs ~1 ms to make: the panel's plenty
        ax.grid(True, alpha=0.3)
        if i + columns < len(plotted):  # a panel below in this column carries the x tick labels
            ax.tick_params(labelbottom=False)
        elif axis is not None:
            ax.set_xlabel(axis, fontsize=7)
        else:  # the run ids (each panel styles its own labels; the ticks are shared)
            ax.set_xticks(range(len(bars)), [r["id"] for r in bars], rotation=60, ha="right")
    if axis is not None:
        first.xaxis.set_major_locator(MaxNLocator(5))
    else:
        first.set_xlim(-0.6, len(bars) - 0.4)
    if legend:
        figure.legend([handles[g] for g in groups if g in handles], [g for g in groups if g in handles],
                      loc="upper center", ncols=3, fontsize=7, frameon=False, borderaxespad=0.1)
    return [metric for metric, _ in plotted], _png(figure)


def _trajectory_figure(trace_path: Path, title: str, passed: bool) -> str | None:
    from matplotlib.figure import Figure

    from forklift_cosim.orchestration.trace.reader import Trace, TraceError

    try:
        trace = Trace(trace_path)
        plant = trace.signals("plant")
        path = trace.scene_path()
    except (TraceError, KeyError, ValueError, OSError):
        return None
    if "x" not in plant or len(plant["x"]) == 0:
        return None
    figure = Figure(figsize=(3.4, 3.0))
    ax = figure.add_subplot()
    if path:
        ax.plot([p[0] for p in path], [p[1] for p in path], "k--", lw=0.8, label="path")
    ax.plot(plant["x"], plant["y"], color="tab:blue" if passed else "tab:red", lw=1.4, label="front axle")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=7)
    ax.tick_params(labelsize=6)
    ax.grid(True, alpha=0.3)
    figure.subplots_adjust(left=0.17, right=0.96, bottom=0.1, top=0.92)  # not tight_layout(): one draw, not two
    return _png(figure)


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value)) if value is not None else ""


STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; font-size: 12px; }
th, td { border: 1px solid #ccc; padding: 3px 6px; text-align: left; vertical-align: top; }
tr.pass td.verdict { background: #d8f5d8; } tr.fail td.verdict { background: #f8d0d0; }
tr.notrun td.verdict { background: #eee; }
.grid { display: flex; flex-wrap: wrap; gap: 8px; }
.grid figure { margin: 0; } .grid figcaption { font-size: 11px; max-width: 280px; word-break: break-all; }
.small { font-size: 11px; color: #555; }
"""


def write_html(campaign: Campaign, rows: Sequence[dict], runs_dir: Path, path: Path) -> None:
    totals = _totals(rows)
    criteria_metrics = []
    for row in rows:
        for item in row["criteria"]:
            metric = item["criterion"].split()[0] if item["criterion"] else ""
            if metric and metric != "status" and metric not in criteria_metrics:
                criteria_metrics.append(metric)
    shown = criteria_metrics + [m for m in TABLE_METRICS if m not in criteria_metrics]
    settings = [k for k in _setting_names(rows) if k != "events"]
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>campaign {html.escape(campaign.name)}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>campaign {html.escape(campaign.name)}</h1>",
             f"<p>{html.escape(campaign.description)}</p>" if campaign.description else "",
             f"<p class='small'>{html.escape(campaign.source)} &middot; system {html.escape(campaign.system)} "
             f"&middot; forklift-cosim {html.escape(package_version())} &middot; "
             f"{datetime.datetime.now().replace(microsecond=0).isoformat()}</p>",
             f"<p><b>{totals['passed']}/{totals['runs']} passed</b>; {totals['failed_criteria']} missed a criterion, "
             f"{totals['failed_runs']} failed to run, {totals['not_run']} not run.</p>",
             "<h2>Runs</h2><table><tr><th>run</th><th>verdict</th><th>status</th>",
             "".join(f"<th>{html.escape(k)}</th>" for k in settings),
             "".join(f"<th>{html.escape(m)}</th>" for m in shown),
             "<th>task</th><th>wall [s]</th><th>why it failed</th></tr>"]
    for row in rows:
        verdict = "pass" if row["passed"] else (NOT_RUN if row["status"] == NOT_RUN else "FAIL")
        css = "pass" if row["passed"] else ("notrun" if row["status"] == NOT_RUN else "fail")
        why = _failure_text(row) if row["status"] in ("ok", NOT_RUN) else f"{row['status']}: {row['error'] or ''}"
        link = f"runs/{row['id']}/trace.mcap"
        parts.append(f"<tr class='{css}'><td><a href='{html.escape(link)}'>{html.escape(row['id'])}</a></td>"
                     f"<td class='verdict'>{verdict}</td><td>{html.escape(row['status'])}</td>"
                     + "".join(f"<td>{_cell(row['settings'].get(k))}</td>" for k in settings)
                     + "".join(f"<td>{_cell(row['metrics'].get(m))}</td>" for m in shown)
                     + f"<td>{html.escape(row['task'] or 'done')}</td><td>{_cell(row['wall_time'])}</td><td class='small'>{html.escape(why)}</td></tr>")
    parts.append("</table>")
    figure = _metric_figure(rows)
    if figure:
        metrics, src = figure
        parts.append("<h2>Metrics across the sweep</h2><p class='small'>o passed, red x failed; one panel per "
                     f"metric: {html.escape(', '.join(metrics))}</p>"
                     f"<figure><img alt='{html.escape('metrics: ' + ', '.join(metrics))}' src='{src}'></figure>")
    parts.append("<h2>Trajectories (x-y of the front axle)</h2><div class='grid'>")
    for row in rows:
        image = _trajectory_figure(runs_dir / row["id"] / "trace.mcap", row["id"], row["passed"]) \
            if row["status"] != NOT_RUN else None
        caption = f"{html.escape(row['id'])}: {'pass' if row['passed'] else html.escape(row['status'])}"
        parts.append(f"<figure><img alt='{html.escape(row['id'])}' src='{image}'><figcaption>{caption}</figcaption>"
                     f"</figure>" if image else f"<figure><figcaption>{caption} (no trace)</figcaption></figure>")
    parts.append("</div></body></html>")
    path.write_text("".join(parts))


def write_reports(campaign: Campaign, runs: Sequence[Run], records: dict[str, dict], out_dir: Path,
                  html_report: bool = True) -> list[Path]:
    """Write summary.csv, summary.json, junit.xml and report.html into out_dir; their paths."""
    rows = _rows(runs, records)
    paths = [out_dir / "summary.csv", out_dir / "summary.json", out_dir / "junit.xml"]
    write_csv(rows, paths[0])
    write_json(campaign, rows, paths[1])
    write_junit(campaign, rows, paths[2])
    if html_report:
        paths.append(out_dir / "report.html")
        write_html(campaign, rows, out_dir / "runs", paths[3])
    return paths
