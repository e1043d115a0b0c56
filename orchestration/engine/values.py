"""Values a user gives to FMU variables: one place that checks and converts them.

Every value a user gives (a start value in a system file, `--set`, an override event, a
campaign setting, an SSP parameter binding) passes through `coerce`, so each path accepts and
refuses the same values: the FMI 2.0 type, NaN and infinity (refused), 32-bit Integer and
Enumeration ranges, the variable's min and max (its own or its declaredType's), and
Enumeration items by name or by value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from forklift_cosim.orchestration.engine.errors import BadInput

FMI_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
INT32_MIN, INT32_MAX = -(2 ** 31), 2 ** 31 - 1
# The JSON schema type of each FMI type, in trace schemas.
JSON_TYPES = {"Real": "number", "Integer": "integer", "Enumeration": "integer", "Boolean": "boolean",
              "String": "string"}


@dataclass(frozen=True)
class VariableInfo:
    """One FMU variable as its model description declares it (engine/simulators.py's variable_info reads it)."""

    name: str
    causality: str  # parameter, calculatedParameter, input, output, local, independent
    type: str  # Real, Integer, Boolean, String, Enumeration
    value_reference: int
    start: Any = None
    unit: str = ""  # its own, else its declaredType's
    description: str = ""
    variability: str = ""
    min: float | int | None = None  # its own, else its declaredType's
    max: float | int | None = None
    items: tuple[tuple[str, int], ...] = ()  # Enumeration: (name, value) of each item
    declared_type: str = ""  # the name of its declaredType (TypeDefinitions SimpleType), if any


def is_number(value: Any) -> bool:
    """An int or float, not a bool (TOML and JSON booleans are Python bools, a subclass of int)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def finite_number(value: Any, where: str, what: str = "a number") -> float:
    """`value` as a float; anything else, NaN or infinity is a BadInput naming `where`."""
    if not is_number(value):
        raise BadInput(f"{where}: expected {what}, got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        raise BadInput(f"{where}: {value!r} is too large") from None
    if not math.isfinite(number):
        raise BadInput(f"{where}: expected a finite number, got {value!r}")
    return number


def _wrong(where: str, fmi_type: str, need: str, value: Any) -> BadInput:
    return BadInput(f"{where}: expects a value of type {fmi_type} ({need}), got {value!r} ({type(value).__name__})")


def coerce(value: Any, info: VariableInfo | str, where: str) -> Any:
    """A user's value as the Python value of an FMU variable of `info` (a VariableInfo, or a type name).

    Real: a finite number. Integer: a whole number in 32 bits. Enumeration: an item's name or
    value. Boolean: true or false. String: a string. Then min <= value <= max. A value that does
    not fit raises BadInput naming `where`.
    """
    fmi_type = info if isinstance(info, str) else info.type
    minimum = None if isinstance(info, str) else getattr(info, "min", None)
    maximum = None if isinstance(info, str) else getattr(info, "max", None)
    items = () if isinstance(info, str) else getattr(info, "items", ())
    if fmi_type == "Real":
        if not is_number(value):
            raise _wrong(where, fmi_type, "a number", value)
        result: Any = finite_number(value, where)
    elif fmi_type in ("Integer", "Enumeration"):
        if fmi_type == "Enumeration" and isinstance(value, str):
            names = dict(items)
            if value not in names:
                from forklift_cosim.orchestration.engine.system import suggest

                raise BadInput(f"{where}: {value!r} is not an item of this Enumeration; items: "
                               f"{', '.join(f'{n} ({v})' for n, v in items) or 'none'}{suggest(value, names)}")
            return names[value]
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not is_number(value) or not isinstance(value, int):
            raise _wrong(where, fmi_type, "an item name or value" if fmi_type == "Enumeration" else "a whole number",
                         value)
        if not INT32_MIN <= value <= INT32_MAX:
            raise BadInput(f"{where}: {value} does not fit a 32-bit {fmi_type} "
                           f"({INT32_MIN} .. {INT32_MAX})")
        if fmi_type == "Enumeration" and items and value not in {v for _, v in items}:
            raise BadInput(f"{where}: {value} is not an item of this Enumeration; items: "
                           f"{', '.join(f'{n} ({v})' for n, v in items)}")
        result = value
    elif fmi_type == "Boolean":
        if not isinstance(value, bool):
            raise _wrong(where, fmi_type, "true or false", value)
        return value
    elif fmi_type == "String":
        if not isinstance(value, str):
            raise _wrong(where, fmi_type, "a string", value)
        if "\x00" in value:
            raise BadInput(f"{where}: a string cannot hold a NUL character")
        return value
    else:
        raise BadInput(f"{where}: variables of type {fmi_type} cannot be given values")
    if minimum is not None and result < minimum:
        raise BadInput(f"{where}: {value!r} is below the variable's min {minimum:g}")
    if maximum is not None and result > maximum:
        raise BadInput(f"{where}: {value!r} is above the variable's max {maximum:g}")
    return result


def start_value(info: VariableInfo) -> Any:
    """A variable's start value from its model description as a Python value (a neutral one if none)."""
    start = info.start
    if info.type == "Real":
        try:
            return float(start)
        except (TypeError, ValueError):
            return 0.0
    if info.type in ("Integer", "Enumeration"):
        try:
            return int(start)
        except (TypeError, ValueError):
            return info.items[0][1] if getattr(info, "items", ()) else 0
    if info.type == "Boolean":
        return str(start).strip().lower() in ("true", "1")
    return "" if start is None else str(start)
