"""The FMI Compliance Checker (fmuCheck) on every FMU, in an empty environment (tools/fmucheck.py), and the
tools' own judgement of a run (tools/fmucheck.py, tools/exit_proofs.py) on fake checkers that misbehave.

fmuCheck is not shipped here: build it from its public sources (docs/fmi-conformance.md, "FMI Compliance Checker") and set
FORKLIFT_COSIM_FMUCHECK to the binary to run the slow test; without it that test skips, saying so.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description

TOOLS = Path(__file__).resolve().parents[2] / "tools"
FMUCHECK = os.environ.get("FORKLIFT_COSIM_FMUCHECK")
CLEAN_LOG = """[INFO][FMUCHK] Simulation finished successfully at time 1
FMU check summary:
FMU reported:
\t0 warning(s) and error(s)
Checker reported:
\t{warnings} Warning(s)
\t0 Error(s)
"""


def tool(*args: str, timeout: float = 1800) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_every_fmu_passes_the_fmi_compliance_checker_with_no_environment(request):
    if not FMUCHECK:
        pytest.skip("FORKLIFT_COSIM_FMUCHECK is not set: build fmuCheck from its public sources "
                    "(docs/fmi-conformance.md) and set it to the binary's path to run this test")
    assert os.access(FMUCHECK, os.X_OK), f"FORKLIFT_COSIM_FMUCHECK={FMUCHECK} is not an executable file"
    fmu_dir = request.getfixturevalue("fmu_dir")  # built only when the test runs
    done = tool(str(TOOLS / "fmucheck.py"), FMUCHECK, "--fmu-dir", str(fmu_dir))
    results = json.loads(done.stdout)
    models = {read_model_description(str(fmu)).modelName for fmu in fmu_dir.glob("*.fmu")}
    assert {r["fmu"] for r in results} == models and len(models) == 8
    for r in results:
        assert r["exit"] == "exit 0", r
        assert (r["checker_warnings"], r["checker_errors"], r["fmu_warnings_and_errors"]) == (0, 0, 0), r
        assert r["messages"] == [] and r["simulation_completed"], r
        assert r["last_row_at_stop_time"] and r["csv_rows"] == 501, r  # fmuCheck's 500 steps and t = 0
    assert done.returncode == 0, done.stderr


def fake_checker(path: Path, body: str) -> Path:
    """A stand-in for fmuCheck: a Python script (absolute interpreter path: it runs under an empty
    environment) that takes fmuCheck's -e LOG and -o CSV options and then runs `body`."""
    path.write_text(f"#!{sys.executable}\n" + """
import os, sys
args = sys.argv[1:]
log, csv = args[args.index("-e") + 1], args[args.index("-o") + 1]
def write(log_text, rows):
    open(log, "w").write(log_text)
    open(csv, "w").write('"time","y"\\n' + "".join(f"{t!r},0\\n" for t in rows))
""" + body)
    path.chmod(0o755)
    return path


@pytest.fixture
def one_fmu(fmu_dir, tmp_path) -> Path:
    directory = tmp_path / "fmus"
    directory.mkdir()
    (directory / "PID.fmu").symlink_to(fmu_dir / "PID.fmu")
    return directory


@pytest.mark.parametrize("body, finding", [
    # Clean only in an empty environment (Python itself may add LC_CTYPE): the tool passes none.
    (f"write({CLEAN_LOG.format(warnings=0)!r} if not set(os.environ) - {{'LC_CTYPE'}} else repr(os.environ), "
     "[0.0, 0.5, 1.0])", None),
    (f"write({CLEAN_LOG.format(warnings=2)!r}, [0.0, 0.5, 1.0])", ("checker_warnings", 2)),
    (f"write({CLEAN_LOG.format(warnings=0)!r}, [0.0, 0.5])", ("last_row_at_stop_time", False)),
    (f"write({CLEAN_LOG.format(warnings=0)!r}, [0.0, 0.5, 1.0]); os.abort()", ("exit", "SIGABRT")),
    ("write('[FATAL][FMUCHK] Could not load the FMU binary', [])",
     ("simulation_completed", False)),
], ids=["clean", "warnings", "last-row-missing", "abort-at-exit", "no-simulation"])
def test_fmucheck_tool_reports_each_finding(tmp_path, one_fmu, body, finding):
    checker = fake_checker(tmp_path / "fmuCheck", body)
    done = tool(str(TOOLS / "fmucheck.py"), str(checker), "--fmu-dir", str(one_fmu), timeout=60)
    [result] = json.loads(done.stdout)
    assert result["fmu"] == "PID"
    if finding is None:
        assert done.returncode == 0 and result["exit"] == "exit 0" and result["last_row_at_stop_time"]
        assert (result["checker_warnings"], result["checker_errors"], result["fmu_warnings_and_errors"]) == (0, 0, 0)
    else:
        key, value = finding
        assert result[key] == value and done.returncode == 1, result


def test_exit_proofs_counts_abnormal_exits_and_the_signals_seen(tmp_path, one_fmu):
    checker = fake_checker(tmp_path / "fmuCheck",
                           f"write({CLEAN_LOG.format(warnings=0)!r}, [0.0, 1.0]); os.abort()")
    done = tool(str(TOOLS / "exit_proofs.py"), "fmucheck", "--runs", "3", "--fmucheck", str(checker),
                "--fmu-dir", str(one_fmu), timeout=120)
    report = json.loads(done.stdout)
    assert (report["processes"], report["normal"], report["abnormal"]) == (3, 0, 3)
    assert report["signals"] == {"SIGABRT": 3} and report["exits"] == {"SIGABRT": 3}
    assert done.returncode == 1 and len(report["failures"]) == 3
