"""Drive an FMU through fmpy with given parameters and an input sequence, collecting every output.

The twin tests run a native FMU and its Python twin through this with the same inputs."""

from __future__ import annotations

import atexit
import shutil
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Sequence

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Boolean, fmi2Integer, fmi2Real, fmi2True, fmi2ValueReference, fmi2Warning


@dataclass
class Variables:
    inputs: list[str]
    outputs: list[str]


class DrivenFmu:
    """One instance of an FMU, initialized with the parameters, stepped by step()."""

    def __init__(self, fmu: Path, parameters: dict | None = None, name: str = "twin"):
        self.description = read_model_description(str(fmu))
        unzipped = _unzipped(fmu.resolve(), fmu.stat().st_mtime_ns)
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=unzipped,
                             modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=name)
        self.by_name = {v.name: v for v in self.description.modelVariables}
        self.inputs = [v.name for v in self.description.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in self.description.modelVariables if v.causality == "output"]
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for key, value in (parameters or {}).items():
            self.set(key, value)
        self.fmu.exitInitializationMode()
        self._get = self._batches()

    def set(self, name: str, value) -> None:
        v = self.by_name[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        elif v.type == "String":
            self.fmu.setString([v.valueReference], [str(value)])
        else:
            self.fmu.setInteger([v.valueReference], [int(value)])

    def _batches(self) -> list[tuple]:
        """One batched get per type (the FMI calls taken straight from the library, fmpy's per-call logging and
        array building cost more than a native step): (get function, references, values array, positions)."""
        numeric = [name for name in self.outputs if self.by_name[name].type != "String"]  # path_geometry: get_string
        batches = []
        kinds = [{"Real": "Real", "Boolean": "Boolean"}.get(self.by_name[name].type, "Integer") for name in numeric]
        for function, ctype, kind in (("fmi2GetReal", fmi2Real, "Real"), ("fmi2GetBoolean", fmi2Boolean, "Boolean"),
                                      ("fmi2GetInteger", fmi2Integer, "Integer")):
            at = [k for k, found in enumerate(kinds) if found == kind]
            if at:
                refs = (fmi2ValueReference * len(at))(*(self.by_name[numeric[k]].valueReference for k in at))
                batches.append((getattr(self.fmu.dll, function), refs, (ctype * len(at))(), at))
        self._width = len(numeric)
        return batches

    def get_outputs(self) -> list[float]:
        """The numeric outputs in self.outputs' order (Booleans and Integers as floats)."""
        values = [0.0] * self._width
        for function, refs, buffer, at in self._get:
            _check(function.__name__, function(self.fmu.component, refs, len(at), buffer))
            for k, value in zip(at, buffer):
                values[k] = float(value)
        return values

    def get_string(self, name: str) -> str:
        return self.fmu.getString([self.by_name[name].valueReference])[0].decode()

    def run(self, times: Sequence[float], inputs: np.ndarray) -> np.ndarray:
        """Step from times[k] to times[k+1] with inputs[k] (one column per self.inputs); outputs after each."""
        rows = []
        refs = (fmi2ValueReference * len(self.inputs))(*(self.by_name[name].valueReference for name in self.inputs))
        values = (fmi2Real * len(self.inputs))()
        dll, component = self.fmu.dll, self.fmu.component
        for k in range(len(times) - 1):
            values[:] = [float(x) for x in inputs[k]]
            _check("fmi2SetReal", dll.fmi2SetReal(component, refs, len(self.inputs), values))
            _check("fmi2DoStep", dll.fmi2DoStep(component, times[k], times[k + 1] - times[k], fmi2True))
            rows.append(self.get_outputs())
        return np.array(rows)

    def replays_from_mid_run(self, times: Sequence[float], inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        """Run to half way, save the state (got and serialized), run the rest; then the rest again from the
        saved state and from its bytes: the three runs of the rest, for the state tests to compare."""
        half = len(times) // 2
        self.run(times[:half + 1], inputs[:half])
        saved = self.fmu.getFMUstate()
        serialized = self.fmu.serializeFMUstate(saved)
        first = self.run(times[half:], inputs[half:])
        self.fmu.setFMUstate(saved)
        again = self.run(times[half:], inputs[half:])
        self.fmu.setFMUstate(self.fmu.deSerializeFMUstate(serialized))
        from_bytes = self.run(times[half:], inputs[half:])
        self.fmu.freeFMUstate(saved)
        return first, again, from_bytes

    def close(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


@cache
def _unzipped(fmu: Path, modified_ns: int) -> str:
    """The FMU unzipped once per process for all its instances, as the engine's FmuArchive does: a Python FMU
    unzipped afresh compiled its bundled modules again and wrote and deleted their bytecode each time (measured:
    3 s of the wave-driven twin test's 10). Removed at exit; modified_ns keys a rebuilt FMU anew."""
    directory = extract(str(fmu))
    atexit.register(shutil.rmtree, directory, ignore_errors=True)
    return directory


def _check(function: str, status: int) -> None:
    """fmpy's rule: a status above fmi2Warning fails the call."""
    if status > fmi2Warning:
        raise FMICallException(function=function, status=status)


def relative_mismatch(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max(|a|, |b|, tiny): the twins' worst relative difference on any output."""
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)
    return float(np.max(np.abs(a - b) / scale)) if a.size else 0.0


# The callbacks given to initialization_messages' instances, for the life of the process: an FMU may keep
# the pointer (FMI 2.0), and a Python FMU's instance, garbage-collected later, still logs through it.
_CALLBACKS_KEPT: list = []


def initialization_messages(fmu: Path, parameters: dict[str, float | str], name: str = "probe") -> tuple[int, list[str]]:
    """Instantiate with a logger, set Real (and String) parameters, exit initialization: (its status, the logged
    lines)."""
    import ctypes

    from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE, free)
    from fmpy.logging import addLoggerProxy

    from forklift_cosim.orchestration.engine.simulators import arm_fmu_logger

    description = read_model_description(str(fmu))
    unzipped = extract(str(fmu))
    messages: list[str] = []
    callbacks = fmi2CallbackFunctions()
    thunk = fmi2CallbackLoggerTYPE(lambda env, instance, status, category, message:
                                   messages.append(message.decode()))
    callbacks.logger = thunk
    _CALLBACKS_KEPT.append((callbacks, thunk))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(callbacks))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
    dll = slave.dll
    component = dll.fmi2Instantiate(name.encode(), 1, description.guid.encode(),
                                    ("file://" + str(unzipped) + "/resources").encode(), ctypes.byref(callbacks), 0, 0)
    status = -1
    try:
        assert component, messages
        assert dll.fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0) == 0
        assert dll.fmi2EnterInitializationMode(component) == 0
        by_name = {v.name: v.valueReference for v in description.modelVariables}
        for key, value in parameters.items():
            if isinstance(value, str):
                text = (ctypes.c_char_p * 1)(value.encode())
                assert dll.fmi2SetString(component, (ctypes.c_uint * 1)(by_name[key]), 1, text) == 0
            else:
                assert dll.fmi2SetReal(component, (ctypes.c_uint * 1)(by_name[key]), 1,
                                       (ctypes.c_double * 1)(value)) == 0
        status = dll.fmi2ExitInitializationMode(component)
    finally:
        # After fmi2Fatal no call may follow (FMI 2.0, 2.1.3): freeing the Python twin's instance then
        # corrupts this process's memory (measured: a segfault at the next garbage collection).
        if component and status != 4:
            dll.fmi2FreeInstance(component)
        arm_fmu_logger()  # fmpy's one proxy target back to the engine's logger: this thunk goes on return
        shutil.rmtree(unzipped, ignore_errors=True)
    return status, messages
