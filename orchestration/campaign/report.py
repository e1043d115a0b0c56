"""A campaign's reports, made from its runs and their records (metrics.json) alone, judged once
(judged.py): summary.csv, summary.json, junit.xml (the Ant/Jenkins JUnit shape CI tools read) and a
self-contained report.html (report_page.py).
"""

from __future__ import annotations

import csv
import datetime
import json
import math
import platform
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Sequence

from forklift_cosim.orchestration.campaign.expand import package_version
from forklift_cosim.orchestration.campaign.judged import (NOT_RUN, Row, failure_text, judged_rows,
                                                          metric_names, setting_names, totals)
from forklift_cosim.orchestration.campaign.report_page import write_html
from forklift_cosim.orchestration.campaign.results import Record
from forklift_cosim.orchestration.campaign.spec import Campaign, Run

_XML_INVALID = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def _strict(value: Any) -> Any:
    """JSON without NaN/Infinity (which strict parsers reject): non-finite floats as strings."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def write_csv(rows: Sequence[Row], path: Path) -> None:
    settings, metrics = setting_names(rows), metric_names(rows)
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["id", "scenario", "seed", "status", "passed", "failed_criteria", "error", "wall_time",
                         "sim_time", "hash", *settings, *metrics])
        for row in rows:
            writer.writerow([row["id"], row["scenario"], row["seed"], row["status"], row["passed"],
                             failure_text(row), (row["error"] or "").splitlines()[0] if row["error"] else "",
                             row["wall_time"], row["sim_time"], row["hash"],
                             *[row["settings"].get(k, "") for k in settings],
                             *[row["metrics"].get(m, "") for m in metrics]])


def write_json(campaign: Campaign, rows: Sequence[Row], path: Path) -> None:
    data = {"campaign": campaign.name, "description": campaign.description, "source": campaign.source,
            "system": campaign.system, "version": package_version(), "totals": totals(rows), "runs": rows}
    path.write_text(json.dumps(_strict(data), indent=2, allow_nan=False, default=str))


# --- JUnit ----------------------------------------------------------------------------------------

def _xml_text(text: Any) -> str:
    return _XML_INVALID.sub("", _ANSI.sub("", str(text)))


def _seconds(value: Any) -> str:
    return f"{max(0.0, float(value or 0.0)):.3f}"


def write_junit(campaign: Campaign, rows: Sequence[Row], path: Path) -> None:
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


def write_reports(campaign: Campaign, runs: Sequence[Run], records: dict[str, Record], out_dir: Path,
                  html_report: bool = True, plots: bool = True) -> list[Path]:
    """Write summary.csv, summary.json, junit.xml and report.html (its figures unless not plots) into
    out_dir; their paths."""
    rows = judged_rows(runs, records)
    paths = [out_dir / "summary.csv", out_dir / "summary.json", out_dir / "junit.xml"]
    write_csv(rows, paths[0])
    write_json(campaign, rows, paths[1])
    write_junit(campaign, rows, paths[2])
    if html_report:
        paths.append(out_dir / "report.html")
        write_html(campaign, rows, out_dir / "runs", paths[3], plots)
    return paths
