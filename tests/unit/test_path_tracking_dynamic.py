"""Path trackers on the DYNAMIC plant model in-process (single-track, tyre slip, plant/model.py):
the understeer feedforward and the slip-consistent rates of PathLQR against closed forms."""

import json
import math

import numpy as np
import pytest

from forklift_cosim.controllers.path import SpeedProfileSettings
from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker, steady_cornering, steady_slip
from forklift_cosim.plant.model import OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import PlantParams

OUT = {name: index for index, name in enumerate(OUTPUT_NAMES)}
T = 0.02  # s, tracker period
INNER = 0.005  # s, the test's steer and speed loops
# Steer: J = 20 kg m^2, 37.5 N m/V, back-EMF damping 582 N m s/rad: V = 120 V/rad * error gives
# w_n = 15 rad/s, zeta ~ 1 (a ~0.13 s loop, as the trackers' design lag). Coulomb friction off: a
# P loop would hold a friction offset, which is the steer loop's business, not the tracker's.
STEER_GAIN = 120.0  # V/rad
SPEED_GAIN = 50.0  # V/(m/s): 12 kN/(m/s) of drive force on 2-3.5 t


def plant_params(**overrides):
    return PlantParams(model="dynamic", steer_coulomb_per_newton=0.0, rolling_resistance=0.0,
                       drive_viscous_friction=0.0, max_step=5e-4, **overrides)


def drive(tracker, plant_p, payload, duration, speed=None, until=math.inf):
    """Closed loop: tracker at 50 Hz -> P loops on the motor voltages at 200 Hz -> dynamic plant.
    speed overrides the tracker's speed reference (a constant-speed circle); the run ends at `duration` [s],
    done, or `until` [m] along the path. Returns the outputs."""
    x, y, yaw = tracker.path.pose_at(0.0)
    plant = ForkliftPlantModel(PlantParams(**{**vars(plant_p), "x0": x, "y0": y, "yaw0": yaw,
                                              "v0": speed or 0.0}))
    back_emf = plant_p.drive_motor_constant * plant_p.drive_gear_ratio / plant_p.wheel_radius
    rows = []
    out = plant.outputs()
    for _ in range(round(duration / T)):
        step = tracker.step(out[OUT["x"]], out[OUT["y"]], out[OUT["yaw"]], out[OUT["v"]], out[OUT["steer_angle"]],
                            payload, T, out[OUT["fork_height"]])
        rows.append((out, step))
        if step.done or step.progress * tracker.path.length >= until:
            break
        v_ref = step.speed_ref if speed is None else speed
        for _ in range(round(T / INNER)):
            steer_v = STEER_GAIN * (step.steer_ref - out[OUT["steer_angle"]])
            drive_v = back_emf * v_ref + SPEED_GAIN * (v_ref - out[OUT["v"]])
            plant.step(INNER, [drive_v, steer_v, 0.0, payload, 0.0, 0.0, 1.0, 0.0, 0.0])
            out = plant.outputs()
    return rows


def circle_file(tmp_path, radius):
    """A short straight lead-in, then 1.5 turns of a left circle, as a JSON waypoint file."""
    lead_in = [[x, 0.0] for x in np.linspace(-3.0, 0.0, 7)[:-1]]
    t = np.linspace(0.0, 3.0 * math.pi, 200)
    arc = np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))]).tolist()
    file = tmp_path / "circle.json"
    file.write_text(json.dumps({"waypoints": lead_in + arc}))
    return str(file)


# --- closed forms -----------------------------------------------------------------------------------------
def axle_stiffness(plant, payload):
    """(C_f, C_r) [N/rad] at constant speed: the plant's coefficient times the static axle load
    N_f = m g b/L, N_r = m g a/L (a = cg_x behind the front axle, b = L - a)."""
    a = plant.cg_x(payload)
    weight = plant.mass_total(payload) * 9.81
    return (plant.cornering_coefficient_front * weight * (plant.wheelbase - a) / plant.wheelbase,
            plant.cornering_coefficient_rear * weight * a / plant.wheelbase)


def understeer_gradient(plant, payload):
    """K_us [rad/(m/s^2)] of the rear-steer single-track model: m/L*(b/C_f - a/C_r)."""
    a = plant.cg_x(payload)
    c_f, c_r = axle_stiffness(plant, payload)
    return plant.mass_total(payload) / plant.wheelbase * ((plant.wheelbase - a) / c_f - a / c_r)


@pytest.mark.parametrize("payload", [0.0, 1500.0])
@pytest.mark.parametrize("v", [1.5, -1.0])
def test_steady_cornering_is_the_single_track_understeer_formula(payload, v):
    """delta = -sigma*L*kappa - K_us*v^2*kappa, K_us = m/L*(b/C_f - a/C_r) (rear steer), and
    steady_slip inverts it: the slip state is the same steady turn."""
    plant = PlantParams()
    kappa = 0.25
    sigma = 1.0 if v > 0 else -1.0
    delta, theta = steady_cornering(v, plant, payload, kappa * abs(v))
    k_us = understeer_gradient(plant, payload)
    assert delta == pytest.approx(-sigma * plant.wheelbase * kappa - k_us * v * v * kappa, rel=1e-9, abs=1e-12)
    # the front axle slides outwards by F_f/C_f: F_f = m*v*r*b/L, its share of the centripetal force
    a = plant.cg_x(payload)
    front_force = plant.mass_total(payload) * v * abs(v) * kappa * (plant.wheelbase - a) / plant.wheelbase
    lateral_velocity, yaw_rate = steady_slip(v, plant, payload, delta)
    assert yaw_rate == pytest.approx(kappa * abs(v), rel=1e-9)
    assert lateral_velocity == pytest.approx(-v * theta, rel=1e-9)
    assert lateral_velocity == pytest.approx(-front_force * abs(v) / axle_stiffness(plant, payload)[0], rel=1e-9)
    # With stiffness proportional to axle load, K_us = (1/g)(1/k_f - 1/k_r) whatever the payload:
    # the steer tyre's smaller coefficient makes the truck oversteer slightly (K_us < 0).
    k_f, k_r = plant.cornering_coefficient_front, plant.cornering_coefficient_rear
    assert k_us == pytest.approx((1.0 / k_f - 1.0 / k_r) / 9.81, rel=1e-2)
    assert k_us < 0.0


# --- closed loop on the dynamic plant --------------------------------------------------------------------------
@pytest.mark.parametrize("payload", [0.0, 1500.0])
def test_understeer_feedforward_gives_zero_steady_state_lateral_error_on_a_circle(tmp_path, payload):
    """No integral action: with the dynamic design (understeer feedforward, the steady slip angle as
    the heading reference, slip rates) e_y settles to ~0 on a 4 m circle at 1.5 m/s; the kinematic
    design, blind to slip, settles off the path by the slip angle's share of its heading gain. 10 s: settled
    by 8 s (measured: the 8-10 s window's peak within 0.05 mm of the 12-14 s one, both designs)."""
    path = circle_file(tmp_path, 4.0)
    plant_p = plant_params()
    settled = {}
    for model in ("dynamic", "kinematic") if payload > 0.0 else ("dynamic",):
        tracker = PathLQRTracker(PathLQRSettings(path=path, model=model, use_integral=False), plant_p)
        rows = drive(tracker, plant_p, payload, 10.0, speed=1.5)
        e_y = np.array([step.lateral_error for _, step in rows])
        settled[model] = np.abs(e_y[-100:]).max()  # the last 2 s, 6 s into the circle
    assert settled["dynamic"] < 2e-3  # measured 1.5 mm (the lateral allowance is 0.3 m, PathLQRSettings)
    if payload > 0.0:
        assert settled["kinematic"] > 5.0 * settled["dynamic"]


@pytest.mark.parametrize("payload, cruise, allowed", [(0.0, 1.5, 0.01), (1500.0, 1.2, 0.03)])
def test_dynamic_design_tracks_the_aisle_turn_on_the_dynamic_plant(payload, cruise, allowed):
    """Measured max |e_y|: 7.8 mm empty at 1.5 m/s; 20 mm at 1500 kg and 1.2 m/s. At rated load only 9 %
    of the weight is on the steer wheel, and its saturating tyre limits the yaw acceleration the
    clothoids need: the profile now enters them at that limit (0.93 m/s, Path.yaw_accel_limit); the
    kinematic design, blind to the steer tyre's slip, reaches 27 mm (0.36 m when the profile entered
    them at 1.2 m/s). Loaded, both designs run until 11.5 m of the 12.9 (520 of 817 steps): past their peaks
    (8.8-8.9 m, the turn's exit) and 2.5 m of straight; the stop is the empty run's."""
    plant_p = plant_params()
    designs = ("dynamic", "kinematic") if payload > 0.0 else ("dynamic",)
    worst = {}
    for model in designs:
        settings = PathLQRSettings(path="aisle_turn_90", model=model,
                                   speed_profile=SpeedProfileSettings(cruise_speed=cruise))
        tracker = PathLQRTracker(settings, plant_p)
        rows = drive(tracker, plant_p, payload, 30.0, until=11.5 if payload > 0.0 else math.inf)
        worst[model] = max(abs(step.lateral_error) for _, step in rows)
        assert rows[-1][1].done if payload == 0.0 else rows[-1][1].progress * tracker.path.length >= 11.5
    assert worst["dynamic"] < allowed
    if payload > 0.0:
        assert worst["kinematic"] > 1.2 * worst["dynamic"]
