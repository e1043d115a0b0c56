"""How many runs a local campaign may run at once: the CPUs it may use and the memory it may fill.

Each run is a worker process that keeps one CPU busy, so more workers than CPUs only share them;
each holds its FMUs and trace buffers, so more workers than the memory holds make the machine swap
or the kernel kill. The CPUs are the process's affinity, lowered by a cgroup's CPU quota (a
container's --cpus); the memory is the kernel's MemAvailable, lowered by a cgroup's limit less its
usage. Both cgroup versions are read (v2's unified files, v1's controllers).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

# What one more worker needs: 105 MB resident at most, measured for each tracker (lqr, mpc, mppi,
# pid; 4 s runs with traces, sampled every 0.2 s from /proc/PID/smaps_rollup). A forked worker
# shares about 40 MB of that with the launcher (its own pages: 52-60 MB), but a worker started
# as its own process (no launcher) shares nothing: the resident figure, rounded up, is the estimate.
WORKER_MEMORY_BYTES = 110 * 2**20


@dataclass(frozen=True)
class Capacity:
    cpus: int
    cpu_limit: str  # what set `cpus`, for the note
    memory_bytes: int | None  # None: not known (no /proc/meminfo)
    memory_limit: str

    @property
    def workers_in_memory(self) -> int | None:
        return None if self.memory_bytes is None else max(1, self.memory_bytes // WORKER_MEMORY_BYTES)


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def _cgroup_dirs(root: Path, controller: str) -> list[Path]:
    """The cgroup folders of this process for `controller` (v1) or the unified hierarchy (v2), with
    the mount's top as a fallback: inside a container the recorded path is often not mounted."""
    found = []
    for line in (_read(root / "proc/self/cgroup") or "").splitlines():
        _, controllers, path = line.split(":", 2)
        if controllers == "":  # v2
            found += [root / "sys/fs/cgroup" / path.lstrip("/"), root / "sys/fs/cgroup"]
        elif controller in controllers.split(","):  # v1: mounted as "cpu,cpuacct", often linked as "cpu"
            for base in (root / "sys/fs/cgroup" / controller, root / "sys/fs/cgroup" / controllers):
                found += [base / path.lstrip("/"), base]
    return [d for i, d in enumerate(found) if d.is_dir() and d not in found[:i]]


def _cgroup_cpus(root: Path) -> float | None:
    """The CPU quota in CPUs (v2 cpu.max 'quota period', v1 cfs_quota_us / cfs_period_us), or None."""
    quotas = []
    for directory in _cgroup_dirs(root, "cpu"):
        v2 = _read(directory / "cpu.max")
        if v2 is not None and not v2.startswith("max"):
            v2_quota, v2_period = v2.split()[:2]
            quotas.append(int(v2_quota) / int(v2_period))
        quota, period = _read(directory / "cpu.cfs_quota_us"), _read(directory / "cpu.cfs_period_us")
        if quota is not None and period is not None and int(quota) > 0:  # v1: -1 is no quota
            quotas.append(int(quota) / int(period))
    return min(quotas) if quotas else None


def _cgroup_memory(root: Path) -> int | None:
    """Bytes the cgroup may still take (limit less usage), or None without a limit."""
    left = []
    for directory in _cgroup_dirs(root, "memory"):
        for limit_name, usage_name in (("memory.max", "memory.current"),
                                       ("memory.limit_in_bytes", "memory.usage_in_bytes")):
            limit, usage = _read(directory / limit_name), _read(directory / usage_name)
            # v1 writes "no limit" as a page-rounded 2^63
            if limit is not None and usage is not None and limit != "max" and int(limit) < 2**62:
                left.append(max(0, int(limit) - int(usage)))
    return min(left) if left else None


def _mem_available(root: Path) -> int | None:
    for line in (_read(root / "proc/meminfo") or "").splitlines():
        if line.startswith("MemAvailable:"):
            return int(line.split()[1]) * 1024
    return None


def machine_capacity(root: Path = Path("/")) -> Capacity:
    """The CPUs and memory this process may use (`root`: where /proc and /sys are, for tests)."""
    if root == Path("/") and hasattr(os, "sched_getaffinity"):
        cpus, cpu_limit = len(os.sched_getaffinity(0)), "CPU affinity"
    else:
        cpus, cpu_limit = os.cpu_count() or 1, "CPUs"
    quota = _cgroup_cpus(root)
    if quota is not None and math.ceil(quota) < cpus:
        cpus, cpu_limit = max(1, math.ceil(quota)), f"cgroup CPU quota {quota:g}"
    available, limited = _mem_available(root), _cgroup_memory(root)
    if limited is not None and (available is None or limited < available):
        return Capacity(cpus, cpu_limit, limited, "cgroup memory limit")
    return Capacity(cpus, cpu_limit, available, "available memory")


def worker_count(requested: int | None, runs: int, capacity: Capacity) -> tuple[int, str | None]:
    """(workers to start, a note when the request or the default was lowered, else None).

    No more than the CPUs, nor than the memory holds, nor than there are runs (that last one
    without a note: a worker without a run is no loss)."""
    wanted = requested if requested is not None else capacity.cpus
    fits = min(capacity.cpus, capacity.workers_in_memory or capacity.cpus)
    workers = max(1, min(wanted, fits))
    note = None
    if workers < wanted and workers < runs:
        memory = ("" if capacity.memory_bytes is None else
                  f" and {capacity.memory_bytes / 2**30:.1f} GB ({capacity.memory_limit}), room for "
                  f"{capacity.workers_in_memory} worker(s) of ~{WORKER_MEMORY_BYTES // 2**20} MB each")
        asked = f"--workers {requested}" if requested is not None else f"the default of {wanted} workers"
        note = (f"note: {asked} lowered to {workers}: the campaign may use {capacity.cpus} CPU(s) "
                f"({capacity.cpu_limit}){memory}")
    return min(workers, max(1, runs)), note
