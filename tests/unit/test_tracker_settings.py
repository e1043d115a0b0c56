"""Each tracker setting is declared once (controllers/tracker_settings.py): the FMU tables derived from
it, the settings rebuilt from FMU values, the tracker protocol, and the limits the trackers share."""

import dataclasses
import importlib
import math
import typing

import numpy as np
import pytest

from forklift_cosim.controllers.mpc import PathMPCSettings
from forklift_cosim.controllers.mppi import CriticWeights, PathMPPISettings, PathMPPITracker
from forklift_cosim.controllers.path import SpeedProfileSettings, load_path, tip_lateral_accel
from forklift_cosim.controllers.path_lqr import PathLQRSettings
from forklift_cosim.controllers.path_pid import PathPIDSettings
from forklift_cosim.controllers.tracker_settings import (NESTED, SETTING, PathTracker, internal_fields,
                                                         setting_fields, settings_from_values)
from forklift_cosim.fmus.base import PARAMETER
from forklift_cosim.fmus.catalogue import CATALOGUE, TRACKER, Entry
from forklift_cosim.fmus.path_mppi import PathMPPI
from forklift_cosim.fmus.tracker import TRACKER_INPUTS, settings_from_parameters
from forklift_cosim.fmus.units import SI_EXPONENTS
from forklift_cosim.plant.params import PlantParams


def tracker_classes(entry: Entry) -> tuple[type, type, type]:
    """(FMU class, settings class, tracker class) of a tracker of the catalogue: the FMU from its module,
    the settings its entry names, the tracker its FMU's make_tracker returns."""
    fmu = getattr(importlib.import_module(f"forklift_cosim.fmus.{entry.module}"), entry.model_name)
    module, _, name = str(entry.settings).rpartition(".")
    settings_cls = getattr(importlib.import_module(f"forklift_cosim.controllers.{module}"), name)
    return fmu, settings_cls, typing.get_type_hints(fmu.make_tracker)["return"]


# Every tracker of the catalogue: a new one is covered without being listed here.
TRACKERS = [tracker_classes(entry) for entry in CATALOGUE if entry.role == TRACKER]
IDS = [entry.model_name for entry in CATALOGUE if entry.role == TRACKER]
# What stays out of the FMU tables, and why: unbounded Bryson allowances (an FMU Real start of inf
# is not portable) and the gain-schedule grids (tuples).
_LQR_INTERNAL = {"lateral_rate_max", "heading_rate_max", "steer_deviation_max", "speeds", "payloads"}
INTERNAL = {PathLQRSettings: _LQR_INTERNAL, PathMPCSettings: _LQR_INTERNAL,
            PathMPPISettings: set(), PathPIDSettings: set(), SpeedProfileSettings: set(), CriticWeights: set()}


def all_settings_fields(cls):
    """(class, field) for every field of a settings dataclass and its nested ones."""
    for f in dataclasses.fields(cls):
        yield cls, f
        if NESTED in f.metadata:
            yield from all_settings_fields(type(getattr(cls(), f.name)))


@pytest.mark.parametrize("fmu, settings_cls, _", TRACKERS, ids=IDS)
def test_every_settings_field_appears_in_its_fmu_table_with_unit_and_description(fmu, settings_cls, _):
    table = {var.name: var for var in fmu.variables if var.causality == PARAMETER}
    exposed = list(setting_fields(settings_cls))
    for f in exposed:
        var = table[f.name]
        assert var.description, f.name
        if var.fmi_type.__name__ == "Real":
            assert var.unit in SI_EXPONENTS, f"{f.name}: unit {var.unit!r}"
        assert var.start == f.default
    # Every parameter comes from a setting: nothing is declared a second time by hand.
    assert sorted(table) == sorted(f.name for f in exposed)
    # Every field is a setting, except those listed (with their reason) above.
    for cls, f in all_settings_fields(settings_cls):
        if SETTING not in f.metadata and NESTED not in f.metadata:
            assert f.name in INTERNAL.get(cls, set()), f"{cls.__name__}.{f.name} is neither a setting() nor listed internal"
    assert set(internal_fields(settings_cls)) == INTERNAL.get(settings_cls, set())


@pytest.mark.parametrize("fmu, settings_cls, _", TRACKERS, ids=IDS)
def test_fmu_start_values_rebuild_the_default_settings(fmu, settings_cls, _):
    values = {var.name: var.start for var in fmu.variables if var.causality == PARAMETER}
    assert settings_from_values(settings_cls, values) == settings_cls()


def test_renamed_and_sentinel_settings_map_both_ways():
    # The FMU name wins: lateral_accel_limit is PathMPPISettings.lateral_accel_max; 0 means None.
    fmu = PathMPPI(instance_name="mppi")
    fmu.set_value("lateral_accel_limit", 1.7)
    fmu.set_value("wheelbase", 1.5)
    fmu.set_value("path_align_weight", 12.0)
    fmu.set_value("profile_accel_max", 0.4)
    settings = settings_from_parameters(PathMPPISettings, fmu.parameters())
    assert settings.lateral_accel_max == 1.7 and settings.wheelbase == 1.5 and settings.steer_angle_max is None
    assert settings.weights.path_align == 12.0 and settings.speed_profile.accel_max == 0.4
    lqr = settings_from_values(PathLQRSettings, {"steer_share_max": 0.0, "use_integral": 0})
    assert lqr.steer_share_max is None and lqr.use_integral is False


@pytest.mark.parametrize("fmu, settings_cls, tracker_cls", TRACKERS, ids=IDS)
def test_trackers_follow_the_protocol_and_take_fork_height(fmu, settings_cls, tracker_cls):
    assert "fork_height" in {var.name for var in fmu.variables}
    assert [var.name for var in TRACKER_INPUTS][-1] == "fork_height"
    settings = settings_cls(path="aisle_turn_90")
    if settings_cls is PathMPPISettings:
        settings = dataclasses.replace(settings, batch_size=64)
    tracker = tracker_cls(settings)
    assert isinstance(tracker, PathTracker)


@pytest.mark.parametrize("settings_cls, tracker_cls", [(s, t) for _, s, t in TRACKERS], ids=IDS)
def test_the_trackers_share_the_load_aware_tip_limit(settings_cls, tracker_cls):
    """Raised forks with 1500 kg: every tracker's profile on the 2.5 m arc drops to the same tip limit
    (PathMPC's lateral-acceleration bound is the same tip limit: tests/unit/test_mpc.py)."""
    profile = SpeedProfileSettings(lateral_accel_max=3.0, cruise_speed=2.0)
    settings = settings_cls(path="aisle_turn_90", speed_profile=profile)
    if settings_cls is PathMPPISettings:
        settings = dataclasses.replace(settings, batch_size=64)
    tracker = tracker_cls(settings)
    path = tracker.path
    on_arc = np.abs(path.curvature - 0.4) < 1e-4
    x, y, yaw = path.pose_at(0.0)
    tracker.step(x, y, yaw, 0.0, 0.0, 1500.0, 0.02, 3.0)
    limit = tip_lateral_accel(PlantParams(), 1500.0, 3.0, max(profile.accel_max, profile.decel_max),
                              profile.tip_safety)
    assert path.lateral_accel_limit == pytest.approx(limit, rel=1e-12) and limit < 3.0
    # on the arc no faster than the tip limit allows (the clothoids' yaw-authority caps keep it lower there),
    # and the same profile for every tracker
    assert np.all(np.abs(path.speed[on_arc]) <= math.sqrt(limit * 2.5) * (1 + 1e-3))
    shared = load_path("aisle_turn_90", profile)
    shared.update_load(PlantParams(), 1500.0, 3.0)
    np.testing.assert_array_equal(path.speed, shared.speed)
    if tracker_cls is PathMPPITracker:  # the critics read the new profile too
        segment = tracker.segments[0]
        first, last = path.segment_bounds(0)
        reference = [abs(path.reference_speed(s, 0, segment.lookahead)) for s in path.s[first:last + 1]]
        np.testing.assert_allclose(segment.speed_limit[:-1], reference, rtol=1e-6)


@pytest.mark.parametrize("path_name, s0", [("straight", 0.0), ("reverse_to_pallet", 12.0)])
def test_mppi_warm_starts_from_the_profile_speed_not_from_rest(path_name, s0):
    tracker = PathMPPITracker(PathMPPISettings(path=path_name, batch_size=64))
    path = tracker.path
    x, y, _ = path.pose_at(s0)
    proj = path.project(x, y, None if s0 == 0.0 else path.next_segment_start(path.segment_bounds(0)[1]))
    sequence = tracker.initial_sequence(proj)
    st = tracker.settings
    # Euler through the profile: u_t = profile speed at s_t, s_{t+1} = s_t + |u_t|*model_dt.
    s, expected = proj.s, []
    for _ in range(st.time_steps):
        speed = abs(path.reference_speed(s, proj.segment, st.speed_lookahead))
        expected.append(proj.direction * speed)
        s += speed * st.model_dt
    np.testing.assert_allclose(sequence[0], expected, rtol=1e-3)  # the critics sample the profile per path sample
    assert np.all(sequence[1] == 0.0)
    # From rest it starts at sqrt(2*a*lookahead), not 0, and ramps towards the cruise speed.
    assert abs(sequence[0][0]) == pytest.approx(math.sqrt(2 * 0.5 * 0.3), rel=1e-3)
    assert abs(sequence[0][-1]) > 1.0 if path_name == "straight" else abs(sequence[0][-1]) > 0.3
    assert np.sign(sequence[0][0]) == proj.direction
    # The first step uses it: from rest the speed sent takes the whole rate limit accel_max*dt.
    x, y, yaw = path.pose_at(0.0)
    out = PathMPPITracker(PathMPPISettings(path=path_name, batch_size=64)).step(x, y, yaw, 0.0, 0.0, 0.0, 0.02)
    assert out.speed_ref == pytest.approx(st.accel_max * 0.02, rel=1e-4)
