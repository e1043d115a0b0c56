"""Simulators: what the master steps. One interface, an FMI implementation on fmpy.

The master sees only this interface, so its timing can be tested with fake simulators
and the monolithic reference (orchestration/reference.py) can run the same master.
Each simulator fixes, once, which inputs it is given and which outputs it returns, so
every step is one batched set, one doStep and one batched get (docs/architecture.md, "Master semantics").
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import shutil
import tempfile
import zipfile
from abc import ABC, abstractmethod
from collections import deque
from pathlib import Path
from typing import Any, Callable, Sequence

from forklift_cosim.orchestration.engine.errors import BadInput, SimulationError, SimulationTerminated
from forklift_cosim.orchestration.engine.system import suggest
from forklift_cosim.orchestration.engine.values import FMI_TYPES, VariableInfo, coerce

FMI_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


@functools.cache
def _calls() -> dict[str, tuple[str, str, Any]]:
    """The FMI setter, getter and C type of each variable type (fmpy is imported on first use)."""
    from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String

    return {"Real": ("fmi2SetReal", "fmi2GetReal", fmi2Real),
            "Integer": ("fmi2SetInteger", "fmi2GetInteger", fmi2Integer),
            "Enumeration": ("fmi2SetInteger", "fmi2GetInteger", fmi2Integer),  # FMI 2.0: Enumerations are Integers
            "Boolean": ("fmi2SetBoolean", "fmi2GetBoolean", fmi2Boolean),
            "String": ("fmi2SetString", "fmi2GetString", fmi2String)}


# FMU log messages by instance name. One logger serves every instance: fmpy's native proxy (which
# formats the printf-style arguments) keeps a single target, so a logger per simulator would be
# called after its simulator is gone (a freed ctypes thunk: a segfault) or for another instance.
_MESSAGES: dict[str, deque] = {}


def _log_message(env: Any, instance: bytes | None, status: int, category: bytes | None, message: bytes | None) -> None:
    name = instance.decode("utf-8", "replace") if instance else ""
    text = message.decode("utf-8", "replace") if message else ""
    line = f"[{FMI_STATUS[status] if 0 <= status < 6 else status}] {text}"
    messages = _MESSAGES.get(name)
    if messages is None:
        print(f"{name}: {line}")  # an FMU instance this module does not drive (as fmpy's default logger)
    else:
        messages.append(line)


@functools.cache
def _logger_thunk() -> Any:
    """The ctypes thunk of _log_message, alive as long as the process."""
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    return fmi2CallbackLoggerTYPE(_log_message)


def arm_fmu_logger() -> None:
    """Point fmpy's native logging proxy (one target per process) at _log_message.

    fmpy.simulate_fmu(logger=...) points the proxy at a logger of its own that is freed when it returns,
    and an FMU message after that calls freed memory (a segfault). Every instantiation re-arms it, so a
    process that ran simulate_fmu before a run is safe."""
    from fmpy.fmi2 import fmi2CallbackFunctions
    from fmpy.logging import addLoggerProxy

    scratch = fmi2CallbackFunctions()  # addLoggerProxy takes the target from it, then overwrites it
    scratch.logger = _logger_thunk()
    addLoggerProxy(ctypes.byref(scratch))


@functools.cache
def _shared_callbacks() -> Any:
    """The one fmi2CallbackFunctions of the process (kept alive by the cache)."""
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, calloc, free
    from fmpy.logging import addLoggerProxy

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _logger_thunk()
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(callbacks))  # callbacks.logger becomes the proxy, which formats the message
    return callbacks


_FROM_C: dict[str, Callable[[Any], Any]] = {
    "Real": float, "Integer": int, "Enumeration": int, "Boolean": bool,
    "String": lambda value: value.decode("utf-8", "replace") if value else ""}


def variable_info(v: Any) -> VariableInfo:
    """An fmpy ModelVariable as a VariableInfo, with what its declaredType gives resolved."""
    declared = v.declaredType
    number = float if v.type == "Real" else int

    def bound(name: str) -> float | int | None:
        text = getattr(v, name, None)
        if text is None and declared is not None:
            text = getattr(declared, name, None)
        try:
            return None if text is None else number(float(text)) if number is int else float(text)
        except (TypeError, ValueError):
            return None

    unit = v.unit or (getattr(declared, "unit", None) if declared is not None else None) or ""
    items = tuple((item.name, int(item.value)) for item in getattr(declared, "items", None) or ()) \
        if v.type == "Enumeration" else ()
    return VariableInfo(v.name, v.causality, v.type, v.valueReference, v.start, unit, v.description or "",
                        v.variability or "", bound("min"), bound("max"), items,
                        getattr(declared, "name", "") if declared is not None else "")




class Simulator(ABC):
    """One component instance of the system."""

    name: str
    model_name: str
    variables: dict[str, VariableInfo]
    input_names: tuple[str, ...] = ()  # fixed by configure()
    output_names: tuple[str, ...] = ()
    numeric_outputs: int | None = None  # the outputs before the first String one (None: all numeric)
    fixed_step: bool = False  # canHandleVariableCommunicationStepSize = false: every step the same size
    supported_types: tuple[str, ...] = FMI_TYPES  # the variable types it can set and get at every step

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
    def set_inputs(self, values: list) -> None:
        """Set the configured inputs (Python values of their types, in input_names order)."""

    @abstractmethod
    def do_step(self, time: float, step: float) -> None: ...

    @abstractmethod
    def get_outputs(self) -> list[float]: ...

    def compiled_parts(self) -> dict | None:
        """What the compiled master loop (engine/compiled.py) needs to make this simulator's FMI
        calls itself, or None: the Python loop steps it (the default)."""
        return None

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
            binary = self.unzip_dir / "binaries" / "linux64" / f"{self.model_identifier}.so"
            if not binary.exists():
                raise BadInput(f"{path}: has no linux64 binary ({binary.name})")
        except zipfile.BadZipFile as error:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            raise BadInput(f"{path}: corrupt FMU: {error}") from None
        except BaseException:  # a bad archive or Ctrl-C: leave no unpacked folder behind
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            raise
        self.variables = {v.name: variable_info(v) for v in self.description.modelVariables}
        # FMI 2.0: false means every fmi2DoStep must get the same communication step size.
        self.fixed_step = not self.description.coSimulation.canHandleVariableCommunicationStepSize
        # A pythonfmu FMU runs its slave in the calling thread's interpreter: it takes the GIL on
        # every call anyway, so it is called holding it (no release and re-take per call).
        self.runs_python = (self.unzip_dir / "resources" / "slavemodule.txt").is_file()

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
        self.fixed_step = self.archive.fixed_step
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

    def configure(self, input_names: Sequence[str], output_names: Sequence[str]) -> None:
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        for name in list(input_names) + list(output_names):
            if self.variables[name].type not in _calls():
                raise BadInput(f"{self.name}.{name}: variables of type {self.variables[name].type} cannot be "
                               f"connected or recorded")
        self.input_names, self.output_names = tuple(input_names), tuple(output_names)
        self.numeric_outputs = sum(1 for n in self.output_names if self.variables[n].type != "String")
        # All-Real inputs (outputs) take one fmi2SetReal (fmi2GetReal) per step; the others one
        # batched call per type present.
        self._real_inputs = all(self.variables[n].type == "Real" for n in self.input_names)
        self._real_outputs = all(self.variables[n].type == "Real" for n in self.output_names)
        self._in_vr = (fmi2ValueReference * len(input_names))(*[self.variables[n].value_reference for n in input_names])
        self._in_val = (fmi2Real * len(input_names))()
        self._n_in = ctypes.c_size_t(len(input_names))
        self._out_vr = (fmi2ValueReference * len(output_names))(*[self.variables[n].value_reference for n in output_names])
        self._out_val = (fmi2Real * len(output_names))()
        self._n_out = ctypes.c_size_t(len(output_names))
        self._in_groups = self._groups(self.input_names)
        self._out_groups = self._groups(self.output_names)
        if self._fmu is not None:  # configured again after initialization
            self._bind_groups(self._raw)

    def _groups(self, names: Sequence[str]) -> list[list]:
        """Per FMI call present (Enumerations share the Integer calls), for batched calls:
        [setter name, getter name, value references, count, C buffer, picker of the group's
        values from a list in `names` order, conversion of what the getter gives (None: none needed),
        FMI type]. The functions are bound at initialization (_bind_groups)."""
        from operator import itemgetter

        from fmpy.fmi2 import fmi2ValueReference

        by_call: dict[str, list[int]] = {}
        for i, name in enumerate(names):
            by_call.setdefault(_calls()[self.variables[name].type][0], []).append(i)
        groups = []
        for setter, positions in by_call.items():
            fmi_type = next(t for t, (s, _, _) in _calls().items() if s == setter)
            _, getter, ctype = _calls()[fmi_type]
            vrs = (fmi2ValueReference * len(positions))(*[self.variables[names[i]].value_reference
                                                           for i in positions])
            contiguous = positions == list(range(positions[0], positions[-1] + 1))
            # itemgetter of a slice is one C call; of several indices, it gives their tuple
            pick = itemgetter(slice(positions[0], positions[-1] + 1)) if contiguous else itemgetter(*positions)
            convert = {"Boolean": bool, "String": _FROM_C["String"]}.get(fmi_type)
            groups.append([setter, getter, vrs, ctypes.c_size_t(len(positions)), (ctype * len(positions))(), pick,
                           convert, fmi_type, positions])
        return groups

    def _bind_groups(self, raw: Callable[[str], Any]) -> None:
        """The typed hot path's plans: raw C functions, and how the outputs are put back in order."""
        from operator import itemgetter

        # [function, name, vrs, n, buffer, pick, strings, values last sent (Reals: None, always sent),
        #  the container type pick() gives (a list for a slice, else a tuple)]
        every = list(range(len(self.input_names)))
        self._in_plan: list[list[Any]] = [[raw(g[0]), g[0], g[2], g[3], g[4], g[5], g[7] == "String", g[7] != "Real" or None,
                          type(g[5](every))] for g in self._in_groups]
        self._out_plan = [(raw(g[1]), g[1], g[2], g[3], g[4], g[6]) for g in self._out_groups]
        # The getters' values concatenated, in group order; the permutation back to output order.
        order = [i for g in self._out_groups for i in g[8]]
        if order == list(range(len(order))):
            self._out_order = None
        else:
            position = {output: k for k, output in enumerate(order)}
            self._out_order = itemgetter(*[position[i] for i in range(len(order))])

    def _check(self, status: int, call: str, time: float | None = None) -> None:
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

    def initialize(self, parameters: dict[str, Any], inputs: dict[str, float], start_time: float) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._callbacks = _shared_callbacks()
        arm_fmu_logger()  # the proxy's one target may have been re-pointed since (fmpy.simulate_fmu)
        _MESSAGES[self.name] = self._messages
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
        # The hot path calls the library's functions without fmpy's argtypes, on arguments that are
        # C objects already (half the cost of a call); a second handle on the loaded library, with
        # the GIL held for FMUs that run Python anyway (FmuArchive.runs_python).
        library = (ctypes.PyDLL if self.archive.runs_python else ctypes.CDLL)(dll._name, handle=dll._handle)

        def raw(name: str) -> Any:
            function = getattr(library, name)
            function.restype = ctypes.c_int
            return function

        self._raw = raw
        self._c_component = ctypes.c_void_p(component)
        self._c_true = ctypes.c_int(1)
        self._set_real, self._get_real, self._do_step = raw("fmi2SetReal"), raw("fmi2GetReal"), raw("fmi2DoStep")
        self._c_time, self._c_step = ctypes.c_double(), ctypes.c_double()
        self._bind_groups(raw)
        self._check(dll.fmi2SetupExperiment(component, 0, 0.0, start_time, 0, 0.0), "fmi2SetupExperiment")
        self._check(dll.fmi2EnterInitializationMode(component), "fmi2EnterInitializationMode")
        for name, value in parameters.items():
            self._set_typed(name, value, "parameter")
        for name, value in inputs.items():
            self._set_typed(name, value, "input")
        self._check(dll.fmi2ExitInitializationMode(component), "fmi2ExitInitializationMode")

    def _set_typed(self, name: str, value: Any, what: str) -> None:
        from fmpy.fmi2 import fmi2ValueReference

        for plan in getattr(self, "_in_plan", ()):
            if plan[7] is not None:
                plan[7] = True  # set by name: the next set_inputs sends every held input again

        info = self.variable(name)
        value = coerce(value, info, f"{self.name}.{name}")
        vr = (fmi2ValueReference * 1)(info.value_reference)
        setter, _, ctype = _calls()[info.type]
        raw = value.encode("utf-8") if info.type == "String" else value
        status = getattr(self._dll, setter)(self._component, vr, 1, (ctype * 1)(raw))
        self._check(status, f"setting {what} {name} = {value!r}")

    # The hot path: raw ctypes calls on preallocated arrays; fmpy's checked wrappers cost more.
    # Simulators with only Real inputs and outputs take one fmi2SetReal and one fmi2GetReal;
    # the others one batched call per type.
    def set_inputs(self, values: list) -> None:
        if not self._real_inputs:
            return self._set_typed_inputs(values)
        buffer = self._in_val
        buffer[:] = values
        status = self._set_real(self._c_component, self._in_vr, self._n_in, buffer)
        if status > 1:
            self._check(status, "fmi2SetReal", self._time)

    def _set_typed_inputs(self, values: list) -> None:
        component = self._c_component
        for plan in self._in_plan:
            function, name, vrs, n, buffer, pick, strings, last, _ = plan
            picked = pick(values)  # a sequence: a slice, or the tuple of two or more indices
            if last is not None:
                # Booleans, Integers and Strings are mostly held (a fault flag, a mode): sent when they
                # change. An FMU keeps an input until it is set again, so an equal set is no news.
                if picked == last:
                    continue
                plan[7] = picked
            buffer[:] = [v.encode("utf-8") for v in picked] if strings else picked
            status = function(component, vrs, n, buffer)
            if status > 1:
                self._check(status, name, self._time)

    def do_step(self, time: float, step: float) -> None:
        self._time = time
        c_time, c_step = self._c_time, self._c_step
        c_time.value, c_step.value = time, step
        status = self._do_step(self._c_component, c_time, c_step, self._c_true)
        if status > 1:
            self._step_failed(status, time)

    def _step_failed(self, status: int, time: float) -> None:
        """Raise what an fmi2DoStep at `time` that returned `status` (> fmi2Warning) means."""
        if status == 2 and self._terminated():
            from fmpy.fmi2 import fmi2Real

            last = fmi2Real(time)
            if self._dll.fmi2GetRealStatus(self._component, 2, ctypes.byref(last)) != 0:  # fmi2LastSuccessfulTime
                last.value = time
            raise SimulationTerminated(self.name, "the FMU ended the simulation (fmi2Terminated)", last.value)
        self._check(status, "fmi2DoStep", time)

    def compiled_parts(self) -> dict | None:
        """The FMI functions and batched calls of set_inputs/do_step/get_outputs, for the compiled
        loop to make the same calls: None before initialization or with a String input."""
        if self._fmu is None:
            return None
        return self._compiled_parts(lambda name: ctypes.cast(self._raw(name), ctypes.c_void_p).value,
                                    self._component, self.archive.runs_python)

    def _compiled_parts(self, address: Callable[[str], int | None], component: int, runs_python: bool) -> dict | None:
        """compiled_parts with the FMI functions `address` gives by name (an idle stand-in in a benchmark)."""
        if any(self.variables[n].type == "String" for n in self.input_names):
            return None  # (String outputs are fetched and captured in C: compiled.py decides what it takes)
        from forklift_cosim.orchestration.engine.compiled import TYPE_CODES

        def specs(groups: list, real_only: bool, vrs: Any, count: int, inputs: bool) -> list[dict]:
            if real_only:  # one call for all, even for none (as set_inputs and get_outputs make it)
                name = "fmi2SetReal" if inputs else "fmi2GetReal"
                return [{"type": TYPE_CODES["Real"], "function": address(name), "vrs": vrs,
                         "positions": list(range(count)), "held": False, "call": name}]
            return [{"type": TYPE_CODES[g[7]], "function": address(g[0] if inputs else g[1]), "vrs": g[2],
                     "positions": list(g[8]), "held": inputs and g[7] != "Real", "call": g[0] if inputs else g[1]}
                    for g in groups]

        inputs = specs(self._in_groups, self._real_inputs, self._in_vr, len(self.input_names), True)
        outputs = specs(self._out_groups, self._real_outputs, self._out_vr, len(self.output_names), False)
        return {
            "component": component, "do_step": address("fmi2DoStep"), "runs_python": runs_python,
            "inputs": inputs, "outputs": outputs, "calls": [g["call"] for g in inputs + outputs],
            "output_kinds": [(i, TYPE_CODES[self.variables[n].type]) for i, n in enumerate(self.output_names)],
            "step_failed": self._step_failed,
            "call_failed": lambda status, call: self._check(status, call, self._time),
            "sync_time": self._sync_time, "sent_inputs": self._sent_inputs, "restore_sent": self._restore_sent,
        }

    def _sync_time(self, time: float) -> None:
        self._time = time

    def _sent_inputs(self) -> list:
        """Per input group of the typed path: the held values set_inputs sent last, True when they
        must be sent again, None for a group sent at every step (Reals). Empty on the all-Real path."""
        return [] if self._real_inputs else [plan[7] for plan in self._in_plan]

    def _restore_sent(self, sent: list) -> None:
        """What _sent_inputs gave, after the compiled loop sent the held inputs in its stead."""
        if self._real_inputs:
            return
        for plan, value in zip(self._in_plan, sent):
            if plan[7] is not None:
                plan[7] = value if value is True else plan[8](value)  # the container pick() gives

    def _terminated(self) -> bool:
        """fmi2GetBooleanStatus(fmi2Terminated): after fmi2Discard, whether the slave ended the simulation."""
        from fmpy.fmi2 import fmi2Boolean

        value = fmi2Boolean(0)
        status = self._dll.fmi2GetBooleanStatus(self._component, 3, ctypes.byref(value))  # 3: fmi2Terminated
        return status == 0 and bool(value.value)

    def get_outputs(self) -> list:
        if not self._real_outputs:
            return self._get_typed_outputs()
        status = self._get_real(self._c_component, self._out_vr, self._n_out, self._out_val)
        if status > 1:
            self._check(status, "fmi2GetReal", self._time)
        return self._out_val[:]

    def _get_typed_outputs(self) -> list:
        component = self._c_component
        outputs: list = []
        for function, name, vrs, n, buffer, convert in self._out_plan:
            status = function(component, vrs, n, buffer)
            if status > 1:
                self._check(status, name, self._time)
            outputs += buffer[:] if convert is None else map(convert, buffer[:])
        order = self._out_order
        if order is None:
            return outputs
        return list(order(outputs)) if len(outputs) > 1 else outputs

    def set_parameter(self, name: str, value: Any) -> None:
        self._set_typed(name, value, "parameter")

    def get_string(self, name: str) -> str:
        from fmpy.fmi2 import fmi2String, fmi2ValueReference

        info = self.variable(name)
        vr = (fmi2ValueReference * 1)(info.value_reference)
        value = (fmi2String * 1)()
        self._check(self._dll.fmi2GetString(self._component, vr, 1, value), f"fmi2GetString({name})")
        return value[0].decode("utf-8") if value[0] else ""

    def terminate(self) -> None:
        try:
            self._terminate()
        finally:
            if _MESSAGES.get(self.name) is self._messages:
                _MESSAGES.pop(self.name)

    def _terminate(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is None or self._fatal:
            return
        # The shared library stays loaded (no dlclose): a foreign FMU may not survive being unloaded
        # and loaded again in one process. (Ours can: fmus/loader keeps pythonfmu's library resident.)
        self._dll.fmi2Terminate(self._component)  # may fail after an error: free regardless
        self._dll.fmi2FreeInstance(self._component)
