"""PathMPPITracker (article §13, after Nav2's nav2_mppi_controller): the pieces of the update against
their formulas, the motion model against closed forms, and closed loops with a rear-steer truck."""

import json
import math

import numpy as np
import pytest

from forklift_cosim.controllers.mppi import (SAVITZKY_GOLAY, Costmap, Critic, CriticWeights, Footprint,
                                             ForkliftModel, PathMPPISettings, PathMPPITracker, default_critics,
                                             parse_obstacles, savitzky_golay, softmax_weights)
from forklift_cosim.plant.params import ParameterError, PlantParams

from fakes import SPEED_LAG, STEER_LAG, kinematic_run

L = PlantParams().wheelbase
BOX = [[9.0, -0.5], [10.0, -0.5], [10.0, 0.5], [9.0, 0.5]]  # a 1 m box across the straight path


simulate = kinematic_run  # (log, poses) of a tracker on the rear-steer truck (tests/fakes.py)


def column(log, name):
    return np.array([getattr(entry[-1], name) for entry in log])


def separation(a, b):
    """The largest gap between the convex polygons a and b (n, 2) along their edge normals: > 0
    exactly when they are disjoint (separating axis theorem), and a lower bound of their distance."""
    gap = -math.inf
    for polygon in (a, b):
        edges = np.roll(polygon, -1, axis=0) - polygon
        for normal in np.column_stack([-edges[:, 1], edges[:, 0]]) / np.hypot(*edges.T)[:, None]:
            pa, pb = a @ normal, b @ normal
            gap = max(gap, pb.min() - pa.max(), pa.min() - pb.max())
    return gap


# --- softmax (§13.3, §13.5) ----------------------------------------------------------------------------------
def test_weights_are_the_softmax_and_an_offset_on_the_costs_changes_nothing():
    costs = np.random.default_rng(1).uniform(0.0, 3.0, 200)
    weights = softmax_weights(costs, 0.3)
    expected = np.exp(-costs / 0.3) / np.exp(-costs / 0.3).sum()
    np.testing.assert_allclose(weights, expected, rtol=1e-12)
    # Costs of 1e4 would underflow exp(-S/lambda) without the min-normalisation.
    np.testing.assert_allclose(softmax_weights(costs + 1.0e4, 0.3), weights, rtol=1e-9)
    assert weights.sum() == pytest.approx(1.0)


def test_temperature_to_zero_picks_the_best_rollout_and_to_infinity_the_mean():
    rng = np.random.default_rng(2)
    costs = rng.uniform(0.0, 3.0, 50)
    samples = rng.normal(size=(50, 7))
    sharp = softmax_weights(costs, 1e-9)
    assert sharp[np.argmin(costs)] == 1.0 and sharp.sum() == 1.0
    np.testing.assert_array_equal(sharp @ samples, samples[np.argmin(costs)])
    flat = softmax_weights(costs, 1e9)
    np.testing.assert_allclose(flat @ samples, samples.mean(axis=0), atol=1e-8)


@pytest.mark.parametrize("temperature, size", [(1e-6, 1.0), (1e9, 200.0)])
def test_effective_sample_size_runs_from_one_to_the_batch(temperature, size):
    tracker = PathMPPITracker(PathMPPISettings(path="straight", batch_size=200, temperature=temperature))
    out = tracker.step(*tracker.path.pose_at(0.0), 0.0, 0.0, 0.0, 0.02)
    assert out.effective_sample_size == pytest.approx(size, rel=1e-6)


# --- Savitzky-Golay --------------------------------------------------------------------------------------------
def test_savitzky_golay_has_the_nine_tap_quadratic_coefficients():
    np.testing.assert_allclose(SAVITZKY_GOLAY * 231.0, [-21, 14, 39, 54, 59, 54, 39, 14, -21])
    impulse = np.zeros((1, 30))
    impulse[0, 15] = 1.0
    smoothed = savitzky_golay(impulse, np.zeros((1, 4)))
    np.testing.assert_allclose(smoothed[0, 11:20], SAVITZKY_GOLAY, atol=1e-15)  # symmetric response
    assert np.all(smoothed[0, :11] == 0.0) and np.all(smoothed[0, 20:] == 0.0)


def test_savitzky_golay_leaves_a_quadratic_unchanged_and_uses_the_history():
    t = np.arange(-4, 40, dtype=float)
    quadratic = 0.3 - 0.2 * t + 0.05 * t**2
    history, sequence = quadratic[None, :4], quadratic[None, 4:]
    smoothed = savitzky_golay(sequence, history)
    # Exact where the window holds the quadratic: from the first sample (history) to the 5th last.
    np.testing.assert_allclose(smoothed[0, :-4], sequence[0, :-4], rtol=1e-12)
    # The end is padded with the last value, so the last samples are bent.
    assert abs(smoothed[0, -1] - sequence[0, -1]) > 0.1
    # A wrong history changes the start.
    assert abs(savitzky_golay(sequence, np.zeros((1, 4)))[0, 0] - sequence[0, 0]) > 0.01


# --- motion model ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [1.2, -0.8], ids=["forward", "reverse"])
def test_rollout_follows_the_rear_steer_circle(speed):
    settings = PathMPPISettings(steer_time_constant=0.0, speed_time_constant=0.0)
    model = ForkliftModel(L, 1.2, settings)
    delta, steps, samples = 0.3, 56, 3
    controls = np.zeros((steps, 2, samples), dtype=np.float32)
    controls[:, 0] = speed  # constant speed, zero steer rate from the steer already set
    references = model.bound(controls, speed, delta, settings.model_dt)
    rollouts = model.rollout((1.0, 2.0, 0.4), speed, delta, controls, references, +1)
    # yaw' = -v tan(delta)/L (rear steer: left steer turns clockwise going forward)
    omega = -speed * math.tan(delta) / L
    t = settings.model_dt * np.arange(1, steps + 1)
    yaw = 0.4 + omega * t
    radius = speed / omega
    x = 1.0 + radius * (np.sin(yaw) - math.sin(0.4))
    y = 2.0 - radius * (np.cos(yaw) - math.cos(0.4))
    np.testing.assert_allclose(rollouts.yaw[:, 0], yaw, atol=1e-4)
    np.testing.assert_allclose(rollouts.x[:, 1], x, atol=2e-3)
    np.testing.assert_allclose(rollouts.y[:, 2], y, atol=2e-3)
    np.testing.assert_allclose(rollouts.progress[-1], speed * t[-1], rtol=1e-5)


def test_bounds_hold_the_rates_and_the_steer_stop_and_the_lags_are_first_order():
    settings = PathMPPISettings()
    model = ForkliftModel(L, 1.2, settings)
    rng = np.random.default_rng(3)
    controls = rng.normal(0.0, 3.0, (56, 2, 400)).astype(np.float32)
    controls[:, 0] += 1.0
    first_dt, dt = 0.02, settings.model_dt
    references = model.bound(controls, 0.5, 1.1, first_dt)
    speed, rate, steer = references[:, 0], controls[:, 1], references[:, 1]
    assert np.abs(speed[0] - 0.5).max() <= settings.accel_max * first_dt + 1e-6
    assert np.abs(np.diff(speed, axis=0)).max() <= settings.accel_max * dt + 1e-6
    assert np.abs(rate).max() <= settings.steer_rate_max + 1e-5
    assert np.abs(steer).max() <= 1.2 + 1e-6 and np.isclose(np.abs(steer).max(), 1.2)  # reaches the stop
    # The steer reference is the integral of the bounded rate, first step over the control period.
    integral = 1.1 + np.cumsum(rate * np.r_[first_dt, [dt] * 55][:, None], axis=0)
    np.testing.assert_allclose(steer, integral, atol=1e-5)
    rollouts = model.rollout((0.0, 0.0, 0.0), 0.4, 0.2, controls, references, +1)
    # Over the first step the lag moves a fraction 1 - exp(-dt/tau) towards the reference; the
    # rollout reports the step's mean, halfway between the values at its ends.
    for axis, start, tau, mean in ((0, 0.4, SPEED_LAG, rollouts.speed), (1, 0.2, STEER_LAG, rollouts.steer)):
        end = start + (1.0 - math.exp(-dt / tau)) * (references[0, axis] - start)
        np.testing.assert_allclose(mean[0], 0.5 * (start + end), atol=1e-6)


# --- obstacles -------------------------------------------------------------------------------------------------
def test_clearance_is_a_lower_bound_within_two_cell_diagonals():
    resolution = 0.05
    costmap = Costmap([np.array(BOX)], [], (0.0, -5.0, 20.0, 5.0), resolution)
    rng = np.random.default_rng(4)
    x = rng.uniform(6.0, 13.0, 2000).astype(np.float32)
    y = rng.uniform(-3.0, 3.0, 2000).astype(np.float32)
    exact = np.hypot(np.maximum(np.maximum(9.0 - x, x - 10.0), 0.0), np.maximum(np.abs(y) - 0.5, 0.0))
    clearance = costmap.clearance(x, y)
    assert np.all(clearance <= exact + 1e-6)
    assert np.all(clearance >= exact - 2.0 * math.sqrt(2.0) * resolution - 1e-6)
    assert costmap.clearance(np.float32([-100.0]), np.float32([0.0]))[0] == Costmap.FAR  # off the map: free


def test_the_footprint_with_the_forks_is_checked_not_the_reference_point():
    settings = PathMPPISettings()
    footprint = Footprint.of_truck(PlantParams(), L, settings.body_width, settings.body_rear_overhang,
                                   settings.footprint_sample_spacing)
    assert footprint.front == pytest.approx(1.55) and footprint.rear == pytest.approx(2.05)
    costmap = Costmap([np.array(BOX)], [], (0.0, -5.0, 20.0, 5.0), settings.costmap_resolution)

    def check(x, y=0.0, yaw=0.0):
        clearance, near, lethal = footprint.check(costmap, np.float32([x]), np.float32([y]), np.float32([yaw]),
                                                  settings.inflation_radius)
        return float(clearance[0]), bool(near[0]), bool(lethal[0])

    # Front axle 1.45 m short of the box, fork tips 10 cm into it.
    assert check(9.0 - 1.45)[2]
    # 30 cm short: free, and the circle cover's clearance is a lower bound of the true 0.3 m.
    clearance, near, lethal = check(9.0 - 1.85)
    assert not lethal and not near and 0.0 < clearance <= 0.3
    # Alongside: the side of the body 8 cm into the box, 25 cm clear.
    assert check(9.5, 1.05 - 0.08)[2]
    assert not check(9.5, 1.05 + 0.25)[2]
    # Turned 90 degrees, the forks point at the box from the side.
    assert check(9.5, -0.5 - 1.45, math.pi / 2)[2] and not check(9.5, -0.5 - 1.8, math.pi / 2)[2]


def test_obstacles_from_json_polygons_and_an_occupancy_grid_file(tmp_path):
    polygons, grids = parse_obstacles(json.dumps([BOX]))
    assert len(polygons) == 1 and not grids
    occupied = np.zeros((20, 20), dtype=int)
    occupied[5:9, 8:12] = 1  # 0.25 m cells from (7, -2): x in [9, 10), y in [-0.75, 0.25)
    file = tmp_path / "map.json"
    file.write_text(json.dumps({"grid": {"resolution": 0.25, "origin": [7.0, -2.0], "occupied": occupied.tolist()}}))
    polygons, grids = parse_obstacles(str(file))
    assert not polygons and grids[0].occupied.sum() == 16
    costmap = Costmap([], grids, (0.0, -5.0, 20.0, 5.0), 0.05)
    inside, outside = costmap.clearance(np.float32([9.5, 9.5]), np.float32([-0.25, 1.5]))
    assert inside == 0.0 and 1.0 < outside <= 1.25
    for bad in ("[[[0, 0], [1, 1]]]", "nowhere.json", "{", str(tmp_path / "map.csv")):
        with pytest.raises(ParameterError) as info:
            parse_obstacles(bad)
        assert info.value.name == "obstacles"


# --- closed loop -----------------------------------------------------------------------------------------------
# 3-5 s of CPU; test_tracks_the_second_bend_of_the_s_curve_and_stops_at_its_end guards the tracking, the
# stop at the end and the speed profile.
@pytest.mark.slow
def test_tracks_the_straight_path_and_stops_at_its_end():
    tracker = PathMPPITracker(PathMPPISettings(path="straight"))
    log, _ = simulate(tracker, period=0.05)  # control period = model_dt: Nav2's whole-step shift
    assert log[-1][-1].done
    # Measured: 3 mm.
    assert np.abs(column(log, "lateral_error")).max() < 0.02
    _, x, y, *_ = log[-1]
    assert math.hypot(x - tracker.path.x[-1], y - tracker.path.y[-1]) < tracker.settings.goal_tolerance
    speeds = np.array([entry[4] for entry in log])
    assert speeds.max() > 0.95 * tracker.path.settings.cruise_speed  # it drives the profile, not below it


# 5-6 s of CPU (481 steps of 1000 rollouts); test_tracks_the_second_bend_of_the_s_curve_and_stops_at_its_end
# guards the tracking on the bends and at the curvature reversal, the limits, the speed profile and the stop.
@pytest.mark.slow
def test_tracks_the_s_curve():
    tracker = PathMPPITracker(PathMPPISettings(path="s_curve"))
    log, _ = simulate(tracker, period=0.04)  # 25 Hz: the warm start shifts by 0.8 model steps
    assert_tracks_and_stops(tracker, log, 0.04)


def test_tracks_the_second_bend_of_the_s_curve_and_stops_at_its_end():
    # From rest at the inflection (curvature 0, 9.74 m): half the reversal, the second bend, its exit and
    # the stop, 304 steps instead of 481 (the first bend is the same turn mirrored).
    tracker = PathMPPITracker(PathMPPISettings(path="s_curve"))
    log, _ = simulate(tracker, period=0.04, pose=tracker.path.pose_at(9.74))
    assert log[0][-1].progress == pytest.approx(0.5, abs=0.01)
    # Measured: 7.0 mm and 9.5 mrad (the whole s-curve: 6.3 mm, 11.7 mrad).
    assert_tracks_and_stops(tracker, log, 0.04)


def assert_tracks_and_stops(tracker, log, period):
    assert log[-1][-1].done
    # Measured on the whole s-curve: 7 mm and 12 mrad (8 mm, 13 mrad at 50 Hz; PathLQR: 2.3 mm).
    assert np.abs(column(log, "lateral_error")).max() < 0.05
    assert np.abs(column(log, "heading_error")).max() < 0.05
    _, x, y, *_ = log[-1]
    assert math.hypot(x - tracker.path.x[-1], y - tracker.path.y[-1]) < tracker.settings.goal_tolerance
    assert np.all(np.diff(column(log, "progress")) >= -1e-3)
    assert np.abs(column(log, "steer_ref")).max() <= tracker.steer_angle_max
    assert np.abs(np.diff(column(log, "steer_ref"))).max() <= tracker.settings.steer_rate_max * period + 1e-9
    speeds = np.array([entry[4] for entry in log])
    assert speeds.max() > 0.95 * tracker.path.settings.cruise_speed  # it drives the profile (measured 0.985)


def test_goes_around_an_obstacle_on_the_path_without_touching_it():
    # From rest 3 m along (the fork tips 4.5 m short of the box), until the whole footprint is past the box
    # (at 6.9 s, measured), not to the stop 10 m further (16.9 s): nothing after can touch it, and the stop
    # is test_tracks_the_second_bend_of_the_s_curve_...'s.
    tracker = PathMPPITracker(PathMPPISettings(path="straight", obstacles=json.dumps([BOX])))
    log, poses = simulate(tracker, period=0.05, duration=7.5, pose=tracker.path.pose_at(3.0))
    box = np.array(BOX)
    assert tracker.footprint.corners(*poses[-1])[:, 0].min() > box[:, 0].max()  # past it: the closest is behind
    assert not column(log, "blocked").any()
    gaps = [separation(tracker.footprint.corners(*pose), box) for pose in poses]
    # Measured: 0.30 m at the closest (0.28 m from the path's start).
    assert min(gaps) > 0.05
    assert np.abs(column(log, "lateral_error")).max() > 1.0  # around it: half the box and half the truck


def test_stops_when_every_rollout_collides():
    # The box overlaps the truck where it stands: nothing it can do is free.
    tracker = PathMPPITracker(PathMPPISettings(path="straight", obstacles=json.dumps([[[0, -1], [1, -1], [1, 1]]])))
    out = tracker.step(*tracker.path.pose_at(0.0), 0.5, 0.1, 0.0, 0.02)
    assert out.blocked and out.speed_ref == 0.0 and out.steer_ref == pytest.approx(0.1)
    assert out.best_cost >= 0.5 * tracker.settings.collision_cost


@pytest.mark.slow
def test_reverse_to_pallet_through_the_cusps():
    tracker = PathMPPITracker(PathMPPISettings(path="reverse_to_pallet"))
    log, _ = simulate(tracker, duration=80.0)
    assert log[-1][-1].done
    assert column(log, "segment").max() == tracker.path.segment_count - 1
    assert np.array([entry[4] for entry in log]).min() < -0.5  # reversed at speed
    # Measured: 10 mm.
    assert np.abs(column(log, "lateral_error")).max() < 0.03


# --- the control cost, critics, determinism, state --------------------------------------------------------------
class Recorder(Critic):
    """Costs nothing; keeps the rollouts it was shown."""

    name = "recorder"

    def cost(self, rollouts, context):
        self.rollouts = rollouts
        return np.zeros(rollouts.x.shape[1])


def test_control_cost_is_gamma_over_sigma_squared_times_bounded_noise_times_control():
    recorder = Recorder(1.0)
    settings = PathMPPISettings(path="straight", batch_size=300)
    tracker = PathMPPITracker(settings, critics=default_critics(CriticWeights(), False) + [recorder])
    pose = tracker.path.pose_at(0.0)
    tracker.step(*pose, 0.0, 0.0, 0.0, 0.02)  # now the nominal drives off: u != 0
    nominal = tracker.get_state()["sequence"]
    assert np.abs(nominal[0]).max() > 0.1
    tracker.critics = [recorder]  # only the control cost remains
    out = tracker.step(*pose, 0.0, 0.0, 0.0, 0.02)
    r = recorder.rollouts
    costs = sum(settings.gamma / std**2 * ((controls - u[:, None]) * u[:, None]).sum(axis=0)
                for controls, u, std in ((r.speed_ref, nominal[0], settings.speed_std),
                                         (r.steer_rate, nominal[1], settings.steer_rate_std)))
    assert out.best_cost == pytest.approx(costs.min(), rel=1e-4, abs=1e-6)
    assert out.mean_cost == pytest.approx(costs.mean(), rel=1e-4, abs=1e-6)


def test_an_added_critic_steers_the_result():
    class StandStill(Critic):
        name = "stand_still"

        def cost(self, rollouts, context):
            return self.weight * np.abs(rollouts.speed).sum(axis=0)

    settings = PathMPPISettings(path="straight", batch_size=300)
    free, held = PathMPPITracker(settings), PathMPPITracker(
        settings, critics=default_critics(settings.weights, False) + [StandStill(100.0)])
    for tracker in (free, held):
        log, _ = simulate(tracker, duration=1.0)
        tracker.final_speed = log[-1][4]
    assert free.final_speed > 0.3 and abs(held.final_speed) < 0.05


def test_same_seed_same_outputs_other_seed_other_outputs():
    def run(seed):
        tracker = PathMPPITracker(PathMPPISettings(path="s_curve", seed=seed, batch_size=300))
        return [entry[-1] for entry in simulate(tracker, duration=0.3)[0]]  # 15 steps, each from the noise

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_state_round_trip_reproduces_the_outputs_and_reset_starts_over():
    tracker = PathMPPITracker(PathMPPISettings(path="s_curve", batch_size=300))
    log, _ = simulate(tracker, duration=0.4)  # under way: 20 steps whose outputs depend on the whole state
    inputs = [(x, y + 0.01, yaw, v, delta, 0.0, 0.02) for _, x, y, yaw, v, delta, _ in log]
    state = tracker.get_state()
    first = [tracker.step(*args) for args in inputs]
    tracker.set_state(state)
    assert [tracker.step(*args) for args in inputs] == first
    tracker.reset()
    fresh = PathMPPITracker(PathMPPISettings(path="s_curve", batch_size=300))
    assert tracker.step(*inputs[0]) == fresh.step(*inputs[0])


def test_done_latches_with_zero_speed_until_reset():
    tracker = PathMPPITracker(PathMPPISettings(path="straight", batch_size=100))
    x, y, yaw = tracker.path.pose_at(tracker.path.length)
    out = tracker.step(x, y, yaw, 0.0, 0.0, 0.0, 0.02)
    assert out.done and out.speed_ref == 0.0 and out.progress == 1.0
    assert tracker.step(x - 1.0, y, yaw, 0.5, 0.0, 0.0, 0.02).done
    tracker.reset()
    assert not tracker.step(x - 1.0, y, yaw, 0.5, 0.0, 0.0, 0.02).done


@pytest.mark.parametrize("change, name", [
    (dict(batch_size=1), "batch_size"), (dict(time_steps=10), "time_steps"), (dict(temperature=0.0), "temperature"),
    (dict(model_dt=-0.05), "model_dt"), (dict(speed_min=0.5), "speed_min"), (dict(seed=-1), "seed"),
    (dict(batch_size=10.5), "batch_size"), (dict(obstacles="[[1, 2]]"), "obstacles"), (dict(path="nowhere"), "path"),
    (dict(weights=CriticWeights(goal=-1.0)), "goal_weight"),
])
def test_settings_validation(change, name):
    with pytest.raises(ParameterError) as info:
        PathMPPITracker(PathMPPISettings(**change))
    assert info.value.name == name


# --- through FMI -------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mppi_fmu(fmu_dir):
    # The session's build (PathMPPI has no native twin): a build of its own here cost 1-2 s of CPU, and
    # failed in a worker that had run a Python FMU in-process before (its bundled pythonfmu, no export library).
    return fmu_dir / "PathMPPI.fmu"


def test_runs_through_fmi_with_obstacles_trajectory_and_state_restore(mppi_fmu):
    from forklift_cosim.orchestration.engine.simulators import FmiSimulator

    fmu = FmiSimulator("tracker", mppi_fmu)
    inputs = ["x", "y", "yaw", "v", "steer_angle", "payload_mass"]
    fmu.configure(inputs, ["steer_ref", "speed_ref", "lateral_error", "progress", "effective_sample_size"])
    fmu.initialize({"path": "straight", "batch_size": 200, "seed": 3, "publish_trajectory": True,
                    "obstacles": json.dumps([BOX])}, {}, 0.0)

    def run(steps, t0):
        out = []
        for k in range(steps):
            fmu.set_inputs([0.05 * k, 0.01, 0.0, 0.3, 0.0, 0.0])
            fmu.do_step(t0 + 0.02 * k, 0.02)
            out.append(fmu.get_outputs())
        return out

    run(10, 0.0)
    trajectory = json.loads(fmu.get_string("optimal_trajectory"))
    assert len(trajectory) == 15 and trajectory[-1][0] > 0.5  # 56 poses, every 4th and the last, ahead
    state = fmu._fmu.getFMUstate()
    first = run(5, 0.2)
    assert first[-1][1] > 0.3 and 1.0 <= first[-1][4] <= 200.0
    fmu._fmu.setFMUstate(state)
    assert run(5, 0.2) == first  # the noise generator's state is saved too
    fmu.terminate()
