"""Fork height loop (controllers/fork_loop.py) against an in-test copy of the plant's fork hydraulics."""

import json
import math
import random

import pytest

from forklift_cosim.controllers.fork_loop import ForkLoop
from forklift_cosim.plant.params import ParameterError, PlantParams

PARAMS = PlantParams()
CONTROL_DT = 0.01  # 100 Hz, the ForkLoop FMU's default rate
SUBSTEPS = 10  # plant steps per control period (1 ms)


def fork_velocity(p: PlantParams, spool: float, payload: float) -> float:
    """Fork speed [m/s] from the spool position: dead zone, direction-dependent flow gain, droop."""
    dz = p.valve_dead_zone
    opening = math.copysign(max(abs(spool) - dz, 0.0) / (1.0 - dz), spool)
    pressure, empty = p.load_pressure(payload), p.load_pressure(0.0)
    if opening > 0:
        velocity = opening * p.lift_speed_max * math.sqrt((p.supply_pressure - pressure) / (p.supply_pressure - empty))
    else:
        velocity = max(opening * p.lower_speed_max * math.sqrt(pressure / empty), -p.lower_speed_limit)
    return velocity - p.cylinder_leakage * pressure


def simulate(loop, ref_of_t, payload, *, h0, duration, noise_std=0.0, seed=0):
    """Sampled loop: spool s' = (cmd - s)/tau (exact per substep), height integrated at 1 ms, stroke limits."""
    spool_decay = math.exp(-CONTROL_DT / SUBSTEPS / PARAMS.valve_time_constant)
    rng = random.Random(seed)
    height, spool, log = h0, 0.0, []
    for k in range(int(round(duration / CONTROL_DT))):
        t = k * CONTROL_DT
        measured = height + (rng.gauss(0.0, noise_std) if noise_std else 0.0)
        cmd = loop.step(ref_of_t(t), measured, payload, CONTROL_DT)
        for _ in range(SUBSTEPS):
            spool = cmd + (spool - cmd) * spool_decay
            height += fork_velocity(PARAMS, spool, payload) * CONTROL_DT / SUBSTEPS
            height = min(max(height, PARAMS.fork_height_min), PARAMS.fork_height_max)
        log.append((t + CONTROL_DT, height, cmd))
    return log


def _through_dead_zone(opening):
    return math.copysign(PARAMS.valve_dead_zone + (1 - PARAMS.valve_dead_zone) * abs(opening), opening)


# --- set-point steps ------------------------------------------------------------------------------------
@pytest.mark.parametrize("payload", [0.0, 1500.0])
@pytest.mark.parametrize("start, target", [(0.1, 1.2), (1.2, 0.1)])
def test_step_reaches_within_5_mm_with_small_overshoot(payload, start, target):
    log = simulate(ForkLoop(), lambda t: target, payload, h0=start, duration=6.0)
    heights = [h for _, h, _ in log]
    direction = 1.0 if target > start else -1.0
    overshoot = max(direction * (h - target) for h in heights)
    assert overshoot < 0.003
    inside = [abs(h - target) < 0.005 for h in heights]
    first_inside = inside.index(True) * CONTROL_DT
    assert all(inside[inside.index(True):])  # stays inside once in
    g_lift, g_lower, lower_open_max, droop = ForkLoop().flow_gains(payload)
    top_speed = g_lift - droop if direction > 0 else g_lower * lower_open_max + droop
    travel_time = abs(target - start) / top_speed
    assert first_inside < travel_time + 1.0
    assert heights[-1] == pytest.approx(target, abs=0.001)
    assert all(-1.0 <= cmd <= 1.0 for _, _, cmd in log)


def test_lowering_a_heavy_load_never_opens_past_the_speed_cap():
    """Past lower_speed_limit a wider opening adds no speed, so the output limit stops there (no windup)."""
    loop = ForkLoop()
    g_lift, g_lower, lower_open_max, droop = loop.flow_gains(1500.0)
    assert lower_open_max == pytest.approx(PARAMS.lower_speed_limit / g_lower)
    log = simulate(loop, lambda t: 0.1, 1500.0, h0=2.5, duration=5.0)
    commands = [cmd for _, _, cmd in log]
    assert min(commands) == pytest.approx(_through_dead_zone(-lower_open_max), abs=1e-9)
    assert log[-1][1] == pytest.approx(0.1, abs=0.001)


# --- feedforward closed forms ---------------------------------------------------------------------------
def test_flow_gains_match_the_hydraulic_formulas():
    loop = ForkLoop()
    g_lift, g_lower, lower_open_max, droop = loop.flow_gains(0.0)
    assert (g_lift, g_lower, lower_open_max) == pytest.approx((PARAMS.lift_speed_max, PARAMS.lower_speed_max, 1.0))
    assert droop == pytest.approx(PARAMS.cylinder_leakage * PARAMS.carriage_mass * 9.81 / PARAMS.cylinder_area)
    g_lift, g_lower, _, _ = loop.flow_gains(1500.0)
    pressure, empty = PARAMS.load_pressure(1500.0), PARAMS.load_pressure(0.0)
    assert g_lift == pytest.approx(0.5 * math.sqrt((18e6 - pressure) / (18e6 - empty)))
    assert g_lower == pytest.approx(0.4 * math.sqrt(pressure / empty))


@pytest.mark.parametrize("payload", [0.0, 800.0, 1500.0])
def test_gravity_feedforward_is_the_droop_cancelling_opening_through_the_dead_zone(payload):
    loop = ForkLoop()
    g_lift, _, _, droop = loop.flow_gains(payload)
    cmd = loop.step(1.0, 1.0, payload, CONTROL_DT)  # zero error, no reference motion yet
    assert cmd == pytest.approx(_through_dead_zone(droop / g_lift))
    assert fork_velocity(PARAMS, cmd, payload) == pytest.approx(0.0, abs=1e-12)  # the spool at rest holds


@pytest.mark.parametrize("slope", [0.2, -0.3])
def test_rate_feedforward_is_the_reference_rate_over_the_directional_flow_gain(slope):
    payload = 1000.0
    loop = ForkLoop()
    g_lift, g_lower, _, droop = loop.flow_gains(payload)
    for k in range(300):  # the fork follows the ramp exactly, so only the feedforward acts
        height = 1.5 + slope * k * CONTROL_DT
        cmd = loop.step(height, height, payload, CONTROL_DT)
    valve_velocity = slope + droop
    gain = g_lift if valve_velocity > 0 else g_lower
    assert cmd == pytest.approx(_through_dead_zone(valve_velocity / gain), rel=1e-6)


def test_rate_feedforward_removes_the_ramp_following_error():
    def ramp(t):
        return 0.5 + 0.15 * min(t, 6.0)

    errors = {}
    for rate_ff in (True, False):
        log = simulate(ForkLoop(rate_ff=rate_ff), ramp, 500.0, h0=0.5, duration=5.0)
        errors[rate_ff] = max(abs(h - ramp(t)) for t, h, _ in log if 2.0 <= t <= 5.0)
    assert errors[True] < 0.001
    assert errors[True] < 0.2 * errors[False]


# --- holding against droop ---------------------------------------------------------------------------------
def test_holds_height_against_droop_with_gravity_feedforward():
    # The spool starts closed, so the fork sags ~0.5 mm until it reaches the dead-zone edge.
    log = simulate(ForkLoop(), lambda t: 1.5, 1500.0, h0=1.5, duration=20.0)
    assert max(abs(h - 1.5) for t, h, _ in log if t >= 1.0) < 3e-5
    assert abs(log[-1][1] - 1.5) < 3e-6


def test_without_gravity_feedforward_the_integrator_learns_the_droop():
    loop = ForkLoop(gravity_ff=False)
    log = simulate(loop, lambda t: 1.5, 1500.0, h0=1.5, duration=60.0)
    droop = PARAMS.cylinder_leakage * PARAMS.load_pressure(1500.0)
    assert min(1.5 - h for t, h, _ in log if 1.0 <= t <= 3.0) > 3e-4  # sags by ~droop/kp meanwhile
    assert abs(log[-1][1] - 1.5) < 3e-5  # steady error -> 0
    assert loop.pid.i_term == pytest.approx(droop, rel=0.02)  # the I term now carries the droop


def test_noisy_height_does_not_ratchet_the_integrator_through_gain_switching():
    for payload in (0.0, 1500.0):
        log = simulate(ForkLoop(), lambda t: 1.0, payload, h0=1.0, duration=20.0, noise_std=0.0005, seed=3)
        rms = math.sqrt(sum((h - 1.0) ** 2 for _, h, _ in log) / len(log))
        assert rms < 0.0005


# --- dead zone ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("without", [{"dead_zone_compensation": False}, {"dead_zone": 0.0}])
def test_dead_zone_compensation_makes_small_corrections_move_the_fork(without):
    moved = []
    for kwargs in ({}, without):
        log = simulate(ForkLoop(**kwargs), lambda t: 1.0 if t < 1.0 else 1.005, 0.0, h0=1.0, duration=1.5)
        moved.append(log[-1][1] - 1.0)
    assert moved[0] > 0.004
    assert moved[1] < 0.5 * moved[0]


# --- structure --------------------------------------------------------------------------------------------------
def test_gain_set_follows_the_error_sign_with_hysteresis():
    loop = ForkLoop(kp_up=8.0, kp_down=3.0)
    loop.step(1.0, 1.0, 0.0, CONTROL_DT)
    assert loop.direction == "lift"
    loop.step(1.0, 1.003, 0.0, CONTROL_DT)  # inside the 5 mm band: keep
    assert loop.direction == "lift" and loop.pid.kp == 8.0
    loop.step(1.0, 1.2, 0.0, CONTROL_DT)
    assert loop.direction == "lower" and loop.pid.kp == 3.0


def test_reference_beyond_the_stroke_is_the_stroke_end():
    first = simulate(ForkLoop(), lambda t: 5.0, 0.0, h0=2.5, duration=4.0)
    second = simulate(ForkLoop(), lambda t: PARAMS.fork_height_max, 0.0, h0=2.5, duration=4.0)
    assert first == second


@pytest.mark.parametrize("kwargs, name", [
    ({"kp_up": -1.0}, "kp_up"),
    ({"ki_down": math.nan}, "ki_down"),
    ({"dead_zone": 0.95}, "dead_zone"),
    ({"rate_filter_time": -0.01}, "rate_filter_time"),
    ({"gravity_ff": 2}, "gravity_ff"),
    ({"dead_zone_compensation": "on"}, "dead_zone_compensation"),
    ({"antiwindup": "magic"}, "antiwindup"),
    ({"params": PlantParams(valve_time_constant=0.0)}, "valve_time_constant"),
])
def test_bad_parameters_raise_parameter_error(kwargs, name):
    with pytest.raises(ParameterError) as info:
        ForkLoop(**kwargs)
    assert info.value.name == name


@pytest.mark.parametrize("payload, dt", [(-1.0, 0.01), (math.nan, 0.01), (0.0, 0.0), (0.0, math.nan)])
def test_bad_inputs_raise_value_error(payload, dt):
    with pytest.raises(ValueError):
        ForkLoop().step(1.0, 0.5, payload, dt)


def test_state_roundtrip_continues_identically():
    loop = ForkLoop()
    inputs = [(1.0 + 0.8 * math.sin(0.02 * k), 1.0 + 0.75 * math.sin(0.02 * k - 0.2), 700.0, CONTROL_DT)
              for k in range(600)]
    for args in inputs[:300]:
        loop.step(*args)
    state = loop.get_state()
    assert json.loads(json.dumps(state)) == state
    first = [loop.step(*args) for args in inputs[300:]]
    loop.reset()
    loop.set_state(state)
    assert [loop.step(*args) for args in inputs[300:]] == first
