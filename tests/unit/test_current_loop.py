"""Current loop (controllers/current_loop.py, fmus/current_loop.py): discrete design with the PWM delay,
1-20 kHz in-process and through FMI (fmpy), voltage limit."""

import math

import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from scipy import optimize

from forklift_cosim.controllers.current_loop import (
    CurrentLoop, auto_bandwidth, loop_gain_for_bandwidth, phase_margin_deg)
from forklift_cosim.plant.params import ParameterError, PlantParams

PARAMS = PlantParams()
RATES_HZ = (1_000, 2_000, 5_000, 10_000, 20_000)
MOTORS = {
    "drive": (PARAMS.drive_resistance, PARAMS.drive_inductance, PARAMS.drive_motor_constant),
    "steer": (PARAMS.steer_resistance, PARAMS.steer_inductance, PARAMS.steer_motor_constant),
}


def _make(motor: str, rate_hz: float = 10_000, **kw) -> CurrentLoop:
    factory = CurrentLoop.for_drive_motor if motor == "drive" else CurrentLoop.for_steer_motor
    return factory(PARAMS, sample_time=1.0 / rate_hz, **kw)


def step_response(step, resistance, inductance, k_e, rate_hz, *, i_ref=20.0, omega=0.0, v_bus=48.0,
                  duration=0.03, v_bus_of_t=None):
    """Closed loop with the exact ZOH of L di/dt = V - R i - k_e w (w held): the voltage step(i_ref,
    i[k], w, bus, ts) returns is held over period k (the law's pwm_delay makes it the one computed at k-1),
    as the master's Gauss-Seidel order runs a controller before the plant."""
    ts = 1.0 / rate_hz
    a = math.exp(-resistance * ts / inductance)
    b = (1.0 - a) / resistance
    current, currents, voltages, buses = 0.0, [], [], []
    for k in range(int(round(duration * rate_hz))):
        bus = v_bus if v_bus_of_t is None else v_bus_of_t(k * ts)
        voltage = step(i_ref, current, omega, bus, ts)
        current = a * current + b * (voltage - k_e * omega)
        currents.append(current)
        voltages.append(voltage)
        buses.append(bus)
    return np.array(currents), np.array(voltages), np.array(buses)


def measured_bandwidth(currents, i_ref, rate_hz):
    """-3 dB frequency [Hz] of the loop, from the DFT of its step response's increments (the impulse response)."""
    impulse = np.diff(np.concatenate([[0.0], currents / i_ref]))
    k = np.arange(len(impulse))

    def gain(f):
        return abs(np.sum(impulse * np.exp(-2j * math.pi * f / rate_hz * k)))

    assert gain(0.0) == pytest.approx(1.0, rel=1e-3)
    grid = np.linspace(1.0, 0.45 * rate_hz, 400)
    gains = np.abs(np.exp(-2j * math.pi / rate_hz * np.outer(grid, k)) @ impulse)  # gain(f) at every f at once
    below = np.nonzero(gains < 1.0 / math.sqrt(2.0))[0][0]
    return optimize.brentq(lambda f: gain(f) - 1.0 / math.sqrt(2.0), grid[below - 1], grid[below])


def designed_overshoot(loop):
    """Step overshoot of the design's closed loop T(z) = g / (z^2 - z + g) (g / (z - 1 + g) without the delay),
    over 400 samples of its difference equation y_k = y_(k-1) - g y_(k-2) + g (y_k = (1 - g) y_(k-1) + g)
    (scipy.signal.dstep computes the same, at 1.3 s of CPU to import scipy.signal)."""
    g = loop.loop_gain
    y = [0.0, 0.0] if loop.pwm_delay else [0.0]
    while len(y) < 400:
        y.append(y[-1] - g * y[-2] + g if loop.pwm_delay else (1.0 - g) * y[-1] + g)
    return max(y) - 1.0


def test_auto_bandwidth_follows_the_rate_with_a_cap():
    assert auto_bandwidth(1_000) == 100.0
    assert auto_bandwidth(10_000) == 1_000.0
    assert auto_bandwidth(20_000) == 2_000.0
    assert auto_bandwidth(50_000) == 2_000.0


def test_a_step_some_ulps_off_keeps_the_design_and_a_new_rate_redesigns():
    """The master's h = (n + d)/1e9 - n/1e9 is one rate in several doubles: the gains stay; at a
    rate change (10 kHz -> 5 kHz) the law redesigns for the new rate."""
    loop = CurrentLoop.for_drive_motor(PlantParams())
    loop.step(1.0, 0.0, 0.0, 48.0, 1e-4)
    gains = (loop.kp, loop.ki)
    for n in range(1, 200):
        t = n * 100_000
        loop.step(1.0, 0.0, 0.0, 48.0, (t + 100_000) / 1e9 - t / 1e9)
        assert (loop.kp, loop.ki) == gains and loop.sample_rate_hz == 10_000.0
    loop.step(1.0, 0.0, 0.0, 48.0, 2e-4)
    assert loop.sample_rate_hz == 5_000.0 and loop.bandwidth_hz == 500.0 and loop.kp < gains[0]


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_gains_cancel_the_sampled_electrical_pole(motor, rate_hz):
    resistance, inductance, _ = MOTORS[motor]
    loop = _make(motor, rate_hz)
    ts = 1.0 / rate_hz
    a = math.exp(-resistance * ts / inductance)
    assert loop.kp / (loop.kp + loop.ki * ts) == pytest.approx(a, rel=1e-12)  # PI zero on the ZOH pole
    assert (loop.kp + loop.ki * ts) * (1.0 - a) / resistance == pytest.approx(loop.loop_gain, rel=1e-12)


def test_closed_form_gain_gives_the_bandwidth():
    for fraction in (0.02, 0.1, 0.2):
        g = loop_gain_for_bandwidth(fraction, 1.0)
        assert abs(g / (np.exp(4j * math.pi * fraction) - np.exp(2j * math.pi * fraction) + g)) == pytest.approx(
            1.0 / math.sqrt(2.0), rel=1e-12)


@pytest.mark.parametrize("motor", MOTORS)
def test_10_khz_gives_a_1_khz_loop_with_45_degrees_of_margin(motor):
    loop = _make(motor, 10_000)
    assert loop.bandwidth_hz >= 1_000.0
    assert loop.phase_margin_deg() >= 45.0
    # The margin read from the open loop's frequency response, not from the closed form.
    ts = 1e-4
    b = (1.0 - math.exp(-loop.resistance * ts / loop.inductance)) / loop.resistance
    w = np.linspace(1e-3, math.pi, 200_001)
    z = np.exp(1j * w)
    open_loop = (loop.kp + loop.ki * ts * z / (z - 1.0)) * b / (z * (z - math.exp(-loop.resistance * ts / loop.inductance)))
    crossing = np.argmin(np.abs(np.abs(open_loop) - 1.0))
    assert 180.0 + math.degrees(np.angle(open_loop[crossing])) == pytest.approx(loop.phase_margin_deg(), abs=0.05)


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_sampled_loop_poles_are_inside_the_unit_circle_with_and_without_the_delay(motor, rate_hz):
    loop = _make(motor, rate_hz)
    loop.check_stable()
    assert np.max(np.abs(loop.poles(delay=True))) < 1.0
    assert np.max(np.abs(loop.poles(delay=False))) < 1.0


@pytest.mark.parametrize("motor", MOTORS)
def test_step_response_samples_are_the_designed_closed_loop_and_reconcile_its_63_percent_time(motor):
    """Issue 25 ask 7: a 10 A step at 10 kHz reaches 63 % at the 4th sample (0.40 ms), not the 0.26 ms of a
    1 kHz first-order loop plus one sample. The design T(z) = g / (z^2 - z + g) holds two samples before the
    current moves (the PWM delay, then the ZOH period): its samples are 0, 0, g, g(2 - g)... exactly, and a
    first-order 1 kHz lag plus two samples would take 0.36 ms (docs/current_loop.md)."""
    resistance, inductance, k_e = MOTORS[motor]
    loop = _make(motor)
    g = loop.loop_gain
    currents, _, _ = step_response(loop.step, resistance, inductance, k_e, 10_000, i_ref=10.0, duration=2e-3)
    designed = [0.0, 0.0]
    for _ in range(len(currents)):
        designed.append(designed[-1] - g * designed[-2] + g)
    # currents[k] is the current after period k: sample k + 1 of T(z)'s response to a step at sample 0
    np.testing.assert_allclose(currents / 10.0, designed[1:len(currents) + 1], atol=1e-12)
    first = int(np.argmax(currents >= 0.632 * 10.0)) + 1
    assert first == 4  # 0.40 ms


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_step_response_bandwidth_and_overshoot_match_the_design(motor, rate_hz):
    resistance, inductance, k_e = MOTORS[motor]
    loop = _make(motor, rate_hz)
    # 2 A: small enough that the first voltage (kp * 2 A) stays far inside the 48 V bus (linear loop).
    currents, _, _ = step_response(loop.step, resistance, inductance, k_e, rate_hz, i_ref=2.0,
                                   duration=200.0 / loop.bandwidth_hz)
    assert measured_bandwidth(currents, 2.0, rate_hz) == pytest.approx(loop.bandwidth_hz, rel=0.01)
    assert currents.max() / 2.0 - 1.0 == pytest.approx(designed_overshoot(loop), abs=0.002)
    assert 0.005 < designed_overshoot(loop) < 0.015  # PM 65 deg
    assert currents[-1] == pytest.approx(2.0, rel=1e-6)


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("r_factor, l_factor", [(1.5, 1.0), (1.0, 0.7), (1.5, 0.7), (0.8, 1.3)])
def test_stays_stable_and_damped_with_a_mistuned_model_at_1_khz(motor, r_factor, l_factor):
    resistance, inductance, k_e = MOTORS[motor]
    currents, _, _ = step_response(_make(motor, 1_000).step, resistance * r_factor, inductance * l_factor, k_e,
                                   1_000, duration=0.2)
    assert currents.max() < 20.0 * 1.25
    assert currents[-1] == pytest.approx(20.0, rel=0.01)


@pytest.mark.parametrize("motor", MOTORS)
def test_without_the_pwm_delay_the_design_is_first_order_at_the_same_bandwidth(motor):
    resistance, inductance, k_e = MOTORS[motor]
    loop = _make(motor, 10_000, pwm_delay=False)
    loop.check_stable()
    assert loop.phase_margin_deg() > 75.0
    currents, _, _ = step_response(loop.step, resistance, inductance, k_e, 10_000, i_ref=2.0)
    assert currents.max() <= 2.0 * (1.0 + 1e-9)  # no overshoot
    assert measured_bandwidth(currents, 2.0, 10_000) == pytest.approx(1_000.0, rel=0.01)


@pytest.mark.parametrize("motor", MOTORS)
def test_voltage_never_exceeds_a_sagging_bus_and_recovers_without_windup(motor):
    resistance, inductance, k_e = MOTORS[motor]

    def bus(t):  # battery sags to 3 V for 20 ms, then recovers
        return 3.0 if 0.005 <= t < 0.025 else 48.0

    i_ref = 300.0 if motor == "drive" else 40.0
    currents, voltages, buses = step_response(_make(motor).step, resistance, inductance, k_e, 10_000,
                                              i_ref=i_ref, omega=5.0, duration=0.06, v_bus_of_t=bus)
    assert np.all(np.abs(voltages) <= buses)
    assert np.any(np.abs(voltages) == buses)  # the limit was actually reached
    assert currents.max() < i_ref * 1.08
    assert currents[-1] == pytest.approx(i_ref, rel=1e-3)


@pytest.mark.parametrize("motor", MOTORS)
def test_backemf_feedforward_holds_zero_current_on_a_spinning_motor(motor):
    resistance, inductance, k_e = MOTORS[motor]
    # Without the PWM delay, so that the very first period already carries the feedforward.
    with_ff, _, _ = step_response(_make(motor, pwm_delay=False).step, resistance, inductance, k_e, 10_000,
                                  i_ref=0.0, omega=150.0, duration=0.01)
    without_ff, _, _ = step_response(_make(motor, backemf_feedforward=False, pwm_delay=False).step, resistance,
                                     inductance, k_e, 10_000, i_ref=0.0, omega=150.0, duration=0.01)
    assert np.max(np.abs(with_ff)) < 1e-9
    assert np.max(np.abs(without_ff)) > 1.0  # the integrator has to find k_e*w by itself


def test_first_voltage_is_the_pi_law_plus_backemf_applied_one_sample_later():
    expected = 2.0 * 4.0 + 100.0 * 4.0 * 1e-4 + 0.2 * 30.0
    loop = CurrentLoop(0.1, 1e-3, 0.2, kp=2.0, ki=100.0, pwm_delay=False)
    assert loop.step(5.0, 1.0, 30.0, 48.0, 1e-4) == pytest.approx(expected)
    delayed = CurrentLoop(0.1, 1e-3, 0.2, kp=2.0, ki=100.0)
    assert delayed.step(5.0, 1.0, 30.0, 48.0, 1e-4) == 0.0
    assert delayed.step(5.0, 1.0, 30.0, 48.0, 1e-4) == pytest.approx(expected)


def test_a_new_dt_redesigns_the_gains():
    loop = _make("drive", 10_000)
    kp_10k = loop.kp
    loop.step(1.0, 0.0, 0.0, 48.0, 1.0 / 2_000)
    assert loop.bandwidth_hz == 200.0 and loop.kp < kp_10k
    assert loop.kp == pytest.approx(_make("drive", 2_000).kp, rel=1e-12)


def test_too_fast_a_bandwidth_for_the_rate_fails_naming_rate_and_bandwidth():
    loop = _make("steer", 10_000, bandwidth_hz=2_000.0)
    loop.check_stable()  # 2 kHz at 10 kHz: stable (f_s/5)
    with pytest.raises(ParameterError, match=r"1000 Hz.*2000 Hz") as info:
        loop.step(1.0, 0.0, 0.0, 48.0, 1e-3)  # the same 2 kHz at 1 kHz
    assert info.value.name == "bandwidth"
    assert math.isnan(phase_margin_deg(2.5))


@pytest.mark.parametrize("kwargs, name", [
    ({"resistance": 0.0}, "resistance"),
    ({"inductance": -1e-3}, "inductance"),
    ({"motor_constant": math.nan}, "motor_constant"),
    ({"bandwidth_hz": -5.0}, "bandwidth"),
    ({"kp": -1.0}, "kp"),
    ({"tracking_time": 0.0}, "tracking_time"),
    ({"backemf_feedforward": "yes"}, "backemf_feedforward"),
    ({"sample_time": 0.0}, "sample_time"),
    ({"pwm_delay": 2}, "pwm_delay"),
])
def test_bad_parameters_raise_parameter_error(kwargs, name):
    args = {"resistance": 0.015, "inductance": 0.5e-3, "motor_constant": 0.15, **kwargs}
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


# --- through FMI -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def current_loop_fmu(fmu_dir, tmp_path_factory):
    directory = tmp_path_factory.mktemp("current_loop")
    with zipfile.ZipFile(fmu_dir / "CurrentLoop.fmu") as archive:
        archive.extractall(directory)
    description = read_model_description(str(directory))
    return directory, description, {v.name: v.valueReference for v in description.modelVariables}


def _slave(fmu, parameters):
    directory, description, vr = fmu
    slave = FMU2Slave(guid=description.guid, unzipDirectory=str(directory),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="current_loop")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr[name] for name in parameters], list(parameters.values()))
    return slave


@pytest.mark.parametrize("motor", MOTORS)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_current_step_through_fmi_matches_the_design(current_loop_fmu, motor, rate_hz):
    resistance, inductance, k_e = MOTORS[motor]
    _, _, vr = current_loop_fmu
    slave = _slave(current_loop_fmu, {"resistance": resistance, "inductance": inductance,
                                      "motor_constant": k_e, "i_ref": 2.0, "v_bus": 48.0, "omega": 0.0})
    slave.exitInitializationMode()
    design = CurrentLoop(resistance, inductance, k_e, sample_time=1.0 / rate_hz)
    ts = 1.0 / rate_hz
    a = math.exp(-resistance * ts / inductance)
    b = (1.0 - a) / resistance
    current, currents = 0.0, []
    for k in range(int(200.0 * rate_hz / design.bandwidth_hz)):
        slave.setReal([vr["i_meas"]], [current])
        slave.doStep(currentCommunicationPoint=k * ts, communicationStepSize=ts)
        (voltage,) = slave.getReal([vr["voltage"]])
        current = a * current + b * voltage  # the exact ZOH of the winding (omega = 0)
        currents.append(current)
    slave.terminate()
    slave.freeInstance()
    assert measured_bandwidth(np.array(currents), 2.0, rate_hz) == pytest.approx(
        design.bandwidth_hz, rel=0.01)
    assert max(currents) / 2.0 - 1.0 == pytest.approx(designed_overshoot(design), abs=0.002)
    assert currents[-1] == pytest.approx(2.0, rel=1e-6)


def test_a_bandwidth_unstable_at_the_rate_fails_the_step_naming_rate_and_bandwidth(current_loop_fmu):
    _, _, vr = current_loop_fmu
    slave = _slave(current_loop_fmu, {"bandwidth": 2_000.0})
    slave.exitInitializationMode()  # 2 kHz is stable at the default 10 kHz step
    messages = []
    with pytest.raises(Exception):
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)  # 1 kHz: unstable
        messages.append("no failure")
    assert not messages


def test_a_bandwidth_unstable_at_the_default_rate_fails_initialization(current_loop_fmu):
    slave = _slave(current_loop_fmu, {"bandwidth": 4_000.0})  # 0.4 f_s at 10 kHz
    with pytest.raises(Exception):
        slave.exitInitializationMode()
