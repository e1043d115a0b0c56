"""PathLQRTracker in closed loop with the nonlinear rear-steer kinematics (article §8.2, §9, §10.3)."""

import json
import math

import numpy as np
import pytest

from forklift_cosim.controllers.lqr import dlqr
from forklift_cosim.controllers.path import Path, wrap_angle
from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker
from forklift_cosim.plant.linearise import discretize, kinematic_error_model
from forklift_cosim.plant.params import ParameterError, PlantParams

L = PlantParams().wheelbase
STEER_LAG = 0.15  # s, the simulated steer loop (matches the default design model)
SPEED_LAG = 0.3  # s, the simulated speed loop
T = 0.02


def simulate(tracker, pose=None, slip=0.0, duration=60.0, substeps=4, payload=0.0):
    """Plain rear-steer kinematics: x' = v cos(yaw + slip), y' = v sin(yaw + slip), yaw' = -v tan(delta)/L,
    first-order steer and speed lags. slip is a constant side-slip angle (a lateral disturbance).
    Returns a list of (t, x, y, yaw, v, delta, output) until done or the duration."""
    x, y, yaw = pose or tracker.path.pose_at(0.0)
    v = delta = 0.0
    h = T / substeps
    log = []
    for k in range(int(round(duration / T))):
        out = tracker.step(x, y, yaw, v, delta, payload, T)
        log.append((k * T, x, y, yaw, v, delta, out))
        if out.done:
            break
        for _ in range(substeps):
            x += h * v * math.cos(yaw + slip)
            y += h * v * math.sin(yaw + slip)
            yaw += h * (-v * math.tan(delta) / L)
            delta += h * (out.steer_ref - delta) / STEER_LAG
            v += h * (out.speed_ref - v) / SPEED_LAG
    return log


def column(log, name):
    return np.array([getattr(entry[-1], name) for entry in log])


def arc_file(tmp_path, radius=4.0, turn=1.5 * math.pi, lead=4.0):
    """A straight lead-in, then a constant-radius left arc, as a JSON waypoint file."""
    lead_in = [[x, 0.0] for x in np.linspace(-lead, 0.0, 9)[:-1]]
    t = np.linspace(0.0, turn, 80)
    arc = np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))]).tolist()
    file = tmp_path / "arc.json"
    file.write_text(json.dumps({"waypoints": lead_in + arc}))
    return str(file)


# --- error model -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("direction", [1, -1], ids=["forward", "reverse"])
def test_error_rates_match_the_nonlinear_kinematics(direction):
    radius = 5.0
    t = np.linspace(0.0, 1.5 * math.pi, 90)
    path = Path.from_waypoints(np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))]),
                               [direction] * 90)
    v = 0.8 * direction
    steer_ff = -math.atan(direction * L / radius)
    x0, y0, h0 = path.pose_at(3.0)
    x, y, yaw = x0 - 0.2 * math.sin(h0), y0 + 0.2 * math.cos(h0), h0 + 0.1
    dt, hint = 1e-3, None
    records = []
    for k in range(3000):
        delta = steer_ff + 0.05 * math.sin(2.0 * k * dt)
        proj = path.project(x, y, hint)
        hint = proj.index
        records.append((proj.e_y, wrap_angle(yaw - proj.heading), proj.s, delta))
        # RK2 (midpoint) on the kinematics.
        yaw_rate = -v * math.tan(delta) / L
        yawm = yaw + 0.5 * dt * yaw_rate
        x, y, yaw = x + dt * v * math.cos(yawm), y + dt * v * math.sin(yawm), yaw + dt * yaw_rate
    e_y, e_theta, s, delta = (np.array(c) for c in zip(*records))
    kappa = 1.0 / radius
    s_rate = direction * v * np.cos(e_theta) / (1.0 - direction * kappa * e_y)
    predicted = {
        "e_y": v * np.sin(e_theta),
        "s": s_rate,
        "e_theta": -v * np.tan(delta) / L - kappa * s_rate,
    }
    # Integrate the predicted rates and compare with the projected trajectory: the polyline's
    # vertices make finite differences jitter, integrals do not. Off the path the foot point's s
    # has a sawtooth of +/- e_y*ds*kappa/2 (0.6 mm here) from the vertices.
    for name, actual, tolerance in (("e_y", e_y, 5e-4), ("s", s, 2e-3), ("e_theta", e_theta, 5e-4)):
        rate = predicted[name]
        integral = actual[0] + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
        np.testing.assert_allclose(actual, integral, atol=tolerance, err_msg=name)
    assert np.abs(e_y).max() > 0.1 and np.abs(e_theta).max() > 0.05  # not a trivial trajectory
    # Near the path ds/dt ~ |v|, so de_theta/dt ~ -v tan(delta)/L - kappa |v|.
    assert np.all(s_rate > 0.0)


def open_loop_arc_error(direction, delta, radius=4.0, enough=math.inf):
    """Largest |e_y| [m] driving 8 m along an arc with a constant steer angle and no feedback, or the first
    beyond `enough` [m]."""
    t = np.linspace(0.0, math.pi, 60)
    path = Path.from_waypoints(np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))]),
                               [direction] * 60)
    x, y, yaw = path.pose_at(1.0)
    v, dt, hint = 0.8 * direction, 1e-3, None
    worst = 0.0
    for _ in range(int(8.0 / abs(v) / dt)):
        x, y, yaw = x + dt * v * math.cos(yaw), y + dt * v * math.sin(yaw), yaw - dt * v * math.tan(delta) / L
        proj = path.project(x, y, hint)
        hint = proj.index
        worst = max(worst, abs(proj.e_y))
        if worst > enough:
            break
    return worst


@pytest.mark.parametrize("direction", [1, -1], ids=["forward", "reverse"])
def test_curvature_feedforward_alone_holds_the_truck_on_an_arc(direction):
    radius = 4.0
    # -atan(L kappa) forward, +atan(L kappa) in reverse.
    assert open_loop_arc_error(direction, -math.atan(direction * L / radius), radius) < 2e-3
    # The other sign (the front-steer feedforward forward) drives off the arc.
    assert open_loop_arc_error(direction, math.atan(direction * L / radius), radius, enough=1.0) > 1.0


# --- closed loop -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_tracks_the_s_curve(model):
    tracker = PathLQRTracker(PathLQRSettings(path="s_curve", model=model))
    log = simulate(tracker)
    e_y = column(log, "lateral_error")
    assert log[-1][-1].done
    # Measured: 2.3 mm (kinematic design), 2.2 mm (dynamic design).
    assert np.abs(e_y).max() < 0.01
    assert np.abs(column(log, "heading_error")).max() < 0.02
    _, x, y, *_ = log[-1]
    assert math.hypot(x - tracker.path.x[-1], y - tracker.path.y[-1]) < tracker.settings.goal_tolerance
    assert np.all(np.diff(column(log, "progress")) >= -1e-9)


def test_starts_three_metres_off_the_path_and_converges():
    tracker = PathLQRTracker(PathLQRSettings(path="straight"))
    log = simulate(tracker, pose=(0.0, 3.0, 0.0))
    e_y = column(log, "lateral_error")
    times = np.array([entry[0] for entry in log])
    assert log[-1][-1].done
    # e_y's share is capped (steer_share_max) below full lock, the heading term adds to it
    assert 0.5 < np.abs(column(log, "steer_ref")).max() <= PlantParams().steer_angle_max
    # joining at the join speed (Path.join_speed) while the heading is beyond its allowance, then on the path
    assert np.abs(e_y[times > times[-1] - 4.0]).max() < 0.005
    # No integration while e_y is clamped far from the path (anti-windup).
    assert np.all(column(log, "integral")[e_y > 1.0] == 0.0)


def reverse_straight_run(gain_speed, v=-0.8, duration=15.0):
    """Reverse along the x axis (body heading 0) from e_y = 0.1 m with the gain designed at gain_speed."""
    A, B = kinematic_error_model(gain_speed, L, STEER_LAG)
    K, *_ = dlqr(*discretize(A, B, T), np.diag([400.0, 25.0, 0.0]), [[1.0 / 1.2**2]])
    x, y, yaw, delta = 0.0, 0.1, 0.0, 0.0
    h = T / 4
    worst_late = 0.0
    for k in range(int(duration / T)):
        steer_ref = float(np.clip(-K[0] @ [y, yaw, delta], -1.2, 1.2))
        for _ in range(4):
            x, y = x + h * v * math.cos(yaw), y + h * v * math.sin(yaw)
            yaw += h * (-v * math.tan(delta) / L)
            delta += h * (steer_ref - delta) / STEER_LAG
        if k * T > duration - 2.0:
            worst_late = max(worst_late, abs(y))
    return worst_late


def test_forward_gains_are_unstable_in_reverse_and_re_solved_gains_track():
    """§10.3: in reverse v < 0 flips A and B; the gain must be re-solved, not reused."""
    assert reverse_straight_run(gain_speed=-0.8) < 1e-3
    assert reverse_straight_run(gain_speed=+0.8) > 0.5
    # The linear closed loop says the same: forward gain on the reverse model leaves the unit circle.
    A, B = kinematic_error_model(-0.8, L, STEER_LAG)
    Ad, Bd = discretize(A, B, T)
    A_f, B_f = kinematic_error_model(0.8, L, STEER_LAG)
    K_fwd, *_ = dlqr(*discretize(A_f, B_f, T), np.diag([400.0, 25.0, 0.0]), [[1.0 / 1.2**2]])
    assert np.abs(np.linalg.eigvals(Ad - Bd @ K_fwd)).max() > 1.0


def steady_lateral_error(log, t_from, t_to):
    times = np.array([entry[0] for entry in log])
    window = (times > t_from) & (times < t_to)
    return column(log, "lateral_error")[window], log[int(np.argmax(window))]


def test_curvature_feedforward_removes_the_steady_error_on_an_arc(tmp_path):
    path = arc_file(tmp_path)
    errors = {}
    for use_ff in (True, False):
        tracker = PathLQRTracker(PathLQRSettings(path=path, use_feedforward=use_ff, use_integral=False,
                                                 model="kinematic"))  # the kinematic design's steady state
        log = simulate(tracker)
        errors[use_ff], sample = steady_lateral_error(log, 9.0, 13.0)
        if not use_ff:
            # Steady state without feedforward: e_theta = 0, the command's rate is 0 and the steer and
            # the command are delta = -atan(L kappa), from feedback 0 = K_y e_y + (K_delta + K_c) delta
            #   =>  e_y = atan(L kappa) (K_delta + K_c) / K_y   (states e_y, e_theta, delta, delta_c).
            _, _, _, _, v, delta, out = sample
            K = tracker.schedule.gain(v, 0.0)
            predicted = -delta * (K[2] + K[3]) / K[0]  # the measured steer: the truck runs off the 4 m radius
            np.testing.assert_allclose(errors[False], predicted, rtol=0.03)
    assert np.abs(errors[True]).max() < 3e-3  # measured 2.0 mm (0.33 m without the feedforward)
    assert np.abs(errors[False]).min() > 0.02


def test_lqi_removes_the_steady_error_under_a_lateral_disturbance():
    slip = 0.01  # rad of side slip, e.g. from a cross slope
    errors = {}
    for use_integral in (True, False):
        tracker = PathLQRTracker(PathLQRSettings(path="straight", use_integral=use_integral, model="kinematic"))
        log = simulate(tracker, slip=slip)
        errors[use_integral], sample = steady_lateral_error(log, 12.0, 13.0)
        if not use_integral:
            # Without integral: e_theta = -slip and e_y = K_theta*slip/K_y.
            _, _, _, _, v, _, _ = sample
            K = tracker.schedule.gain(v, 0.0)
            np.testing.assert_allclose(errors[False], K[1] * slip / K[0], rtol=0.02)
    assert np.abs(errors[True]).max() < 2e-4
    assert np.abs(errors[False]).min() > 3e-3


def test_integral_share_of_the_steer_is_clamped():
    tracker = PathLQRTracker(PathLQRSettings(path="straight", model="kinematic"))
    log = simulate(tracker, slip=0.3, duration=15.0)
    share = []
    for *_, out in log:
        if not out.done:
            # the integral's static share: K_i I / (K_delta + K_c)  (states e_y, e_theta, delta, I, delta_c)
            K = tracker.schedule.gain(out.gain_speed, 0.0)
            share.append(abs(K[3] * out.integral / (K[2] + K[4])))
    assert max(share) <= tracker.settings.integral_steer_limit + 1e-9
    assert max(share) > 0.9 * tracker.settings.integral_steer_limit


def test_reverse_to_pallet_through_the_cusps_onto_the_pallet():
    tracker = PathLQRTracker(PathLQRSettings(path="reverse_to_pallet"))
    log = simulate(tracker, duration=80.0)
    assert log[-1][-1].done
    segment = column(log, "segment")
    speed_ref = column(log, "speed_ref")
    gain_speed = column(log, "gain_speed")
    speeds = np.array([entry[4] for entry in log])
    switch = int(np.argmax(segment == 1))
    assert segment.max() == tracker.path.segment_count - 1
    # At the cusp the truck had stopped, and the gain turns to the reverse one before it moves.
    first, last = tracker.path.segment_bounds(0)
    _, x, y, *_ = log[switch]
    assert math.hypot(x - tracker.path.x[last], y - tracker.path.y[last]) < 2 * tracker.settings.goal_tolerance
    assert abs(speeds[switch]) < tracker.settings.stop_speed
    assert gain_speed[switch] == -tracker.settings.speed_floor
    assert speed_ref[switch] < 0.0
    # Reversing at speed; a small positive command only to come back after overshooting the next cusp.
    assert speed_ref[segment == 1].min() < -0.5
    assert speed_ref[segment == 1].max() < 0.1
    assert np.abs(column(log, "lateral_error")).max() < 0.02
    # Fork tips at the pallet face.
    _, x, y, yaw, *_ = log[-1]
    plant = PlantParams()
    reach = -plant.fork_heel_x + plant.fork_length
    x_p, y_p, heading_p = tracker.path.pallet
    assert math.hypot(x + reach * math.cos(yaw) - x_p, y + reach * math.sin(yaw) - y_p) < 0.06
    assert abs(wrap_angle(yaw - heading_p)) < 0.01


def test_without_steer_lag_model_the_two_state_design_tracks():
    tracker = PathLQRTracker(PathLQRSettings(path="s_curve", steer_time_constant=0.0, model="kinematic"))
    assert len(tracker.schedule.gain(1.0, 0.0)) == 4  # e_y, e_theta, integral, the command
    log = simulate(tracker)
    assert log[-1][-1].done
    assert np.abs(column(log, "lateral_error")).max() < 0.03


# --- state, latching, validation ---------------------------------------------------------------------
def test_state_round_trip_reproduces_the_outputs():
    tracker = PathLQRTracker(PathLQRSettings(path="s_curve"))
    log = simulate(tracker, duration=4.0)
    inputs = [(x, y + 0.01, yaw, v, delta, 500.0, T) for _, x, y, yaw, v, delta, _ in log]
    state = tracker.get_state()
    first = [tracker.step(*args) for args in inputs]
    tracker.set_state(state)
    second = [tracker.step(*args) for args in inputs]
    assert first == second
    tracker.reset()
    assert tracker.get_state() == {"hint": None, "integral": 0.0, "done": False, "held_steer": None,
                                   "held_ff": None}


def test_done_latches_with_zero_speed_until_reset():
    tracker = PathLQRTracker(PathLQRSettings(path="straight"))
    x, y, yaw = tracker.path.pose_at(tracker.path.length)
    out = tracker.step(x, y, yaw, 0.0, 0.0, 0.0, T)
    assert out.done and out.speed_ref == 0.0 and out.progress == 1.0
    out = tracker.step(x - 1.0, y, yaw, 0.5, 0.0, 0.0, T)
    assert out.done and out.speed_ref == 0.0
    tracker.reset()
    out = tracker.step(x - 1.0, y, yaw, 0.5, 0.0, 0.0, T)
    assert not out.done and out.speed_ref > 0.0


def test_from_rest_at_the_start_the_speed_reference_is_positive():
    tracker = PathLQRTracker(PathLQRSettings(path="s_curve"))
    out = tracker.step(*tracker.path.pose_at(0.0), 0.0, 0.0, 0.0, T)
    assert out.speed_ref > 0.3 and out.gain_speed == tracker.settings.speed_floor


def test_settings_validation():
    with pytest.raises(ParameterError, match="model"):
        PathLQRTracker(PathLQRSettings(model="mpc"))
    with pytest.raises(ParameterError) as info:
        PathLQRTracker(PathLQRSettings(path="nowhere"))
    assert info.value.name == "path"
    with pytest.raises(ParameterError, match="sample_time"):
        PathLQRTracker(PathLQRSettings(sample_time=0.0))
    with pytest.raises(ParameterError, match="speeds"):
        PathLQRTracker(PathLQRSettings(speeds=(-1.0, 0.1, 1.0)))
