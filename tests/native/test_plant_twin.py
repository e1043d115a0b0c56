"""The native plant library (fmus/native/plant_model.c) is the twin of ForkliftPlantModel.

Both are driven step by step with the same inputs, and every output must agree to 1e-9 relative
(with a 1e-12 absolute floor for outputs at 0): both models and configurations, empty and loaded,
slopes, cross slopes, lateral force, the fork moving, the faults, thermal model, noise and encoders,
at 10 kHz and 2 kHz; with the inputs the default cascade sends its plant; with random parameters.
On glibc, where the library and Python share one libm, the outputs are also bit-identical.
A copied state continues bit for bit; bad inputs, step sizes and parameters give the Python's errors.
"""

from __future__ import annotations

import copy
import math
import platform
import random
import re

import pytest

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.forklift.reference import InProcessSimulator
from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import PARAMETER_NAMES, ParameterError, PlantParams
from native.plant_lib import SOURCE_DIR, NativeError, NativePlant, PlantLib, build_plant_lib

RELATIVE = 1e-9
ABSOLUTE_FLOOR = 1e-12
SAME_LIBM = platform.libc_ver()[0] == "glibc"  # Python's math module and the library call the same libm
STATUS = {"input": 2, "step": 3, "parameter": 1}  # plant_model.h's PLANT_BAD_*
NOISY = dict(position_noise_std=0.01, yaw_noise_std=0.002, speed_noise_std=0.02, fork_height_noise_std=0.003,
             steer_encoder_counts=4096, drive_encoder_counts=1024, noise_seed=20240611)
STRUCTURES = [(c, m) for c in ("counterbalance", "steer_drive") for m in ("kinematic", "dynamic")]


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> PlantLib:
    try:
        return PlantLib(build_plant_lib(tmp_path_factory.mktemp("native_plant")))
    except FileNotFoundError as error:
        pytest.skip(str(error))


def compare(python: ForkliftPlantModel, native: NativePlant, steps, label: str) -> dict:
    """Step both through (h, inputs) pairs; assert every output within tolerance; return statistics."""
    worst, differing, rows = 0.0, 0, 0
    first = python.outputs(), native.outputs()
    for k, (h, inputs) in enumerate(steps):
        python.step(h, inputs)
        native.step(h, inputs)
        expected, actual = python.outputs(), native.outputs()
        rows += 1
        if expected == actual:
            continue
        for name, a, b in zip(OUTPUT_NAMES, expected, actual):
            if a != b:
                differing += 1
                error = abs(a - b)
                worst = max(worst, error / max(abs(a), ABSOLUTE_FLOOR))
                assert error <= RELATIVE * max(abs(a), ABSOLUTE_FLOOR / RELATIVE), (
                    f"{label}: step {k} (h={h!r}): {name} = {b!r} natively, {a!r} in Python")
    return {"rows": rows, "worst": worst, "differing": differing, "first": first, "last": (expected, actual)}


# --- synthetic input sequences ----------------------------------------------------------------------
def synthetic(scenario: str, h: float, duration: float):
    """(h, inputs) for duration seconds: voltages in the cascade's range, with each scenario's extras."""
    steps = int(round(duration / h))
    for k in range(steps):
        t = k * h
        drive = 24.0 * math.sin(0.9 * t) + 6.0 * math.sin(31.0 * t)  # forward and back, with ripple
        steer = 12.0 * math.sin(2.3 * t) * (1.0 if t % 1.0 < 0.7 else -1.0)  # steps reverse the steer motor
        valve = 0.8 * math.sin(1.7 * t) if t % 1.5 < 1.2 else 0.05  # lift, lower, inside the dead zone
        payload = slope = cross = lateral = 0.0
        stuck, friction = 0.0, 1.0
        if scenario == "loaded":
            payload = 0.0 if t < 0.4 else 1400.0 if t < 2.0 else 900.0  # picked up, partly unloaded
            slope, cross = 0.06, -0.04
            lateral = 800.0 * math.sin(1.3 * t)
        elif scenario == "faults":
            payload = 600.0
            stuck = 1.0 if 0.8 < t < 1.6 else 0.0  # the mast jams while the valve is open
            friction = 3.0 if t < 1.2 else 0.0 if t < 2.0 else 1.0  # steer friction fault, then none
            slope = -0.05
        elif scenario == "overvoltage":  # commands beyond the bus clamp to the battery
            drive = 70.0 * math.sin(2.0 * t)
            steer = -60.0 if t % 0.8 < 0.4 else 60.0
            payload, cross, lateral = 1000.0, 0.08, -1500.0
        yield h, [drive, steer, valve, payload, slope, stuck, friction, cross, lateral]


SCENARIOS = {
    "empty": {},
    "loaded": {},
    "faults": {},
    "overvoltage": {},
    "noisy": dict(NOISY, thermal_model=True),  # the loaded inputs, measured through noise and encoders
}


RATES = [(10_000, 0.25), (2_000, 1.0), (10_000, 3.0), (2_000, 3.0)]  # Hz, s: the last two only slow
# The default suite's cases, at 2 kHz (5 substeps a step): together they take every line and branch of
# plant_model.c that the 40 cases at the two default rates take, but one (gcov, measured): a step of a single
# substep, which the 10 kHz cascade inputs below and random parameter set #3 take. Every scenario's inputs are
# in them (noisy drives the loaded inputs). The other 75 cases are slow (0.1-0.6 s of CPU each).
DEFAULT_CASES = {("steer_drive", "dynamic", "noisy"), ("steer_drive", "kinematic", "overvoltage"),
                 ("steer_drive", "dynamic", "overvoltage"), ("counterbalance", "kinematic", "faults"),
                 ("counterbalance", "dynamic", "loaded")}


def _grid() -> list:
    cases = []
    for configuration, model in STRUCTURES:
        for scenario in SCENARIOS:
            for rate_hz, duration in RATES:
                default = (rate_hz, duration) == (2_000, 1.0) and (configuration, model, scenario) in DEFAULT_CASES
                values = (configuration, model, scenario, rate_hz, duration)
                cases.append(pytest.param(*values, id="-".join(map(str, values)),
                                          marks=() if default else pytest.mark.slow))
    return cases


@pytest.mark.parametrize("configuration,model,scenario,rate_hz,duration", _grid())
def test_native_plant_agrees_with_the_python_model(lib, configuration, model, scenario, rate_hz, duration):
    params = PlantParams(configuration=configuration, model=model, v0=0.5, steer_angle0=0.1,
                         **SCENARIOS[scenario])
    h = 1.0 / rate_hz
    inputs = "loaded" if scenario == "noisy" else scenario
    stats = compare(ForkliftPlantModel(params), NativePlant(lib, params), synthetic(inputs, h, duration),
                    f"{configuration}/{model}/{scenario}/{rate_hz} Hz")
    assert stats["rows"] == round(duration * rate_hz)
    if SAME_LIBM:
        assert stats["differing"] == 0, f"not bit-identical: worst relative difference {stats['worst']:.3g}"
    # The scenario moved the truck, its steer and its forks (the comparison was not of a parked truck).
    first, last = stats["first"][0], stats["last"][0]
    out = dict(zip(OUTPUT_NAMES, last))
    assert math.hypot(out["x"] - first[0], out["y"] - first[1]) > 0.05
    assert out["steer_angle"] != first[OUTPUT_NAMES.index("steer_angle")]
    assert out["fork_height"] != first[OUTPUT_NAMES.index("fork_height")]


# --- the default cascade's own plant inputs ------------------------------------------------------------
class PlantInputs(Observer):
    """The plant's step sizes and inputs (INPUT_NAMES order) at every one of its steps, and its outputs.
    An input the master does not move (fork_stuck, a Boolean) keeps its start value from `held`."""

    def __init__(self, held: dict):
        self.held = held

    def subscriptions(self, run):
        self.rows = []
        self.plant = next(i for i, c in enumerate(run.components) if c.name == "plant")
        component = run.components[self.plant]
        self.index = [component.input_names.index(n) if n in component.input_names else None for n in INPUT_NAMES]
        self.outputs = [component.output_names.index(n) for n in OUTPUT_NAMES]
        self.period_ns = component.period_ns
        return {self.plant: 1}

    def on_step(self, component, t_ns, inputs, outputs):
        start = t_ns - self.period_ns
        h = t_ns / 1e9 - start / 1e9  # the master's step size (orchestration/engine/master.py)
        row = [float(self.held[n]) if i is None else float(inputs[i]) for n, i in zip(INPUT_NAMES, self.index)]
        self.rows.append((h, row, [outputs[i] for i in self.outputs]))


@pytest.fixture(scope="module")
def cascade_plant_inputs(fmu_dir):
    """0.5 s of the default cascade (PathLQR on its pallet approach, dynamic plant, 800 kg on the forks, the
    fork lifting to 1 m), run in-process on the Python laws: its plant's inputs at each of its 10 kHz steps.
    The start holds what the first second sends (measured): the drive voltage's whole range, -0.6 to 50 V, in
    its first 0.2 s, the valve open all along, the steer at 0 on the straight start; 1 s doubled the cost."""
    system = prepare_system("forklift", stop_time=0.5)
    plant, fork = system.component("plant"), system.component("fork")
    system = system.with_component("plant", inputs={**plant.inputs, "payload_mass": 800.0})
    system = system.with_component("fork", inputs={**fork.inputs, "height_ref": 1.0})
    grab = PlantInputs(system.component("plant").inputs)
    Execution(system, fmu_dir=fmu_dir, simulator_factory=InProcessSimulator.factory).run(observers=[grab])
    return grab.rows


@pytest.mark.parametrize("configuration,model", [
    s if s == ("counterbalance", "dynamic") else pytest.param(*s, marks=pytest.mark.slow) for s in STRUCTURES])
def test_native_plant_agrees_on_the_default_cascades_inputs(lib, cascade_plant_inputs, configuration, model):
    rows = cascade_plant_inputs
    assert len(rows) == 5_000
    drive = [inputs[0] for _, inputs, _ in rows]
    assert max(drive) - min(drive) > 5.0  # the current loop's voltages, not a constant
    params = PlantParams(configuration=configuration, model=model)
    python = ForkliftPlantModel(params)
    python.step(0.0, rows[0][1])  # as the FMU takes in its start inputs
    native = NativePlant(lib, params)
    native.step(0.0, rows[0][1])
    stats = compare(python, native, [(h, inputs) for h, inputs, _ in rows], f"cascade inputs, {configuration}/{model}")
    if SAME_LIBM:
        assert stats["differing"] == 0
    if (configuration, model) == ("counterbalance", "dynamic"):  # the cascade's own plant: the replay is faithful
        assert stats["last"][0] == rows[-1][2]


# --- random parameter sets ----------------------------------------------------------------------------
def random_params(rng: random.Random) -> PlantParams:
    """A valid parameter set away from the defaults: geometry, masses, tyres, motors, battery, hydraulics."""
    while True:
        configuration = rng.choice(("counterbalance", "steer_drive"))
        params = PlantParams(
            configuration=configuration, model=rng.choice(("kinematic", "dynamic")),
            wheelbase=rng.uniform(1.1, 2.2), track_front=rng.uniform(0.7, 1.3), wheel_radius=rng.uniform(0.15, 0.35),
            cg_empty_x=rng.uniform(0.5, 1.0), cg_empty_z=rng.uniform(0.4, 0.9), mass_empty=rng.uniform(1500, 4000),
            payload_rated=rng.uniform(500, 2000), payload_cg_x=rng.uniform(-1.0, -0.6),
            cornering_coefficient_front=rng.uniform(6, 14), cornering_coefficient_rear=rng.uniform(4, 10),
            friction_coefficient=rng.uniform(0.3, 1.0), rolling_resistance=rng.uniform(0.0, 0.03),
            drive_gear_ratio=rng.uniform(12, 28), drive_resistance=rng.uniform(0.008, 0.05),
            battery_open_circuit_voltage=rng.uniform(40, 85), battery_internal_resistance=rng.uniform(0.0, 0.05),
            steer_coulomb_per_newton=rng.uniform(0.0, 0.05), valve_dead_zone=rng.uniform(0.0, 0.3),
            max_step=rng.choice((1e-4, 7e-5, 2.5e-4)), thermal_model=rng.random() < 0.5,
            fork_height0=rng.uniform(0.0, 2.0), v0=rng.uniform(-1.0, 2.0),
            steer_angle0=rng.uniform(-0.5, 0.5), noise_seed=rng.randrange(-2**31, 2**31),
            position_noise_std=rng.choice((0.0, 0.02)), steer_encoder_counts=rng.choice((0, 1000)))
        try:
            params.validate()
        except ParameterError:
            continue
        return params


def random_cases(count: int) -> list[tuple[int, PlantParams, float]]:
    """The first `count` random (case, parameters, step size), always the same sequence."""
    rng = random.Random(24)
    return [(case, random_params(rng), rng.choice((1e-4, 5e-4, 1e-3))) for case in range(count)]


def _agree_on_random_parameter_sets(lib: PlantLib, cases: list[tuple[int, PlantParams, float]]) -> None:
    for case, params, h in cases:
        stats = compare(ForkliftPlantModel(params), NativePlant(lib, params), synthetic("loaded", h, 0.5),
                        f"random parameters #{case}: {params}")
        if SAME_LIBM:
            assert stats["differing"] == 0, f"random parameters #{case}"


# Sets #1, #3, #5 and #6 of the sequence: together they take every line and branch of plant_model.c that the
# first 12 take (gcov, measured per set; the 5000-step #0 adds none). The other 28 of the first 32 are slow.
RANDOM_DEFAULT, RANDOM_COUNT = (1, 3, 5, 6), 32


def test_native_plant_agrees_with_random_parameter_sets(lib):
    _agree_on_random_parameter_sets(lib, [random_cases(RANDOM_COUNT)[k] for k in RANDOM_DEFAULT])


@pytest.mark.slow  # 28 sets more, ~2.5 s of CPU; test_native_plant_agrees_with_random_parameter_sets runs four
def test_native_plant_agrees_with_more_random_parameter_sets(lib):
    _agree_on_random_parameter_sets(lib, [c for c in random_cases(RANDOM_COUNT) if c[0] not in RANDOM_DEFAULT])


def test_step_sizes_change_mid_run_as_a_master_sends_them(lib):
    """h = (n + d)/1e9 - n/1e9 takes neighbouring doubles, and a host may change the step: each gets its plan."""
    params = PlantParams(model="dynamic", **NOISY)
    sizes = [(k + 100_000) / 1e9 - k / 1e9 for k in range(0, 10**9, 37_123_457)] + [3e-4, 1e-3, 0.0, 2.5e-5]
    # 0.3 s: each size taken about a hundred times, in many states (1 s cost three times as much)
    steps = [(sizes[k % len(sizes)], inputs) for k, (_, inputs) in enumerate(synthetic("loaded", 1e-4, 0.3))]
    compare(ForkliftPlantModel(params), NativePlant(lib, params), steps, "varying step sizes")


# --- state copies ----------------------------------------------------------------------------------------
# The state is one struct for every structure; the default suite copies it mid-run for the default plant and for
# the other configuration and model together (the others slow, 0.12 s each).
COPIED_BY_DEFAULT = (("counterbalance", "dynamic"), ("steer_drive", "kinematic"))


@pytest.mark.parametrize("configuration,model", [
    s if s in COPIED_BY_DEFAULT else pytest.param(*s, marks=pytest.mark.slow) for s in STRUCTURES])
def test_a_copied_state_continues_bit_for_bit(lib, configuration, model):
    params = PlantParams(configuration=configuration, model=model, thermal_model=True, **NOISY)
    steps = list(synthetic("loaded", 1e-4, 0.5))  # the rest, from 0.2 s, picks up the load at 0.4 s
    plant = NativePlant(lib, params)
    for h, inputs in steps[:2001]:  # odd: the gauss cache holds a value
        plant.step(h, inputs)
    saved = plant.get_state()

    def rest(target):
        out = []
        for h, inputs in steps[2001:]:
            target.step(h, inputs)
            out.append(target.outputs())
        return out

    first = rest(plant)
    plant.set_state(saved)
    assert rest(plant) == first
    other = NativePlant(lib, params)  # a fresh instance given the state
    other.set_state(saved)
    assert rest(other) == first
    assert plant.get_state() == other.get_state()


# --- errors -------------------------------------------------------------------------------------------
NON_FINITE_PARAMS = PlantParams(model="dynamic", **NOISY)
NON_FINITE_STEPS = list(synthetic("loaded", 1e-4, 0.03))


@pytest.fixture(scope="module")
def started(lib) -> tuple[ForkliftPlantModel, bytes]:
    """Both twins 200 steps into a noisy loaded run, for the 27 non-finite input cases to copy (the Python
    model deep-copied, the library's raw state): stepping them there for each case cost half of each."""
    python, native = ForkliftPlantModel(NON_FINITE_PARAMS), NativePlant(lib, NON_FINITE_PARAMS)
    for h, inputs in NON_FINITE_STEPS[:200]:
        python.step(h, inputs)
        native.step(h, inputs)
    return python, native.get_state()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("index", range(len(INPUT_NAMES)))
def test_a_non_finite_input_is_refused_as_python_refuses_it(lib, started, index, value):
    python, native = copy.deepcopy(started[0]), NativePlant(lib, NON_FINITE_PARAMS)
    native.set_state(started[1])
    assert python.outputs() == native.outputs()
    steps = NON_FINITE_STEPS
    before = native.get_state()
    bad = list(steps[200][1])
    bad[index] = value
    with pytest.raises(ValueError) as expected:
        python.step(1e-4, bad)
    with pytest.raises(NativeError) as actual:
        native.step(1e-4, bad)
    assert actual.value.status == STATUS["input"]
    assert str(actual.value) == str(expected.value)
    assert native.get_state() == before  # the failed step changed nothing: the run goes on as Python's
    compare(python, native, steps[200:300], "after a refused input")  # any state the refusal left shows at once


@pytest.mark.parametrize("h", [-1e-4, math.nan, math.inf, 1e-20, -0.0 - 5e-324])
def test_a_bad_step_size_is_refused_as_python_refuses_it(lib, h):
    params = PlantParams()
    native = NativePlant(lib, params)
    before = native.get_state()
    with pytest.raises(ValueError) as expected:
        ForkliftPlantModel(params).step(h, [0.0] * 6 + [1.0, 0.0, 0.0])
    with pytest.raises(NativeError) as actual:
        native.step(h, [0.0] * 6 + [1.0, 0.0, 0.0])
    assert (actual.value.status, str(actual.value)) == (STATUS["step"], str(expected.value))
    assert native.get_state() == before


BAD_PARAMETERS = [
    dict(wheelbase=-1.0), dict(drive_inductance=math.nan), dict(x0=math.inf), dict(rolling_resistance=-0.01),
    dict(steer_encoder_counts=-3), dict(cg_empty_x=2.0), dict(valve_dead_zone=0.95), dict(carriage_mass=2500.0),
    dict(steer_angle_max=1.5), dict(configuration="steer_drive", steer_angle_max=1.6),
    dict(steer_angle0=1.3), dict(fork_height_max=25.0), dict(fork_height0=3.5), dict(payload_rated=20000.0),
    dict(max_step=0.02), dict(supply_pressure=8e6), dict(fork_height_min=-1e-5, fork_height0=-2e-5),
    dict(ambient_temperature=-math.inf), dict(mass_empty=1.5e16, carriage_mass=2e16),
]


@pytest.mark.parametrize("overrides", BAD_PARAMETERS, ids=lambda o: ",".join(o))
def test_a_bad_parameter_is_refused_with_python_s_message(lib, overrides):
    params = PlantParams(**overrides)
    with pytest.raises(ParameterError) as expected:
        params.validate()
    assert lib.validate(params) == (STATUS["parameter"], str(expected.value))
    with pytest.raises(NativeError, match=re.escape(str(expected.value))):
        NativePlant(lib, params)


def test_valid_parameters_pass(lib):
    assert lib.validate(PlantParams()) == (0, "")
    assert lib.validate(PlantParams(configuration="steer_drive", steer_angle_max=math.pi / 2)) == (0, "")


# --- one declaration ---------------------------------------------------------------------------------
def test_the_library_declares_the_python_names_in_their_order(lib):
    assert lib.input_names == INPUT_NAMES
    assert lib.output_names == OUTPUT_NAMES
    header = (SOURCE_DIR / "plant_model.h").read_text()
    body = re.search(r"typedef struct \{(.*?)\} plant_params;", header, re.S).group(1)
    body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
    names = re.findall(r"[a-z_0-9]+(?=\s*[,;])", body)
    assert tuple(names) == PARAMETER_NAMES
    for prefix, declared in (("IN", INPUT_NAMES), ("OUT", OUTPUT_NAMES)):  # the index enumerations
        constants = re.findall(rf"\bPLANT_{prefix}_([A-Z_0-9]+)\b", header)
        assert [c.lower() for c in constants] == list(declared)
