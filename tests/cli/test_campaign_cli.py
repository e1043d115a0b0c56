"""The shipped smoke campaign through the CLI, found by its name as package data.

Its s_curve half (one round of 2 runs on 2 workers, the harder path with both payloads) keeps
the suite fast; `make test-all` runs the whole campaign (test below, slow)."""

from __future__ import annotations

import json

import pytest

from forklift_cosim.orchestration.cli.commands import main


# Slow, both: the shipped smoke campaign end to end costs 8.5 s of CPU filtered to two runs (measured,
# tools/suite_profile.py); the campaign command, its runs and every report are in test_campaign_runs.py.
@pytest.mark.slow
@pytest.mark.parametrize("filters, count", [(["--filter", "path=s_curve"], 2), ([], 4)])
def test_smoke_campaign_passes_and_writes_every_report(tmp_path, fmu_dir, filters, count):
    out = tmp_path / "smoke"
    assert main(["campaign", "smoke", *filters, "--out", str(out), "--workers", "2", "--fmu-dir", str(fmu_dir)]) == 0
    reports = out / "filtered" if filters else out  # a filtered run never overwrites the full summary
    for name in ("summary.csv", "summary.json", "junit.xml", "report.html"):
        assert (reports / name).stat().st_size > 0, name
    summary = json.loads((reports / "summary.json").read_text())
    runs = summary["runs"] if isinstance(summary, dict) else summary
    assert len(runs) == count
    for run_dir in (out / "runs").iterdir():
        assert (run_dir / "trace.mcap").exists() and (run_dir / "metrics.json").exists()
