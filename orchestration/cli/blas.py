"""One BLAS thread per process unless the user chose otherwise.

The laws' matrices are tiny (a 4-state LQR, a 20-step MPC): OpenBLAS's worker threads gain
nothing on them, and between calls they spin against the stepping thread and against the
other campaign workers (measured on 2 shared cores: up to 10x the CPU time of a run). The
variables take effect only before numpy is first imported, so the entry points call this first.
"""

from __future__ import annotations

import os

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread() -> None:
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
