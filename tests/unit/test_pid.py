"""PID law (controllers/pid.py) against closed forms and the article's §2.3-§2.5 behaviour."""

import json
import math

import pytest

from forklift_cosim.controllers.pid import ANTIWINDUP_SCHEMES, PID
from forklift_cosim.plant.params import ParameterError


# --- closed forms of the three terms -----------------------------------------------------------
@pytest.mark.parametrize("kp, ref, meas, ff", [(2.0, 1.0, 0.25, 0.0), (0.5, -3.0, 1.0, 0.7), (7.0, 0.0, 0.0, -1.0)])
def test_pure_p_is_kp_times_error_plus_feedforward(kp, ref, meas, ff):
    pid = PID(kp)
    for _ in range(3):
        u = pid.step(ref, meas, ff, 0.01)
        assert u == pytest.approx(kp * (ref - meas) + ff, abs=1e-12)
        assert pid.p_term == pytest.approx(kp * (ref - meas))
        assert pid.i_term == 0.0 and pid.d_term == 0.0


def test_integral_term_after_n_steps_of_constant_error():
    ki, error, dt = 3.0, 0.4, 0.002
    pid = PID(kp=0.0, ki=ki)
    for n in range(1, 51):
        u = pid.step(error, 0.0, 0.0, dt)
        assert pid.i_term == pytest.approx(ki * error * n * dt, rel=1e-12)  # backward rectangle
        assert u == pytest.approx(pid.i_term)


def test_variable_dt_integrates_with_the_actual_interval():
    ki, error = 2.0, 0.5
    pid = PID(kp=0.0, ki=ki)
    for dt in (0.01, 0.005, 0.02):
        pid.step(error, 0.0, 0.0, dt)
    assert pid.i_term == pytest.approx(ki * error * 0.035, rel=1e-12)


@pytest.mark.parametrize("kp", [2.0, 0.0])
def test_filtered_derivative_of_a_ramp_follows_the_first_order_closed_form(kp):
    kd, n_filter, slope, dt = 0.3, 8.0, -1.5, 0.001
    filter_time = kd / ((kp if kp > 0 else 1.0) * n_filter)  # Tf = kd/(kp N); N alone when kp = 0
    ratio = filter_time / (filter_time + dt)
    pid = PID(kp=kp, kd=kd, derivative_filter=n_filter)  # derivative on the measurement
    for k in range(1000):
        meas = -slope * k * dt  # -meas is the ramp slope * t
        pid.step(0.0, meas, 0.0, dt)
        assert pid.d_term == pytest.approx(kd * slope * (1.0 - ratio**k), rel=1e-9, abs=1e-15)
    assert pid.d_term == pytest.approx(kd * slope, rel=1e-6)


def test_converged_derivative_stays_at_kd_slope_under_variable_dt():
    kd, slope = 0.5, 2.0
    pid = PID(kp=1.0, kd=kd, derivative_on="error")
    t = 0.0
    for _ in range(2000):
        t += 0.001
        pid.step(slope * t, 0.0, 0.0, 0.001)
    for dt in (0.0003, 0.004, 0.0011, 0.02, 0.0005):
        t += dt
        pid.step(slope * t, 0.0, 0.0, dt)
        assert pid.d_term == pytest.approx(kd * slope, rel=1e-9)


def test_derivative_on_measurement_has_no_setpoint_kick():
    kp, kd, dt = 1.0, 0.5, 0.01
    first_after_step = {}
    for where in ("measurement", "error"):
        pid = PID(kp=kp, kd=kd, derivative_on=where)
        for _ in range(10):
            pid.step(0.0, 0.0, 0.0, dt)
        first_after_step[where] = pid.step(1.0, 0.0, 0.0, dt)
    assert first_after_step["measurement"] == pytest.approx(kp * 1.0)  # P only, no derivative of ref
    filter_time = kd / (kp * 10.0)
    assert first_after_step["error"] == pytest.approx(kp + kd / (filter_time + dt))  # the kick
    assert first_after_step["error"] > 5 * first_after_step["measurement"]


# --- anti-windup -----------------------------------------------------------------------------------
def _jam_then_release(scheme: str, plant: str) -> float:
    """Peak output of a PI loop whose plant is jammed for 3 s (actuator saturated), then released."""
    pid = PID(kp=2.0, ki=4.0, u_min=-1.0, u_max=1.0, antiwindup=scheme)
    ref = 1.0 if plant == "integrator" else 0.6  # the first-order plant needs u = ref < u_max
    y, dt, peak = 0.0, 0.01, -math.inf
    for k in range(1500):
        u = pid.step(ref, y, 0.0, dt)
        if k * dt >= 3.0:
            y += (u if plant == "integrator" else (u - y) / 0.5) * dt
            peak = max(peak, y)
    assert y == pytest.approx(ref, abs=0.01)
    return peak - ref


@pytest.mark.parametrize("plant", ["integrator", "first_order"])
@pytest.mark.parametrize("scheme", [s for s in ANTIWINDUP_SCHEMES if s != "none"])
def test_each_antiwindup_scheme_cuts_the_overshoot_after_saturation(scheme, plant):
    overshoot_none = _jam_then_release("none", plant)
    overshoot = _jam_then_release(scheme, plant)
    assert overshoot_none > 0.3
    assert overshoot < 0.5 * overshoot_none


def test_backcalc_moves_the_integral_back_by_dt_over_tt_plus_dt_of_the_excess():
    kp, ki, dt = 1.0, 2.0, 0.1
    pid = PID(kp=kp, ki=ki, u_max=1.0)
    assert pid.tracking_time == pytest.approx(kp / ki)  # Ti without D
    u = pid.step(3.0, 0.0, 0.0, dt)
    unsat = kp * 3.0 + ki * 3.0 * dt
    expected_integral = ki * 3.0 * dt - dt / (pid.tracking_time + dt) * (unsat - 1.0)
    assert u == 1.0 and pid.saturated
    assert pid.i_term == pytest.approx(expected_integral)
    # the closed form of the implicit step: I' = ki e + (u_sat - u)/Tt with u after the update
    assert (pid.i_term - 0.0) / dt == pytest.approx(ki * 3.0 + (1.0 - pid.u_unsat) / pid.tracking_time)


def test_default_tracking_time_is_sqrt_ti_td_with_derivative():
    pid = PID(kp=2.0, ki=0.5, kd=0.25)
    assert pid.tracking_time == pytest.approx(math.sqrt((2.0 / 0.5) * (0.25 / 2.0)))
    assert PID(kp=1.0, ki=0.0).tracking_time == math.inf
    assert PID(kp=1.0, ki=1.0, tracking_time=0.3).tracking_time == 0.3


def test_conditional_freezes_only_while_the_error_pushes_into_saturation():
    pid = PID(kp=1.0, ki=1.0, u_max=1.0, antiwindup="conditional")
    for _ in range(5):
        pid.step(2.0, 0.0, 0.0, 0.1)  # saturated high, error > 0: frozen
    assert pid.i_term == 0.0 and pid.saturated
    pid.step(2.0, 2.5, 0.0, 0.1)  # unsaturated: integrates
    assert pid.i_term == pytest.approx(-0.05)
    pid.step(-0.5, 0.0, 2.0, 0.1)  # ff saturates the output high, error < 0 unwinds it
    assert pid.saturated and pid.i_term == pytest.approx(-0.1)


def test_clamp_bounds_the_integral_term_default_to_the_largest_output_magnitude():
    pid = PID(kp=0.0, ki=10.0, u_min=-2.0, u_max=0.5, antiwindup="clamp")
    assert pid.integrator_limit == 2.0
    for _ in range(100):
        pid.step(1.0, 0.0, 0.0, 0.1)
    assert pid.i_term == 2.0 and pid.u == 0.5
    pid = PID(kp=0.0, ki=10.0, u_min=-2.0, u_max=0.5, antiwindup="clamp", integrator_limit=0.2)
    for _ in range(100):
        pid.step(-1.0, 0.0, 0.0, 0.1)
    assert pid.i_term == -0.2 and pid.u == -0.2


def test_saturation_applies_to_the_sum_with_feedforward():
    pid = PID(kp=1.0, u_min=-1.0, u_max=1.0)
    assert pid.step(0.5, 0.0, 0.8, 0.01) == 1.0
    assert pid.u_unsat == pytest.approx(1.3) and pid.saturated
    assert pid.step(0.5, 0.0, -0.8, 0.01) == pytest.approx(-0.3) and not pid.saturated


def test_equal_runtime_limits_pin_the_output_and_crossed_ones_raise():
    pid = PID(kp=1.0, ki=1.0, u_min=-5.0, u_max=5.0)
    pid.set_limits(0.0, 0.0)
    assert pid.step(1.0, 0.0, 0.0, 0.01) == 0.0
    for u_min, u_max in ((1.0, 0.0), (math.nan, 1.0), ("0", "1")):
        with pytest.raises(ParameterError):
            pid.set_limits(u_min, u_max)
    assert (pid.u_min, pid.u_max) == (0.0, 0.0)


# --- bumpless gain changes ---------------------------------------------------------------------------
@pytest.mark.parametrize("change", [{"kp": 5.0}, {"ki": 0.3}, {"kp": 0.2, "ki": 6.0}, {"kd": 0.4}])
def test_gain_change_mid_run_leaves_the_output_continuous(change):
    dt, error, speed = 0.01, 0.3, 2.0  # the measurement ramps, so the D term is not zero
    pid = PID(kp=1.0, ki=2.0, kd=0.1)
    for k in range(80):
        meas = speed * k * dt
        before = pid.step(meas + error, meas, 0.1, dt)
    assert pid.d_term == pytest.approx(-0.1 * speed)
    pid.set_gains(**change)
    assert pid.p_term + pid.i_term + pid.d_term + 0.1 == pytest.approx(before, abs=1e-12)
    meas = speed * 80 * dt
    after = pid.step(meas + error, meas, 0.1, dt)
    # Same error and rate: u only moves by the new integral increment, never by a kp, kd or ki jump.
    assert abs(after - before - pid.ki * error * dt) < 1e-9


def test_gain_change_while_p_alone_saturates_does_not_plant_windup():
    pid = PID(kp=8.0, ki=1.0, u_min=-0.5, u_max=0.5, antiwindup="conditional")
    for _ in range(10):
        pid.step(0.0, 1.0, 0.0, 0.01)  # error -1: deep in negative saturation
    pid.set_gains(kp=6.0)
    assert pid.i_term == 0.0  # still saturated after the change: nothing to transfer
    assert pid.step(0.0, 1.0, 0.0, 0.01) == -0.5


# --- parameters and inputs -------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, name", [
    ({"kp": -1.0}, "kp"),
    ({"kp": 1.0, "ki": -0.1}, "ki"),
    ({"kp": 1.0, "kd": -2.0}, "kd"),
    ({"kp": math.nan}, "kp"),
    ({"kp": 1.0, "u_min": 1.0, "u_max": 1.0}, "u_min"),
    ({"kp": 1.0, "u_min": 2.0, "u_max": 1.0}, "u_min"),
    ({"kp": 1.0, "u_max": math.nan}, "u_max"),
    ({"kp": 1.0, "antiwindup": "integral_reset"}, "antiwindup"),
    ({"kp": 1.0, "tracking_time": 0.0}, "tracking_time"),
    ({"kp": 1.0, "tracking_time": -1.0}, "tracking_time"),
    ({"kp": 1.0, "derivative_filter": 0.0}, "derivative_filter"),
    ({"kp": 1.0, "derivative_filter": -5.0}, "derivative_filter"),
    ({"kp": 1.0, "derivative_on": "reference"}, "derivative_on"),
    ({"kp": 1.0, "integrator_limit": 0.0}, "integrator_limit"),
])
def test_bad_parameters_raise_parameter_error(kwargs, name):
    with pytest.raises(ParameterError) as info:
        PID(**kwargs)
    assert info.value.name == name


def test_bad_runtime_gain_change_raises_and_leaves_gains_untouched():
    pid = PID(kp=1.0, ki=1.0)
    with pytest.raises(ParameterError):
        pid.set_gains(kp=2.0, ki=-1.0)
    assert (pid.kp, pid.ki) == (1.0, 1.0)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_bad_dt_raises_value_error(dt):
    with pytest.raises(ValueError):
        PID(kp=1.0).step(1.0, 0.0, 0.0, dt)


def test_nan_measurement_raises_and_keeps_the_state():
    pid = PID(kp=1.0, ki=1.0)
    pid.step(1.0, 0.0, 0.0, 0.1)
    with pytest.raises(ValueError):
        pid.step(1.0, math.nan, 0.0, 0.1)
    assert pid.i_term == pytest.approx(0.1)


# --- state save/restore ------------------------------------------------------------------------------------
def test_state_roundtrip_continues_identically():
    pid = PID(kp=1.5, ki=2.0, kd=0.2, u_min=-1.0, u_max=1.0)
    inputs = [(math.sin(0.1 * k) * 2.0, math.cos(0.07 * k), 0.1 * math.sin(0.3 * k), 0.01 + 0.001 * (k % 3))
              for k in range(200)]
    for args in inputs[:100]:
        pid.step(*args)
    state = pid.get_state()
    assert json.loads(json.dumps(state)) == state  # plain floats
    first = [pid.step(*args) for args in inputs[100:]]
    pid.reset()
    pid.set_state(state)
    second = [pid.step(*args) for args in inputs[100:]]
    assert first == second


def test_reset_clears_the_state():
    pid = PID(kp=1.0, ki=1.0, kd=1.0)
    for k in range(10):
        pid.step(1.0, 0.1 * k, 0.0, 0.01)
    pid.reset()
    fresh = PID(kp=1.0, ki=1.0, kd=1.0)
    assert pid.get_state() == fresh.get_state()
    assert pid.step(1.0, 0.5, 0.0, 0.01) == fresh.step(1.0, 0.5, 0.0, 0.01)
