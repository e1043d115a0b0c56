"""Our FMUs run in a Python process that already imported another pythonfmu (cofmupy pulls in 0.6.3).

The FMU's loader puts its bundled pythonfmu in sys.modules while pythonfmu instantiates the slave,
and puts the host's back after (fmus/runtime_swap.py, staged as resources/forklift_cosim/fmus/runtime_swap.py).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

FOREIGN_VERSION = "0.6.3"

SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[2])
    import pythonfmu
    assert pythonfmu.__version__ == sys.argv[3], pythonfmu.__version__
    from fmpy import simulate_fmu
    result = simulate_fmu(sys.argv[1], stop_time=0.05, output_interval=0.01,
                          start_values={"kp": 2.0, "ki": 0.5, "ref": 1.0})
    print(repr(float(result["u"][-1])))
    assert sys.modules["pythonfmu"] is pythonfmu  # the host keeps its own
""")


@pytest.fixture(scope="module")
def foreign_pythonfmu(tmp_path_factory):
    target = tmp_path_factory.mktemp("foreign_pythonfmu")
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target),
                           f"pythonfmu=={FOREIGN_VERSION}"], capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        pytest.skip(f"cannot install pythonfmu {FOREIGN_VERSION}: {done.stderr[-500:]}")
    return target


@pytest.mark.slow
def test_the_bundled_runtime_wins_over_a_foreign_pythonfmu(fmu_dir, foreign_pythonfmu):
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(fmu_dir / "PID.fmu"), str(foreign_pythonfmu),
                           FOREIGN_VERSION], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    # u = kp*e + ki*integral(e): 2*0.8 ... here meas = 0, so e = 1: u(0.05) = 2 + 0.5*0.05
    assert float(done.stdout.split()[-1]) == pytest.approx(2.025, abs=1e-9)
