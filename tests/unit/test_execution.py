"""Resolving a system against its simulators: cascade order, --set, types (fake simulators, no FMU)."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import pytest

from forklift_cosim.orchestration.engine.execution import Execution, apply_assignments, parse_assignment
from forklift_cosim.orchestration.engine.system import BadInput, ComponentRoles, parse_system
from fakes import FakeSimulator, factory

MODELS = {  # model -> (inputs, outputs, parameters {name: type})
    "Outer": (("meas",), ("ref",), {"gain": "Real"}),
    "Inner": (("ref", "meas"), ("u",), {"mode": "String"}),
    "Plant": (("u",), ("y",), {}),
}


SYSTEM = """
connections = ["p.y -> o.meas", "o.ref -> i.ref", "p.y -> i.meas", "i.u -> p.u"]
[components.p]
fmu = "Plant"
rate_hz = 1000
role = "plant"
[components.i]
fmu = "Inner"
rate_hz = 100
[components.o]
fmu = "Outer"
rate_hz = 50
"""


# What an application would declare (the forklift's: forklift/roles.py ENGINE_ROLES); the engine names no role.
ROLES = ComponentRoles(steps_last=frozenset({"plant"}), pose="plant")


def execution(text=SYSTEM, roles=ROLES, **kw):
    system = replace(parse_system(tomllib.loads(text), "test.toml"), roles=roles)
    return Execution(system, simulator_factory=factory(MODELS), **kw)


def test_cascade_order_is_outer_to_inner_with_the_plant_last_whatever_the_file_order():
    ex = execution()
    names = list(ex.simulators)
    assert [names[i] for i in ex.order] == ["o", "i", "p"]


def test_a_role_means_only_what_the_application_declares():
    """Without the application's ComponentRoles the plant is one more component: its feedback closes
    a loop among the connections, so all step in file order (with a warning), and nothing poses a body frame."""
    warnings: list[str] = []
    plain = execution(roles=ComponentRoles(), warn=warnings.append)
    names = list(plain.simulators)
    assert [names[i] for i in plain.order] == ["p", "i", "o"]
    assert any("form a loop" in w for w in warnings)
    assert plain.pose_component is None
    assert execution().pose_component == "p"
    other = execution(SYSTEM.replace('role = "plant"', 'role = "model"'),
                      roles=ComponentRoles(steps_last=frozenset({"model"})))
    assert [list(other.simulators)[i] for i in other.order] == ["o", "i", "p"]


def test_order_can_be_overridden():
    ex = execution('order = ["i", "o", "p"]\n' + SYSTEM)
    names = list(ex.simulators)
    assert [names[i] for i in ex.order] == ["i", "o", "p"]


def test_a_loop_among_controllers_warns_and_keeps_file_order():
    text = SYSTEM.replace('"p.y -> i.meas"', '"i.u -> o.meas"').replace('"p.y -> o.meas", ', "")
    warnings = []
    ex = execution(text, warn=warnings.append)
    assert any("form a loop" in w for w in warnings)
    names = list(ex.simulators)
    assert names[ex.order[-1]] == "p"


def test_assignments_parse_values_and_types_are_checked():
    assert parse_assignment("o.gain=2") == ("o", "gain", 2)
    assert parse_assignment("i.mode=fast") == ("i", "mode", "fast")
    assert parse_assignment("x.flag=true") == ("x", "flag", True)
    system = parse_system(tomllib.loads(SYSTEM), "test.toml")
    # a String variable takes --set's text as it is; other types are checked
    execution = Execution(apply_assignments(system, ["i.mode=3"]), simulator_factory=factory(MODELS))
    assert execution.parameters["i"]["mode"] == "3"
    with pytest.raises(BadInput, match="--set o.gain=fast.*expects a value of type Real"):
        Execution(apply_assignments(system, ["o.gain=fast"]), simulator_factory=factory(MODELS))
    with pytest.raises(BadInput, match="expected instance.variable=value"):
        parse_assignment("gain=2")


def test_a_failing_terminate_is_reported_and_the_others_are_still_terminated():
    made = {}

    def make(name, path):
        inputs, outputs, parameters = MODELS[path.stem]
        made[name] = FakeSimulator(name, path.stem, inputs, outputs, parameters,
                                   terminate_error=RuntimeError("fmi2Terminate: error") if name == "i" else None)
        return made[name]

    run = Execution(parse_system(tomllib.loads(SYSTEM), "test.toml"), simulator_factory=make)
    result = run.run(stop_ns=20_000_000)
    assert result.status == "ok" and all(s.terminated for s in made.values())
    assert any("i: terminate failed: fmi2Terminate: error" in w for w in result.warnings)


def test_the_forklift_application_gives_its_systems_the_meaning_of_its_roles():
    from forklift_cosim.orchestration.forklift.roles import ENGINE_ROLES, resolve_roles

    system = resolve_roles(parse_system(tomllib.loads(SYSTEM), "test.toml"))
    assert system.roles == ENGINE_ROLES
    resolved = Execution(system, simulator_factory=factory(MODELS))
    assert [list(resolved.simulators)[i] for i in resolved.order] == ["o", "i", "p"]
    assert resolved.pose_component == "p"
    with pytest.raises(BadInput, match=r"test.toml: components.p.role: 'plnat' is not a role; roles: plant, "
                                       r"tracker, controller \(did you mean 'plant'\?\)"):
        resolve_roles(parse_system(tomllib.loads(SYSTEM.replace('"plant"', '"plnat"')), "test.toml"))
