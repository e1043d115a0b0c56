"""Every FMU's variable table (no FMU build needed): each variable is described; each Real has a unit, or
"1" when dimensionless, or is a generic block's Real whose unit follows from its use and is stated in its
description; flags are Booleans, fixed sets of names Enumerations, and start values lie in min..max."""

from __future__ import annotations

import importlib
import math
import re

import pytest
from pythonfmu.variables import Boolean, Integer, Real, String

from forklift_cosim.fmus.base import Enumeration, FmuBase, type_definitions_xml
from forklift_cosim.fmus.builder import available_specs
from forklift_cosim.fmus.units import SI_EXPONENTS


def fmu_class(spec) -> type[FmuBase]:
    return getattr(importlib.import_module(f"forklift_cosim.fmus.{spec.module}"), spec.model_name)


CLASSES = {spec.model_name: fmu_class(spec) for spec in available_specs()}


@pytest.mark.parametrize("model", sorted(CLASSES))
def test_every_variable_has_a_description_and_every_real_a_unit(model):
    cls = CLASSES[model]
    missing = []
    for var in cls.variables:
        assert var.description.strip(), f"{model}.{var.name} has no description"
        if var.fmi_type is Real:
            if var.unit:
                assert var.unit in SI_EXPONENTS, f"{model}.{var.name}: unit {var.unit!r} has no SI definition"
                assert var.name not in cls.units_by_use, f"{model}.{var.name} has a unit and a use-dependent one"
            elif var.name in cls.units_by_use:
                assert cls.units_by_use[var.name] in var.description, \
                    f"{model}.{var.name}: the description does not state its unit {cls.units_by_use[var.name]}"
            else:
                missing.append(var.name)
        else:  # FMI 2.0 gives Integer, Boolean, String and Enumeration no unit
            assert not var.unit, f"{model}.{var.name} is a {var.fmi_type.__name__} with a unit"
    assert not missing, f"{model}: Reals without a unit (use '1' for a dimensionless one): {missing}"
    assert set(cls.units_by_use) <= {v.name for v in cls.variables}


@pytest.mark.parametrize("model", sorted(CLASSES))
def test_flags_are_booleans_and_option_names_enumerations(model):
    for var in CLASSES[model].variables:
        if var.fmi_type is Real:  # a 0/1 flag in a Real: "1 while ...", "1 once ...", "> 0.5 ..."
            assert not re.match(r"(1 (while|once|if|when)|.*> 0\.5)", var.description), f"{model}.{var.name}"
        if var.fmi_type is String:  # a String with a fixed set of values would be an Enumeration
            assert not re.search(r"\b\w+, \w+(,)? or \w+\b", var.description) or "file" in var.description, \
                f"{model}.{var.name} lists its values: declare them as Enumeration items"
        if var.fmi_type is Enumeration:
            assert var.start in var.items and len(set(var.items)) == len(var.items)
            assert var.fmi_start == var.items.index(var.start) + 1
            assert var.law_value(var.fmi_start) == var.start
    type_definitions_xml(CLASSES[model].variables)  # one declared type, one set of items


def test_the_option_parameters_and_flags_of_the_issue_have_their_fmi_types():
    expected = {
        ("PID", "antiwindup"): Enumeration, ("PID", "derivative_on"): Enumeration,
        ("ForkLoop", "antiwindup"): Enumeration, ("ForkliftPlant", "model"): Enumeration,
        ("ForkliftPlant", "configuration"): Enumeration, ("PathLQR", "model"): Enumeration,
        ("PathLQR", "gain_design"): Enumeration,
        ("PID", "saturated"): Boolean, ("CurrentLoop", "saturated"): Boolean, ("PathMPPI", "blocked"): Boolean,
        ("ForkliftPlant", "fork_stuck"): Boolean, ("ForkliftPlant", "thermal_model"): Boolean,
        ("ForkliftPlant", "noise_seed"): Integer, ("PathMPPI", "batch_size"): Integer,
        ("PathLQR", "path"): String,
        ("PathMPC", "fallback"): Enumeration, ("PathMPC", "solver_status"): Enumeration,
        ("PathMPC", "iterations"): Integer,
    }
    expected.update({(model, "done"): Boolean for model in CLASSES if model.startswith("Path")})
    for (model, name), fmi_type in expected.items():
        if model in CLASSES:
            var = next(v for v in CLASSES[model].variables if v.name == name)
            assert var.fmi_type is fmi_type, (model, name, var.fmi_type)


@pytest.mark.parametrize("model", sorted(CLASSES))
def test_start_values_lie_within_min_and_max(model):
    for var in CLASSES[model].variables:
        if var.min is not None and var.max is not None:
            assert var.min <= var.max, f"{model}.{var.name}"
        if var.fmi_type in (Real, Integer):
            assert var.min is None or var.start >= var.min, f"{model}.{var.name}"
            assert var.max is None or var.start <= var.max, f"{model}.{var.name}"


@pytest.mark.parametrize("model, name, bounds", [
    ("PID", "u_min", "min max"), ("PID", "u_max", "min max"), ("PathMPPI", "speed_min", "max"),
    ("ForkliftPlant", "yaw0", "min max"), ("ForkliftPlant", "v0", "min max"),
    ("ForkliftPlant", "steer_angle0", "min max"), ("ForkliftPlant", "payload_cg_x", "min max"),
    ("PathMPPI", "time_steps", "min max"),
])
def test_physical_ranges_are_declared(model, name, bounds):
    var = next(v for v in CLASSES[model].variables if v.name == name)
    for bound in bounds.split():
        assert getattr(var, bound) is not None and math.isfinite(getattr(var, bound)), (model, name, bound)


def test_an_enumeration_value_outside_its_items_is_a_parameter_error():
    from forklift_cosim.plant.params import ParameterError

    pid = CLASSES["PID"](instance_name="table")
    pid.set_value("antiwindup", 7)
    with pytest.raises(ParameterError, match=r"'antiwindup' = 7 is invalid: allowed one of 1 \(none\), 2 "):
        pid.parameters()
    pid.set_value("antiwindup", 1)
    assert pid.parameters().antiwindup == "none"
    pid.set_value("antiwindup", "clamp")  # an in-process host may give the name
    assert pid.parameters().antiwindup == "clamp"
    assert pid.value("saturated") is False
