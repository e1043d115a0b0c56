"""The shared base of every forklift-cosim FMU.

An FMU module declares one table of `Var`s and implements two hooks:

    initialize(params) -> None        build the law from the parameter values
    step(t, h, inputs) -> outputs     one communication step; inputs and outputs
                                      are lists in the table's declaration order

Everything else is done here, once: registration with pythonfmu, units, min/max and
descriptions in modelDescription.xml, fast batched get/set, state save and restore,
and turning a bad parameter or a non-finite output into an FMI error status with a
message that names the instance, the variable and the time.

Value references are assigned in the order parameters, inputs, outputs, so the hot
path reads inputs and writes outputs as contiguous slices of one Python list.
"""

from __future__ import annotations

import ctypes
import math
import pickle
import sys
from abc import abstractmethod
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, ClassVar, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

from forklift_cosim.fmus.units import unit_definitions_xml
from forklift_cosim.plant.params import ParameterError

PARAMETER = "parameter"
INPUT = "input"
OUTPUT = "output"
_CAUSALITY_ORDER = (PARAMETER, INPUT, OUTPUT)


@dataclass(frozen=True)
class Var:
    """One FMU variable. The FMI type follows from the start value's Python type."""

    name: str
    causality: str  # PARAMETER, INPUT or OUTPUT
    start: float | int | bool | str
    unit: str = ""
    description: str = ""
    min: float | None = None
    max: float | None = None
    tunable: bool = False  # a parameter the master may change during simulation
    # An Enumeration: its item names (FMI values 1..n, in this order); start is an item name. The FMU
    # holds and exchanges the Integer value; the law receives the name (FmuBase.parameters).
    items: tuple[str, ...] = ()
    item_descriptions: tuple[str, ...] = ()  # one per item, or none

    def __post_init__(self) -> None:
        if self.items and self.start not in self.items:
            raise ValueError(f"Var {self.name}: start {self.start!r} is not one of its items {self.items}")
        if self.item_descriptions and len(self.item_descriptions) != len(self.items):
            raise ValueError(f"Var {self.name}: {len(self.item_descriptions)} item descriptions for "
                             f"{len(self.items)} items")

    @property
    def fmi_type(self) -> type:
        if self.items:
            return Enumeration
        if isinstance(self.start, bool):
            return Boolean
        if isinstance(self.start, int):
            return Integer
        if isinstance(self.start, str):
            return String
        return Real

    @property
    def variability(self) -> Fmi2Variability:
        if self.causality == PARAMETER:
            return Fmi2Variability.tunable if self.tunable else Fmi2Variability.fixed
        # fmpy validate: only Reals may be continuous.
        return Fmi2Variability.continuous if self.fmi_type is Real else Fmi2Variability.discrete


    @property
    def fmi_start(self) -> float | int | bool | str:
        """The start value as the FMU holds it: an Enumeration's item value, else the start itself."""
        return self.items.index(self.start) + 1 if self.items else self.start

    @property
    def enumeration_items(self) -> tuple[tuple[str, int], ...]:
        """(name, value) of each Enumeration item; () for other types."""
        return tuple((name, value) for value, name in enumerate(self.items, start=1))

    @property
    def declared_type(self) -> str:
        """The name of an Enumeration's SimpleType: the variable's name in CamelCase (derivative_on: DerivativeOn)."""
        return "".join(part.capitalize() for part in self.name.split("_")) if self.items else ""

    def law_value(self, value: Any) -> Any:
        """What the law receives for the value the FMU holds: an Enumeration's item name."""
        if not self.items:
            return value
        if isinstance(value, str) and value in self.items:  # an in-process host may set the name
            return value
        if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(self.items):
            return self.items[value - 1]
        raise ParameterError(self.name, value, "one of " + ", ".join(f"{v} ({n})" for n, v in self.enumeration_items))


def real(name: str, causality: str, start: float = 0.0, unit: str = "", description: str = "", **kw: Any) -> Var:
    """A Real variable; the start value is coerced to float so 0 does not become an Integer."""
    return Var(name, causality, float(start), unit, description, **kw)


class _AnnotatedReal(Real):
    """pythonfmu's Real with the unit, min and max it does not write itself."""

    def __init__(self, var: Var, **kwargs: Any) -> None:
        super().__init__(var.name, **kwargs)
        self._extra = {key: value for key, value in
                       (("unit", var.unit or None), ("min", var.min), ("max", var.max)) if value is not None}

    def to_xml(self) -> Element:
        node = super().to_xml()
        real_node = node.find("Real")
        for key, value in self._extra.items():
            real_node.set(key, value if isinstance(value, str) else f"{value:.16g}")
        return node


class _AnnotatedInteger(Integer):
    """pythonfmu's Integer with the min and max it does not write itself (FMI 2.0 Integers have no unit)."""

    def __init__(self, var: Var, **kwargs: Any) -> None:
        super().__init__(var.name, **kwargs)
        self._extra = {key: int(value) for key, value in (("min", var.min), ("max", var.max)) if value is not None}

    def to_xml(self) -> Element:
        node = super().to_xml()
        for key, value in self._extra.items():
            node.find("Integer").set(key, str(value))
        return node


class Enumeration(Integer):
    """FMI 2.0 Enumeration, which pythonfmu 0.7 lacks: Integer-valued (fmi2Get/SetInteger reach it, as
    pythonfmu's Integer), written <Enumeration declaredType=...> against a TypeDefinitions SimpleType."""

    def __init__(self, var: Var, **kwargs: Any) -> None:
        super().__init__(var.name, **kwargs)
        self.declared_type = var.declared_type

    def to_xml(self) -> Element:
        node = super().to_xml()
        value_node = node.find("Integer")
        value_node.tag = "Enumeration"
        value_node.set("declaredType", self.declared_type)
        return node


def type_definitions_xml(variables: Sequence[Var]) -> Element | None:
    """<TypeDefinitions> with one Enumeration SimpleType per declared type of the variables, or None."""
    types: dict[str, Var] = {}
    for var in variables:
        if var.items:
            known = types.setdefault(var.declared_type, var)
            if known.items != var.items:
                raise ValueError(f"variables {known.name} and {var.name} declare type {var.declared_type} "
                                 "with different items")
    if not types:
        return None
    root = Element("TypeDefinitions")
    for name, var in sorted(types.items()):
        enumeration = SubElement(SubElement(root, "SimpleType", name=name), "Enumeration")
        descriptions = var.item_descriptions or ("",) * len(var.items)
        for (item, value), text in zip(var.enumeration_items, descriptions):
            attrib = {"name": item, "value": str(value)}
            if text:
                attrib["description"] = text
            SubElement(enumeration, "Item", attrib)
    return root


class FmuBase(Fmi2Slave):
    """Base of all forklift-cosim FMUs: a declarative variable table plus a step."""

    variables: ClassVar[tuple[Var, ...]] = ()
    step_size: ClassVar[float] = 1e-3  # design communication step [s], written as DefaultExperiment stepSize
    description: ClassVar[str] = ""
    # Reals of a generic block whose unit follows from its use (no `unit` exists): name -> the unit
    # in words, which the variable's description states (tests/unit/test_fmu_tables.py).
    units_by_use: ClassVar[dict[str, str]] = {}
    author = "forklift-cosim"
    version = None  # set by the builder from the package version

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if "logger" in kwargs:  # instantiated by pythonfmu's binary, not by the builder or in-process
            _repay_entry_module_reference(kwargs.get("resources"))
        from forklift_cosim import __version__

        self.version = __version__
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=self.step_size)
        # parameters, inputs, Real outputs, then other outputs (set by the module, not by step())
        ordered = sorted(self.variables, key=lambda v: (_CAUSALITY_ORDER.index(v.causality),
                                                        v.causality == OUTPUT and v.fmi_type is not Real))
        self._vars: tuple[Var, ...] = tuple(ordered)  # index = value reference
        self._values: list[Any] = [v.fmi_start for v in ordered]
        self._index = {v.name: i for i, v in enumerate(ordered)}
        counts = [sum(v.causality == c for v in ordered) for c in _CAUSALITY_ORDER]
        real_outputs = sum(v.causality == OUTPUT and v.fmi_type is Real for v in ordered)
        self._inputs = slice(counts[0], counts[0] + counts[1])
        self._outputs = slice(counts[0] + counts[1], counts[0] + counts[1] + real_outputs)
        self._output_names = [v.name for v in ordered[self._outputs]]
        self._real_refs = frozenset(i for i, v in enumerate(ordered) if v.fmi_type is Real)
        self._tunable = frozenset(i for i, v in enumerate(ordered) if v.tunable)
        self._tunable_changed = False
        self._failed: str | None = None
        self._n_outputs = real_outputs
        self._checked_vrs: tuple = ((), ())  # the last value-reference lists get_real/set_real checked
        for i, var in enumerate(ordered):
            self.register_variable(self._scalar_variable(i, var))
        if "logger" in kwargs:
            _register_with_loader(self, kwargs.get("resources"))

    def _scalar_variable(self, index: int, var: Var) -> Any:
        causality = getattr(Fmi2Causality, var.causality)
        kwargs = dict(
            causality=causality,
            description=var.description or None,
            variability=var.variability,
            getter=lambda: self._values[index],
            setter=lambda value: self._values.__setitem__(index, value),
        )
        if var.causality == OUTPUT:
            kwargs["initial"] = Fmi2Initial.exact  # fmpy validate wants exact outputs with a start
        if var.fmi_type is Real:
            return _AnnotatedReal(var, **kwargs)
        if var.fmi_type is Enumeration:
            return Enumeration(var, **kwargs)
        if var.fmi_type is Integer:
            return _AnnotatedInteger(var, **kwargs)
        return var.fmi_type(var.name, **kwargs)

    @property
    def table(self) -> tuple[Var, ...]:
        """The variable table in value-reference order."""
        return self._vars

    @property
    def failure(self) -> str | None:
        """The message of the failure that stopped this instance, if any."""
        return self._failed

    def inputs(self) -> list:
        """The current input values in declaration order."""
        return self._values[self._inputs]

    def value(self, name: str) -> Any:
        """The current value of a variable, by name (for in-process hosts)."""
        return self._values[self._index[name]]

    def set_value(self, name: str, value: Any) -> None:
        """Set a variable by name, any type (for in-process hosts, before initialization)."""
        self._values[self._index[name]] = value

    # --- hooks for the FMU modules --------------------------------------------------------
    @abstractmethod
    def initialize(self, params: SimpleNamespace) -> None:
        """Build the law from the parameter values; raise ParameterError for a bad one."""

    @abstractmethod
    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        """Advance one communication step; return the Real outputs in declaration order.

        Outputs of other types are set with set_value()."""

    def parameters_changed(self, params: SimpleNamespace) -> None:
        """Called before a step when a tunable parameter was set during simulation."""

    def law_state(self) -> Any:
        """A picklable snapshot of the law's internal state (FMU state save).

        Default: the get_state() of the object in self.law, by the laws' convention
        get_state()/set_state(); None when there is none. Override for another holder."""
        law = getattr(self, "law", None)
        return law.get_state() if law is not None else None

    def restore_law_state(self, state: Any) -> None:
        """Restore what law_state() returned (default: self.law.set_state)."""
        law = getattr(self, "law", None)
        if law is not None:
            law.set_state(state)

    # --- FMI -------------------------------------------------------------------------------
    def parameters(self) -> SimpleNamespace:
        return SimpleNamespace(**{v.name: v.law_value(self._values[i]) for i, v in enumerate(self._vars)
                                  if v.causality == PARAMETER})

    def exit_initialization_mode(self) -> None:
        # pythonfmu can only report a Python exception here, as fmi2Fatal; our logged
        # message (fmi2Error category) says what was wrong.
        try:
            self.initialize(self.parameters())
            self._tunable_changed = False
            # The outputs are defined from the first get on, before any step.
            self._publish(self.initial_outputs(), 0.0)
        except FmuFailure:
            raise
        except ParameterError as error:
            self._fail(f"{self._who()}: {error}")
        except Exception as error:  # a bug or a bad value the law did not anticipate
            self._fail(f"{self._who()}: initialization failed: {type(error).__name__}: {error}")
        if self._failed:
            raise FmuFailure(self._failed)

    def initial_outputs(self) -> Sequence[float] | None:
        """Outputs at the start time; None keeps the declared start values."""
        return None

    def do_step(self, current_time: float, step_size: float) -> bool:
        # Failures return False (fmi2Discard) rather than raising: an exception would make
        # pythonfmu destroy the instance, and the master could no longer restore a state.
        # The hot path of every FMU: _publish is inlined (one method call less per step).
        if self._failed:
            return False
        try:
            if self._tunable_changed:
                self._tunable_changed = False
                self.parameters_changed(self.parameters())
            outputs = self.step(current_time, step_size, self._values[self._inputs])
            if outputs is not None:
                total = sum(outputs)  # one cheap pass: NaN or Inf anywhere makes total - total non-zero
                if len(outputs) != self._n_outputs or total - total != 0.0:
                    self._publish(outputs, current_time + step_size)
                self._values[self._outputs] = outputs
        except FmuFailure:
            return False
        except ParameterError as error:
            self._fail(f"{self._who()} at t={current_time:.9g} s: {error}", raise_=False)
            return False
        except Exception as error:
            self._fail(f"{self._who()} at t={current_time:.9g} s: step failed: "
                       f"{type(error).__name__}: {error}", raise_=False)
            return False
        return True

    def _publish(self, outputs: Sequence[float] | None, time: float) -> None:
        if outputs is None:
            return
        if len(outputs) != len(self._output_names):
            self._fail(f"{self._who()}: step returned {len(outputs)} outputs, expected {len(self._output_names)}")
        total = sum(outputs)  # one cheap pass: NaN or Inf anywhere makes total - total non-zero
        if total - total != 0.0:  # (or large finite outputs whose sum overflowed: then none is found)
            found = next(((n, v) for n, v in zip(self._output_names, outputs) if not math.isfinite(v)), None)
            if found is not None:
                self._fail(f"{self._who()}: output '{found[0]}' = {found[1]} at t={time:.9g} s is not finite")
        self._values[self._outputs] = outputs

    def _who(self) -> str:
        return f"{self.modelName} '{self.instance_name}'"

    def _fail(self, message: str, raise_: bool = True) -> None:
        """Log the message (fmi2Error category) and leave the FMU in a failed state."""
        self._failed = message
        self.log(message, Fmi2Status.error)
        if raise_:
            raise FmuFailure(message)

    # Fast batched access for in-process hosts and pythonfmu's path: one list lookup per value
    # instead of pythonfmu's per-variable isinstance check and lambda call (DESIGN.md, "Per-call
    # cost"). A host passes the same value-reference list at every step: it is checked once.
    # Through FMI the loader's fast path reads and writes _values itself (_fmi_fast_path).
    def get_real(self, vrs: Sequence[int]) -> list[float]:
        if vrs is not self._checked_vrs[0]:
            self._check_real(vrs)
            self._checked_vrs = (vrs, self._checked_vrs[1])
        values = self._values
        return [values[vr] for vr in vrs]

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        if vrs is not self._checked_vrs[1]:
            self._check_real(vrs)
            if self._tunable.isdisjoint(vrs):  # a set of a tunable is never taken as checked
                self._checked_vrs = (self._checked_vrs[0], vrs)
        store = self._values
        for vr, value in zip(vrs, values):
            store[vr] = value
        if vrs is not self._checked_vrs[1]:
            self._tunable_changed = True

    def _check_real(self, vrs: Sequence[int]) -> None:
        if not self._real_refs.issuperset(vrs):
            raise TypeError(f"{self.instance_name}: a value reference in {vrs} is not a Real")

    # --- the loader's fast path (fmus/loader/fmu_loader.c) --------------------------------------
    def _fmi_fast_path(self) -> tuple | None:
        """What the FMU loader's fmi2SetReal/fmi2GetReal/fmi2DoStep use instead of pythonfmu's
        per-call path: the value list (never rebound: state restore assigns into it), the bound
        do_step, pythonfmu's log queue and its drain, and one tunable flag per value reference
        (a set of a tunable still goes through set_real). None for a module that overrides
        get_real or set_real: it keeps pythonfmu's path."""
        cls = type(self)
        if cls.get_real is not FmuBase.get_real or cls.set_real is not FmuBase.set_real:
            return None
        tunable = bytes(1 if i in self._tunable else 0 for i in range(len(self._vars)))
        return (self._values, self.do_step, self.log_queue, self._drain_log, tunable)

    def _drain_log(self) -> list[tuple[int, str, str]]:
        """The messages logged since the last drain, as (status, category, text); clears the queue."""
        entries = [(int(m.status), m.category, m.msg) for m in self.log_queue]
        self.log_queue.clear()  # in place: pythonfmu and the loader hold this list
        return entries

    # --- state save and restore ---------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        return {"values": list(self._values), "law": self.law_state(), "failed": self._failed}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._values[:] = state["values"]
        self._failed = state["failed"]
        self.restore_law_state(state["law"])

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        return pickle.loads(data)

    # --- model description ----------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, Any] = dict()) -> Element:
        root = super().to_xml(model_options)
        # FMI 2.0 order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, DefaultExperiment
        position = list(root).index(root.find("CoSimulation")) + 1
        for definitions in (unit_definitions_xml(v.unit for v in self._vars if v.unit),
                            type_definitions_xml(self._vars)):
            if definitions is not None:
                root.insert(position, definitions)
                position += 1
        _describe_release(root)
        self._declare_initial_values_and_structure(root)
        return root

    def _calculated_outputs(self) -> set[int]:
        """Outputs that do not simply keep their start value through initialization.

        A module with initial_outputs() computes its Real outputs from the parameters; any other
        output that differs from its start after initialization with the default parameters is
        computed too. Those are initial="calculated"; the rest hold their start: "exact"."""
        computed = type(self).initial_outputs is not FmuBase.initial_outputs
        probe = type(self)(instance_name="modelDescription probe")
        probe.exit_initialization_mode()
        return {i for i, v in enumerate(self._vars) if v.causality == OUTPUT
                and ((computed and v.fmi_type is Real) or probe._values[i] != v.fmi_start)}

    def _declare_initial_values_and_structure(self, root: Element) -> None:
        calculated = self._calculated_outputs()
        variables = list(_child(root, "ModelVariables"))
        for index in calculated:
            node = variables[index]
            node.set("initial", "calculated")
            node[0].attrib.pop("start", None)  # a calculated variable has no start value
        structure = _child(root, "ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = [i for i, v in enumerate(self._vars) if v.causality == OUTPUT]
        if outputs:
            # Co-simulation outputs change only in doStep: none depends directly on an input.
            node = SubElement(structure, "Outputs")
            for i in outputs:
                SubElement(node, "Unknown", index=str(i + 1), dependencies="")
        if calculated:
            node = SubElement(structure, "InitialUnknowns")
            for i in sorted(calculated):
                SubElement(node, "Unknown", index=str(i + 1))


def _child(parent: Element, tag: str) -> Element:
    """The first <tag> child of a model description node (pythonfmu always writes the ones we edit)."""
    node = parent.find(tag)
    if node is None:
        raise ValueError(f"the model description has no <{tag}> below <{parent.tag}>")
    return node


def _describe_release(root: Element) -> None:
    """forklift-cosim's version and license on the model description (build time only)."""
    from importlib import metadata

    from forklift_cosim import __version__

    root.set("version", __version__)
    try:
        described = metadata.metadata("forklift-cosim")
        # An SPDX expression (pyproject's `license = "MIT"`, metadata 2.4), else the older free text.
        license_ = (described.get_all("License-Expression") or described.get_all("License") or [None])[0]
    except metadata.PackageNotFoundError:
        license_ = None
    if license_:
        root.set("license", license_)


def _register_with_loader(slave: FmuBase, resources: str | None) -> None:
    """Hand the loader (binaries/linux64/<Model>.so, our fmu_loader.c) the slave's fast path.

    Called inside the loader's fmi2Instantiate, so it knows which instance this is. ctypes
    opens the already loaded binary again (the same handle), with the GIL held (PyDLL). A
    binary without the function (not our loader) leaves pythonfmu's path in place."""
    fast = slave._fmi_fast_path()
    if not resources or fast is None:
        return
    binary = Path(resources).parent / "binaries" / "linux64" / f"{slave.modelName}.so"
    try:
        register = ctypes.PyDLL(str(binary)).forklift_cosim_register
    except (OSError, AttributeError):
        return
    register.argtypes, register.restype = [ctypes.py_object], ctypes.c_int
    register(fast)


def _repay_entry_module_reference(resources: str | None) -> None:
    """Give back the reference pythonfmu 0.7 takes from the entry script's globals.

    Its findClass (PySlaveInstance.cpp) calls Py_DECREF on the borrowed result of
    PyModule_GetDict once per fmi2Instantiate. Uncompensated, the dict is freed while the
    module still uses it: the second instance finds the module empty, and the interpreter's
    heap is corrupted. The entry script holds one reference in advance (so the decrement
    never reaches zero) and every instance gives one back here, after the decrement.
    """
    if not resources:
        return
    try:
        module_name = (Path(resources) / "slavemodule.txt").read_text().strip()
    except OSError:
        return
    module = sys.modules.get(module_name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))


class FmuFailure(RuntimeError):
    """Raised inside the FMU so pythonfmu reports an error status with our message."""

    def __repr__(self) -> str:  # pythonfmu logs repr(exception); keep it a plain sentence
        return str(self)
