"""The native path trackers (PathLQR, PathPID) against their Python twins, driven open loop along the
shipped paths (the cascade twin test, test_native_cascade.py, drives them in closed loop): every design
variant the native PathLQR carries, the load changes that rebuild the speed profile, a state restored
mid-run, and the settings a native tracker cannot follow, refused with one line naming the parameter."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from forklift_cosim.controllers.path import BUILTIN_PATHS, load_path
from native.twins import DrivenFmu, initialization_messages, relative_mismatch

TOLERANCE = 1e-9
STEP = 0.02
DURATION = 16.0

# PathLQR's parameter sets: every schedule variant kind the native FMU carries, and the gain points
LQR_CASES = [{}, {"model": 1}, {"use_integral": False}, {"gain_design": 4}, {"model": 1, "gain_design": 4},
             {"gain_design": 2}, {"gain_design": 3, "fixed_payload_mass": 1000.0}, {"sample_time": 0.04},
             {"use_feedforward": False, "steer_share_max": 0.0, "steer_angle_max": 0.9}]
PID_CASES = [{}, {"lateral_ki": 0.4, "lateral_kd": 0.2, "heading_ki": 0.3, "heading_kd": 0.05},
             {"use_feedforward": False, "steer_angle_max": 0.7}]


@cache  # once per path for all the runs (the path's build is a tenth of a native-and-twin pair); read-only
def _drive(path_name: str) -> tuple[np.ndarray, np.ndarray]:
    """Times and inputs (x, y, yaw, v, steer_angle, payload_mass, fork_height): the pose walks along the path
    at its travel direction, off it by a wave, with a heading error; the load steps and the forks rise and
    fall, so the speed profile is rebuilt; near the end the truck stops (the done latch)."""
    path = load_path(path_name)
    times = np.arange(int(round(DURATION / STEP)) + 1) * STEP
    t = times[:-1]
    s = np.minimum(path.length * t / (0.8 * DURATION), path.length + 0.02)
    rows = []
    for k, (tk, sk) in enumerate(zip(t, s)):
        x, y, heading = path.pose_at(sk)
        offset = 0.15 * np.sin(0.7 * tk) + (0.6 if 3.0 < tk < 3.5 else 0.0)  # a jump far off: the clamps
        stopped = sk >= path.length
        v = 0.0 if stopped else path.length / (0.8 * DURATION)
        payload = 0.0 if tk < 4.0 else (1500.0 if tk < 10.0 else 600.0)
        fork = 0.1 + 2.0 * max(0.0, np.sin(0.4 * tk))
        rows.append([x - offset * np.sin(heading), y + offset * np.cos(heading), heading + 0.05 * np.sin(1.3 * tk)
                     + (0.5 if 6.0 < tk < 6.3 else 0.0), v, 0.2 * np.sin(0.9 * tk), payload, fork])
    inputs = np.array(rows)
    times.flags.writeable = inputs.flags.writeable = False
    return times, inputs


def _run_pair(fmu_dir, python_fmu_dir, model: str, parameters: dict, path_name: str):
    runs, geometries = [], []
    for fmu in (fmu_dir / f"{model}.fmu", python_fmu_dir / f"{model}.fmu"):
        driven = DrivenFmu(fmu, {"path": path_name, **parameters}, name=model)
        try:
            times, inputs = _drive(path_name)
            runs.append(driven.run(times, inputs))
            geometries.append(driven.get_string("path_geometry"))
        finally:
            driven.close()
    return runs, geometries


CASES = [("PathLQR", p) for p in LQR_CASES] + [("PathPID", p) for p in PID_CASES]
CUSPS = "reverse_to_pallet"  # two cusps: the segment hand-over, reverse gains, the forward tip's limits


def _case_id(value) -> str:
    return str(value) if isinstance(value, dict) else value


def _assert_twins(fmu_dir, python_fmu_dir, model: str, parameters: dict, path_name: str) -> None:
    (native, python), (native_geometry, python_geometry) = _run_pair(fmu_dir, python_fmu_dir, model, parameters,
                                                                     path_name)
    assert native_geometry == python_geometry and native_geometry.startswith('{"path": [[')
    assert native.shape == python.shape and np.all(np.isfinite(native))
    assert np.ptp(native, axis=0)[:2].min() > 0, "steer_ref and speed_ref never moved: no test"
    assert relative_mismatch(native, python) <= TOLERANCE, (model, parameters, path_name)


# The default suite: the defaults, the other design model and Riccati equation, a fixed gain point, PID's I and D.
FAST = [("PathLQR", {}), ("PathLQR", {"model": 1, "gain_design": 4}),
        ("PathLQR", {"gain_design": 3, "fixed_payload_mass": 1000.0}), ("PathPID", PID_CASES[1])]


@pytest.mark.parametrize("model, parameters", FAST, ids=_case_id)
def test_the_native_trackers_match_their_python_twins(model, parameters, fmu_dir, python_fmu_dir):
    _assert_twins(fmu_dir, python_fmu_dir, model, parameters, CUSPS)


@pytest.mark.slow
@pytest.mark.parametrize("model, parameters", [case for case in CASES if case not in FAST], ids=_case_id)
def test_the_native_trackers_match_their_python_twins_in_every_variant(model, parameters, fmu_dir, python_fmu_dir):
    _assert_twins(fmu_dir, python_fmu_dir, model, parameters, CUSPS)


@pytest.mark.slow
@pytest.mark.parametrize("path_name", sorted(set(BUILTIN_PATHS) - {CUSPS}))
@pytest.mark.parametrize("model, parameters", CASES, ids=_case_id)
def test_the_native_trackers_match_their_python_twins_on_every_path(model, parameters, path_name, fmu_dir,
                                                                    python_fmu_dir):
    _assert_twins(fmu_dir, python_fmu_dir, model, parameters, path_name)


@pytest.mark.parametrize("model", ["PathLQR", "PathPID"])
def test_a_tracker_state_restored_mid_run_replays_the_rest_bit_for_bit(model, fmu_dir):
    driven = DrivenFmu(fmu_dir / f"{model}.fmu", {"path": "reverse_to_pallet"}, name=model)
    try:
        first, again, from_bytes = driven.replays_from_mid_run(*_drive("reverse_to_pallet"))
    finally:
        driven.close()
    assert np.ptp(first, axis=0).max() > 0
    assert first.tobytes() == again.tobytes() == from_bytes.tobytes()


@pytest.mark.parametrize("model, parameters, named", [
    ("PathLQR", {"path": "/tmp/waypoints.csv"}, "path"),
    ("PathPID", {"path": "no_such_path"}, "path"),
    ("PathLQR", {"lateral_error_max": 0.5}, "lateral_error_max"),
    ("PathLQR", {"sample_time": 0.03}, "sample_time"),
    ("PathLQR", {"wheelbase": 1.8}, "wheelbase"),
    ("PathPID", {"sample_spacing": 0.05}, "sample_spacing"),
])
def test_what_a_native_tracker_cannot_follow_is_refused_in_one_line(model, parameters, named, fmu_dir):
    status, messages = initialization_messages(fmu_dir / f"{model}.fmu", parameters)
    assert status == 3, messages  # fmi2Error: this instance cannot go on
    assert len(messages) == 1 and f"parameter '{named}' = " in messages[0], messages
    assert "--kind python" in messages[0]


def test_a_bad_tracker_parameter_is_refused_as_the_python_twin_words_it(fmu_dir, python_fmu_dir):
    for model, parameters in (("PathPID", {"approach_speed": 2.0}), ("PathLQR", {"speed_floor": 0.5}),
                              ("PathLQR", {"fixed_payload_mass": -1.0})):
        _, native = initialization_messages(fmu_dir / f"{model}.fmu", parameters, name="bad")
        _, python = initialization_messages(python_fmu_dir / f"{model}.fmu", parameters, name="bad")
        assert native and python and native[0] in python[0], (native, python)


def test_every_campaign_s_tracker_settings_are_ones_the_native_trackers_carry(fmu_dir):
    """Native by default: each distinct PathLQR and PathPID parameter set of every shipped campaign's runs
    (campaigns/*.toml, the rates campaign's sample times included) initializes the native FMU."""
    from pathlib import Path

    from forklift_cosim.orchestration.campaign.expand import expand, fmu_variables, resolve_all
    from forklift_cosim.orchestration.campaign.spec import load_campaign

    variables = fmu_variables(fmu_dir)
    seen: set = set()
    for file in sorted((Path(__file__).resolve().parents[2] / "campaigns").glob("*.toml")):
        campaign = load_campaign(file)
        for run in resolve_all(campaign, expand(campaign), variables):
            for c in run.system.components:
                if c.fmu in ("PathLQR", "PathPID"):
                    seen.add((c.fmu, tuple(sorted(c.parameters.items()))))
    assert {fmu for fmu, _ in seen} == {"PathLQR", "PathPID"} and len(seen) > 10
    for fmu, parameters in sorted(seen, key=repr):
        driven = DrivenFmu(fmu_dir / f"{fmu}.fmu", _fmi_values(fmu_dir / f"{fmu}.fmu", dict(parameters)), name=fmu)
        driven.close()


def _fmi_values(fmu, parameters: dict) -> dict:
    """Enumeration item names as their FMI values (DrivenFmu sets Integers)."""
    from fmpy import read_model_description

    by_name = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    values = {}
    for name, value in parameters.items():
        variable = by_name[name]
        if variable.type == "Enumeration" and isinstance(value, str):
            value = [item.name for item in variable.declaredType.items].index(value) + 1
        values[name] = value
    return values
