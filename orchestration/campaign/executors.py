"""Executors: the runs on local worker processes or on a Dask cluster, and the campaign's progress bar."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable, Sequence, TextIO

from forklift_cosim.orchestration.engine.system import BadInput

from forklift_cosim.orchestration.campaign.protocol import RunTask
from forklift_cosim.orchestration.campaign.results import RECORD_FILE, Record, failed_record, write_json_atomic
from forklift_cosim.orchestration.campaign.supervisor import (campaign_stopping, execute_run, shared_launcher,
                                                              stop_workers, worker_environment)

# --- executors ------------------------------------------------------------------------------------

def run_local(tasks: Sequence[RunTask], workers: int, on_done: Callable[[RunTask, Record], None]) -> None:
    """Run the tasks over `workers` concurrent worker processes."""
    from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

    campaign_stopping.clear()
    # forks the workers (kept for the next campaign of this process); None: each is `python -c`
    launcher = shared_launcher(worker_environment(), tasks[0].fmu_dir) if tasks else None
    pool = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="campaign")
    futures: dict[Future[Record | None], RunTask] = {}
    try:
        futures.update({pool.submit(execute_run, task, launcher): task for task in tasks})
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for future in done:
                record = future.result()
                if record is not None:
                    on_done(futures[future], record)
    except BaseException:
        stop_workers()
        for future in futures:
            future.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_dask(tasks: Sequence[RunTask], address: str, workers: int,
             on_done: Callable[[RunTask, Record], None]) -> None:
    """Run the tasks on a Dask cluster: `local` starts a LocalCluster, else the scheduler's address.

    Each task still runs its run in a worker process of its own, so a crash costs one run and not
    the Dask worker. A remote cluster must see the same paths (the output and FMU directories)."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BadInput("--dask needs dask[distributed]: pip install 'forklift-cosim[dask]'") from None
    import logging

    cluster = None
    try:
        if address == "local":
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=10)
            except (OSError, TimeoutError, ValueError) as error:
                raise BadInput(f"--dask {address}: cannot reach the scheduler: {error}") from None
        with client:
            futures = [client.submit(execute_run, task, key=f"run-{task.run_id}-{task.hash[:12]}", pure=False)
                       for task in tasks]
            by_key = {future.key: task for future, task in zip(futures, tasks)}
            try:
                for future in as_completed(futures):
                    task = by_key[future.key]
                    try:
                        record = future.result()
                    except Exception as error:  # the Dask worker itself died or the task could not run
                        record = failed_record(task, "crashed", f"Dask task failed: {type(error).__name__}: {error}")
                        Path(task.run_dir).mkdir(parents=True, exist_ok=True)
                        write_json_atomic(Path(task.run_dir) / RECORD_FILE, record)
                    if record is not None:
                        on_done(task, record)
            except BaseException:
                client.cancel(futures)
                raise
    finally:
        if cluster is not None:
            cluster.close()


# --- progress -------------------------------------------------------------------------------------

class CampaignProgress:
    """done/total, failures and the ETA on stderr: one line per run, or a live line on a terminal."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 28):
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream or sys.stderr
        self.width = width
        self.started = time.perf_counter()

    def update(self, run_id: str, record: Record, passed: bool) -> None:
        self.done += 1
        self.failed += 0 if passed else 1
        elapsed = time.perf_counter() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        filled = int(self.width * self.done / max(1, self.total))
        verdict = "pass" if passed else ("FAIL" if record["status"] == "ok" else record["status"].upper())
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}  "
                f"{self.failed} failed  elapsed {elapsed:5.1f} s  ETA {eta:5.1f} s")
        if self.stream.isatty():
            self.stream.write(f"\r\x1b[K{verdict:5s} {run_id}\n{line}")
        else:
            self.stream.write(f"{line}  {verdict} {run_id}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream.isatty() and self.done:
            self.stream.write("\n")
            self.stream.flush()


class ExpansionProgress:
    """'resolved 40000/100000 runs' on stderr while a large campaign is prepared: a live line on a
    terminal, else a line every few seconds; nothing for a campaign prepared within a second."""

    def __init__(self, stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic,
                 quiet_for: float = 1.0):
        self.stream = stream or sys.stderr
        self.clock = clock
        self.started = clock()
        self.quiet_for = quiet_for
        self.last: float | None = None  # when a line was last written

    def __call__(self, phase: str, done: int, total: int) -> None:
        now = self.clock()
        live = self.stream.isatty()
        interval = 0.2 if live else 5.0
        if done < total and (now - self.started < self.quiet_for
                             or self.last is not None and now - self.last < interval):
            return
        if done == total and self.last is None:  # quick: say nothing
            return
        self.last = now
        line = f"preparing the campaign: {phase} {done}/{total} runs ({now - self.started:.1f} s)"
        if live:
            self.stream.write(f"\r\x1b[K{line}" + ("\n" if done == total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
