"""Campaigns run through FMI: failing and crashing runs are recorded and the campaign goes on,
an interrupted campaign resumes with nothing lost or run twice, local processes and a Dask
LocalCluster give bit-identical metrics, and the reports are complete and valid.

Runs are short (0.3-0.5 s simulated: a worker's start, the FMUs' instantiation and a trace are most of
their cost) and no test waits on a timer to find a run under way: each watches the files the runs write."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import threading
import time
from pathlib import Path

import pytest

from forklift_cosim.orchestration import campaign as cp
from forklift_cosim.orchestration.campaign.supervisor import live_workers
from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.engine.exit_codes import ExitCode

JUNIT_XSD = Path(__file__).resolve().parents[1] / "data" / "junit" / "junit.xsd"
CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"

FAILURES = """
[campaign]
name = "failures"
criteria = ['status == "ok"', "max_lateral_error < 0.05"]

[defaults]
stop_time = 0.5
path = "s_curve"

[[scenarios]]
name = "cases"
[[scenarios.list]]
name = "nominal"
[[scenarios.list]]
name = "bad_steer"  # within the variable's min/max, refused by the FMU at initialization
set = { "plant.steer_angle_max" = 1.5 }
[[scenarios.list]]
name = "bad_mass"
set = { "plant.mass_empty" = 0.0 }

[[scenarios]]
name = "missed"  # runs fine, but 0.5 s are not enough to finish half the path
criteria = ["final_progress > 0.5"]
"""

THREE = """
[campaign]
name = "three"
[defaults]
stop_time = 0.3
path = "straight"
[[scenarios]]
name = "p"
grid = { payload = [0.0, 500.0, 1000.0] }
"""

# A run long enough (5 s simulated) to be surely running when the test kills it, then a short one.
CRASH = """
[campaign]
name = "crash"
[defaults]
stop_time = 0.3
path = "straight"
[[scenarios]]
name = "c"
list = [{ name = "long", stop_time = 5.0 }, { name = "after" }]
"""


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def run(path: Path, out: Path, fmu_dir: Path, *args: str) -> int:
    return main(["campaign", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir), *args])


def metrics_files(out: Path) -> dict[str, tuple[int, bytes]]:
    return {p.parent.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "runs").glob("*/metrics.json")}


def test_failing_runs_are_recorded_and_the_campaign_goes_on(tmp_path, fmu_dir, capsys):
    etree = pytest.importorskip("lxml.etree")
    source = write(tmp_path, FAILURES)
    out = tmp_path / "out"
    assert run(source, out, fmu_dir, "--workers", "2") == 1
    records = {name: json.loads(data) for name, (_, data) in metrics_files(out).items()}
    assert set(records) == {"cases-nominal", "missed", "cases-bad_steer", "cases-bad_mass"}
    assert records["cases-nominal"]["status"] == "ok"
    assert records["cases-bad_steer"]["status"] == "failed"
    assert "steer_angle_max" in records["cases-bad_steer"]["error"]
    assert records["cases-bad_mass"]["status"] == "failed" and "mass_empty" in records["cases-bad_mass"]["error"]
    assert all(len(r["hash"]) == 64 for r in records.values())
    stdout = capsys.readouterr().out
    assert "1/4 passed" in stdout and "FAIL missed: final_progress > 0.5: final_progress = 0.0" in stdout

    schema = etree.XMLSchema(etree.parse(str(JUNIT_XSD)))
    junit = etree.parse(str(out / "junit.xml"))
    assert schema.validate(junit), schema.error_log
    suite = junit.getroot()[0]
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("4", "1", "2")
    assert "final_progress > 0.5" in suite.find("testcase[@name='missed']/failure").get("message")
    summary = json.loads((out / "summary.json").read_text())
    assert [r["passed"] for r in summary["runs"]] == [True, False, False, False]
    assert [r["status"] for r in summary["runs"]] == ["ok", "failed", "failed", "ok"]
    html = (out / "report.html").read_text()
    # one figure of the metrics, a panel for each metric two runs have, and the trajectories of the two runs with traces
    assert html.count("data:image/png;base64,") == 3
    def numeric(record):
        return {m for m, v in record["metrics"].items() if type(v) in (int, float) and math.isfinite(v)}
    panels = re.search(r"<img alt='metrics: ([^']*)'", html).group(1).split(", ")
    assert set(panels) == numeric(records["cases-nominal"]) & numeric(records["missed"]) and len(panels) > 10
    from forklift_cosim.orchestration.forklift.metrics import metric_of

    assert [name for name in records["cases-nominal"]["metrics"] if metric_of(name) is None] == []  # one table
    assert "cases-bad_mass: failed (no trace)" in html
    assert (out / "runs" / "cases-nominal" / "trace.mcap").stat().st_size > 0


def partial_trace_writer(run_dir: Path, deadline: float) -> int | None:
    """The pid of the worker writing run_dir's trace (its `trace.mcap.<pid>.partial`), once it writes it."""
    while time.monotonic() < deadline:
        for partial in run_dir.glob("trace.mcap.*.partial"):
            return int(partial.name.split(".")[-2])
        time.sleep(0.02)
    return None


def test_a_crashing_worker_costs_only_its_run(tmp_path, fmu_dir):
    source = write(tmp_path, CRASH)
    out = tmp_path / "out"

    def crash_the_long_run():  # a segfault in native FMU code, as the campaign sees it
        # once the worker writes its trace it is running the FMUs, with faulthandler enabled
        pid = partial_trace_writer(out / "runs" / "c-long", time.monotonic() + 60)
        if pid is not None and pid in live_workers:
            os.kill(pid, signal.SIGSEGV)

    threading.Thread(target=crash_the_long_run, daemon=True).start()
    assert run(source, out, fmu_dir, "--workers", "1", "--no-plots") == 1
    files = metrics_files(out)
    records = {name: json.loads(data) for name, (_, data) in files.items()}
    assert {name: r["status"] for name, r in records.items()} == {"c-long": "crashed", "c-after": "ok"}
    assert files["c-after"][0] > files["c-long"][0]  # one worker: the next run ran after the crash
    error = records["c-long"]["error"]
    assert "killed by SIGSEGV" in error and "Segmentation fault" in error  # faulthandler's


def test_a_launcher_started_from_a_thread_outlives_it_and_a_run_it_loses_is_recorded(tmp_path, fmu_dir):
    # One launcher for both halves (each start costs about 1 s of CPU). PR_SET_PDEATHSIG would end
    # it with the thread that started it; another thread's campaign may share it. Then killed while
    # its forked worker runs: that run is recorded as lost, and the next starts a process of its own.
    from forklift_cosim.orchestration.campaign.supervisor import start_launcher
    from forklift_cosim.orchestration.campaign.supervisor import execute_run, worker_environment

    campaign, runs = cp.prepare(write(tmp_path, CRASH), fmu_dir=fmu_dir, warn=pytest.fail, build=False)
    long, after = cp.make_tasks(campaign, runs, tmp_path / "runs", fmu_dir)
    started = []
    thread = threading.Thread(target=lambda: started.append(start_launcher(worker_environment())))
    thread.start()
    thread.join()
    launcher = started[0]
    assert launcher is not None

    def kill_the_launcher():  # once the forked worker runs the FMUs
        if partial_trace_writer(Path(long.run_dir), time.monotonic() + 60) is not None:
            launcher.process.kill()

    try:
        time.sleep(0.3)  # a death signal would have come by now
        assert launcher.process.poll() is None
        threading.Thread(target=kill_the_launcher, daemon=True).start()
        lost = execute_run(long, launcher)
        record = execute_run(after, launcher)
    finally:
        launcher.close()
    assert launcher.started == 1  # the long run's worker: forked by the launcher the thread started
    assert lost["status"] == "crashed" and "launcher process ended" in lost["error"], lost["error"]
    assert record["status"] == "ok"  # the second: a `python -c` process (started is still 1)


def test_no_run_starts_once_the_campaign_is_stopping(tmp_path, fmu_dir):
    from forklift_cosim.orchestration.campaign import supervisor

    campaign, runs = cp.prepare(write(tmp_path, CRASH), fmu_dir=fmu_dir, warn=pytest.fail, build=False)
    _, after = cp.make_tasks(campaign, runs, tmp_path / "runs", fmu_dir)
    supervisor.campaign_stopping.set()
    try:
        assert supervisor.execute_run(after) is None
    finally:
        supervisor.campaign_stopping.clear()
    assert not (Path(after.run_dir) / "worker.log").exists()  # no worker was started


def test_a_run_over_its_timeout_is_killed_and_recorded(tmp_path, fmu_dir):
    # 60 s simulated: surely longer than the 0.3 s timeout (a 0.3 s run finished within it on a quiet machine).
    source = write(tmp_path, THREE.replace('name = "three"', 'name = "three"\ntimeout = 0.3').replace(
        "grid = { payload = [0.0, 500.0, 1000.0] }", "").replace("stop_time = 0.3", "stop_time = 60.0"))
    out = tmp_path / "out"
    assert run(source, out, fmu_dir, "--no-plots") == 1
    record = json.loads((out / "runs" / "p" / "metrics.json").read_text())
    assert record["status"] == "failed" and "timed out after 0.3 s" in record["error"]


def test_resume_after_a_filtered_run_runs_exactly_the_missing_ones(tmp_path, fmu_dir, capsys, monkeypatch):
    # --no-plots: four campaigns' figures would be most of this test's CPU, and it reads none of them
    # (test_failing_runs_are_recorded_and_the_campaign_goes_on reads a report's figures)
    source = write(tmp_path, THREE)
    out = tmp_path / "out"
    assert run(source, out, fmu_dir, "--filter", "payload=500", "--no-plots") == 0
    first = metrics_files(out)
    assert set(first) == {"p-payload=500"}
    assert run(source, out, fmu_dir, "--resume", "--workers", "2", "--no-plots") == 0
    assert "3 runs, 1 already done, 2 to run" in capsys.readouterr().err
    second = metrics_files(out)
    assert set(second) == {"p-payload=0", "p-payload=500", "p-payload=1000"}
    assert second["p-payload=500"] == first["p-payload=500"]  # untouched: same mtime, same bytes
    assert run(source, out, fmu_dir, "--resume", "--no-plots") == 0
    assert "3 runs, 3 already done, 0 to run" in capsys.readouterr().err
    assert metrics_files(out) == second
    summary = json.loads((out / "summary.json").read_text())
    assert summary["totals"]["passed"] == 3
    html = (out / "report.html").read_text()  # --no-plots: the runs table, no figure
    assert all(f"title='{run_id}'" in html for run_id in second) and "data:image/png" not in html
    # a changed run (new hash) is run again on resume; the others are kept
    assert run(write(tmp_path, THREE.replace("1000.0", "1200.0")), out, fmu_dir, "--resume", "--no-plots") == 0
    assert "3 runs, 2 already done, 1 to run" in capsys.readouterr().err
    # the launcher that forked these runs' workers is kept for the next campaign, the next test's too:
    # pytest names each test in the environment, a Python FMU run in-process adds to sys.path, and a
    # launcher per test cost about 1 s of CPU each
    from forklift_cosim.orchestration.campaign.supervisor import shared_launcher, worker_environment

    launcher = shared_launcher(worker_environment(), fmu_dir)
    monkeypatch.setenv("PYTEST_CURRENT_TEST", "another test")
    monkeypatch.syspath_prepend(str(tmp_path / "an FMU's resources"))
    assert launcher is not None and shared_launcher(worker_environment(), fmu_dir) is launcher


def test_a_killed_campaign_keeps_its_completed_runs_and_resumes(tmp_path, fmu_dir, capsys):
    # SIGTERM to the process running the campaign, as `kill` sends it to the command line's: this
    # one, through the same main() (a `python -c` campaign cost a second interpreter and launcher,
    # 2-3 s of CPU, for the same handlers). A SIGTERM that the command's handlers do not take lands in `stray`.
    source = write(tmp_path, THREE)
    out = tmp_path / "out"
    stray = []
    finished = threading.Event()

    def kill_during_the_second_run():
        # Safety net only, never waited out when all goes well: at a load of 25 on this 2-core
        # machine a campaign took over 60 s to finish its first run.
        deadline = time.monotonic() + 600
        while not finished.is_set() and time.monotonic() < deadline:
            # one run done and the next under way (writing its trace): then the kill
            if list((out / "runs").glob("*/metrics.json")) and list((out / "runs").glob("*/trace.mcap.*.partial")):
                os.kill(os.getpid(), signal.SIGTERM)
                return
            time.sleep(0.02)

    previous = signal.signal(signal.SIGTERM, lambda signum, frame: stray.append(signum))
    killer = threading.Thread(target=kill_during_the_second_run, daemon=True)
    killer.start()
    try:
        code = run(source, out, fmu_dir, "--workers", "1", "--no-plots")
    finally:
        finished.set()
        killer.join()
        signal.signal(signal.SIGTERM, previous)
    stderr = capsys.readouterr().err
    assert code == ExitCode.INTERRUPTED and not stray, stderr
    assert "--resume runs the rest" in stderr
    kept = metrics_files(out)
    assert 1 <= len(kept) < 3
    for name, (_, data) in kept.items():
        assert json.loads(data)["status"] == "ok"
    assert run(source, out, fmu_dir, "--resume", "--no-plots") == 0
    after = metrics_files(out)
    assert len(after) == 3
    assert {name: after[name] for name in kept} == kept


@pytest.mark.slow  # a Dask LocalCluster's scheduler and worker processes: 14 s of CPU, the most of any default test
def test_local_processes_and_a_dask_local_cluster_give_identical_metrics(tmp_path, fmu_dir):
    pytest.importorskip("distributed")
    # measurement noise drawn from the plant's seed: the two repeats differ, each executor agrees
    source = write(tmp_path, """
[campaign]
name = "executors"
repeats = 2
seed = 3
[defaults]
stop_time = 0.3
path = "s_curve"
set = { "plant.position_noise_std" = 0.01, "plant.yaw_noise_std" = 0.005 }
""")
    assert run(source, tmp_path / "local", fmu_dir, "--workers", "2") == 0
    assert run(source, tmp_path / "dask", fmu_dir, "--dask", "local", "--workers", "1") == 0  # one Dask worker process
    local = {n: json.loads(d)["metrics"] for n, (_, d) in metrics_files(tmp_path / "local").items()}
    dask = {n: json.loads(d)["metrics"] for n, (_, d) in metrics_files(tmp_path / "dask").items()}
    assert set(local) == {"executors-seed=3", "executors-seed=4"}
    assert local == dask
    assert local["executors-seed=3"]["rms_lateral_error"] != local["executors-seed=4"]["rms_lateral_error"]


def test_the_shipped_campaigns_resolve_against_the_fmus(fmu_dir):
    for name in ("smoke", "loads_and_slopes", "rates"):
        _, runs = cp.prepare(CAMPAIGNS / f"{name}.toml", fmu_dir=fmu_dir, warn=pytest.fail, build=False)
        assert runs
