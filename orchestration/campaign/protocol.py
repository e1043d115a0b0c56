"""What the campaign's process and its worker processes share: the task of one run (plain,
picklable data), the workers' environment, and the framed messages the launcher exchanges.

Both sides of execution import this module and nothing of each other: the campaign's side
(supervisor.py: start, wait, stop, record a crash) and the worker processes' side (worker.py runs
one run, launcher.py forks workers).
"""

from __future__ import annotations

import os
import pickle
import struct
from dataclasses import dataclass
from typing import Any

from forklift_cosim.orchestration.engine.system import SystemSpec

# The campaign's pid, given to a worker (and the launcher) so that it can tell when its parent died.
PARENT_VARIABLE = "FORKLIFT_COSIM_CAMPAIGN_PARENT"
# One BLAS thread per run: runs are parallel across processes, and a fixed thread count keeps
# results bit-identical whichever executor (local or Dask worker, with its own environment) ran them.
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class RunTask:
    """What a worker process needs: plain, picklable data."""

    run_id: str
    hash: str
    campaign: str
    scenario: str
    seed: int
    labels: dict[str, Any]
    system: SystemSpec
    run_dir: str
    fmu_dir: str
    timeout: float | None = None


def campaign_parent() -> int:
    """The campaign's pid as its environment tells a worker, 0 when it was not started by one."""
    return int(os.environ.get(PARENT_VARIABLE, "0"))


# --- the launcher's messages: length-prefixed pickles ---------------------------------------------------

_HEADER = struct.Struct("<I")


def send(fd: int, message: Any) -> None:
    data = pickle.dumps(message)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _read_exactly(fd: int, size: int) -> bytes | None:
    chunks, left = [], size
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def receive(fd: int) -> Any:
    """The next message, or None at the end of the stream."""
    header = _read_exactly(fd, _HEADER.size)
    if header is None:
        return None
    data = _read_exactly(fd, _HEADER.unpack(header)[0])
    return None if data is None else pickle.loads(data)
