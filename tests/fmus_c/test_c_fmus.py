"""The C test FMUs are right before the orchestrator is tested with them: fmpy validates them and
runs them, and a plain FMU2Slave drives each behaviour they exist for."""

from __future__ import annotations


import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Error, fmi2Fatal, fmi2LastSuccessfulTime, fmi2Terminated
from fmpy.validation import validate_fmu


@pytest.mark.parametrize("model", ["Types", "Counter"])
def test_validates_with_no_problems(c_fmus, model):
    assert validate_fmu(str(c_fmus[model])) == []


def test_declared_types_give_units_and_enumerations(c_fmus):
    description = read_model_description(str(c_fmus["Types"]))
    variables = {v.name: v for v in description.modelVariables}
    assert variables["x"].declaredType.unit == "m" and variables["x"].unit is None
    assert variables["r_in"].declaredType.unit == "m/s"
    assert [item.name for item in variables["e_in"].declaredType.items] == ["red", "green", "blue"]
    assert {v.type for v in variables.values()} == {"Real", "Integer", "Enumeration", "Boolean", "String"}


def test_every_type_through_simulate_fmu(c_fmus):
    result = simulate_fmu(str(c_fmus["Types"]), stop_time=0.5, output_interval=0.1,
                          start_values={"r_in": 1.5, "gain": 3.0, "i_in": 5, "offset": -2, "b_in": True,
                                        "invert": False, "e_in": 3, "mode": 2})
    last = result[-1]
    assert last["time"] == pytest.approx(0.5)
    assert last["x"] == pytest.approx(4.5 * 0.5) and last["r_out"] == 4.5
    assert last["i_out"] == 3 and last["steps"] == 5
    assert bool(last["b_out"]) is True
    assert last["e_out"] == 1     # rotate: blue -> red


class Slave:
    """One instance driven by hand: instantiate, initialize with start values, step."""

    def __init__(self, fmu, directory, **start):
        self.description = read_model_description(str(fmu))
        self.vars = {v.name: v for v in self.description.modelVariables}
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=extract(str(fmu), str(directory)),
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName="probe")
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for name, value in start.items():
            self.set(name, value)
        self.slave.exitInitializationMode()

    def set(self, name, value):
        v = self.vars[name]
        setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
                  "Enumeration": self.slave.setInteger, "Boolean": self.slave.setBoolean,
                  "String": self.slave.setString}[v.type]
        setter([v.valueReference], [value])

    def get(self, name):
        v = self.vars[name]
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
                  "Enumeration": self.slave.getInteger, "Boolean": self.slave.getBoolean,
                  "String": self.slave.getString}[v.type]
        value = getter([v.valueReference])[0]
        return value.decode() if isinstance(value, bytes) else value

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


def test_strings_and_fixed_parameters(c_fmus, tmp_path):
    s = Slave(c_fmus["Types"], tmp_path, prefix="P:", s_in="abc", invert=True)
    assert s.get("s_out") == "P:abc" and s.get("b_out") == 1
    s.set("s_in", "xyz")
    s.slave.doStep(0.0, 0.1)
    assert s.get("s_out") == "P:xyz"
    with pytest.raises(FMICallException):         # a fixed parameter after initialization
        s.set("prefix", "Q:")
    with pytest.raises(FMICallException):         # an output
        s.set("i_out", 1)
    s.close()


@pytest.mark.parametrize("fault,status", [(2, fmi2Error), (3, fmi2Fatal)])
def test_faults_on_demand(c_fmus, tmp_path, fault, status):
    s = Slave(c_fmus["Types"], tmp_path)
    s.slave.doStep(0.0, 0.1)
    s.set("fault", fault)
    with pytest.raises(FMICallException) as raised:
        s.slave.doStep(0.1, 0.1)
    assert raised.value.status == status
    s.slave.freeInstance()


def test_counter_terminates_at_end_time_like_fmpy_ends_it(c_fmus):
    result = simulate_fmu(str(c_fmus["Counter"]), stop_time=20, output_interval=0.1,
                          start_values={"step_tolerance": 1e-12})   # fmpy's own steps differ in the last bits
    assert result[-1]["time"] == pytest.approx(9.0) and result[-1]["count"] == 90


def test_counter_discards_with_terminated_status(c_fmus, tmp_path):
    s = Slave(c_fmus["Counter"], tmp_path, end_time=0.3)
    h = 0.1
    for n in range(3):
        s.slave.doStep(n * h, h)
    assert s.get("count") == 3
    with pytest.raises(FMICallException) as raised:
        s.slave.doStep(3 * h, h)
    assert raised.value.status == 2             # fmi2Discard
    assert s.slave.getBooleanStatus(fmi2Terminated) is True
    assert s.slave.getRealStatus(fmi2LastSuccessfulTime) == 3 * h
    s.close()


def test_counter_refuses_a_step_size_one_bit_off(c_fmus, tmp_path):
    s = Slave(c_fmus["Counter"], tmp_path)
    s.slave.doStep(0.0, 0.1)
    s.slave.doStep(0.1, 0.1)
    with pytest.raises(FMICallException) as raised:
        s.slave.doStep(0.2, 0.30000000000000004 - 0.2)   # 0.10000000000000003
    assert raised.value.status == fmi2Error
    s.slave.freeInstance()
