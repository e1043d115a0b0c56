"""The SSP export runs in Ecos (ecospy 0.7.2) like our Jacobi run of the same system at the same step sizes.

Ecos (the C++ engine from PythonFMU's author) reads SSP its own way: it ignores FMI Enumerations
and refuses an ssv:Enumeration, so the export for it is `--enumerations integers`; and it applies
parameter bindings only as one named set, at init(parameter_set=...), which every component's .ssv
of our export is a part of (ssp.PARAMETER_SET_NAME). The scenario is test_libcosim's (dynamic plant,
800 kg payload, the steer loop saturating at 1.2 rad), sampled at the tracker's 20 ms.

- One step size for all (every component at the 0.1 ms base step): Ecos steps Jacobi like ours, but
  its clock is a double that adds the step (t = 0.0199999... after 200 steps) where ours passes
  integer nanoseconds as doubles; measured, the runs agree to 9e-9 (m, rad, m/s) over 1.5 s.
- Multi-rate (the system's own periods) is another algorithm in Ecos: a component that steps every
  N base steps (the tracker, 200) publishes the outputs of its step [t, t+H] after the first base
  step, at t + 0.1 ms, where ours and libcosim publish them at t + H. The tracker's speed reference
  reaches the speed loop 15 ms earlier, and the trajectories differ by millimetres (measured: x 10.2 mm,
  y 2.8 mm over 1.5 s). Not a reading of the SSP: the same file, other stepping.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ecos_runner import TBB_LIBRARY

if importlib.util.find_spec("ecospy") is None:  # found, not imported: it is loaded in ecos_runner's process only
    pytest.skip("ecospy is not installed (the interop extra)", allow_module_level=True)
if not (Path(sys.prefix) / "lib" / TBB_LIBRARY).is_file():
    pytest.skip(f"ecospy needs {TBB_LIBRARY} from the tbb wheel (the interop extra), not in {sys.prefix}/lib",
                allow_module_level=True)

from forklift_cosim.controllers.speed_profile import SpeedProfileSettings  # noqa: E402
from forklift_cosim.orchestration.forklift.app import prepare_system  # noqa: E402
from forklift_cosim.orchestration.interop.ssp_export import PARAMETER_SET_NAME, export_ssp  # noqa: E402
from test_libcosim import BASE_NS, SAMPLE_NS, SAMPLED, STOP_S, ours  # noqa: E402

RUNNER = Path(__file__).with_name("ecos_runner.py")
SAMPLES = round(STOP_S * 1e9) // SAMPLE_NS
# |Ecos - ours| of x, y [m], yaw [rad], v [m/s], steer angle [rad]: measured 9e-9 with the earlier trackers and
# 1.6e-7 (v) with the steer-axis design and the native loops; not bit-identical, and why is not yet explained
# (multi-rate, Ecos's stepping differs by millimetres: test_multi_rate_*). A wrong parameter set gives ~0.1.
SINGLE_RATE_WORST = 1e-6


def in_ecos(ssp: Path, parameter_set: str = PARAMETER_SET_NAME) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(RUNNER), str(ssp), repr(BASE_NS / 1e9), str(SAMPLE_NS // BASE_NS), str(SAMPLES),
         parameter_set, *(f"plant::{name}" for name in SAMPLED)],
        capture_output=True, text=True, timeout=300)


def worst(a, b) -> dict[str, float]:
    assert len(a) == len(b) == SAMPLES
    return {name: max(abs(ra[i] - rb[i]) for ra, rb in zip(a, b)) for i, name in enumerate(SAMPLED)}


def ecos_rows(ssp: Path, parameter_set: str = PARAMETER_SET_NAME) -> list[list[float]]:
    ran = in_ecos(ssp, parameter_set)
    assert ran.returncode == 0, ran.stderr
    return json.loads(ran.stdout)["rows"]


@pytest.fixture(scope="module")
def system():
    system = prepare_system("forklift", stop_time=STOP_S,
                            assignments=["tracker.path=s_curve", "plant.y0=0.3", "plant.yaw0=0.1",
                                         "tracker.steer_share_max=0"])
    assert system.component("plant").parameters["model"] == "dynamic"  # an Enumeration off its FMU's start
    return system.with_component("plant", inputs={**system.component("plant").inputs, "payload_mass": 800.0})


@pytest.fixture(scope="module")
def ecos_ssp(system, fmu_dir, tmp_path_factory) -> Path:
    return export_ssp(system, tmp_path_factory.mktemp("ecos") / "forklift.ssp", fmu_dir=fmu_dir,
                      enumerations="integers")


def test_single_rate_ssp_export_runs_in_ecos_like_our_jacobi(system, fmu_dir, tmp_path):
    for component in system.components:
        system = system.with_component(component.name, period_ns=BASE_NS)
    ssp = export_ssp(system, tmp_path / "single_rate.ssp", fmu_dir=fmu_dir, enumerations="integers")
    here = ours(system, fmu_dir=fmu_dir)
    assert max(worst(ecos_rows(ssp), here).values()) < SINGLE_RATE_WORST
    assert here[-1][0] > 0.3 and max(abs(r[4]) for r in here) > 0.99 * 1.2  # it drives; the steer saturates


@pytest.fixture(scope="module")
def ours_multi_rate(system, fmu_dir):
    return ours(system, fmu_dir=fmu_dir)


@pytest.mark.slow  # ~25 s: Ecos and ours at the system's periods; the single-rate test is the default suite's
def test_multi_rate_ssp_export_runs_in_ecos_with_every_binding(fmu_dir, ecos_ssp, ours_multi_rate):
    theirs = ecos_rows(ecos_ssp)
    differences = worst(theirs, ours_multi_rate)
    # Ecos publishes a slow component's step early (module docstring): millimetres, not the 0.48 m of a
    # run without the bindings (next test) nor the other way the FMUs' defaults drive. Along the path, a
    # speed reference that leads by at most one tracker period H, ramping at the profile's accel_max at most,
    # differs by accel_max H and moves the truck by at most accel_max H T over the run's T (15 mm; measured
    # 10.2 mm since the speed profile's join and bend-entry caps, 5 mm before them). Across it, 10 mm.
    along = SpeedProfileSettings().accel_max * SAMPLE_NS * 1e-9 * STOP_S
    assert differences["x"] < along and differences["y"] < 0.01, differences
    plain = prepare_system("forklift", stop_time=STOP_S, assignments=["tracker.path=s_curve", "plant.y0=0.3",
                                                                      "plant.yaw0=0.1", "tracker.steer_share_max=0",
                                                                      "plant.model=kinematic"])
    assert worst(ours(plain, fmu_dir=fmu_dir), theirs)["y"] > 0.02


@pytest.mark.slow  # ~25 s, like the test above
def test_ecos_without_the_parameter_set_runs_another_system(ecos_ssp, ours_multi_rate):
    # what the issue measured: Ecos applies no binding unless init names the set; then kp = 1 and the truck creeps
    theirs = ecos_rows(ecos_ssp, parameter_set="")
    assert abs(theirs[-1][0] - ours_multi_rate[-1][0]) > 0.1


def test_ecos_refuses_the_standard_enumeration_export_with_its_message(system, fmu_dir, tmp_path):
    # SSP 1.0's ssv:Enumeration (the default export, model = "dynamic"): Ecos says so, without a crash
    ssp = export_ssp(system, tmp_path / "names.ssp", fmu_dir=fmu_dir)
    ran = in_ecos(ssp)
    assert ran.returncode == 1 and "ecos: Unknown XML node in ssv:Parameter" in ran.stderr, (ran.returncode, ran.stderr)


def test_ecos_publishes_a_slow_components_step_after_one_base_step(c_fmus, tmp_path):
    # Why multi-rate runs differ (module docstring), measured with the Counter test FMU (tests/fmus_c):
    # a component of period 10 ms at a 1 ms base step is stepped doStep(0, 0.01) at t = 0, and its output
    # `time` (the end of its last step) reads 0.01 from the first base step on; ours holds it until 10 ms.
    from forklift_cosim.orchestration.engine.system import load_toml_system

    system_file = tmp_path / "counters.toml"
    system_file.write_text(f'name = "counters"\nstop_time = 0.1\n'
                           f'[components.slow]\nfmu = "{c_fmus["Counter"]}"\nperiod = 0.01\n'
                           f'[components.fast]\nfmu = "{c_fmus["Counter"]}"\nperiod = 0.001\n')
    ssp = export_ssp(load_toml_system(system_file), tmp_path / "counters.ssp")
    ran = subprocess.run([sys.executable, str(RUNNER), str(ssp), "0.001", "1", "11", PARAMETER_SET_NAME,
                          "slow::time", "slow::step_size", "fast::time"], capture_output=True, text=True, timeout=120)
    assert ran.returncode == 0, ran.stderr
    rows = json.loads(ran.stdout)["rows"]
    assert [row[0] for row in rows[:10]] == [0.01] * 10 and rows[10][0] > 0.019  # the next step at 10 ms
    assert {row[1] for row in rows} == {0.01}  # doStep's h is the component's period
    assert rows[0][2] == 0.001
