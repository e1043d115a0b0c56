"""The shipped smoke campaign through the CLI, as CI runs it."""

from __future__ import annotations

import json
from pathlib import Path

from forklift_cosim.orchestration.cli.main import main

SMOKE = Path(__file__).resolve().parents[2] / "campaigns" / "smoke.toml"


def test_smoke_campaign_passes_and_writes_every_report(tmp_path, fmu_dir):
    out = tmp_path / "smoke"
    assert main(["campaign", str(SMOKE), "--out", str(out), "--workers", "2", "--fmu-dir", str(fmu_dir)]) == 0
    for name in ("summary.csv", "summary.json", "junit.xml", "report.html"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    runs = summary["runs"] if isinstance(summary, dict) else summary
    assert len(runs) >= 4
    for run_dir in (out / "runs").iterdir():
        assert (run_dir / "trace.mcap").exists() and (run_dir / "metrics.json").exists()
