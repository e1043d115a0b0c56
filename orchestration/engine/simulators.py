"""Simulators: what the master steps. One interface, an FMI implementation on fmpy.

The master sees only this interface, so its timing can be tested with fake simulators
and the monolithic reference (orchestration/reference.py) can run the same master.
Each simulator fixes, once, which inputs it is given and which outputs it returns, so
every step is one batched set, one doStep and one batched get (docs/architecture.md, "Master semantics").
"""

from __future__ import annotations

import atexit
import ctypes
import shutil
import tempfile
import zipfile
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from forklift_cosim.orchestration.engine.errors import BadInput, SimulationError
from forklift_cosim.orchestration.engine.system import suggest

FMI_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


@dataclass(frozen=True)
class VariableInfo:
    name: str
    causality: str  # parameter, calculatedParameter, input, output, local, independent
    type: str  # Real, Integer, Boolean, String
    value_reference: int
    start: Any = None
    unit: str = ""
    description: str = ""
    variability: str = ""




class Simulator(ABC):
    """One component instance of the system."""

    name: str
    model_name: str
    variables: dict[str, VariableInfo]
    input_names: tuple[str, ...] = ()  # fixed by configure()
    output_names: tuple[str, ...] = ()

    def variable(self, name: str, where: str = "") -> VariableInfo:
        try:
            return self.variables[name]
        except KeyError:
            raise BadInput(f"{where}{self.name} ({self.model_name}) has no variable '{name}'"
                           f"{suggest(name, self.variables)}") from None

    @property
    def default_step_ns(self) -> int | None:
        return None

    @abstractmethod
    def configure(self, input_names: Sequence[str], output_names: Sequence[str]) -> None:
        """Fix the inputs set and the outputs got at every step, in this order."""

    @abstractmethod
    def initialize(self, parameters: dict[str, Any], inputs: dict[str, float], start_time: float) -> None:
        """Instantiate, set parameters and input start values, and leave initialization mode."""

    @abstractmethod
    def set_inputs(self, values: list[float]) -> None: ...

    @abstractmethod
    def do_step(self, time: float, step: float) -> None: ...

    @abstractmethod
    def get_outputs(self) -> list[float]: ...

    @abstractmethod
    def set_parameter(self, name: str, value: Any) -> None:
        """Set a tunable parameter during the run (scenario events)."""

    @abstractmethod
    def get_string(self, name: str) -> str: ...

    @abstractmethod
    def terminate(self) -> None:
        """Terminate and free the instance; safe to call twice and after a failure."""


# --- FMI ------------------------------------------------------------------------------------------


class FmuArchive:
    """An FMU file, checked, described and unzipped once per process for all its instances."""

    _cache: dict[Path, "FmuArchive"] = {}

    def __init__(self, path: Path):
        from fmpy import read_model_description

        self.path = path
        if not path.exists():
            raise BadInput(f"{path}: FMU not found")
        if not zipfile.is_zipfile(path):
            raise BadInput(f"{path}: not an FMU (not a zip archive)")
        try:
            self.description = read_model_description(str(path), validate=True)
        except Exception as error:  # fmpy raises several kinds for a broken archive
            raise BadInput(f"{path}: corrupt FMU: {error}") from None
        if self.description.fmiVersion != "2.0" or self.description.coSimulation is None:
            raise BadInput(f"{path}: not an FMI 2.0 co-simulation FMU")
        self.model_identifier = self.description.coSimulation.modelIdentifier
        self.unzip_dir = Path(tempfile.mkdtemp(prefix=f"fcs_{self.model_identifier}_"))
        try:
            with zipfile.ZipFile(path) as archive:
                for member in archive.namelist():
                    target = (self.unzip_dir / member).resolve()
                    if not target.is_relative_to(self.unzip_dir.resolve()):
                        raise BadInput(f"{path}: archive entry '{member}' escapes the archive")
                archive.extractall(self.unzip_dir)
        except zipfile.BadZipFile as error:
            raise BadInput(f"{path}: corrupt FMU: {error}") from None
        binary = self.unzip_dir / "binaries" / "linux64" / f"{self.model_identifier}.so"
        if not binary.exists():
            raise BadInput(f"{path}: has no linux64 binary ({binary.name})")
        self.variables = {
            v.name: VariableInfo(v.name, v.causality, v.type, v.valueReference, v.start, v.unit or "",
                                 v.description or "", v.variability or "")
            for v in self.description.modelVariables
        }

    @classmethod
    def open(cls, path: str | Path) -> "FmuArchive":
        path = Path(path).resolve()
        if path not in cls._cache:
            if not cls._cache:
                atexit.register(cls.clear_cache)
            cls._cache[path] = cls(path)
        return cls._cache[path]

    @classmethod
    def clear_cache(cls) -> None:
        for archive in cls._cache.values():
            shutil.rmtree(archive.unzip_dir, ignore_errors=True)
        cls._cache.clear()


class FmiSimulator(Simulator):
    """A co-simulation FMU instance driven through fmpy with raw, batched ctypes calls."""

    def __init__(self, name: str, fmu_path: str | Path):
        self.name = name
        self.archive = FmuArchive.open(fmu_path)
        self.model_name = self.archive.description.modelName
        self.variables = self.archive.variables
        self._fmu = None
        self._fatal = False
        self._messages: deque[str] = deque(maxlen=20)
        self._time = 0.0

    @property
    def default_step_ns(self) -> int | None:
        experiment = self.archive.description.defaultExperiment
        if experiment is None or not experiment.stepSize:
            return None
        return round(float(experiment.stepSize) * 1e9)

    def configure(self, input_names, output_names):
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        for name in list(input_names) + list(output_names):
            if self.variables[name].type != "Real":
                raise BadInput(f"{self.name}.{name}: only Real variables can be connected or recorded "
                               f"(it is {self.variables[name].type})")
        self._in_vr = (fmi2ValueReference * len(input_names))(*[self.variables[n].value_reference for n in input_names])
        self._in_val = (fmi2Real * len(input_names))()
        self._n_in = len(input_names)
        self.input_names, self.output_names = tuple(input_names), tuple(output_names)
        self._out_vr = (fmi2ValueReference * len(output_names))(*[self.variables[n].value_reference for n in output_names])
        self._out_val = (fmi2Real * len(output_names))()
        self._n_out = len(output_names)

    def _log(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        self._messages.append(f"[{FMI_STATUS[status] if 0 <= status < 6 else status}] {text}")

    def _check(self, status: int, call: str, time: float | None = None):
        if status == 4:
            # FMI 2.0 §2.1.3: after fmi2Fatal no further call is allowed, not even fmi2FreeInstance
            # (pythonfmu has already released the instance's Python objects; freeing it again
            # corrupts the interpreter's memory).
            self._fatal = True
        if status > 1:  # warnings pass
            messages = list(self._messages)
            # pythonfmu adds a generic "[fatal] Fatal py exception" after the model's own error message
            specific = [m for m in messages if "Fatal py exception" not in m]
            logged = "; ".join(specific or messages) or "no message logged"
            raise SimulationError(self.name, f"{call} returned {FMI_STATUS[status]}: {logged}",
                                  time if time is not None else None)

    def initialize(self, parameters, inputs, start_time):
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, calloc, free)
        from fmpy.logging import addLoggerProxy

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self._callbacks))
        fmu = FMU2Slave(guid=self.archive.description.guid, unzipDirectory=str(self.archive.unzip_dir),
                        modelIdentifier=self.archive.model_identifier, instanceName=self.name)
        try:
            fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception:
            raise SimulationError(self.name, "fmi2Instantiate failed: " + ("; ".join(self._messages) or "no message"))
        self._fmu = fmu
        self._component = component = fmu.component
        # fmpy's methods raise on any error status; the raw functions (argtypes set by fmpy)
        # return it, so every call is checked in one place, _check.
        self._dll = dll = fmu.dll
        self._set_real, self._get_real, self._do_step = dll.fmi2SetReal, dll.fmi2GetReal, dll.fmi2DoStep
        self._check(dll.fmi2SetupExperiment(component, 0, 0.0, start_time, 0, 0.0), "fmi2SetupExperiment")
        self._check(dll.fmi2EnterInitializationMode(component), "fmi2EnterInitializationMode")
        for name, value in parameters.items():
            self._set_typed(name, value, "parameter")
        for name, value in inputs.items():
            self._set_typed(name, value, "input")
        self._check(dll.fmi2ExitInitializationMode(component), "fmi2ExitInitializationMode")

    def _set_typed(self, name: str, value, what: str):
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

        info = self.variable(name)
        vr = (fmi2ValueReference * 1)(info.value_reference)
        expected = {"Real": (int, float), "Integer": int, "Boolean": bool, "String": str}[info.type]
        if isinstance(value, bool) and info.type != "Boolean" or not isinstance(value, expected):
            raise BadInput(f"{self.name}.{name}: {what} of type {info.type} cannot be set to {value!r}")
        dll, component = self._dll, self._component
        if info.type == "Real":
            status = dll.fmi2SetReal(component, vr, 1, (fmi2Real * 1)(float(value)))
        elif info.type == "Integer":
            status = dll.fmi2SetInteger(component, vr, 1, (fmi2Integer * 1)(value))
        elif info.type == "Boolean":
            status = dll.fmi2SetBoolean(component, vr, 1, (fmi2Boolean * 1)(1 if value else 0))
        else:
            status = dll.fmi2SetString(component, vr, 1, (fmi2String * 1)(value.encode()))
        self._check(status, f"setting {what} {name} = {value!r}")

    # The hot path: raw ctypes calls on preallocated arrays; fmpy's checked wrappers cost more.
    def set_inputs(self, values):
        buffer = self._in_val
        buffer[:] = values
        status = self._set_real(self._component, self._in_vr, self._n_in, buffer)
        if status > 1:
            self._check(status, "fmi2SetReal", self._time)

    def do_step(self, time, step):
        self._time = time
        status = self._do_step(self._component, time, step, 1)
        if status > 1:
            self._check(status, "fmi2DoStep", time)

    def get_outputs(self):
        status = self._get_real(self._component, self._out_vr, self._n_out, self._out_val)
        if status > 1:
            self._check(status, "fmi2GetReal", self._time)
        return self._out_val[:]

    def set_parameter(self, name, value):
        self._set_typed(name, value, "parameter")

    def get_string(self, name):
        from fmpy.fmi2 import fmi2String, fmi2ValueReference

        info = self.variable(name)
        vr = (fmi2ValueReference * 1)(info.value_reference)
        value = (fmi2String * 1)()
        self._check(self._dll.fmi2GetString(self._component, vr, 1, value), f"fmi2GetString({name})")
        return value[0].decode("utf-8") if value[0] else ""

    def terminate(self):
        fmu, self._fmu = self._fmu, None
        if fmu is None or self._fatal:
            return
        # The shared library stays loaded (no dlclose): unloading pythonfmu's library runs its
        # interpreter-finalizing destructor, and loading it again later in the same process
        # corrupts the heap ("corrupted double-linked list" at exit).
        self._dll.fmi2Terminate(self._component)  # may fail after an error: free regardless
        self._dll.fmi2FreeInstance(self._component)
