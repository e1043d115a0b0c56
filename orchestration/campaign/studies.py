"""Studies: the article's claims reproduced as campaigns, judged on one HTML page (issue 8).

Each claim is one campaign file campaigns/studies/<key>.toml holding one scenario named <key>;
campaigns/studies/all.toml is those scenarios in one campaign (made by `combine`, checked by a
unit test). The study is split as a pipeline, each part apart from the next:

    claims.py           the claims as data (sentence, section, mechanism, falsifier, analysis)
    analyses_*.py       one pure function per claim: its runs -> a Finding (verdict, table, figure data)
    figures.py          a Finding's figure data drawn into a PNG
    studies.py          this page: studies.html from a campaign's outputs alone (results.read_results)

    forklift-cosim studies --fmu-dir build/fmus
    forklift-cosim studies --report-only --out DIR

The first runs the campaign (runner.run_campaign) and then writes DIR/studies.html; the second
only writes the page from a finished campaign's DIR.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

from forklift_cosim.orchestration.campaign.analysis import Finding, verdict_word
from forklift_cosim.orchestration.campaign.claims import (ALL_FILE, CAMPAIGN_CLAIMS, CLAIMS, CLAIMS_BY_KEY,
                                                          STUDIES_DIR, Claim, claim_files, combine,
                                                          scenario_descriptions, study_file)
from forklift_cosim.orchestration.campaign.figures import png
from forklift_cosim.orchestration.campaign.results import SUMMARY_FILE, RunRecord, read_results
from forklift_cosim.orchestration.engine.errors import BadInput
from forklift_cosim.orchestration.campaign.spec import campaign_file as shipped_campaign
from forklift_cosim.orchestration.campaign.spec import default_out, load_campaign

__all__ = ["ALL_FILE", "CAMPAIGN_CLAIMS", "CLAIMS", "CLAIMS_BY_KEY", "STUDIES_DIR", "campaign_findings",
           "campaign_outputs", "claim_files", "combine", "study_file", "study_findings", "write_if_study",
           "write_studies"]

Judged = tuple[Claim, list[RunRecord], Finding]


def _analysed(claim: Claim, runs: list[RunRecord]) -> Finding:
    try:
        return claim.analyse(runs)
    except (OSError, KeyError, ValueError, ArithmeticError, IndexError) as error:  # a trace unreadable,
        # without a signal, or too short for the analysis
        return Finding(None, f"not judged: {type(error).__name__}: {error}", [], [])


def study_findings(results: list[RunRecord]) -> list[Judged]:
    """Each claim with runs in the results, analysed."""
    found: list[Judged] = []
    for claim in CLAIMS:
        runs = [r for r in results if r.scenario == claim.key]
        if runs:
            found.append((claim, runs, _analysed(claim, runs)))
    return found


def campaign_outputs() -> dict[str, Path]:
    """Where each claim of CAMPAIGN_CLAIMS finds its campaign's output by default: that campaign's own
    default output (its file's `out`, else runs/campaigns/<name>, from the working directory)."""
    return {claim.key: default_out(load_campaign(shipped_campaign(str(claim.campaign))))
            for claim in CAMPAIGN_CLAIMS}


def campaign_findings(outputs: dict[str, Path]) -> list[Judged]:
    """Each claim of CAMPAIGN_CLAIMS judged on every run of its campaign's output (outputs[key]); a
    claim whose campaign has not written one is inconclusive, saying how to run it."""
    found: list[Judged] = []
    for claim in CAMPAIGN_CLAIMS:
        out = outputs.get(claim.key)
        if out is None or not (Path(out) / SUMMARY_FILE).is_file():
            finding = Finding(None, f"not run: no {SUMMARY_FILE} in {out}; `forklift-cosim campaign {claim.campaign} "
                                    f"--out {out}` runs it", [], [])
            found.append((claim, [], finding))
            continue
        try:
            runs = read_results(Path(out))
        except BadInput as error:  # a summary.json being written, or not one of ours: the reader says which
            found.append((claim, [], Finding(None, f"not judged: {error}", [], [])))
            continue
        found.append((claim, runs, _analysed(claim, runs)))
    return found


# --- the page -------------------------------------------------------------------------------------

STYLE = ("body{font-family:sans-serif;max-width:60em;margin:auto}table{border-collapse:collapse}"
         "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}.held{color:#070}.contradicted{color:#b00}"
         ".inconclusive{color:#a60}section{border-top:1px solid #999;margin-top:1.5em}")


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.4g}"
    return html.escape(str(value))


def _table(finding: Finding) -> str:
    if not finding.columns:
        return ""
    return ("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in finding.columns) + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>" for row in finding.rows)
            + "</table>")


def _section(claim: Claim, runs: list[RunRecord], finding: Finding, description: str, plots: bool) -> str:
    verdict = verdict_word(finding.held)
    figure = (f"<img alt='{claim.key}' src='data:image/png;base64,{base64.b64encode(png(finding.plot)).decode()}'>"
              if finding.plot is not None and plots else "")
    settings = sorted({k for r in runs for k in r.settings if k not in ("scenario", "seed", "repeat")})
    return (f"<section id='{claim.key}'><h2>{claim.key} ({claim.section})</h2>"
            f"<p><b>Claim.</b> {html.escape(claim.sentence)}</p>"
            f"<p><b>Setup.</b> {html.escape(description)}. {len(runs)} runs; settings: "
            f"{html.escape(', '.join(settings))}.</p>"
            + (f"<p><b>Mechanism.</b> {html.escape(claim.mechanism)}</p>" if claim.mechanism else "")
            + f"{figure}{_table(finding)}"
            f"<p><b>Measured and verdict: <span class='{verdict}'>{verdict}</span>.</b> "
            f"{html.escape(finding.verdict.removeprefix(f'{verdict}. '))}</p>"  # the word is said once
            + (f"<p><b>Would falsify it.</b> {html.escape(claim.falsified_if)}</p>" if claim.falsified_if else "")
            + "</section>")


def write_studies(out_dir: Path, campaign_file: Path | None = None, outputs: dict[str, Path] | None = None,
                  plots: bool = True) -> Path:
    """DIR/studies.html from the campaign output in DIR (the campaign file gives the setups), with the
    claims of CAMPAIGN_CLAIMS judged on their campaigns' outputs (`outputs`: key -> DIR; by default
    campaign_outputs()); without the claims' figures when not plots."""
    out_dir = Path(out_dir)
    descriptions = scenario_descriptions(campaign_file) if campaign_file else {}
    for claim in CAMPAIGN_CLAIMS:
        description = load_campaign(shipped_campaign(str(claim.campaign))).description
        descriptions[claim.key] = f"campaign {claim.campaign}: {description}"
    judged = study_findings(read_results(out_dir))
    judged += campaign_findings(campaign_outputs() if outputs is None else outputs)
    sections, summary_rows = [], []
    for claim, runs, finding in judged:
        verdict = verdict_word(finding.held)
        summary_rows.append(f"<tr><td><a href='#{claim.key}'>{claim.key}</a></td><td>{claim.section}</td>"
                            f"<td class='{verdict}'>{verdict}</td></tr>")
        sections.append(_section(claim, runs, finding, descriptions.get(claim.key, ""), plots))
    page = (
        "<!doctype html><html><head><meta charset='utf-8'><title>forklift-cosim: the article's claims</title>"
        f"<style>{STYLE}</style></head><body>"
        "<h1>The article's claims, reproduced</h1>"
        f"<p>From {html.escape(str(out_dir))}. Each section: the claim, the setup, the figure, the numbers "
        "and whether the claim held in this co-simulation.</p>"
        "<table><tr><th>claim</th><th>article</th><th>verdict</th></tr>" + "".join(summary_rows) + "</table>"
        + "".join(sections) + "</body></html>")
    path = out_dir / "studies.html"
    path.write_text(page)
    return path


def write_if_study(campaign_file: str | Path, out_dir: Path, outputs: dict[str, Path] | None = None,
                   plots: bool = True) -> list[Path]:
    """The hook for runner.run_campaign: [DIR/studies.html] when the campaign holds a study
    scenario (one named after a claim), else []."""
    names = scenario_descriptions(Path(campaign_file))
    return [write_studies(Path(out_dir), Path(campaign_file), outputs, plots)] if set(names) & set(CLAIMS_BY_KEY) \
        else []
