"""A campaign's report.html, self-contained: the runs table (grouped by scenario: what a group's
runs share in its heading, per run only what varies within the group), each metric across the
sweep, each run's x-y track. Made from the judged rows (judged.py) and the runs' traces.
"""

from __future__ import annotations

import base64
import datetime
import html
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from forklift_cosim.orchestration.campaign.expand import package_version
from forklift_cosim.orchestration.campaign.judged import (NOT_RUN, Row, failure_text, is_numeric, metric_names,
                                                          setting_names, totals)
from forklift_cosim.orchestration.campaign.spec import Campaign

# --- HTML -----------------------------------------------------------------------------------------

def _png(figure: Any) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _sweep_axis(rows: Sequence[Row]) -> tuple[str | None, list[str]]:
    """The numeric setting to plot metrics against (varies most, set in every run), and the others that vary."""
    varying = []
    for key in setting_names(rows):
        if key == "events":
            continue
        values = {repr(r["settings"].get(key)) for r in rows}
        if len(values) > 1:
            varying.append(key)
    numeric = [k for k in varying if all(is_numeric(r["settings"].get(k)) for r in rows)]
    axis = max(numeric, key=lambda k: len({r["settings"][k] for r in rows}), default=None)
    return axis, [k for k in varying if k != axis]


# One panel per metric, all in one figure (small multiples): one draw and one PNG per report
# instead of one per metric (22 metrics: 1.1 -> 0.5 s of CPU, measured side by side). The panels
# share the x axis, so only the lowest panel of each column carries its tick labels.
PANEL_COLUMNS = 4
PANEL_WIDTH, PANEL_HEIGHT = 2.6, 1.75  # in; the height holds the panel's title and its y tick labels
GROUPS_IN_LEGEND = 8  # more groups than this: no legend (it would hide the panels)


def _plotted_metrics(rows: Sequence[Row]) -> list[tuple[str, dict[str, float]]]:
    """(metric, {run id: finite value}) for each metric at least two runs have: one value is in the
    table already, and a plot of one point says no more."""
    plotted = []
    for metric in metric_names(rows):
        values = {r["id"]: float(v) for r in rows
                  if is_numeric(v := r["metrics"].get(metric)) and math.isfinite(v)}
        if len(values) >= 2:
            plotted.append((metric, values))
    return plotted


def metric_figure(rows: Sequence[Row]) -> tuple[list[str], str] | None:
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

    def group_of(row: Row) -> str:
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


# Criteria-free columns of the runs table, beside the metrics the criteria name.
TABLE_METRICS = ("rms_lateral_error", "max_lateral_error", "min_tip_margin", "final_progress")
LONG_TEXT = 24  # characters: a longer cell wraps
WHY_SHOWN = 120  # characters of why a run failed shown in its row
RUN_KEYS = ("seed",)  # a run's label that is not a setting: a column when it varies within a group


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value)) if value is not None else ""


@dataclass(frozen=True)
class RunGroup:
    """The runs of one scenario in the runs table: the settings they all share (the group's
    heading), the settings that vary within the group (a column each), the metric columns."""

    name: str
    shared: dict[str, Any]
    varying: list[str]
    metrics: list[str]
    rows: list[Row]

    def label(self, row: Row) -> str:
        """The run's name within its group: its id without the scenario's prefix."""
        return str(row["id"]).removeprefix(f"{self.name}-") or str(row["id"])


def _criteria_metrics(rows: Sequence[Row]) -> list[str]:
    """The metrics the rows' criteria name (not status: the verdict column shows it), in order."""
    names: list[str] = []
    for row in rows:
        for item in row["criteria"]:
            metric = item["criterion"].split()[0] if item["criterion"] else ""
            if metric and metric != "status" and metric not in names:
                names.append(metric)
    return names


def run_groups(rows: Sequence[Row]) -> list[RunGroup]:
    """The rows by scenario, in run order, each group with its shared and varying settings and the
    metrics it shows: those its criteria name, then TABLE_METRICS that any of its runs has."""
    by_scenario: dict[str, list[Row]] = {}
    for row in rows:
        by_scenario.setdefault(row["scenario"], []).append(row)
    groups = []
    for name, members in by_scenario.items():
        keys = [*RUN_KEYS, *setting_names(members)]
        labels = [r["settings"] for r in members]  # the run's labels: its settings, seed and repeat
        missing = object()  # a key some runs lack varies too
        varying = [k for k in keys if len({repr(label.get(k, missing)) for label in labels}) > 1]
        shared = {k: labels[0][k] for k in keys if k not in varying and k not in RUN_KEYS and k in labels[0]}
        named = _criteria_metrics(members)
        present = {m for r in members for m in r["metrics"]}
        metrics = named + [m for m in TABLE_METRICS if m not in named and m in present]
        groups.append(RunGroup(name, shared, varying, metrics, members))
    return groups


def _td(value: Any) -> str:
    """A cell of the runs table: numbers and short words on one line, a long text (events) wrapped."""
    long = isinstance(value, str) and len(value) > LONG_TEXT
    return f"<td class='long'>{_cell(value)}</td>" if long else f"<td>{_cell(value)}</td>"


def _task(why: str | None) -> str:
    """The task cell: done, or why not in a few words (judged.task_failure says it in full)."""
    if why is None:
        return "done"
    return why.replace("did not complete its path (progress ", "path not done (")


def _header(name: str) -> str:
    """A column's name, which may break after a dot or an underscore (tracker.lateral_accel_max)."""
    return "".join(html.escape(c) + ("<wbr>" if c in "._" else "") for c in name)


def _verdict(row: Row) -> tuple[str, str]:
    """(the verdict shown, its css class): pass, FAIL (a criterion), or the status of a run that did not finish."""
    if row["passed"]:
        return "pass", "pass"
    if row["status"] == NOT_RUN:
        return NOT_RUN, "notrun"
    return ("FAIL" if row["status"] == "ok" else row["status"]), "fail"


def _group_table(group: RunGroup) -> str:
    """A group's heading (what its runs share) and its table (per run what varies, its metrics, its verdict)."""
    passed = sum(1 for r in group.rows if r["passed"])
    shared = " &middot; ".join(f"{html.escape(k)} = {_cell(v)}" for k, v in group.shared.items())
    parts = [f"<h3 id='{html.escape(group.name)}'>{html.escape(group.name)} "
             f"<span class='small'>{passed}/{len(group.rows)} passed</span></h3>",
             f"<p class='small shared'>{shared}</p>" if shared else "",
             "<table class='runs'><tr><th>run</th><th>verdict</th>",
             "".join(f"<th>{_header(k)}</th>" for k in group.varying),
             "".join(f"<th>{_header(m)}</th>" for m in group.metrics),
             "<th>task</th><th>wall [s]</th><th>why it failed</th></tr>"]
    for row in group.rows:
        verdict, css = _verdict(row)
        why = failure_text(row) if row["status"] in ("ok", NOT_RUN) else f"{row['status']}: {row['error'] or ''}"
        first, _, rest = why.partition("\n")
        if len(first) > WHY_SHOWN:  # the rest is in the cell's title (a tooltip) and in summary.json
            first, rest = first[:WHY_SHOWN], first[WHY_SHOWN:]
        link = f"runs/{row['id']}/trace.mcap"
        parts.append(f"<tr class='{css}'><td><a href='{html.escape(link)}' title='{html.escape(row['id'])}'>"
                     f"{html.escape(group.label(row))}</a></td><td class='verdict'>{verdict}</td>"
                     + "".join(_td(row["settings"].get(k)) for k in group.varying)
                     + "".join(_td(row["metrics"].get(m)) for m in group.metrics)
                     + _td(_task(row["task"])) + _td(row["wall_time"])
                     + f"<td class='small why' title='{html.escape(why)}'>{html.escape(first)}"
                     f"{' &hellip;' if rest else ''}</td></tr>")
    parts.append("</table>")
    return "".join(parts)


STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; font-size: 12px; }
th, td { border: 1px solid #ccc; padding: 3px 6px; text-align: left; vertical-align: top; }
table.runs td { white-space: nowrap; } table.runs td.why, table.runs td.long { white-space: normal; }
td.why { min-width: 14em; max-width: 28em; overflow-wrap: anywhere; } td.long { max-width: 24em; }
h3 { margin: 1.2em 0 0.2em; font-size: 15px; } p.shared { margin: 0 0 0.4em; }
tr.pass td.verdict { background: #d8f5d8; } tr.fail td.verdict { background: #f8d0d0; }
tr.notrun td.verdict { background: #eee; }
.grid { display: flex; flex-wrap: wrap; gap: 8px; }
.grid figure { margin: 0; } .grid figcaption { font-size: 11px; max-width: 280px; word-break: break-all; }
.small { font-size: 11px; color: #555; }
"""


def write_html(campaign: Campaign, rows: Sequence[Row], runs_dir: Path, path: Path, plots: bool = True) -> None:
    """report.html; plots=False (`campaign --no-plots`) leaves out the figures, the most of its cost."""
    total = totals(rows)
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>campaign {html.escape(campaign.name)}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>campaign {html.escape(campaign.name)}</h1>",
             f"<p>{html.escape(campaign.description)}</p>" if campaign.description else "",
             f"<p class='small'>{html.escape(campaign.source)} &middot; system {html.escape(campaign.system)} "
             f"&middot; forklift-cosim {html.escape(package_version())} &middot; "
             f"{datetime.datetime.now().replace(microsecond=0).isoformat()}</p>",
             f"<p><b>{total['passed']}/{total['runs']} passed</b>; {total['failed_criteria']} missed a criterion, "
             f"{total['failed_runs']} failed to run, {total['not_run']} not run.</p>",
             "<h2>Runs</h2>", *(_group_table(group) for group in run_groups(rows))]
    if not plots:
        parts.append("<p class='small'>No figures: the campaign ran with --no-plots.</p></body></html>")
        path.write_text("".join(parts))
        return
    figure = metric_figure(rows)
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


