"""Running a campaign: prepare (load, expand, select, resolve, check), execute, judge, report."""

from __future__ import annotations

import atexit
import json
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any, Callable, Sequence, TextIO

Warn = Callable[[str], None]
Progress = Callable[[str, int, int], None]  # (phase, done, total)
SignalHandler = Any  # what signal.signal returns: a handler, SIG_DFL/SIG_IGN or None (None here too: not the main thread)

from forklift_cosim.orchestration.engine.exit_codes import ExitCode
from forklift_cosim.orchestration.forklift.roles import resolve_roles
from forklift_cosim.orchestration.engine.system import BadInput, SystemSpec
from forklift_cosim.orchestration.forklift.app import load_system

from forklift_cosim.orchestration.campaign.spec import (Campaign, RunPoint, Run, campaign_file, default_out, judge,
                                                        load_campaign)
from forklift_cosim.orchestration.campaign.expand import expand, select, fmu_variables, resolve_all, check_runs
from forklift_cosim.orchestration.campaign.protocol import RunTask
from forklift_cosim.orchestration.campaign.results import (FILTERED, RECORD_FILE, REPORT_FILES, TRACE_FILE, Record,
                                                           read_record)
from forklift_cosim.orchestration.campaign.executors import run_local, run_dask, CampaignProgress, ExpansionProgress
from forklift_cosim.orchestration.campaign.capacity import machine_capacity, worker_count

# --- the command ----------------------------------------------------------------------------------

def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def prepare(path: str | Path, *, fmu_dir: Path, filters: Sequence[str] = (), warn: Warn = _warn,
            build: bool = True, progress: Progress | None = None) -> tuple[Campaign, list[Run]]:
    """Load, expand, select and resolve a campaign's runs, checked against the FMUs.

    progress(phase, done, total): told while the runs are resolved and checked (ExpansionProgress)."""
    from forklift_cosim.orchestration.forklift.app import ensure_builtin_fmus

    campaign, points, systems = _points(path, filters, warn)
    if build:
        for system in systems:
            ensure_builtin_fmus(system, fmu_dir, log=lambda text: print(text, file=sys.stderr))
    return campaign, _resolved(campaign, points, systems[0], fmu_dir, warn, progress)


def _resolved(campaign: Campaign, points: Sequence[RunPoint], base: SystemSpec, fmu_dir: Path, warn: Warn,
              progress: Progress | None) -> list[Run]:
    digest = Path(fmu_dir) / "SOURCE_DIGEST"
    sources = digest.read_text().strip() if digest.exists() else ""
    runs = resolve_all(campaign, points, fmu_variables(fmu_dir), base, sources, progress)
    check_runs(runs, fmu_dir, warn, progress)
    return runs


def _points(path: str | Path, filters: Sequence[str], warn: Warn) -> tuple[Campaign, list[RunPoint], list[SystemSpec]]:
    """The campaign, its selected points, and its system (first) with each tracker they choose."""
    campaign = load_campaign(path, warn)
    points = select(expand(campaign), filters)
    if not points:
        raise BadInput(f"{path}: --filter {' '.join(filters)} selects no run")
    base = resolve_roles(load_system(campaign.system))
    trackers = {p.settings["tracker"].value if "tracker" in p.settings else None: p for p in points}
    return campaign, points, [base] + [with_tracker_of(base, point) for point in trackers.values()]


def with_tracker_of(base: SystemSpec, point: RunPoint) -> SystemSpec:
    from forklift_cosim.orchestration.forklift.app import with_tracker

    tracker = point.settings.get("tracker")
    if tracker is None:
        return with_tracker(base, None)
    try:
        return with_tracker(base, tracker.value)
    except BadInput as error:
        raise BadInput(f"{tracker.where}: {error}") from None


def run_campaign(path: str | Path, *, out: Path | None = None, workers: int | None = None, dask: str | None = None,
                 filters: Sequence[str] = (), resume: bool = False, fmu_dir: Path | None = None,
                 warn: Warn = _warn, progress_stream: TextIO | None = None, report: bool = True,
                 study_outputs: dict[str, Path] | None = None, plots: bool = True) -> int:
    """Run a campaign and write its reports; the exit code (0 all passed, 1 a run or criterion failed).

    plots=False: report.html and studies.html without their figures (`--no-plots`).
    study_outputs: for a study campaign's page, where the claims judged on campaigns of their own find
    those campaigns' outputs (studies.campaign_outputs() by default)."""
    from forklift_cosim.orchestration.campaign import report as campaign_report
    from forklift_cosim.orchestration.campaign import studies
    from forklift_cosim.orchestration.engine.execution import fmu_dir_default
    from forklift_cosim.orchestration.engine.simulators import FmuArchive

    fmu_dir = Path(fmu_dir if fmu_dir is not None else fmu_dir_default()).resolve()
    path = campaign_file(path)
    try:
        campaign, runs = prepare(path, fmu_dir=fmu_dir, filters=filters, warn=warn,
                                 progress=ExpansionProgress(progress_stream))
    finally:
        FmuArchive.clear_cache()
    from forklift_cosim.orchestration.engine.files import OutputLock, output_dir

    out_dir = output_dir(Path(out if out is not None else default_out(campaign)), "--out").resolve()
    lock = OutputLock(out_dir, "--out").acquire()  # a second campaign into this folder: "in use by process N"
    atexit.register(lock.release)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    # A filtered run reports on its selection only, so it writes beside the full summary, not over it.
    report_dir = out_dir / FILTERED if filters else out_dir
    for stale in REPORT_FILES:  # rewritten at the end; a
        (report_dir / stale).unlink(missing_ok=True)  # killed campaign must not leave an old one looking current
    records = _resumable(runs, runs_dir) if resume else {}
    todo = [run for run in runs if run.id not in records]
    if dask is None or dask == "local":  # a remote cluster has its own machines
        workers, note = worker_count(workers, len(todo), machine_capacity())
        if note:
            print(note, file=sys.stderr)
    else:
        workers = workers or 1  # unused: the cluster's own workers run the tasks
    print(f"campaign {campaign.name}: {len(runs)} runs, {len(records)} already done, {len(todo)} to run "
          f"on {'Dask ' + dask if dask else f'{workers} local worker(s)'}; output in {out_dir}", file=sys.stderr)
    by_id = {run.id: run for run in runs}
    progress = CampaignProgress(len(todo), progress_stream)

    def on_done(task: RunTask, record: Record) -> None:
        records[task.run_id] = record
        progress.update(task.run_id, record, judge(by_id[task.run_id], record)[0])

    tasks = make_tasks(campaign, todo, runs_dir, fmu_dir)
    interrupted = False
    previous = _sigterm_as_interrupt()
    try:
        if tasks and dask:
            run_dask(tasks, dask, workers, on_done)
        elif tasks:
            run_local(tasks, workers, on_done)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: completed runs are kept; --resume runs the rest", file=sys.stderr)
    finally:
        progress.close()
        _restore_sigterm(previous)
    if report:
        report_dir.mkdir(parents=True, exist_ok=True)
        paths = campaign_report.write_reports(campaign, runs, records, report_dir, plots=plots)
        paths += studies.write_if_study(path, out_dir, study_outputs, plots)  # the claims: one page per study campaign
        print(f"reports: {', '.join(str(p) for p in paths)}", file=sys.stderr)
    passed = _print_outcome(campaign, runs, records)
    lock.release()
    if interrupted:
        return ExitCode.INTERRUPTED
    return ExitCode.OK if passed == len(runs) else ExitCode.FAILED


def _resumable(runs: Sequence[Run], runs_dir: Path) -> dict[str, Record]:
    """The records --resume keeps: of a run that ended (ok with its trace still there, or failed in the
    simulation) with the run's hash; crashed and timed-out runs, and ok runs whose trace was deleted, run again."""
    records = {}
    for run in runs:
        record = read_record(runs_dir / run.id / RECORD_FILE)
        if record is None:
            continue
        timed_out = "timed out" in str(record.get("error") or "")
        trace_kept = record.get("status") != "ok" or (runs_dir / run.id / TRACE_FILE).exists()
        if record.get("hash") == run.hash and record.get("status") in ("ok", "failed") and not timed_out \
                and trace_kept:
            records[run.id] = record
    return records


def _print_outcome(campaign: Campaign, runs: Sequence[Run], records: dict[str, Record]) -> int:
    """'campaign NAME: P/N passed' and a FAIL line per run that failed, on stdout; the number passed."""
    results = [judge(run, records.get(run.id)) for run in runs]
    passed = sum(1 for ok, _ in results if ok)
    missing = sum(1 for run in runs if run.id not in records)
    print(f"campaign {campaign.name}: {passed}/{len(runs)} passed"
          + (f", {missing} not run" if missing else ""), file=sys.stdout)
    for run, (ok, verdicts) in zip(runs, results):
        record = records.get(run.id)
        if record is not None and not ok:
            if record["status"] != "ok":
                reasons = [f"{record['status']}: {(record.get('error') or 'no error message').splitlines()[0]}"]
            else:
                reasons = [v.reason for v in verdicts if not v.passed]
            print(f"  FAIL {run.id}: {'; '.join(reasons)}", file=sys.stdout)
    return passed


def make_tasks(campaign: Campaign, runs: Sequence[Run], runs_dir: Path, fmu_dir: Path) -> list[RunTask]:
    return [RunTask(run.id, run.hash, campaign.name, run.point.scenario, run.point.seed, run.point.labels,
                    run.system, str(runs_dir / run.id), str(fmu_dir), campaign.timeout) for run in runs]


def _sigterm_as_interrupt() -> SignalHandler:
    """A kill (SIGTERM) stops the campaign like Ctrl-C: workers stopped, completed runs kept."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, handler)


def _restore_sigterm(previous: SignalHandler) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def list_runs(path: str | Path, filters: Sequence[str], fmu_dir: Path | None, warn: Warn = _warn) -> int:
    """Print the runs; builds nothing: with FMUs that are missing or stale, the runs are listed
    from the campaign alone, without their hashes (which need the FMUs' variables and sources)."""
    from forklift_cosim.orchestration.engine.execution import fmu_dir_default
    from forklift_cosim.orchestration.engine.simulators import FmuArchive
    from forklift_cosim.orchestration.forklift.app import builtin_fmus_ready

    fmu_dir = Path(fmu_dir or fmu_dir_default()).resolve()
    campaign, points, systems = _points(path, filters, warn)
    if all(builtin_fmus_ready(system, fmu_dir) for system in systems):
        try:
            runs = _resolved(campaign, points, systems[0], fmu_dir, warn, ExpansionProgress())
        finally:
            FmuArchive.clear_cache()
        listed = [(run.point, run.hash[:12]) for run in runs]
    else:
        print(f"note: the FMUs in {fmu_dir} are missing or not built from the current sources, and --list "
              f"builds nothing: the runs are listed unchecked and without hashes (forklift-cosim build --out "
              f"{fmu_dir} builds them)", file=sys.stderr)
        listed = [(point, "-" * 12) for point in points]
    for point, digest in listed:
        shown = {k: v for k, v in point.labels.items() if k not in ("scenario", "repeat")}
        print(f"{point.id}  {digest}  {json.dumps(shown, default=str)}")
    print(f"{len(listed)} runs", file=sys.stderr)
    return ExitCode.OK
