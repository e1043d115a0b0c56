"""Load-aware plant against closed forms: understeer gradient, tipping speed, load transfer, slopes, side force."""

import math

import pytest

from forklift_cosim.plant.linearise import cornering_stiffness, tip_lateral_accel, understeer_gradient
from forklift_cosim.plant.model import OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import GRAVITY, PlantParams

OUT = {name: index for index, name in enumerate(OUTPUT_NAMES)}
P = PlantParams()


def inputs(drive=0.0, steer=0.0, payload=0.0, slope=0.0, cross_slope=0.0, lateral_force=0.0, valve=0.0):
    return [drive, steer, valve, payload, slope, 0.0, 1.0, cross_slope, lateral_force]


def steady_circle(payload, speed, delta, duration=4.0, fork_height=0.1):
    """Dynamic truck held at speed [m/s] and steer angle [rad] by stiff loops on the motor voltages;
    returns the outputs once the circle is steady."""
    plant = ForkliftPlantModel.from_overrides(model="dynamic", v0=speed, steer_angle0=delta,
                                              fork_height0=fork_height)
    out, integral, h = plant.outputs(), 0.0, 1e-4
    for _ in range(int(duration / h)):
        error = speed - out[OUT["v"]]
        integral += error * h
        drive = 3.0 + 60.0 * error + 200.0 * integral
        steer = 2000.0 * (delta - out[OUT["steer_angle"]]) - 50.0 * out[OUT["steer_rate"]]
        plant.step(h, inputs(drive=drive, steer=steer, payload=payload))
        out = plant.outputs()
    return out


def test_cornering_stiffness_is_proportional_to_the_axle_load():
    for payload in (0.0, 1500.0):
        front, rear = P.axle_loads(payload)
        assert front + rear == pytest.approx(P.mass_total(payload) * GRAVITY, rel=1e-12)
        assert cornering_stiffness(P, payload) == pytest.approx(
            (P.cornering_coefficient_front * front, P.cornering_coefficient_rear * rear), rel=1e-12)
    assert cornering_stiffness(P, 1500.0)[1] < 0.35 * cornering_stiffness(P, 0.0)[1]  # the unloaded steer tyre


# Empty (~0.5 s of CPU) is slow: the payload cancels from the formula (asserted), and 1500 kg runs the same
# load-aware stiffnesses with the load that moves them most.
@pytest.mark.parametrize("payload", [pytest.param(0.0, marks=pytest.mark.slow), 1500.0])
def test_steady_circle_understeer_gradient_matches_the_single_track_formula(payload):
    """delta = -(L kappa + K a_y): K from two steady circles at the same steer angle, read as
    (-tan(delta) - L kappa) / a_y (the exact kinematic part, so only the slip is left)."""
    out = steady_circle(payload, 3.0, -0.03)
    kappa = out[OUT["yaw_rate"]] / out[OUT["v"]]
    measured = (-math.tan(out[OUT["steer_angle"]]) - P.wheelbase * kappa) / out[OUT["lateral_accel"]]
    expected = understeer_gradient(P, payload)
    c_f, c_r = cornering_stiffness(P, payload)
    a = P.cg_x(payload)
    assert expected == pytest.approx(P.mass_total(payload) / P.wheelbase * ((P.wheelbase - a) / c_f - a / c_r))
    assert expected == pytest.approx((1 / P.cornering_coefficient_front - 1 / P.cornering_coefficient_rear)
                                     / GRAVITY, rel=1e-12)  # C = k N: the payload cancels
    assert measured == pytest.approx(expected, rel=0.03)
    assert out[OUT["lateral_velocity"]] < 0.0  # the front axle slides outwards (turning left)


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_load_transfer_ratio_is_one_at_the_predicted_tipping_speed_with_raised_loaded_forks(model):
    payload, fork, radius = 1500.0, 3.0, 4.0
    a_tip = tip_lateral_accel(P, payload, fork)
    delta = -math.atan(P.wheelbase / radius)  # a left turn
    if model == "kinematic":
        speed = math.sqrt(a_tip * radius)
        plant = ForkliftPlantModel.from_overrides(v0=speed, steer_angle0=delta, fork_height0=fork)
        plant.step(0.0, inputs(payload=payload))
        out = plant.outputs()
        assert out[OUT["lateral_accel"]] == pytest.approx(a_tip, rel=1e-12)
        assert out[OUT["load_transfer_ratio"]] == pytest.approx(1.0, rel=1e-12)
        assert out[OUT["tip_margin"]] == pytest.approx(0.0, abs=1e-12)
    else:  # a steady circle: the measured lateral acceleration predicts the ratio, a_y / a_tip
        out = steady_circle(payload, 2.5, delta, duration=3.0, fork_height=fork)
        ratio = out[OUT["lateral_accel"]] / a_tip
        assert 0.5 < ratio < 1.0
        assert out[OUT["load_transfer_ratio"]] == pytest.approx(ratio, rel=5e-3)  # + the speed loop's residual a_x
    # The tilted edge: the ratio is cos(17 deg) = 0.955 of the article's a h / (g d).
    half_track = 0.5 * P.track_front
    d = half_track * (P.wheelbase - P.cg_x(payload)) / math.hypot(P.wheelbase, half_track)
    assert a_tip * P.cg_height(payload, fork) / (GRAVITY * d) == pytest.approx(
        math.hypot(P.wheelbase, half_track) / P.wheelbase, rel=1e-12)


def test_braking_margin_and_the_front_edge():
    """A forward acceleration a_x adds h a_x sin(phi)/(g d) on the diagonal edge; braking loads the front edge."""
    payload, fork = 1500.0, 2.0
    assert tip_lateral_accel(P, payload, fork, accel=1.0) < tip_lateral_accel(P, payload, fork)
    plant = ForkliftPlantModel.from_overrides(v0=2.0, fork_height0=fork)
    plant.step(0.0, inputs(payload=payload))
    for _ in range(2000):  # braking with the drive motor shorted: a_x < 0
        plant.step(1e-4, inputs(drive=-20.0, payload=payload))
    before = plant.outputs()[OUT["v"]]
    plant.step(1e-4, inputs(drive=-20.0, payload=payload))
    out = plant.outputs()
    accel = (out[OUT["v"]] - before) / 1e-4
    assert accel < -0.5
    h = out[OUT["cg_height"]]
    assert out[OUT["load_transfer_ratio"]] == pytest.approx(h * -accel / (GRAVITY * P.cg_x(payload)), rel=1e-3)
    # and the steer wheel unloads by m a_x h / L
    front, rear = P.axle_loads(payload, fork, accel)
    assert out[OUT["steer_wheel_load"]] == pytest.approx(rear, rel=1e-3)
    assert rear < P.axle_loads(payload, fork)[1]


def test_cross_slope_tilts_the_tip_margin_and_pushes_only_the_dynamic_truck_sideways():
    slope, fork, payload = 0.05, 2.0, 800.0
    half_track = 0.5 * P.track_front
    edge = math.hypot(P.wheelbase, half_track)
    d = half_track * (P.wheelbase - P.cg_x(payload)) / edge
    kinematic = ForkliftPlantModel.from_overrides(fork_height0=fork)
    kinematic.step(0.0, inputs(payload=payload, cross_slope=slope))
    out = kinematic.outputs()
    assert out[OUT["load_transfer_ratio"]] == pytest.approx(
        P.cg_height(payload, fork) * math.tan(slope) * P.wheelbase / edge / d, rel=1e-12)
    ys = {}
    for model in ("kinematic", "dynamic"):
        plant = ForkliftPlantModel.from_overrides(model=model, v0=1.5)
        for _ in range(10000):
            plant.step(1e-4, inputs(drive=3.0, cross_slope=slope))
        ys[model] = plant.outputs()[OUT["y"]]
    assert ys["kinematic"] == 0.0
    assert ys["dynamic"] < -1e-3  # the left side is higher: the truck drifts to its right


def test_lateral_force_pushes_the_dynamic_truck_and_counts_in_the_tip_margin():
    force = 2000.0
    plant = ForkliftPlantModel.from_overrides(model="dynamic", v0=1.5)
    for _ in range(10000):
        plant.step(1e-4, inputs(drive=3.0, lateral_force=force))
    out = plant.outputs()
    assert out[OUT["y"]] > 1e-3
    assert out[OUT["lateral_velocity"]] != 0.0
    standing = ForkliftPlantModel.from_overrides()
    standing.step(0.0, inputs(lateral_force=force))
    half_track = 0.5 * P.track_front
    edge = math.hypot(P.wheelbase, half_track)
    d = half_track * (P.wheelbase - P.cg_x(0.0)) / edge
    assert standing.outputs()[OUT["load_transfer_ratio"]] == pytest.approx(
        force / P.mass_empty * P.cg_height(0.0, P.fork_height0) * P.wheelbase / edge / (GRAVITY * d), rel=1e-12)


def test_the_cog_rises_with_the_forks_and_the_yaw_inertia_follows_the_payload_only():
    assert P.cg_height(1500.0, 3.0) > P.cg_height(0.0, 3.0) > P.cg_height(0.0, 0.0)
    assert P.yaw_inertia(1500.0) > P.yaw_inertia(0.0)
    plant = ForkliftPlantModel.from_overrides(fork_height0=2.5)
    plant.step(0.0, inputs(payload=1500.0))
    assert plant.outputs()[OUT["cg_height"]] == pytest.approx(P.cg_height(1500.0, 2.5), rel=1e-12)
