"""Paths: splines, arc-length sampling, speed profile (article §11.1), projection, built-ins, files."""

import json
import math

import numpy as np
import pytest

from forklift_cosim.controllers.path import (BUILTIN_PATHS, DLC_LENGTH_SCALE, DLC_OFFSET_SCALE, ISO3888_OFFSET,
                                             ISO3888_SECTIONS, Path, SpeedProfileSettings, load_path, wrap_angle)
from forklift_cosim.plant.params import GRAVITY, ParameterError, PlantParams


@pytest.fixture(scope="module")
def paths():
    return {name: load_path(name) for name in BUILTIN_PATHS}


def circle(radius, count=60, turns=0.75, clockwise=False):
    t = np.linspace(0.0, 2.0 * np.pi * turns, count)
    sign = -1.0 if clockwise else 1.0
    return np.column_stack([radius * np.sin(t), sign * radius * (1.0 - np.cos(t))])


def segments(path):
    return [path.segment_bounds(k) for k in range(path.segment_count)]


# --- geometry --------------------------------------------------------------------------------------------
def test_builtins_are_sampled_uniformly_and_finely(paths):
    for name, path in paths.items():
        assert path.name == name
        for first, last in segments(path):
            ds = np.diff(path.s[first:last + 1])
            assert 0.02 <= ds.min() and ds.max() <= 0.05, name
            np.testing.assert_allclose(ds, ds[0], rtol=1e-9)
            # Sample spacing in the plane equals the arc-length spacing (uniform resampling worked).
            chord = np.hypot(np.diff(path.x[first:last + 1]), np.diff(path.y[first:last + 1]))
            np.testing.assert_allclose(chord, ds, rtol=2e-3)
        assert path.length == pytest.approx(path.s[-1])
        assert not path.x.flags.writeable


def test_heading_and_curvature_agree_with_finite_differences(paths):
    for name, path in paths.items():
        for first, last in segments(path):
            sl = slice(first, last + 1)
            x, y, s, h, k = path.x[sl], path.y[sl], path.s[sl], path.heading[sl], path.curvature[sl]
            direction = path.direction[first]
            travel = np.arctan2(np.diff(y), np.diff(x))
            body_mid = 0.5 * (h[1:] + h[:-1]) + (0.0 if direction > 0 else math.pi)
            assert np.abs(np.vectorize(wrap_angle)(travel - body_mid)).max() < 1e-3, name
            kappa_mid = 0.5 * (k[1:] + k[:-1])
            assert np.abs(np.diff(h) / np.diff(s) - kappa_mid).max() < 2e-3, name


@pytest.mark.parametrize("radius", [2.5, 6.0])
@pytest.mark.parametrize("clockwise", [False, True])
@pytest.mark.parametrize("direction", [1, -1])
def test_circle_waypoints_have_curvature_one_over_r(radius, clockwise, direction):
    path = Path.from_waypoints(circle(radius, clockwise=clockwise), [direction] * 60)
    inner = path.curvature[10:-10]  # the natural spline ends relax towards zero curvature
    expected = (-1.0 if clockwise else 1.0) / radius
    np.testing.assert_allclose(inner, expected, rtol=2e-3)
    assert path.length == pytest.approx(radius * 1.5 * math.pi, rel=1e-4)
    # The heading is the BODY heading: in reverse it points against the travel direction.
    start_travel = math.atan2(path.y[1] - path.y[0], path.x[1] - path.x[0])
    expected_heading = start_travel if direction > 0 else start_travel + math.pi
    assert wrap_angle(path.heading[0] - expected_heading) == pytest.approx(0.0, abs=0.02)


def test_smoothing_bounds_the_deviation_from_noisy_waypoints():
    rng = np.random.default_rng(3)
    xs = np.linspace(0.0, 10.0, 51)
    noisy = np.column_stack([xs, 0.01 * rng.standard_normal(51)])
    rough = Path.from_waypoints(noisy)
    smooth = Path.from_waypoints(noisy, smoothing=0.01)
    assert np.abs(smooth.curvature).max() < 0.2 * np.abs(rough.curvature).max()
    assert np.abs(smooth.y).max() < 0.04


def test_double_lane_change_has_the_scaled_iso_3888_geometry(paths):
    path = paths["double_lane_change"]
    assert DLC_LENGTH_SCALE == 0.3 and DLC_OFFSET_SCALE == 0.5
    entry, change, side, back, exit_ = (DLC_LENGTH_SCALE * length for length in ISO3888_SECTIONS)
    assert path.x[-1] == pytest.approx(entry + change + side + back + exit_)
    on_side_lane = (path.x > entry + change + 0.1) & (path.x < entry + change + side - 0.1)
    np.testing.assert_allclose(path.y[on_side_lane], DLC_OFFSET_SCALE * ISO3888_OFFSET, atol=1e-3)
    np.testing.assert_allclose(path.y[path.x < entry - 0.1], 0.0, atol=1e-3)


def test_aisle_turn_is_a_90_degree_turn_with_a_2_5_m_radius(paths):
    path = paths["aisle_turn_90"]
    assert path.heading[-1] - path.heading[0] == pytest.approx(math.pi / 2, abs=1e-3)
    assert np.abs(path.curvature).max() == pytest.approx(1.0 / 2.5, rel=2e-3)


def test_figure_eight_crosses_itself_and_turns_both_ways(paths):
    path = paths["figure_eight"]
    assert path.curvature.max() > 0.25 and path.curvature.min() < -0.25
    assert math.hypot(path.x[-1] - path.x[0], path.y[-1] - path.y[0]) < 1e-6


def test_pallet_paths_stop_the_front_axle_one_fork_reach_short_of_the_pallet(paths):
    plant = PlantParams()
    reach = -plant.fork_heel_x + plant.fork_length
    for name in ("pallet_approach", "reverse_to_pallet"):
        path = paths[name]
        x_p, y_p, heading_p = path.pallet
        assert path.direction[-1] == 1  # the forks go in first
        assert wrap_angle(path.heading[-1] - heading_p) == pytest.approx(0.0, abs=1e-3)
        tip = (path.x[-1] + reach * math.cos(path.heading[-1]), path.y[-1] + reach * math.sin(path.heading[-1]))
        assert math.hypot(tip[0] - x_p, tip[1] - y_p) < 5e-3
        # Lined up: straight for the last approach distance.
        assert np.abs(path.curvature[path.s > path.length - 2.0]).max() < 1e-3
    assert paths["straight"].pallet is None


def test_reverse_to_pallet_has_a_forward_to_reverse_cusp_with_zero_speed(paths):
    path = paths["reverse_to_pallet"]
    assert path.segment_count >= 2
    first, last = path.segment_bounds(0)
    assert path.direction[first] == 1 and path.direction[last + 1] == -1
    assert path.speed[last] == 0.0 and path.speed[last + 1] == 0.0
    assert path.x[last] == path.x[last + 1] and path.s[last] == path.s[last + 1]
    reverse_first, reverse_last = path.segment_bounds(1)
    assert np.all(path.speed[reverse_first + 1:reverse_last] < 0.0)
    # The body heading is continuous through the cusp.
    assert abs(path.heading[last + 1] - path.heading[last]) < 1e-3
    # Driving forward past the pallet: the forward segment runs beyond its x.
    assert path.x[last] > path.pallet[0] + 2.0


# --- speed profile ---------------------------------------------------------------------------------------
def check_profile(path, st):
    speed = np.abs(path.speed)
    kappa = np.abs(path.curvature)
    with np.errstate(divide="ignore"):
        radius = 1.0 / kappa
    assert np.all(speed <= np.sqrt(st.lateral_accel_max * radius) + 1e-9)
    assert path.lateral_accel_limit <= st.lateral_accel_max
    assert np.all(speed <= np.sqrt(path.lateral_accel_limit * radius) + 1e-9)
    assert np.all(speed[path.direction > 0] <= st.cruise_speed + 1e-12)
    assert np.all(speed[path.direction < 0] <= st.reverse_speed + 1e-12)
    assert np.all(speed[path.s >= path.length - st.approach_distance] <= st.approach_speed + 1e-12)
    assert path.speed[-1] == 0.0 and path.speed[0] == 0.0
    for first, last in segments(path):
        v2 = speed[first:last + 1] ** 2
        dv2_ds = np.diff(v2) / np.diff(path.s[first:last + 1])
        assert dv2_ds.max() <= 2.0 * st.accel_max * (1 + 1e-9)
        assert dv2_ds.min() >= -2.0 * st.decel_max * (1 + 1e-9)


def test_speed_profiles_respect_every_limit(paths):
    for path in paths.values():
        check_profile(path, path.settings)


def tip_speed_closed_form(plant, payload, fork_height, radius, accel, safety):
    """safety*sqrt(g*d_eff*R/h): h the loaded CoG height, d_eff the CoG's distance to the tilted tipping
    axis (front wheel to steer wheel) along the body's y axis, less the margin h*accel*tan(psi)/g for an
    inertial load of accel towards the steer wheel."""
    mass = plant.mass_empty + payload
    h = (plant.mass_empty * plant.cg_empty_z + payload * plant.payload_cg_z
         + (plant.carriage_mass + payload) * fork_height) / mass  # fork_height_min = 0
    a = (plant.mass_empty * plant.cg_empty_x + payload * plant.payload_cg_x) / mass
    w, L = plant.track_front / 2, plant.wheelbase
    d_eff = w * (L - a) / L - h * accel * (w / L) / GRAVITY
    return safety * math.sqrt(GRAVITY * d_eff * radius / h)


def test_tip_limited_speed_for_raised_forks_with_payload_is_the_closed_form():
    # 1500 kg on forks at 3 m, the lateral-acceleration cap raised to 3 m/s^2 (issue 14's case):
    # h = 1.97 m, d_eff = 0.415 m, the tip limit 1.59 m/s on the 2.5 m arc binds (sqrt(3*2.5) = 2.74).
    plant = PlantParams()
    st = SpeedProfileSettings(lateral_accel_max=3.0, cruise_speed=3.0)
    path = load_path("aisle_turn_90", st, plant)
    on_arc = np.abs(path.curvature - 0.4) < 1e-4
    empty_speed = np.abs(path.speed[on_arc]).copy()
    assert path.update_load(plant, 1500.0, 3.0)
    check_profile(path, st)
    expected = tip_speed_closed_form(plant, 1500.0, 3.0, 2.5, max(st.accel_max, st.decel_max),
                                     st.tip_safety)
    assert expected == pytest.approx(1.59, abs=0.01)
    # The tip limit is the profile's lateral limit; on the arc the loaded truck stays below its speed, as
    # the clothoids' yaw-authority caps (0.7 m/s) and the braking between them bound it there.
    assert path.lateral_accel_limit == pytest.approx(expected**2 / 2.5, rel=2e-3)
    assert np.all(np.abs(path.speed[on_arc]) <= expected * (1 + 1e-3))
    # and no slower than the tightest clothoid's cap sqrt(limit / |dkappa/ds|): on the arc itself (dkappa/ds = 0)
    # only the envelopes out of and into the clothoids bound it (measured 0.81-1.36 m/s against a 0.77 cap)
    clothoid_cap = math.sqrt(path.yaw_accel_limit / np.max(np.abs(np.gradient(path.curvature, path.s))))
    assert np.all(np.abs(path.speed[on_arc]) >= clothoid_cap * (1 - 1e-3))
    # Empty with the forks low the same truck may go faster (the limit is the empty one, not 0.6 m).
    assert np.all(empty_speed > expected * 1.2)
    np.testing.assert_allclose(empty_speed, tip_speed_closed_form(plant, 0.0, 0.0, 2.5,
                                                                  max(st.accel_max, st.decel_max), st.tip_safety), rtol=1e-3)


def test_join_speed_is_the_sway_limit_empty_and_the_steer_tyres_yaw_authority_loaded_high():
    # Yaw acceleration r' = v delta' / L near the path. Empty: the tail's sway cg_x r' at the tip limit binds
    # (0.98 m/s at the axis' 3 rad/s). 1500 kg on forks at 2.5 m: the steer tyre's grip mu N_r about the front
    # axle against the yaw inertia there, tip_safety of it, binds at 0.35 m/s (the sway would allow 4.1).
    plant = PlantParams()
    path = load_path("straight", plant=plant)
    L, rate = plant.wheelbase, 3.0
    assert path.join_speed(0.0, L, rate) == pytest.approx(path.tip_lateral_limit * L / (plant.cg_x(0.0) * rate))
    assert path.join_speed(0.0, L, rate) == pytest.approx(0.98, abs=0.01)
    assert path.join_speed(1.2, L, rate) == pytest.approx(math.cos(1.2) ** 2 * path.join_speed(0.0, L, rate))
    path.update_load(plant, 1500.0, 2.5)
    cg_x, mass = plant.cg_x(1500.0), plant.mass_total(1500.0)
    steer_load = mass * GRAVITY * cg_x / L
    inertia = plant.yaw_inertia(1500.0) + mass * cg_x**2
    authority = path.settings.tip_safety * plant.friction_coefficient * steer_load * L**2 / (inertia * rate)
    assert path.join_speed(0.0, L, rate) == pytest.approx(authority)
    assert authority == pytest.approx(0.35, abs=0.01)
    assert path.tip_lateral_limit * L / (cg_x * rate) > 10 * authority


def test_bend_entry_keeps_the_yaw_acceleration_within_the_steer_tyres_authority():
    # v^2 |dkappa/ds| <= min(sway, tip_safety^2 mu N_r L / I_A) with N_r under the profile's braking: the
    # aisle turn's 1 m clothoids (0.4 /m^2) cap 1500 kg with forks low at 0.93 m/s; empty the limit
    # (2.1 m/s) stays above the 0.8 m/s^2 lateral cap's 1.41 m/s, so the empty profile is as before.
    plant = PlantParams()
    path = load_path("aisle_turn_90", plant=plant)
    first, last = path.segment_bounds(0)
    slope = np.abs(np.gradient(path.curvature[first:last + 1], path.s[first + 1] - path.s[first]))
    # empty, the entry limit does not bind anywhere (the lateral cap does)
    assert np.all(path.speed[first:last + 1] ** 2 * slope < 0.6 * path.yaw_accel_limit)
    assert path.update_load(plant, 1500.0, 0.1)
    st, L = path.settings, plant.wheelbase
    cg_x, mass = plant.cg_x(1500.0), plant.mass_total(1500.0)
    braking = min(st.decel_max, path.braking_limit)
    steer_load = mass * (GRAVITY * cg_x - braking * plant.cg_height(1500.0, 0.1)) / L
    inertia = plant.yaw_inertia(1500.0) + mass * cg_x**2
    expected = st.tip_safety**2 * plant.friction_coefficient * steer_load * L / inertia
    assert path.yaw_accel_limit == pytest.approx(min(expected, path.sway_yaw_accel))
    assert np.all(path.speed[first:last + 1] ** 2 * slope <= path.yaw_accel_limit * (1 + 1e-6))
    assert np.abs(path.speed).min(initial=9, where=slope > 0.3) == pytest.approx(0.93, abs=0.01)


def test_update_load_has_hysteresis_and_follows_the_forks_down():
    plant = PlantParams()
    st = SpeedProfileSettings(lateral_accel_max=3.0)
    path = load_path("aisle_turn_90", st, plant)
    assert path.update_load(plant, 1500.0, 2.0)
    limit = path.lateral_accel_limit
    assert not path.update_load(plant, 1500.0, 2.0 - 1e-4)  # a hair lower: no rebuild
    assert path.update_load(plant, 1500.0, 2.01)  # higher: tighter at once
    assert path.lateral_accel_limit < limit
    assert path.update_load(plant, 1500.0, 0.0)  # lowered: looser again
    assert path.lateral_accel_limit > limit
    # At the default cap (0.8 m/s^2) the tip limit does not bind empty: the default profile is unchanged.
    default = load_path("aisle_turn_90", plant=plant)
    assert default.lateral_accel_limit == SpeedProfileSettings().lateral_accel_max


def test_reference_speed_starts_from_rest_and_stops_at_the_end(paths):
    path = paths["straight"]
    assert path.reference_speed(0.0, 0, 0.3) == pytest.approx(math.sqrt(2 * 0.5 * 0.3), rel=1e-3)
    assert path.reference_speed(path.length, 0, 0.3) == 0.0
    # Braking is read at s, not ahead: 5 cm before the end the command is sqrt(2 a_dec d).
    assert path.reference_speed(path.length - 0.05, 0, 0.3) == pytest.approx(math.sqrt(2 * 0.6 * 0.05), rel=0.02)
    reverse = paths["reverse_to_pallet"]
    first, _ = reverse.segment_bounds(1)
    assert reverse.reference_speed(reverse.s[first], 1, 0.3) < -0.3


# --- projection ------------------------------------------------------------------------------------------
def brute_force_foot(path, first, last, x, y):
    """Nearest point on the polyline through the samples of one segment."""
    xs, ys = path.x[first:last + 1], path.y[first:last + 1]
    dx, dy = np.diff(xs), np.diff(ys)
    w = np.clip(((x - xs[:-1]) * dx + (y - ys[:-1]) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    fx, fy = xs[:-1] + w * dx, ys[:-1] + w * dy
    k = int(np.argmin((fx - x) ** 2 + (fy - y) ** 2))
    return path.s[first + k] + w[k] * (path.s[first + k + 1] - path.s[first + k]), math.hypot(fx[k] - x, fy[k] - y)


@pytest.mark.parametrize("name", ["s_curve", "figure_eight", "reverse_to_pallet", "double_lane_change"])
def test_windowed_projection_equals_brute_force_near_the_path(paths, name):
    path = paths[name]
    rng = np.random.default_rng(7)
    crossings = 0
    for _ in range(300):
        i = int(rng.integers(0, len(path.s)))
        first, last = path.segment_bounds(path.project(path.x[i], path.y[i], i).segment)
        offset = rng.uniform(-0.5, 0.5)
        x = path.x[i] - offset * math.sin(path.heading[i])
        y = path.y[i] + offset * math.cos(path.heading[i])
        hint = int(np.clip(i + rng.integers(-20, 21), first, last))
        proj = path.project(x, y, hint)
        s_ref, distance = brute_force_foot(path, first, last, x, y)
        if abs(s_ref - path.s[i]) > 1.0:
            # Near the figure-eight's crossing the global nearest point is on the other branch;
            # tracking wants the branch the truck is on.
            crossings += 1
            assert abs(proj.s - path.s[i]) < 0.6
            continue
        assert proj.s == pytest.approx(s_ref, abs=1e-7)
        assert abs(proj.e_y) == pytest.approx(distance, abs=1e-5)  # e_y is along the interpolated normal
        assert proj.e_y * offset > 0.0 or abs(offset) < 1e-3  # positive to the left of the heading
    assert crossings <= 10


def test_projection_from_three_metres_off_the_path(paths):
    path = paths["s_curve"]
    x0, y0, h0 = path.pose_at(2.0)
    x, y = x0 - 3.0 * math.sin(h0), y0 + 3.0 * math.cos(h0)
    for hint in (None, 0, len(path.s) - 1):
        proj = path.project(x, y, hint)
        s_ref, distance = brute_force_foot(path, 0, len(path.s) - 1, x, y)
        assert proj.s == pytest.approx(s_ref, abs=1e-7)
        assert proj.e_y == pytest.approx(distance, abs=1e-6)
        assert proj.e_y == pytest.approx(3.0, abs=0.05)


def test_projection_never_skips_a_cusp(paths):
    path = paths["reverse_to_pallet"]
    first, last = path.segment_bounds(0)
    hint = first
    # Drive along the forward segment and 0.5 m past the cusp: the reverse segment is nearer
    # there, but the projection stays on the forward one and reports the overshoot.
    for s in np.arange(0.0, path.s[last] + 0.5, 0.05):
        x, y, h = path.pose_at(min(s, path.s[last]))
        if s > path.s[last]:
            x, y = x + (s - path.s[last]) * math.cos(h), y + (s - path.s[last]) * math.sin(h)
        proj = path.project(x, y, hint)
        hint = proj.index
        assert proj.segment == 0 and proj.direction == 1
    assert proj.distance_to_stop == pytest.approx(path.s[last] - s, abs=1e-6)
    assert s - path.s[last] > 0.4
    assert proj.speed == 0.0
    following = path.next_segment_start(proj.index)
    assert following == last + 1
    after = path.project(x, y, following)
    assert after.segment == 1 and after.direction == -1
    assert path.next_segment_start(len(path.s) - 1) is None


def test_projection_fields_on_a_reverse_segment(paths):
    path = paths["reverse_to_pallet"]
    first, last = path.segment_bounds(1)
    i = (first + last) // 2
    h = path.heading[i]
    # 0.1 m to the left of the BODY heading: e_y = +0.1.
    proj = path.project(path.x[i] - 0.1 * math.sin(h), path.y[i] + 0.1 * math.cos(h), i)
    assert proj.e_y == pytest.approx(0.1, abs=1e-3)
    assert proj.direction == -1 and proj.speed < 0.0
    assert proj.distance_to_stop == pytest.approx(path.s[last] - proj.s, abs=1e-9)
    assert proj.distance_to_end == pytest.approx(path.length - proj.s, abs=1e-9)


def test_pose_at_interpolates_and_clamps(paths):
    path = paths["aisle_turn_90"]
    x, y, h = path.pose_at(path.s[100] + 0.25 * (path.s[101] - path.s[100]))
    assert x == pytest.approx(0.75 * path.x[100] + 0.25 * path.x[101])
    assert h == pytest.approx(0.75 * path.heading[100] + 0.25 * path.heading[101])
    assert path.pose_at(-5.0) == (path.x[0], path.y[0], path.heading[0])
    assert path.pose_at(1e3) == (path.x[-1], path.y[-1], path.heading[-1])


# --- files and validation --------------------------------------------------------------------------------
def test_load_path_reads_csv_and_json(tmp_path):
    waypoints = [[0.0, 0.0], [2.0, 0.0], [4.0, 0.5], [6.0, 0.5], [4.0, 0.4], [2.0, 0.0]]
    directions = [1, 1, 1, -1, -1, -1]
    csv_file = tmp_path / "route.csv"
    csv_file.write_text("x,y,direction\n" + "".join(f"{x},{y},{d}\n" for (x, y), d in zip(waypoints, directions)))
    json_file = tmp_path / "route.json"
    json_file.write_text(json.dumps({"waypoints": waypoints, "directions": directions}))
    from_csv, from_json = load_path(str(csv_file)), load_path(str(json_file))
    assert from_csv.name == "route" and from_csv.segment_count == 2
    np.testing.assert_array_equal(from_csv.x, from_json.x)
    np.testing.assert_array_equal(from_csv.direction, from_json.direction)
    plain = tmp_path / "plain.csv"
    plain.write_text("0,0\n5,0\n10,1\n")
    assert load_path(str(plain)).segment_count == 1


def test_load_path_rejects_unknown_names_and_bad_files(tmp_path):
    with pytest.raises(ParameterError) as info:
        load_path("no_such_path")
    assert info.value.name == "path" and "s_curve" in str(info.value)
    bad = tmp_path / "bad.json"
    bad.write_text("{\"points\": []}")
    with pytest.raises(ParameterError, match="path"):
        load_path(str(bad))
    with pytest.raises(ParameterError, match="path"):
        load_path(str(tmp_path / "missing.csv"))


def test_from_waypoints_validation():
    with pytest.raises(ParameterError, match="waypoints"):
        Path.from_waypoints([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ParameterError, match="waypoints"):
        Path.from_waypoints([[0.0, 0.0]])
    with pytest.raises(ParameterError, match="directions"):
        Path.from_waypoints([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], [1, 0, 1])
    with pytest.raises(ParameterError, match="tip_safety"):
        Path.from_waypoints([[0.0, 0.0], [1.0, 0.0]], settings=SpeedProfileSettings(tip_safety=1.5))
