"""Current loop (controllers/current_loop.py): tuning, sampled-loop stability 1-20 kHz, voltage limit."""

import math

import numpy as np
import pytest

from forklift_cosim.controllers.current_loop import DEFAULT_BANDWIDTH_HZ, CurrentLoop
from forklift_cosim.plant.params import ParameterError, PlantParams

PARAMS = PlantParams()
RATES_HZ = (1_000, 2_000, 5_000, 10_000, 20_000)
MOTORS = {
    "drive": (PARAMS.drive_resistance, PARAMS.drive_inductance, PARAMS.drive_motor_constant),
    "steer": (PARAMS.steer_resistance, PARAMS.steer_inductance, PARAMS.steer_motor_constant),
}


def _make(motor: str, **kw) -> CurrentLoop:
    factory = CurrentLoop.for_drive_motor if motor == "drive" else CurrentLoop.for_steer_motor
    return factory(PARAMS, **kw)


def _step_response(loop, resistance, inductance, k_e, rate_hz, *, i_ref=20.0, omega=100.0, v_bus=48.0,
                   duration=0.03, v_bus_of_t=None):
    """Closed loop with the exact ZOH of L di/dt = V - R i - k_e w (w held): controller output held
    for one period, measurement taken at the start of the period (zero computational delay)."""
    ts = 1.0 / rate_hz
    a = math.exp(-resistance * ts / inductance)
    b = (1.0 - a) / resistance
    current, currents, voltages, buses = 0.0, [], [], []
    for k in range(int(round(duration * rate_hz))):
        bus = v_bus if v_bus_of_t is None else v_bus_of_t(k * ts)
        voltage = loop.step(i_ref, current, omega, bus, ts)
        current = a * current + b * (voltage - k_e * omega)
        currents.append(current)
        voltages.append(voltage)
        buses.append(bus)
    return np.array(currents), np.array(voltages), np.array(buses)


@pytest.mark.parametrize("motor", MOTORS)
def test_default_gains_cancel_the_electrical_pole(motor):
    resistance, inductance, _ = MOTORS[motor]
    loop = _make(motor)
    crossover = 2 * math.pi * DEFAULT_BANDWIDTH_HZ
    assert loop.kp == pytest.approx(inductance * crossover)
    assert loop.ki == pytest.approx(resistance * crossover)
    assert loop.ki / loop.kp == pytest.approx(resistance / inductance)  # PI zero on the RL pole


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_sampled_loop_poles_are_inside_the_unit_circle(motor, rate_hz):
    resistance, inductance, _ = MOTORS[motor]
    loop = _make(motor)
    ts = 1.0 / rate_hz
    a = math.exp(-resistance * ts / inductance)
    b = (1.0 - a) / resistance
    # (z - 1)(z - a) + b ((kp + ki Ts) z - kp) = 0: backward-rectangle PI on the ZOH RL circuit
    poles = np.roots([1.0, -(1.0 + a - b * (loop.kp + loop.ki * ts)), a - b * loop.kp])
    assert np.all(np.abs(poles) < 1.0)
    assert np.all(np.abs(poles.imag) < 1e-12)  # real poles: no ringing


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_step_response_settles_with_small_overshoot_from_1_to_20_khz(motor, rate_hz):
    resistance, inductance, k_e = MOTORS[motor]
    currents, voltages, _ = _step_response(_make(motor), resistance, inductance, k_e, rate_hz)
    assert currents.max() < 20.0 * 1.02
    settled = np.abs(currents - 20.0) < 0.02 * 20.0
    t_settle = (len(settled) - np.argmin(settled[::-1])) / rate_hz if not settled.all() else 0.0
    assert settled[-int(0.02 * rate_hz):].all()  # settled within 10 ms, and stays
    assert t_settle < 0.008
    assert currents[-1] == pytest.approx(20.0, rel=1e-3)  # slow tail: the cancellation is not exact when sampled


@pytest.mark.parametrize("motor", MOTORS)
def test_fast_sampling_approaches_the_first_order_closed_loop(motor):
    """At 20 kHz the sampled loop is close to the continuous design: i = i_ref (1 - exp(-wc t))."""
    resistance, inductance, k_e = MOTORS[motor]
    rate_hz = 20_000
    currents, _, _ = _step_response(_make(motor), resistance, inductance, k_e, rate_hz, duration=0.01)
    crossover = 2 * math.pi * DEFAULT_BANDWIDTH_HZ
    t = np.arange(1, len(currents) + 1) / rate_hz
    assert np.max(np.abs(currents - 20.0 * (1.0 - np.exp(-crossover * t)))) < 0.03 * 20.0


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("r_factor, l_factor", [(1.5, 1.0), (1.0, 0.7), (1.5, 0.7), (0.8, 1.3)])
def test_stays_well_damped_with_a_mistuned_model_at_1_khz(motor, r_factor, l_factor):
    resistance, inductance, k_e = MOTORS[motor]
    currents, _, _ = _step_response(_make(motor), resistance * r_factor, inductance * l_factor, k_e, 1_000,
                                    duration=0.05)
    assert currents.max() < 20.0 * 1.06
    assert currents[-1] == pytest.approx(20.0, rel=0.01)


@pytest.mark.parametrize("motor", MOTORS)
def test_voltage_never_exceeds_a_sagging_bus_and_recovers_without_windup(motor):
    resistance, inductance, k_e = MOTORS[motor]

    def bus(t):  # battery sags to 6 V for 20 ms, then recovers
        return 6.0 if 0.005 <= t < 0.025 else 48.0

    i_ref = 100.0 if motor == "drive" else 40.0
    currents, voltages, buses = _step_response(_make(motor), resistance, inductance, k_e, 10_000,
                                               i_ref=i_ref, omega=20.0, duration=0.06, v_bus_of_t=bus)
    assert np.all(np.abs(voltages) <= buses)
    assert np.any(np.abs(voltages) == buses)  # the limit was actually reached
    assert currents.max() < i_ref * 1.03
    assert currents[-1] == pytest.approx(i_ref, rel=1e-3)


@pytest.mark.parametrize("motor", MOTORS)
def test_backemf_feedforward_holds_zero_current_on_a_spinning_motor(motor):
    resistance, inductance, k_e = MOTORS[motor]
    with_ff, _, _ = _step_response(_make(motor), resistance, inductance, k_e, 10_000, i_ref=0.0, omega=150.0,
                                   duration=0.01)
    without_ff, _, _ = _step_response(_make(motor, backemf_feedforward=False), resistance, inductance, k_e,
                                      10_000, i_ref=0.0, omega=150.0, duration=0.01)
    assert np.max(np.abs(with_ff)) < 1e-9
    assert np.max(np.abs(without_ff)) > 1.0  # the integrator has to find k_e*w by itself


def test_first_voltage_is_the_pi_law_plus_backemf():
    loop = CurrentLoop(0.1, 1e-3, 0.2, kp=2.0, ki=100.0)
    voltage = loop.step(5.0, 1.0, 30.0, 48.0, 1e-4)
    assert voltage == pytest.approx(2.0 * 4.0 + 100.0 * 4.0 * 1e-4 + 0.2 * 30.0)


@pytest.mark.parametrize("kwargs, name", [
    ({"resistance": 0.0}, "resistance"),
    ({"inductance": -1e-3}, "inductance"),
    ({"motor_constant": math.nan}, "motor_constant"),
    ({"bandwidth_hz": 0.0}, "bandwidth_hz"),
    ({"kp": -1.0}, "kp"),
    ({"tracking_time": 0.0}, "tracking_time"),
    ({"backemf_feedforward": "yes"}, "backemf_feedforward"),
])
def test_bad_parameters_raise_parameter_error(kwargs, name):
    args = {"resistance": 0.05, "inductance": 0.5e-3, "motor_constant": 0.15, **kwargs}
    with pytest.raises(ParameterError) as info:
        CurrentLoop(**args)
    assert info.value.name == name


@pytest.mark.parametrize("v_bus", [-1.0, math.nan])
def test_bad_bus_voltage_raises(v_bus):
    with pytest.raises(ValueError):
        _make("drive").step(1.0, 0.0, 0.0, v_bus, 1e-4)


def test_state_roundtrip_continues_identically():
    loop = _make("steer")
    inputs = [(10.0 * math.sin(0.01 * k), 9.0 * math.sin(0.01 * k - 0.1), 50.0, 48.0 - 0.01 * k, 1e-4)
              for k in range(400)]
    for args in inputs[:200]:
        loop.step(*args)
    state = loop.get_state()
    first = [loop.step(*args) for args in inputs[200:]]
    loop.reset()
    loop.set_state(state)
    assert [loop.step(*args) for args in inputs[200:]] == first
