"""The forklift plant against closed forms and the article's formulas (§7, §10, §11, §15)."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace
from fractions import Fraction

import pytest

from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import GRAVITY, ParameterError, PlantParams

OUT = {name: index for index, name in enumerate(OUTPUT_NAMES)}


def inputs(drive=0.0, steer=0.0, valve=0.0, payload=0.0, slope=0.0, stuck=0.0, friction=1.0,
           cross_slope=0.0, lateral_force=0.0):
    return [drive, steer, valve, payload, slope, stuck, friction, cross_slope, lateral_force]


def run(plant, duration, h=1e-3, **input_values):
    """Step for duration [s] with constant inputs; the outputs after every step."""
    held = inputs(**input_values)
    rows = []
    for _ in range(round(duration / h)):
        plant.step(h, held)
        rows.append(plant.outputs())
    return rows


def column(rows, name):
    return [row[OUT[name]] for row in rows]


def steady_motor_speed(p: PlantParams, voltage, mass):
    """Closed-form motor speed [rad/s] on flat ground: V = R i + k w, k i = F_roll r / G + b w."""
    k, r, gear = p.drive_motor_constant, p.wheel_radius, p.drive_gear_ratio
    rolling_torque = p.rolling_resistance * mass * GRAVITY * r / gear  # at the motor
    return (voltage - p.drive_resistance * rolling_torque / k) / (k + p.drive_resistance * p.drive_viscous_friction / k)


# --- §7 / §10: rear-steer kinematics ------------------------------------------------------------
def test_turning_radius_is_wheelbase_over_tan_delta_with_the_rear_steer_sign():
    delta = 0.4
    plant = ForkliftPlantModel.from_overrides(v0=1.0, steer_angle0=delta)
    rows = run(plant, 3.0, drive=15.0)
    radius = 1.6 / math.tan(delta)
    # Steering left (delta > 0) driving forward yaws the truck clockwise: the centre is on the right.
    assert all(yaw_rate < 0.0 for yaw_rate in column(rows, "yaw_rate"))
    assert column(rows, "yaw")[-1] < -0.7
    for row in rows:
        assert math.hypot(row[OUT["x"]], row[OUT["y"]] + radius) == pytest.approx(radius, abs=1e-6)
        assert row[OUT["yaw_rate"]] == pytest.approx(-row[OUT["v"]] * math.tan(delta) / 1.6, rel=1e-12)


def _lossless_truck(speed, delta, **overrides):
    """A truck without rolling or motor friction, so a constant voltage holds its speed."""
    return ForkliftPlantModel.from_overrides(v0=speed, steer_angle0=delta, rolling_resistance=0.0,
                                             drive_viscous_friction=0.0, **overrides)


def _back_emf(speed, p=PlantParams()):
    """Drive voltage [V] that holds speed [m/s] with no losses: zero current, zero force."""
    return p.drive_motor_constant * p.drive_gear_ratio / p.wheel_radius * speed


@pytest.mark.parametrize("speed", [1.0, -1.0])
def test_rear_axle_goes_the_wrong_way_first_only_when_driving_forward(speed):
    """§10.2: Y_R/Delta = v (L s - v)/(L s^2): y_R = v d t - v^2 d t^2 / (2 L) for a steer step d."""
    delta, wheelbase = 0.02, 1.6
    rows = run(_lossless_truck(speed, delta), 4.0, h=0.01, drive=_back_emf(speed))
    rear_y = column(rows, "rear_axle_y")
    for t, y_rear in ((0.05, rear_y[4]), (1.0, rear_y[99]), (4.0, rear_y[-1])):
        assert y_rear == pytest.approx(speed * delta * t - speed**2 * delta * t * t / (2 * wheelbase), rel=0.02)
    final_side = math.copysign(1.0, rear_y[-1])
    assert final_side < 0  # the truck ends up turned right of its start
    if speed > 0:  # non-minimum phase: first to the left, the wrong way
        assert max(rear_y) > 0.005
    else:  # minimum phase in reverse: never on the wrong side
        assert max(rear_y) <= 0.0


@pytest.mark.parametrize("speed", [1.0, -1.0])
def test_front_axle_lateral_response_is_a_double_integrator(speed):
    """§10.2: Y_F/Delta = -v^2/(L s^2): no wrong-way start at the front axle."""
    delta = 0.02
    rows = run(_lossless_truck(speed, delta), 1.0, h=0.01, drive=_back_emf(speed))
    front_y = column(rows, "y")
    assert max(front_y) <= 0.0
    assert front_y[-1] == pytest.approx(-(speed**2) * math.tan(delta) / (2 * 1.6), rel=0.02)


# --- longitudinal: motor, rolling resistance, slope ------------------------------------------------
@pytest.mark.parametrize("configuration", ["counterbalance", "steer_drive"])
def test_steady_speed_on_flat_ground_matches_the_motor_constants(configuration):
    p = PlantParams(configuration=configuration, max_step=5e-4)
    omega = steady_motor_speed(p, 24.0, p.mass_empty + 500.0)
    # Started at the closed-form speed, the truck drifts to its true one within a few 1 s time constants.
    plant = ForkliftPlantModel.from_overrides(configuration=configuration, max_step=5e-4,
                                              v0=omega * p.wheel_radius / p.drive_gear_ratio)
    rows = run(plant, 8.0, h=0.01, drive=24.0, payload=500.0)
    assert rows[-1][OUT["drive_motor_speed"]] == pytest.approx(omega, rel=1e-4)
    assert rows[-1][OUT["v"]] == pytest.approx(omega * p.wheel_radius / p.drive_gear_ratio, rel=1e-4)


def test_holding_still_on_a_3_percent_slope_needs_m_g_sin_r_over_k_g():
    p = PlantParams(max_step=5e-4)
    slope, payload = math.atan(0.03), 1500.0
    hold_current = (p.mass_empty + payload) * GRAVITY * math.sin(slope) * p.wheel_radius / (
        p.drive_motor_constant * p.drive_gear_ratio)
    plant = ForkliftPlantModel(p)
    rows = run(plant, 3.0, h=0.01, drive=p.drive_resistance * hold_current, payload=payload, slope=slope)
    assert rows[-1][OUT["drive_current"]] == pytest.approx(hold_current, rel=1e-3)
    assert abs(rows[-1][OUT["v"]]) < 1e-5
    assert abs(rows[-1][OUT["x"]]) < 1e-3
    # Without the holding current the truck rolls back down the slope.
    released = run(ForkliftPlantModel(p), 3.0, h=0.01, payload=payload, slope=slope)
    assert released[-1][OUT["x"]] < -0.05


def test_truck_at_rest_on_flat_ground_stays_at_rest():
    rows = run(ForkliftPlantModel.from_overrides(), 1.0)
    assert max(abs(v) for v in column(rows, "v")) == 0.0


# --- battery and inverter limit ------------------------------------------------------------------
def test_battery_sags_by_its_internal_resistance_and_limits_the_motor_voltage():
    p = PlantParams()
    plant = ForkliftPlantModel(p)
    idle = plant.outputs()[OUT["battery_voltage"]]
    ocv, r_int = p.battery_open_circuit_voltage, p.battery_internal_resistance
    assert idle == pytest.approx(ocv - r_int * p.auxiliary_power / idle, rel=1e-12)
    huge = run(plant, 0.3, drive=1e3)
    hotter = run(ForkliftPlantModel(p), 0.3, drive=1e4)
    assert huge == hotter  # both clamped to the bus
    for row in huge:
        assert row[OUT["battery_voltage"]] == pytest.approx(ocv - r_int * row[OUT["battery_current"]], rel=1e-12)
    assert huge[-1][OUT["battery_voltage"]] < idle - 5.0


def test_clamped_inverter_and_battery_do_not_oscillate():
    """A command beyond the bus connects the motor to the battery: the terminal voltage follows
    the current smoothly (second differences ~ R_int i'' h^2, micro-volts), never a period-2 swing."""
    p = PlantParams()
    bus = column(run(ForkliftPlantModel(p), 0.5, h=1e-4, drive=1e3), "battery_voltage")
    assert min(bus) > 0.5 * p.battery_open_circuit_voltage + 1.0  # OCV - R i, peak i ~1700 A < OCV / (2 R)
    assert max(abs(c - 2.0 * b + a) for a, b, c in zip(bus, bus[1:], bus[2:])) < 0.01


# --- steer actuator ------------------------------------------------------------------------------
def test_steer_stops_at_its_mechanical_limit_with_zero_rate():
    plant = ForkliftPlantModel.from_overrides()
    rows = run(plant, 2.0, steer=20.0)
    assert max(column(rows, "steer_angle")) == plant.params.steer_angle_max
    assert rows[-1][OUT["steer_angle"]] == plant.params.steer_angle_max
    assert rows[-1][OUT["steer_rate"]] == 0.0
    assert rows[-1][OUT["steer_motor_speed"]] == 0.0


def test_steer_coulomb_friction_grows_with_the_steer_wheel_load_and_the_fault_scale():
    """The loaded truck's steer wheel carries less (§11.1), so the same voltage turns it further;
    the fault scale 3 on the friction turns it less."""
    def angle_after(payload, friction):
        rows = run(ForkliftPlantModel.from_overrides(), 0.5, steer=6.0, payload=payload, friction=friction)
        return rows[-1][OUT["steer_angle"]]
    assert angle_after(1500.0, 1.0) > angle_after(0.0, 1.0) > angle_after(0.0, 3.0) > 0.0


# --- fork hydraulics (§15) ---------------------------------------------------------------------------
def test_forks_do_not_move_inside_the_valve_dead_zone():
    plant = ForkliftPlantModel.from_overrides(cylinder_leakage=0.0)
    for valve in (0.09, -0.09):
        rows = run(plant, 1.0, valve=valve, payload=1000.0)
        assert set(column(rows, "fork_height")) == {plant.params.fork_height0}
    # With leakage the held forks droop at cylinder_leakage * P, more with load.
    p = PlantParams(fork_height0=1.0)
    rows = run(ForkliftPlantModel(p), 1.0, valve=0.05, payload=1000.0)
    droop = p.cylinder_leakage * p.load_pressure(1000.0)
    assert rows[-1][OUT["fork_velocity"]] == pytest.approx(-droop, rel=1e-12)
    assert rows[-1][OUT["fork_height"]] == pytest.approx(1.0 - droop, rel=1e-9)


def test_lifting_is_slower_and_lowering_faster_with_load():
    p = PlantParams(fork_height0=1.5)
    empty_pressure = p.load_pressure(0.0)

    def settled_velocity(valve, payload):  # the spool settles in 16 time constants
        plant = ForkliftPlantModel(replace(p, max_step=1e-3))  # the truck stands: coarse steps do
        return run(plant, 0.8, valve=valve, payload=payload)[-1][OUT["fork_velocity"]]

    for payload in (0.0, 1500.0):
        pressure = p.load_pressure(payload)
        lift = p.lift_speed_max * math.sqrt((p.supply_pressure - pressure) / (p.supply_pressure - empty_pressure))
        assert settled_velocity(1.0, payload) == pytest.approx(lift - p.cylinder_leakage * pressure, rel=1e-6)
    for payload in (0.0, 100.0, 1500.0):  # 1500 kg hits the flow limiter
        pressure = p.load_pressure(payload)
        lower = min(p.lower_speed_max * math.sqrt(pressure / empty_pressure), p.lower_speed_limit)
        assert settled_velocity(-1.0, payload) == pytest.approx(-lower - p.cylinder_leakage * pressure, rel=1e-6)
    assert settled_velocity(1.0, 1500.0) < settled_velocity(1.0, 0.0)
    assert settled_velocity(-1.0, 1500.0) < settled_velocity(-1.0, 100.0) < settled_velocity(-1.0, 0.0)
    # Half-open valve: the opening is rescaled past the dead zone.
    half = (0.5 - p.valve_dead_zone) / (1 - p.valve_dead_zone) * p.lift_speed_max
    assert settled_velocity(0.5, 0.0) == pytest.approx(half - p.cylinder_leakage * empty_pressure, rel=1e-6)


def test_fork_stops_at_its_limits_and_a_jammed_mast_does_not_move():
    p = PlantParams(fork_height0=2.9)
    rows = run(ForkliftPlantModel(p), 1.0, valve=1.0)
    assert rows[-1][OUT["fork_height"]] == p.fork_height_max
    assert rows[-1][OUT["fork_velocity"]] == 0.0
    rows = run(ForkliftPlantModel(PlantParams(fork_height0=0.05)), 1.0, valve=-1.0, payload=800.0)
    assert rows[-1][OUT["fork_height"]] == p.fork_height_min
    jammed = run(ForkliftPlantModel(p), 1.0, valve=-1.0, stuck=1.0)
    assert set(column(jammed, "fork_height")) == {2.9}
    assert set(column(jammed, "fork_velocity")) == {0.0}


def test_pump_power_loads_the_battery_while_lifting():
    p = PlantParams()
    lifting = run(ForkliftPlantModel(p), 0.5, valve=1.0, payload=1500.0)[-1]
    pump = p.load_pressure(1500.0) * p.cylinder_area * (lifting[OUT["fork_velocity"]] + p.cylinder_leakage
                                                        * p.load_pressure(1500.0)) / 0.7
    assert lifting[OUT["battery_current"]] * lifting[OUT["battery_voltage"]] == pytest.approx(
        p.auxiliary_power + pump, rel=1e-9)


# --- tip margin (§11.1) ---------------------------------------------------------------------------
def test_load_transfer_ratio_is_one_at_the_tipping_speed_of_a_steady_turn():
    p = PlantParams(fork_height0=1.5)
    payload, radius, fork = 1000.0, 3.0, 1.5
    mass = p.mass_empty + payload
    cg_height = (p.mass_empty * p.cg_empty_z + p.carriage_mass * (fork - p.fork_height_min)
                 + payload * (fork + p.payload_cg_z)) / mass
    x_cg = (p.mass_empty * p.cg_empty_x + payload * p.payload_cg_x) / mass
    # Distance from (x_cg, 0) to the line from the front wheel (0, T/2) to the steer wheel (L, 0);
    # the lateral force's share normal to that edge, yawed by phi from the truck's axis, is cos(phi).
    half_track = p.track_front / 2
    distance = half_track * (p.wheelbase - x_cg) / math.hypot(p.wheelbase, half_track)
    cos_phi = p.wheelbase / math.hypot(p.wheelbase, half_track)
    tipping_speed = math.sqrt(GRAVITY * distance * radius / (cg_height * cos_phi))
    delta = math.atan(p.wheelbase / radius)
    for speed, expected in ((tipping_speed, 1.0), (tipping_speed / math.sqrt(2), 0.5)):
        plant = ForkliftPlantModel.from_overrides(v0=speed, steer_angle0=delta, fork_height0=fork)
        plant.step(0.0, inputs(payload=payload))
        out = plant.outputs()
        assert out[OUT["cg_height"]] == pytest.approx(cg_height, rel=1e-12)
        assert out[OUT["lateral_accel"]] == pytest.approx(-(speed**2) / radius, rel=1e-12)
        assert out[OUT["load_transfer_ratio"]] == pytest.approx(expected, rel=1e-12)
        assert out[OUT["tip_margin"]] == pytest.approx(1.0 - expected, abs=1e-12)


def test_raising_the_forks_raises_the_load_transfer():
    def ratio(fork):
        plant = ForkliftPlantModel.from_overrides(v0=1.5, steer_angle0=0.5, fork_height0=fork)
        plant.step(0.0, inputs(payload=1500.0))
        return plant.outputs()[OUT["load_transfer_ratio"]]
    assert ratio(2.5) > 2.0 * ratio(0.0) > 0.0


def test_fork_tip_is_ahead_of_the_front_axle():
    p = PlantParams(x0=2.0, y0=1.0, yaw0=math.pi / 2)
    out = ForkliftPlantModel(p).outputs()
    ahead = p.fork_length - p.fork_heel_x  # 1.55 m
    assert out[OUT["fork_tip_x"]] == pytest.approx(2.0, abs=1e-12)
    assert out[OUT["fork_tip_y"]] == pytest.approx(1.0 + ahead, rel=1e-12)
    out = ForkliftPlantModel.from_overrides(x0=2.0).outputs()
    assert out[OUT["fork_tip_x"]] == pytest.approx(2.0 + ahead, rel=1e-12)
    assert out[OUT["rear_axle_y"]] == 0.0


# --- dynamic model -------------------------------------------------------------------------------
def _manoeuvre(model, stiffness_scale=1.0, max_step=1e-4):
    plant = ForkliftPlantModel.from_overrides(
        model=model, v0=1.5, max_step=max_step,
        cornering_coefficient_front=10.0 * stiffness_scale,
        cornering_coefficient_rear=7.0 * stiffness_scale)
    rows = run(plant, 0.7, drive=15.0, steer=6.0)
    return rows + run(plant, 0.5, drive=15.0, steer=-6.0)


def test_kinematic_model_is_the_dynamic_one_with_stiff_tyres():
    kinematic = _manoeuvre("kinematic")

    def error(rows):
        return max(max(abs(a[OUT[n]] - b[OUT[n]]) for n in ("x", "y", "v")) for a, b in zip(rows, kinematic))

    nominal, stiff = error(_manoeuvre("dynamic")), error(_manoeuvre("dynamic", 100.0, 2e-5))
    assert 1e-3 < nominal < 0.02  # the nominal tyres do slip
    assert stiff < nominal / 50  # error ~ 1/stiffness: the kinematic model is the limit
    assert stiff < 2e-4


def test_loaded_trucks_light_steer_wheel_slides_first():
    """§11.1: payload moves the CoG forward, unloading the steer wheel; a quick steer slides it.

    The brush tyre slides fully at tan(alpha) = 3 mu N / C = 3 mu / k, the same slip at any load
    (C = k N), but the loaded truck's steer wheel has a far larger yaw inertia to turn per newton."""
    p = PlantParams(model="dynamic", v0=1.5)

    def peak_utilisation(payload):
        rows = run(ForkliftPlantModel(p), 0.6, drive=20.0, steer=24.0, payload=payload)
        return max(math.tan(abs(row[OUT["rear_slip_angle"]])) for row in rows) * p.cornering_coefficient_rear / (
            3.0 * p.friction_coefficient)

    assert peak_utilisation(0.0) < 0.5 < 1.0 < peak_utilisation(1500.0)


def test_dynamic_model_at_standstill_does_not_move_and_at_low_speed_matches_the_kinematic_one():
    still = run(ForkliftPlantModel.from_overrides(model="dynamic"), 0.5, steer=20.0)
    assert {row[OUT["x"]] for row in still} == {0.0} and {row[OUT["yaw"]] for row in still} == {0.0}
    creeping = [run(_lossless_truck(0.1, 0.5, model=model), 2.0, drive=_back_emf(0.1))
                for model in ("kinematic", "dynamic")]
    for name in ("x", "y", "yaw"):
        assert creeping[1][-1][OUT[name]] == pytest.approx(creeping[0][-1][OUT[name]], rel=5e-3)


# --- energy --------------------------------------------------------------------------------------
def _stored_energy(p: PlantParams, out, payload=0.0):
    """Kinetic energy of the truck (CoG translation, yaw, drive rotor, steer) plus magnetic energy."""
    mass, x_cg = p.mass_total(payload), p.cg_x(payload)
    yaw_rate = out[OUT["yaw_rate"]]
    lateral_cg = out[OUT["lateral_velocity"]] - x_cg * yaw_rate
    steer_inertia = p.steer_rotor_inertia * p.steer_gear_ratio**2 + p.steer_wheel_inertia
    return 0.5 * (mass * (out[OUT["v"]] ** 2 + lateral_cg**2) + p.yaw_inertia(payload) * yaw_rate**2
                  + p.drive_rotor_inertia * out[OUT["drive_motor_speed"]] ** 2
                  + steer_inertia * out[OUT["steer_rate"]] ** 2
                  + p.drive_inductance * out[OUT["drive_current"]] ** 2
                  + p.steer_inductance * out[OUT["steer_current"]] ** 2)


@pytest.mark.parametrize("model, configuration", [("kinematic", "counterbalance"), ("dynamic", "counterbalance"),
                                                  ("kinematic", "steer_drive")])
def test_plant_gains_no_energy_without_input(model, configuration):
    p = PlantParams(model=model, configuration=configuration, v0=2.0, steer_angle0=0.3, steer_rate0=1.0)
    plant = ForkliftPlantModel(p)
    energies = [_stored_energy(p, plant.outputs())]
    energies += [_stored_energy(p, out) for out in run(plant, 3.0)]
    assert all(later <= earlier * (1 + 1e-12) for earlier, later in zip(energies, energies[1:]))
    assert energies[-1] < 0.3 * energies[0]


# --- steer-drive configuration ---------------------------------------------------------------------
def test_steer_drive_kinematics_and_ninety_degree_steering():
    p = PlantParams(configuration="steer_drive", steer_angle_max=math.pi / 2, v0=1.0, steer_angle0=1.0)
    plant = ForkliftPlantModel(p)
    for out in run(plant, 0.5, drive=8.0):
        wheel_speed = out[OUT["drive_motor_speed"]] * p.wheel_radius / p.drive_gear_ratio
        assert out[OUT["v"]] == pytest.approx(wheel_speed * math.cos(1.0), rel=1e-12)
        assert out[OUT["yaw_rate"]] == pytest.approx(-wheel_speed * math.sin(1.0) / p.wheelbase, rel=1e-12)
    # At 90 degrees the truck pivots about its front axle.
    plant = ForkliftPlantModel(PlantParams(configuration="steer_drive", steer_angle_max=math.pi / 2, v0=0.5))
    rows = run(plant, 3.0, steer=20.0, drive=4.0)
    assert rows[-1][OUT["steer_angle"]] == math.pi / 2
    assert abs(rows[-1][OUT["v"]]) < 1e-12
    x_before = rows[-1][OUT["x"]]
    pivoting = run(plant, 1.0, steer=20.0, drive=4.0)
    assert pivoting[-1][OUT["x"]] == pytest.approx(x_before, abs=1e-6)
    assert pivoting[-1][OUT["yaw"]] < rows[-1][OUT["yaw"]] - 0.1


@pytest.mark.parametrize("configuration, angle", [("counterbalance", math.radians(81.0)),
                                                  ("steer_drive", math.radians(91.0))])
def test_steer_limit_beyond_the_configuration_is_rejected(configuration, angle):
    with pytest.raises(ParameterError) as error:
        ForkliftPlantModel(PlantParams(configuration=configuration, steer_angle_max=angle))
    assert error.value.name == "steer_angle_max"


# --- parameters and inputs ---------------------------------------------------------------------------
@pytest.mark.parametrize("name, value", [
    ("mass_empty", 0.0), ("mass_empty", -2000.0), ("mass_empty", math.nan), ("wheelbase", 0.0),
    ("wheelbase", math.nan), ("configuration", "tricycle"), ("model", "magic"), ("steer_angle_max", 0.0),
    ("friction_coefficient", math.inf), ("carriage_mass", 0.0), ("thermal_model", "yes"),
    ("noise_seed", 1.5), ("steer_rate0", math.nan), ("fork_height_min", math.nan), ("max_step", 0.1),
    ("payload_cg_x", -5.0),
])
def test_bad_parameter_raises_parameter_error_naming_it(name, value):
    with pytest.raises(ParameterError) as error:
        ForkliftPlantModel.from_overrides(**{name: value})
    text = str(error.value)
    named = "payload_rated" if name == "payload_cg_x" else name  # that load would tip the truck forward
    assert error.value.name == named and f"'{named}'" in text and "allowed" in text


def test_unknown_parameter_is_rejected():
    with pytest.raises(ParameterError, match="whelbase"):
        ForkliftPlantModel.from_overrides(whelbase=1.6)


def test_nan_input_raises_naming_the_input_and_out_of_range_inputs_are_clamped():
    plant = ForkliftPlantModel.from_overrides()
    for index, name in enumerate(INPUT_NAMES):
        bad = inputs()
        bad[index] = math.nan
        with pytest.raises(ValueError, match=name):
            plant.step(1e-3, bad)
    assert run(ForkliftPlantModel.from_overrides(), 0.3, valve=5.0, payload=-10.0) == run(
        ForkliftPlantModel.from_overrides(), 0.3, valve=1.0, payload=0.0)


# --- time, determinism, save/restore -------------------------------------------------------------------
@pytest.mark.parametrize("h", [0.0013, 1e-5, 0.02, 3e-4])
def test_step_ends_exactly_at_t_plus_h(h):
    plant = ForkliftPlantModel.from_overrides(v0=1.0)
    exact = Fraction(0)
    for _ in range(50):
        plant.step(h, inputs(drive=5.0))
        exact += Fraction(h)
        assert plant.time == float(exact)
    plant.step(0.0, inputs())
    assert plant.time == float(exact)


def test_time_does_not_drift():
    plant = ForkliftPlantModel.from_overrides()
    for _ in range(1000):
        plant.step(0.0013, inputs())
    assert plant.time == 1.3


def test_one_long_step_equals_many_short_ones():
    """The internal step is what matters: 0.02 s is 200 internal steps of 1e-4 s either way."""
    long_step, short_steps = (ForkliftPlantModel.from_overrides(model="dynamic", v0=1.0) for _ in range(2))
    held = inputs(drive=12.0, steer=5.0, valve=0.7, payload=700.0)
    long_step.step(0.02, held)
    for _ in range(200):
        short_steps.step(1e-4, held)
    for a, b in zip(long_step.outputs(), short_steps.outputs()):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12)


def _varying_inputs(k):
    return inputs(drive=15.0 * math.sin(0.01 * k), steer=10.0 * math.cos(0.013 * k), valve=math.sin(0.005 * k),
                  payload=0.0 if k < 150 else 900.0, slope=0.02, friction=1.0 + 0.5 * (k > 400))


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_save_restore_reproduces_the_trajectory_bit_for_bit(model):
    p = PlantParams(model=model, thermal_model=True, position_noise_std=0.01, yaw_noise_std=0.001,
                    speed_noise_std=0.01, fork_height_noise_std=0.002, steer_encoder_counts=4096,
                    drive_encoder_counts=1024, noise_seed=7)
    plant = ForkliftPlantModel(p)
    for k in range(200):
        plant.step(1e-3, _varying_inputs(k))
    snapshot = pickle.dumps(plant.get_state())
    first = []
    for k in range(200, 500):
        plant.step(1e-3, _varying_inputs(k))
        first.append(plant.outputs())
    plant.set_state(pickle.loads(snapshot))
    second = []
    for k in range(200, 500):
        plant.step(1e-3, _varying_inputs(k))
        second.append(plant.outputs())
    assert first == second
    # A second plant run from scratch is identical too.
    twin = ForkliftPlantModel(p)
    for k in range(500):
        twin.step(1e-3, _varying_inputs(k))
    assert twin.outputs() == second[-1]


# --- measurement -----------------------------------------------------------------------------------
def test_noise_and_quantization_corrupt_only_the_outputs():
    noisy_params = PlantParams(position_noise_std=0.01, steer_encoder_counts=1000, noise_seed=3, v0=1.0)
    noisy, clean = ForkliftPlantModel(noisy_params), ForkliftPlantModel.from_overrides(v0=1.0)
    noisy_rows = run(noisy, 1.0, steer=5.0)
    clean_rows = run(clean, 1.0, steer=5.0)
    assert noisy.get_state()["state"] == clean.get_state()["state"]
    errors = [a[OUT["x"]] - b[OUT["x"]] for a, b in zip(noisy_rows, clean_rows)]
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert 0.008 < rms < 0.012
    quantum = 2 * math.pi / 1000
    for row, clean_row in zip(noisy_rows, clean_rows):
        assert row[OUT["steer_angle"]] == round(clean_row[OUT["steer_angle"]] / quantum) * quantum
    assert ForkliftPlantModel.from_overrides(v0=1.0).outputs() == ForkliftPlantModel.from_overrides(v0=1.0).outputs()


def test_drive_encoder_speed_counts_whole_increments_and_keeps_the_angle():
    counts, h = 64, 1e-3
    quantum = 2 * math.pi / counts
    encoder, truth = (ForkliftPlantModel.from_overrides(drive_encoder_counts=n, v0=1.0) for n in (counts, 0))
    true_speeds = [truth.outputs()[OUT["drive_motor_speed"]]] + column(run(truth, 0.5, h=h, drive=13.0),
                                                                       "drive_motor_speed")
    measured = column(run(encoder, 0.5, h=h, drive=13.0), "drive_motor_speed")
    increments = [speed * h / quantum for speed in measured]
    assert all(abs(n - round(n)) < 1e-9 for n in increments)
    assert len(set(measured)) > 1  # the motor turns ~0.8 counts per step
    true_angle = sum(0.5 * h * (a + b) for a, b in zip(true_speeds, true_speeds[1:]))
    assert sum(measured) * h == pytest.approx(true_angle, abs=quantum)


# --- thermal ---------------------------------------------------------------------------------------
def test_winding_heats_by_its_copper_loss_and_a_hot_winding_slows_the_truck():
    p = PlantParams(thermal_model=True, max_step=5e-4)
    rows = run(ForkliftPlantModel(p), 2.0, drive=10.0)
    heat = sum(p.drive_resistance * (1 + p.copper_temperature_coefficient * (row[OUT["winding_temperature"]] - 20))
               * row[OUT["drive_current"]] ** 2 * 1e-3 for row in rows)
    assert rows[-1][OUT["winding_temperature"]] - p.ambient_temperature == pytest.approx(
        heat / p.winding_thermal_capacity, rel=0.01)
    hot = PlantParams(thermal_model=True, ambient_temperature=120.0, max_step=5e-4)
    hot_resistance = hot.drive_resistance * (1 + hot.copper_temperature_coefficient * 100.0)
    expected = steady_motor_speed(replace(hot, drive_resistance=hot_resistance), 24.0, hot.mass_empty)
    hot = replace(hot, v0=expected * hot.wheel_radius / hot.drive_gear_ratio)
    rows = run(ForkliftPlantModel(hot), 8.0, h=0.01, drive=24.0)
    assert rows[-1][OUT["drive_motor_speed"]] == pytest.approx(expected, rel=1e-3)
    assert expected < steady_motor_speed(hot, 24.0, hot.mass_empty) * 0.999
