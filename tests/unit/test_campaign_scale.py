"""Campaigns at scale (issue 27): expansion does per tracker or per structure what it used to do
per run (and hashes alike), shows progress, caps the workers at what the machine holds, and
finds its FMUs in the same folder from wherever it is run; `--list` builds nothing."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pytest

from forklift_cosim.orchestration import campaign as cp
from forklift_cosim.orchestration.campaign.capacity import (WORKER_MEMORY_BYTES, Capacity, machine_capacity,
                                                            worker_count)
from forklift_cosim.orchestration.campaign.executors import ExpansionProgress
from forklift_cosim.orchestration.campaign.expand import check_runs, describe, run_hash
from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.campaign.spec import campaign_file
from forklift_cosim.orchestration.engine import execution
from forklift_cosim.orchestration.engine.errors import BadInput
from forklift_cosim.orchestration.forklift.app import load_system
from fake_fmus import fake_variables
from test_campaign import parse

# Settings of every kind a run point can carry: tracker swaps, rates, seeds, grade, zip, cases, events.
VARIED = """
[defaults]
stop_time = 3.0
grade = 2.0
set = {'steer_pid.kp' = 1.5}
[[scenarios]]
name = "a"
repeats = 2
seed = 3
grid = {tracker = ["lqr", "mppi"], payload = [0, 1500]}
rates = {tracker = 25}
[[scenarios]]
name = "b"
zip = {slope = [0.0, 0.05], x0 = [0.0, 1.0]}
events = [{time = 1.0, action = 'ramp', target = 'plant.slope', value = 0.05, duration = 1.0}]
[[scenarios.list]]
name = "fast"
set = {'plant.mass_empty' = 3000.0}
[[scenarios.list]]
name = "slow"
stop_time = 2.0
"""
# The hashes (first 16 digits) the per-run resolution gave these runs before Resolver (main 0b430e4):
# --resume compares them with the records of earlier campaigns, so Resolver must not change them. The last
# four (scenario b, the system's own tracker) changed with the system file itself, when the tracker's e_y cap
# (steer_share_max) left forklift.toml for PathLQR's default; the first eight swap the tracker and kept theirs.
VARIED_HASHES = ["d0c5c58f54019a57", "f36ad1d6655a0289", "c66c8b760cd0102c", "75b531a49215eb7b", "5b542a9023c8bf72",
                 "78d7564504bed1a4", "ca87977703f94ba0", "0f671b3d420c0e67", "c0f729055a5aad69", "bb880cea6cb4e1f1",
                 "b9d6ec75b29f76d5", "88479135d636ff03"]


@pytest.fixture(scope="module")
def forklift():
    return load_system("forklift")


def varied_runs(forklift, variables=fake_variables):
    campaign = parse(VARIED)
    return cp.resolve_all(campaign, cp.expand(campaign), variables, forklift, "digest")


# --- expansion ---------------------------------------------------------------------------------

def test_the_hashes_are_those_of_the_per_run_resolution_and_of_the_declared_description(forklift):
    runs = varied_runs(forklift)
    assert [run.hash[:16] for run in runs] == VARIED_HASHES
    assert [run.hash for run in runs] == [run_hash(describe(run.system, run.point.seed, "digest")) for run in runs]


def test_a_value_coerced_once_is_not_taken_for_an_equal_one_of_another_sign(forklift):
    campaign = parse("[[scenarios]]\nname = 'n'\nx0 = -0.0\n[[scenarios]]\nname = 'p'\nx0 = 0.0")
    runs = cp.resolve_all(campaign, cp.expand(campaign), fake_variables, forklift)
    assert [run.hash for run in runs] == [run_hash(describe(run.system, run.point.seed)) for run in runs]
    assert runs[0].hash != runs[1].hash


def test_the_fmus_variables_are_looked_up_once_per_tracker_not_per_run(forklift):
    calls = []

    def counting(component, system):
        calls.append(component.name)
        return fake_variables(component, system)

    runs = varied_runs(forklift, counting)
    trackers = 3  # none, lqr, mppi
    assert len(runs) == 12 and len(calls) == trackers * len(forklift.components)  # per run: 10 times 12


def test_every_run_is_checked_with_one_execution_per_structure(forklift, monkeypatch):
    checked = []

    class Recorded:
        def __init__(self, system, fmu_dir):
            checked.append(system)
            self.warnings = [f"warning of {system.events!r}"]

    monkeypatch.setattr(execution, "Execution", Recorded)
    runs = varied_runs(forklift)
    warnings = []
    check_runs(runs, Path("."), warnings.append)
    structures = {(run.system.component("tracker").fmu, run.system.stop_time_ns, run.system.events) for run in runs}
    assert len(checked) == len(structures) == 4  # a: 8 runs of 2 trackers; b: 4 runs of 2 stop times
    assert sorted(warnings) == sorted({f"warning of {run.system.events!r}" for run in runs})  # each once


def test_a_structure_error_is_still_found_in_the_run_that_has_it(forklift, monkeypatch):
    class Refusing:
        def __init__(self, system, fmu_dir):
            self.warnings = []
            if system.stop_time_ns == 2_000_000_000:
                raise BadInput("stop time refused")

    monkeypatch.setattr(execution, "Execution", Refusing)
    with pytest.raises(BadInput, match=r"^run b-slow-slope=0: stop time refused$"):
        check_runs(varied_runs(forklift), Path("."), lambda message: None)


def test_expansion_progress_is_silent_when_quick_and_counts_when_slow():
    now = [0.0]
    quick, slow = io.StringIO(), io.StringIO()
    progress = ExpansionProgress(quick, clock=lambda: now[0])
    progress("resolved", 1000, 2000)
    progress("resolved", 2000, 2000)
    assert quick.getvalue() == ""
    progress = ExpansionProgress(slow, clock=lambda: now[0])
    for done in range(1000, 100_001, 1000):
        now[0] += 0.3
        progress("resolved", done, 100_000)
    lines = slow.getvalue().splitlines()
    assert 5 <= len(lines) <= 8  # a line every 5 s of 30, and the last
    assert lines[-1].startswith("preparing the campaign: resolved 100000/100000 runs")


def test_prepare_reports_both_phases_to_its_progress_once_a_thousand_runs_and_at_the_end(fmu_dir, tmp_path):
    payloads = ", ".join(str(p) for p in range(2000))
    (tmp_path / "c.toml").write_text(f"[defaults]\nstop_time = 0.5\n[[scenarios]]\nname = 's'\n"
                                     f"grid = {{payload = [{payloads}]}}\n")
    seen = []
    cp.prepare(tmp_path / "c.toml", fmu_dir=fmu_dir, build=False, progress=lambda *told: seen.append(told))
    assert seen == [("resolved", 1000, 2000), ("resolved", 2000, 2000), ("checked", 1000, 2000),
                    ("checked", 2000, 2000)]


# --- workers -----------------------------------------------------------------------------------

def fake_machine(root: Path, *, meminfo_kb: int, cgroup: str, files: dict[str, str]) -> Path:
    (root / "proc/self").mkdir(parents=True)
    (root / "proc/meminfo").write_text(f"MemTotal: 99999999 kB\nMemAvailable: {meminfo_kb} kB\n")
    (root / "proc/self/cgroup").write_text(cgroup)
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_the_capacity_reads_cgroup_v2_limits(tmp_path):
    root = fake_machine(tmp_path, meminfo_kb=8 * 2**20, cgroup="0::/job\n",
                        files={"sys/fs/cgroup/job/cpu.max": "150000 100000\n",
                               "sys/fs/cgroup/job/memory.max": str(2**30) + "\n",
                               "sys/fs/cgroup/job/memory.current": str(2**29) + "\n"})
    capacity = machine_capacity(root)
    assert capacity.cpus == min(2, os.cpu_count() or 1) and capacity.memory_bytes == 2**29
    assert capacity.memory_limit == "cgroup memory limit"
    assert capacity.workers_in_memory == 2**29 // WORKER_MEMORY_BYTES


def test_the_capacity_reads_cgroup_v1_limits_and_ignores_no_limit(tmp_path):
    root = fake_machine(tmp_path, meminfo_kb=4 * 2**20, cgroup="4:memory:/a\n2:cpu,cpuacct:/a\n",
                        files={"sys/fs/cgroup/cpu/a/cpu.cfs_quota_us": "100000\n",
                               "sys/fs/cgroup/cpu/a/cpu.cfs_period_us": "100000\n",
                               "sys/fs/cgroup/memory/a/memory.limit_in_bytes": "9223372036854771712\n",
                               "sys/fs/cgroup/memory/a/memory.usage_in_bytes": "12345\n"})
    capacity = machine_capacity(root)
    assert (capacity.cpus, capacity.cpu_limit) == (1, "cgroup CPU quota 1") or os.cpu_count() == 1
    assert (capacity.memory_bytes, capacity.memory_limit) == (4 * 2**30, "available memory")


def test_a_request_beyond_the_cpus_or_the_memory_is_lowered_with_a_note():
    roomy = Capacity(2, "CPU affinity", 20 * 2**30, "available memory")
    workers, note = worker_count(1000, 20, roomy)
    assert workers == 2 and note.startswith("note: --workers 1000 lowered to 2: the campaign may use 2 CPU(s)")
    assert worker_count(2, 20, roomy) == (2, None)
    assert worker_count(None, 20, roomy) == (2, None)
    assert worker_count(1000, 1, roomy) == (1, None)  # fewer runs than CPUs: no idle workers, nothing to say
    tight = Capacity(8, "CPU affinity", 3 * WORKER_MEMORY_BYTES + 1, "cgroup memory limit")
    workers, note = worker_count(None, 20, tight)
    assert workers == 3 and "the default of 8 workers lowered to 3" in note and "room for 3 worker(s)" in note


def test_the_campaign_starts_no_more_workers_than_the_machine_holds(forklift, monkeypatch, tmp_path, capsys):
    from forklift_cosim.orchestration.campaign import runner

    text = "[[scenarios]]\nname = 's'\ngrid = {payload = [0, 100, 200, 300, 400]}"
    (tmp_path / "c.toml").write_text(text)
    campaign = parse(text)
    runs = cp.resolve_all(campaign, cp.expand(campaign), fake_variables, forklift)
    started = []
    monkeypatch.setattr(runner, "prepare", lambda *args, **kwargs: (campaign, runs))
    monkeypatch.setattr(runner, "machine_capacity", lambda: Capacity(2, "CPU affinity", 2**34, "available memory"))
    monkeypatch.setattr(runner, "run_local", lambda tasks, workers, on_done: started.append(workers))
    runner.run_campaign(tmp_path / "c.toml", out=tmp_path / "out", workers=1000, fmu_dir=tmp_path, report=False)
    assert started == [2]
    assert "note: --workers 1000 lowered to 2" in capsys.readouterr().err


# --- the FMU folder ----------------------------------------------------------------------------

def test_the_default_fmu_folder_is_the_same_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("FORKLIFT_COSIM_FMU_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    seen = set()
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        monkeypatch.chdir(tmp_path / folder)
        seen.add(execution.fmu_dir_default())
    (found,) = seen
    assert found.is_absolute() and found.is_relative_to(tmp_path / "cache" / "forklift-cosim")
    monkeypatch.setenv("FORKLIFT_COSIM_FMU_DIR", str(tmp_path / "mine"))
    assert execution.fmu_dir_default() == tmp_path / "mine"


def test_list_builds_nothing_and_lists_the_runs_without_hashes(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("FORKLIFT_COSIM_FMU_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    assert main(["campaign", "smoke", "--list"]) == 0
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 4 and all("  ------------  " in line for line in out.splitlines())
    assert "--list builds nothing" in err
    assert list(tmp_path.iterdir()) == []  # no ./build/fmus, no cache folder


def test_list_shows_the_hashes_the_campaign_records_when_the_fmus_are_built(fmu_dir, capsys):
    assert main(["campaign", "smoke", "--list", "--fmu-dir", str(fmu_dir)]) == 0
    listed = [line.split()[1] for line in capsys.readouterr().out.splitlines()]
    _, runs = cp.prepare(campaign_file("smoke"), fmu_dir=fmu_dir, build=False)
    assert listed == [run.hash[:12] for run in runs]


def test_build_writes_where_the_other_commands_look(fmu_dir, monkeypatch, capsys):
    monkeypatch.setenv("FORKLIFT_COSIM_FMU_DIR", str(fmu_dir))
    assert main(["build", "--if-stale"]) == 0
    assert f"FMUs in {fmu_dir} are up to date" in capsys.readouterr().out
