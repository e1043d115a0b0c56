"""The command line runs one BLAS thread per process unless the user chose a count."""

from __future__ import annotations

import os
import subprocess
import sys

from forklift_cosim.orchestration.cli.blas import BLAS_THREAD_VARIABLES, one_blas_thread


def test_unset_variables_become_one_and_a_users_choice_stays(monkeypatch):
    for name in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["MKL_NUM_THREADS"] == "1"
    assert os.environ["OMP_NUM_THREADS"] == "4"


def test_the_entry_point_sets_them_before_numpy_is_imported():
    # main() must not import numpy before one_blas_thread(): OpenBLAS reads the count once, at load.
    code = ("import sys, os; from forklift_cosim.orchestration.cli import main; "
            "assert 'numpy' not in sys.modules, 'numpy imported by the CLI module'; "
            "main(['--help'])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES})
    assert done.returncode == 0, done.stderr
