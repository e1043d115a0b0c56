"""The default cascade through FMI: agrees with the monolithic reference, Jacobi differs as it should,
faults stop the run with a readable trace, and FMU state save/restore is exact."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest

from forklift_cosim.orchestration.engine.errors import BadInput

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.forklift.reference import InProcessSimulator
from forklift_cosim.orchestration.forklift.app import prepare_system, run_system
from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.orchestration.engine.system import NS_PER_S, EventSpec


class Grab(Observer):
    """Every step of every component slower than 1 kHz, and the plant every 100th step."""

    def subscriptions(self, run):
        self.rows = []
        return {i: 1 if c.period_ns >= 1_000_000 else 100 for i, c in enumerate(run.components)}

    def on_step(self, component, t_ns, inputs, outputs):
        self.rows.append((component, t_ns, tuple(outputs)))


def trajectory(system, fmu_dir, **kw):
    grab = Grab()
    Execution(system, fmu_dir=fmu_dir, **kw).run(observers=[grab])
    return grab.rows


def test_cosimulation_agrees_with_the_monolithic_reference(fmu_dir):
    # 1 s: 10000 steps of the 10 kHz layer in Python, 650 rows compared (the s-curve's first bend starts at
    # 3 m, 2.5 s in: 2 s steered no more than 1 s, at twice the cost).
    system = prepare_system("forklift", stop_time=1.0, assignments=["tracker.path=s_curve"])
    through_fmi = trajectory(system, fmu_dir)
    in_process = trajectory(system, fmu_dir, simulator_factory=InProcessSimulator.factory)
    assert len(through_fmi) == len(in_process) > 500
    worst = max(abs(a - b) for ra, rb in zip(through_fmi, in_process) for a, b in zip(ra[2], rb[2]))
    assert worst <= 1e-12


def test_jacobi_runs_and_differs_from_gauss_seidel_by_its_extra_delays(fmu_dir):
    system = prepare_system("forklift", stop_time=1.0, assignments=["tracker.path=straight"])
    gauss_seidel = trajectory(system, fmu_dir)
    jacobi = trajectory(system, fmu_dir, jacobi=True)
    assert len(gauss_seidel) == len(jacobi)
    assert gauss_seidel != jacobi  # one sample of delay per layer changes the trajectory
    # ... but the truck still drives off along the path in both
    plant = [r for r in jacobi if r[0] == 6]
    assert plant[-1][2][0] > 0.1


def test_a_nan_event_value_is_refused_before_the_run(fmu_dir, tmp_path):
    # NaN and infinity are refused at load (engine/values.py); a model's own NaN output still stops
    # a run with a readable trace (tests/unit/test_master.py, tests/integration/test_generic_fmus.py)
    system = prepare_system("forklift", stop_time=3.0)
    event = EventSpec(int(1.0 * NS_PER_S), "override", "plant", "payload_mass", float("nan"), key="test")
    system = replace(system, events=system.events + (event,))
    with pytest.raises(BadInput, match=r"test.value \(plant.payload_mass\): expected a finite number, got nan"):
        run_system(system, trace_path=tmp_path / "trace.mcap", fmu_dir=fmu_dir, build=False)
    assert not (tmp_path / "trace.mcap").exists()


def test_fmu_state_save_and_restore_reproduces_the_plant_bit_for_bit(fmu_dir):
    plant = FmiSimulator("plant", fmu_dir / "ForkliftPlant.fmu")
    inputs = [n for n, v in plant.variables.items() if v.causality == "input"]
    plant.configure(inputs, ["x", "y", "yaw", "v", "steer_angle", "fork_height", "battery_voltage"])
    plant.initialize({"model": "dynamic"}, {}, 0.0)
    command = [20.0, 3.0, 0.5, 500.0, 0.02, False, 1.0, 0.01, 100.0]  # ..., fork_stuck, ..., lateral_force

    def run(steps, t0):
        out = []
        for k in range(steps):
            plant.set_inputs(command)
            plant.do_step(t0 + k * 1e-4, 1e-4)
            out.append(plant.get_outputs())
        return out

    run(300, 0.0)
    fmu = plant._fmu
    state = fmu.getFMUstate()
    serialized = fmu.serializeFMUstate(state)
    first = run(500, 0.03)
    fmu.setFMUstate(state)
    assert run(500, 0.03) == first
    fmu.setFMUstate(fmu.deSerializeFMUstate(serialized))
    assert run(500, 0.03) == first
    plant.terminate()


@pytest.mark.parametrize("model, parameter, value, words", [
    ("ForkliftPlant", "wheelbase", 0.0, "parameter 'wheelbase' = 0.0"),
    ("ForkliftPlant", "mass_empty", 0.0, "parameter 'mass_empty' = 0.0"),
    ("ForkliftPlant", "steer_angle_max", 1.5, "parameter 'steer_angle_max' = 1.5"),
    ("PID", "u_min", 1e9, "u_min"),  # not below u_max
    ("PathLQR", "path", "no_such_path", "parameter 'path' = 'no_such_path'"),
])
def test_bad_parameters_give_an_error_status_and_a_message(fmu_dir, model, parameter, value, words):
    simulator = FmiSimulator("dut", fmu_dir / f"{model}.fmu")
    simulator.configure([], [])
    with pytest.raises(Exception) as error:
        simulator.initialize({parameter: value}, {}, 0.0)
    text = str(error.value)
    assert "fmi2ExitInitializationMode returned" in text and words in text
    assert "Traceback" not in text
    simulator.terminate()


@pytest.mark.parametrize("model, parameter, value", [
    ("ForkliftPlant", "wheelbase", -1.0), ("CurrentLoop", "inductance", -1.0), ("ForkLoop", "kp_up", -2.0),
    ("PathLQR", "lateral_error_max", -0.1),
])
def test_values_outside_min_max_are_refused_before_the_fmu_sees_them(fmu_dir, model, parameter, value):
    simulator = FmiSimulator("dut", fmu_dir / f"{model}.fmu")
    simulator.configure([], [])
    with pytest.raises(BadInput, match=f"dut.{parameter}: {value} is below the variable's min 0"):
        simulator.initialize({parameter: value}, {}, 0.0)
    simulator.terminate()


@pytest.mark.parametrize("model, parameter, value, items", [
    ("ForkliftPlant", "configuration", "tricycle", "counterbalance (1), steer_drive (2)"),
    ("ForkliftPlant", "model", "magic", "kinematic (1), dynamic (2)"),
    ("PID", "antiwindup", "sometimes", "none (1), conditional (2), clamp (3), backcalc (4)"),
    ("PID", "antiwindup", 5, "none (1), conditional (2), clamp (3), backcalc (4)"),
])
def test_names_outside_an_enumeration_are_refused_before_the_fmu_sees_them(fmu_dir, model, parameter, value,
                                                                            items):
    simulator = FmiSimulator("dut", fmu_dir / f"{model}.fmu")
    simulator.configure([], [])
    with pytest.raises(BadInput, match=rf"{value!r} is not an item of this Enumeration; items: {re.escape(items)}"):
        simulator.initialize({parameter: value}, {}, 0.0)
    simulator.terminate()


def test_enumeration_names_reach_the_law(fmu_dir):
    pid = FmiSimulator("pid", fmu_dir / "PID.fmu")  # antiwindup none: the integral winds up past the limit
    pid.configure(["ref", "meas", "ff"], ["u", "i_term", "saturated"])
    pid.initialize({"kp": 1.0, "ki": 10.0, "u_max": 1.0, "antiwindup": "none"}, {}, 0.0)
    for k in range(50):
        pid.set_inputs([2.0, 0.0, 0.0])
        pid.do_step(k * 0.01, 0.01)
    u, i_term, saturated = pid.get_outputs()
    assert u == 1.0 and saturated is True and i_term == pytest.approx(10.0)
    pid.terminate()


def test_tunable_gain_change_through_fmi_is_bumpless(fmu_dir):
    pid = FmiSimulator("pid", fmu_dir / "PID.fmu")
    pid.configure(["ref", "meas", "ff"], ["u"])
    pid.initialize({"kp": 2.0, "ki": 5.0}, {}, 0.0)
    outputs = []
    for k in range(40):
        if k == 20:
            pid.set_parameter("kp", 6.0)
            pid.set_parameter("ki", 1.0)
        pid.set_inputs([1.0, 0.5, 0.0])  # constant error 0.5
        pid.do_step(k * 0.01, 0.01)
        outputs.append(pid.get_outputs()[0])
    steps = [b - a for a, b in zip(outputs, outputs[1:])]
    # with a constant error the output ramps by ki*e*dt per step; the gain change adds no jump
    assert abs(steps[18] - 5.0 * 0.5 * 0.01) < 1e-9
    assert abs(steps[19] - 1.0 * 0.5 * 0.01) < 1e-9
    pid.terminate()
