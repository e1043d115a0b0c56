"""The master's tick loop in C: built once per machine from fastloop.c, driven by Master.run.

Why: through FMI, a tick of the default cascade spent more time in the host's Python (the
master's loop and a ctypes call per FMI function) than in the FMUs' laws. The C loop makes the
same FMI calls with the same arguments in the same order, so runs stay bit-identical to the
Python loop (tests/integration/test_compiled_master.py); Python still does everything else
between segments of ticks: scenario actions, observers (from the steps the loop captured),
error reports and signals.

It steps the simulators that can hand over their FMI functions (Simulator.compiled_parts: FMI
2.0 FMUs with numeric inputs and outputs), its members; the Python loop steps the ticks where
another simulator is due, the ticks of a ramp in progress, and everything when
`FORKLIFT_COSIM_MASTER=python`. Without a C compiler the Python loop runs
(`FORKLIFT_COSIM_MASTER=compiled` makes that an error instead). docs/architecture.md, "The
compiled tick loop".
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import math
import os
import platform
import signal
import shlex
import stat
import shutil
import subprocess
import tempfile
import threading
import time
import weakref
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from forklift_cosim.orchestration.engine import signals
from forklift_cosim.orchestration.engine.batch import StepBatch
from forklift_cosim.orchestration.engine.errors import BadInput, CosimError, SimulationError

SOURCES = (Path(__file__).with_name("fastloop.c"), Path(__file__).with_name("tracewrite.c"))  # one library
MODE_VARIABLE = "FORKLIFT_COSIM_MASTER"
MODES = ("auto", "compiled", "python")
CACHE_VARIABLE = "FORKLIFT_COSIM_CACHE"
REAL, INTEGER, BOOLEAN, STRING = 0, 1, 2, 3  # STRING: outputs only, recorded but not connected
TYPE_CODES = {"Real": REAL, "Integer": INTEGER, "Enumeration": INTEGER, "Boolean": BOOLEAN, "String": STRING}
# back to Python values (Strings are handled apart: C gives an offset into the captured texts)
_KINDS: dict[int, Callable[[Any], Any] | None] = {REAL: None, INTEGER: int, BOOLEAN: bool, STRING: None}
DO_STEP_CALL, NON_FINITE, CAPTURES_FULL = -1, -2, -3
_HELD_SIGNALS = {signal.SIGINT, signal.SIGTERM}
SEGMENT_WALL_S = (0.01, 0.05)  # a segment's wall time, its observers' included, is kept in this band:
MAX_CHUNK_TICKS = 1 << 16       # signals wait for a segment's end, and progress shows per segment
FIRST_CHUNK_TICKS = 64
MAX_CAPTURE_VALUES = 1 << 20    # 8 MB of observed steps per segment at most


class CompiledUnavailable(BadInput):
    """FORKLIFT_COSIM_MASTER=compiled, but the loop cannot be built or loaded here."""


# --- the C structures (fastloop.c) --------------------------------------------------------------
_i32, _i64, _f64, _ptr = ctypes.c_int32, ctypes.c_int64, ctypes.c_double, ctypes.c_void_p


class _Group(ctypes.Structure):
    _fields_ = [("type", _i32), ("call", _i32), ("function", _ptr), ("vrs", ctypes.POINTER(ctypes.c_uint)),
                ("n", _i64), ("positions", ctypes.POINTER(_i32)), ("reals", ctypes.POINTER(_f64)),
                ("ints", ctypes.POINTER(_i32)), ("last", ctypes.POINTER(_i32)), ("has_last", _i32),
                ("strings", ctypes.POINTER(ctypes.c_char_p)), ("captured", ctypes.POINTER(_i64))]


class _Strings(ctypes.Structure):
    _fields_ = [("data", ctypes.POINTER(ctypes.c_char)), ("size", _i64), ("capacity", _i64)]


class _Component(ctypes.Structure):
    _fields_ = [("component", _ptr), ("do_step", _ptr), ("factor", _i64), ("period_ns", _i64), ("fixed_h", _f64),
                ("n_inputs", _i32), ("n_biases", _i32), ("input_slots", ctypes.POINTER(_i64)),
                ("bias_inputs", ctypes.POINTER(_i32)), ("bias_values", ctypes.POINTER(_f64)),
                ("n_in_groups", _i32), ("n_out_groups", _i32), ("in_groups", ctypes.POINTER(_Group)),
                ("out_groups", ctypes.POINTER(_Group)), ("n_outputs", _i32), ("delayed", _i32),
                ("first_slot", _i64), ("has_pending", _i32), ("n_every", _i32), ("pending", ctypes.POINTER(_f64)),
                ("every", ctypes.POINTER(_i64)), ("steps", _i64), ("last_time", _f64),
                ("inputs", ctypes.POINTER(_f64)), ("outputs", ctypes.POINTER(_f64)), ("next_due", _i64)]


class _Transfer(ctypes.Structure):
    _fields_ = [("destination", _i64), ("source", _i64), ("period", _i64)]


class _Plan(ctypes.Structure):
    _fields_ = [("n_components", _i32), ("n_transfers", _i32), ("components", ctypes.POINTER(_Component)),
                ("transfers", ctypes.POINTER(_Transfer)), ("slots", ctypes.POINTER(_f64)), ("base_ns", _i64),
                ("captures", ctypes.POINTER(_f64)), ("capture_width", _i64), ("capture_capacity", _i64),
                ("n_captures", _i64),
                ("stop", ctypes.POINTER(_i32)), ("strings", ctypes.POINTER(_Strings)), ("tick", _i64),
                ("failed", _i32), ("failed_call", _i32),
                ("status", _i32), ("failed_output", _i32)]


# --- building and loading ---------------------------------------------------------------------
def mode() -> str:
    value = os.environ.get(MODE_VARIABLE, "auto").strip().lower() or "auto"
    if value not in MODES:
        raise BadInput(f"{MODE_VARIABLE}={value!r}: must be one of {', '.join(MODES)}")
    return value


class _NoCompiler(Exception):
    """No C compiler: no place to build in would help."""


STALE_AFTER_S = 7 * 86400  # another source's build, unused this long, is removed (another checkout may use it)


def _compiler() -> list[str]:
    return shlex.split(os.environ.get("CC", "")) or [found for found in (shutil.which("cc") or shutil.which("gcc"),)
                                                      if found]


def _cache_dirs() -> list[Path]:
    """Where the library is built, in order of preference: the next one if a directory cannot be used."""
    configured = os.environ.get(CACHE_VARIABLE)
    if configured:
        return [Path(configured)]
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache"))
        first = [base / "forklift-cosim"]
    except RuntimeError:  # no home directory
        first = []
    return first + [Path(tempfile.gettempdir()) / f"forklift-cosim-{os.getuid()}"]


def _private(directory: Path) -> Path:
    """The directory, made if needed, and only if this user alone can write it: a library loaded from
    a directory another user can write would run their code."""
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = os.lstat(directory)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o022:
        raise OSError(f"{directory} is not a directory that only this user can write")
    return directory


def _build(target: Path, compiler: list[str]) -> None:
    # Built under a name the stale-build sweep cannot match, then renamed into place (atomic):
    # campaign workers may build at once.
    handle, scratch = tempfile.mkstemp(prefix=".building-", suffix=".tmp", dir=target.parent)
    os.close(handle)
    try:
        # ISO C and no contraction: the loop's few floating-point operations round as Python's do.
        command = [*compiler, "-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC", "-o", scratch,
                   *map(str, SOURCES)]
        try:
            done = subprocess.run(command, capture_output=True, text=True)
        except OSError as error:  # $CC names no program
            raise _NoCompiler(f"{' '.join(command)}: {error}") from None
        if done.returncode != 0:
            raise OSError(f"{' '.join(command)} failed: {done.stderr.strip()[:500]}")
        os.replace(scratch, target)
    finally:
        if os.path.exists(scratch):
            os.unlink(scratch)
    now = time.time()
    for stale in target.parent.glob("fastloop-*.so"):
        try:
            if stale != target and now - stale.stat().st_mtime > STALE_AFTER_S:
                stale.unlink()
        except OSError:
            pass


_BUILD_LOCK = threading.Lock()  # one build per process (Dask threads); processes meet at the atomic rename


@functools.cache
def _libraries() -> tuple[ctypes.CDLL, ctypes.PyDLL] | str:
    """The loop's library (one handle releasing the GIL, one holding it), or why there is none."""
    with _BUILD_LOCK:
        compiler = _compiler()
        if not compiler:
            return "no C compiler (cc, gcc or $CC)"
        # the name covers the compiler command too: a build with other flags is another library
        try:
            source = b"\0".join(path.read_bytes() for path in SOURCES)
        except OSError as error:  # an installation without its package data
            return f"cannot read {error.filename}: {error.strerror or error}"
        key = source + platform.machine().encode() + "\0".join(compiler).encode()
        name = f"fastloop-{hashlib.sha256(key).hexdigest()[:16]}.so"
        problems = []
        for directory in _cache_dirs():
            try:
                target = _private(directory) / name
                if not target.exists():
                    _build(target, compiler)
                info = os.lstat(target)
                if info.st_uid != os.getuid() or info.st_mode & 0o022:
                    raise OSError(f"{target} can be written by another user")
                released, held = ctypes.CDLL(str(target)), ctypes.PyDLL(str(target))
            except _NoCompiler as error:
                return str(error)
            except OSError as error:  # an unusable directory, a full disk, a failed compile: the next one
                problems.append(f"{directory}: {error}")
                continue
            for library in (released, held):
                library.fcs_run.argtypes = [ctypes.POINTER(_Plan), _i64, _i64]
                library.fcs_run.restype = ctypes.c_int
                library.fcs_strings_new.restype = ctypes.POINTER(_Strings)
                library.fcs_strings_free.argtypes = [ctypes.POINTER(_Strings)]
            return released, held
        return "; ".join(problems)


def shared_library() -> ctypes.CDLL | None:
    """The library (the GIL released in its calls) for other C parts built with the loop (tracewrite.c),
    or None where it cannot be built."""
    loaded = _libraries()
    return None if isinstance(loaded, str) else loaded[0]


def available() -> str | None:
    """None when the compiled loop can run here, else why not."""
    loaded = _libraries()
    return loaded if isinstance(loaded, str) else None


# --- one run's loop --------------------------------------------------------------------------
def _array(ctype: Any, values: Sequence) -> Any:
    return (ctype * max(1, len(values)))(*values)


class CompiledLoop:
    """The C plan of one Master.run: built from the simulators' FMI parts, rebuilt when an action
    re-routes an input; `run_segment` steps a range of ticks and hands back the observed steps."""

    @classmethod
    def for_master(cls, master: Any, everies: Sequence[Sequence[int]], fixed_h: Sequence[float | None]
                   ) -> "CompiledLoop | None":
        """The loop for this run, or None when the Python loop must run it all.

        `master` is the engine.master.Master that runs it (typed Any: master.py imports this module)."""
        chosen = mode()
        if chosen == "python":
            return None
        reason = available()
        if reason is not None:
            if chosen == "compiled":
                raise CompiledUnavailable(f"{MODE_VARIABLE}=compiled: the compiled master loop cannot be built: {reason}")
            return None
        parts = [getattr(s, "compiled_parts", lambda: None)() for s in master.simulators]
        # A String output is only recorded in C (its text captured with the step): one that feeds
        # an input, or is published a step late, leaves its component to the Python loop.
        for k, part in enumerate(parts):
            if part is not None and any(g["type"] == STRING for g in part["outputs"]):
                strings = {p for g in part["outputs"] if g["type"] == STRING for p in g["positions"]}
                if master.delays[k] or any(link.source == k and link.output in strings for link in master.links):
                    parts[k] = None
        if all(p is None for p in parts):
            return None
        return cls(master, parts, everies, fixed_h)

    def __init__(self, master: Any, parts: list[dict | None], everies: Sequence[Sequence[int]],
                 fixed_h: Sequence[float | None]):
        loaded = _libraries()
        assert not isinstance(loaded, str), loaded  # for_master checked available()
        released, held = loaded
        # FMUs that run Python take the GIL on every call: the loop holds it (no release per segment)
        self._run = (held if any(p and p["runs_python"] for p in parts) else released).fcs_run
        self.master = master
        self.parts = parts
        self.chunk = FIRST_CHUNK_TICKS
        self._keep: list = []  # every ctypes object the plan points into
        # The components it steps, in stepping order; the others step in Python at their ticks.
        self.members = [k for k in master.order if parts[k] is not None]
        self.outsiders = [k for k in master.order if parts[k] is None]
        self.n_slots = 0
        self.slots: Any = None  # the slots' C copy (a c_double array)
        # Python types of the values C writes: its members' outputs (and so the connection slots they feed)
        kinds: dict[int, Callable | None] = {}
        for k in self.members:
            for position, code in self._part(k)["output_kinds"]:
                kinds[master.output_offset[k] + position] = _KINDS[code]
        self._kinds = kinds
        self._ranges = [(master.output_offset[k], master.output_offset[k] + master.n_outputs[k]) for k in self.members]
        self._output_fixes = [(slot, kind) for slot, kind in sorted(kinds.items()) if kind is not None]
        # per component: (output position, int or bool) of its non-Real outputs (members only)
        self._output_kinds: list[list[tuple[int, Callable]]] = [[] for _ in master.simulators]
        for k in self.members:
            self._output_kinds[k] = [(p, kind) for p, code in self._part(k)["output_kinds"]
                                     if (kind := _KINDS[code]) is not None]
        # (component, output slot, group, index in it) of each String output: written back after a segment
        self._string_outputs: list[tuple[int, int, Any, int]] = []
        # Jacobi: (connection slot, output slot, every how many ticks), as Master builds them. C makes
        # the transfers from its members; the others' sources are constant during a segment, so
        # Python makes them once after it.
        transfers: list[tuple[int, int, int]] = []
        self._python_transfers: list[tuple[int, int, int]] = []
        for link in master.links if master.jacobi else ():
            transfer = (master._original_source[link.target][link.input], master.output_offset[link.source] + link.output,
                        math.lcm(master.factors[link.source], master.factors[link.target]))
            (transfers if parts[link.source] is not None else self._python_transfers).append(transfer)
        self._transfer_pairs = [(d, s) for d, s, _ in transfers]
        self._transfer_fixes = [(d, kind) for d, s in self._transfer_pairs if (kind := kinds.get(s)) is not None]
        self._transfers = (_Transfer * max(1, len(transfers)))(*[_Transfer(*t) for t in transfers])
        self.components = (_Component * max(1, len(self.members)))()
        self._last: dict[int, list] = {}
        self._pending: dict[int, Any] = {}
        self._everies = everies  # per component: the observers' decimations (a step is captured when one is due)
        self.observed = [k for k in self.members if everies[k]]
        self._width = 3 + max((master.n_inputs[k] + master.n_outputs[k] for k in self.observed), default=0)
        for position, k in enumerate(self.members):
            self._fill(self.components[position], k, fixed_h[k])
        strings = released.fcs_strings_new()
        if not strings:
            raise MemoryError("compiled master: no memory for the captured texts")
        weakref.finalize(self, released.fcs_strings_free, strings)
        self.plan = _Plan(n_components=len(self.members), n_transfers=len(transfers), components=self.components,
                          transfers=self._transfers, base_ns=master.base_tick, capture_width=self._width,
                          stop=ctypes.cast(ctypes.addressof(signals.STOP), ctypes.POINTER(_i32)), strings=strings)
        self._captures: Any = None
        self._capacity_for(self.chunk)
        self.rebuild(master.input_source)

    def segment_end(self, tick: int, limit: int) -> int:
        """The end of the segment C can run from `tick`: `limit`, or the next tick an outsider is due."""
        factors = self.master.factors
        for k in self.outsiders:
            limit = min(limit, -(-tick // factors[k]) * factors[k])
        return limit

    def _part(self, k: int) -> dict:
        part = self.parts[k]
        assert part is not None, f"component {k} is not a member of the compiled loop"
        return part

    def _group(self, spec: dict, call: int) -> tuple[_Group, Any]:
        """A batched call's C group, and its held-values array (None: sent at every step)."""
        n = len(spec["positions"])
        group = _Group(type=spec["type"], call=call, function=spec["function"],
                       vrs=ctypes.cast(spec["vrs"], ctypes.POINTER(ctypes.c_uint)), n=n,
                       positions=_array(_i32, spec["positions"]))
        group.reals = (_f64 * max(1, n))()
        group.ints = (_i32 * max(1, n))()
        group.strings = (ctypes.c_char_p * max(1, n))()
        group.captured = (_i64 * max(1, n))()
        last = None
        if spec.get("held"):
            last = (_i32 * max(1, n))()
            group.last = last
        self._keep += [spec["vrs"], group, group.positions, group.reals, group.ints, group.strings, group.captured, last]
        return group, last

    def _fill(self, c: _Component, k: int, fixed_h: float | None) -> None:
        master, part = self.master, self._part(k)
        c.component = part["component"]
        c.do_step = part["do_step"]
        c.factor = master.factors[k]
        c.period_ns = master.periods[k]
        c.fixed_h = fixed_h or 0.0
        c.n_inputs = master.n_inputs[k]
        calls = part["calls"]
        made = [self._group(g, calls.index(g["call"])) for g in part["inputs"]]
        in_groups = [group for group, _ in made]
        self._last[k] = [last for _, last in made]  # the held groups' arrays (None: sent at every step)
        out_groups = [self._group(g, calls.index(g["call"]))[0] for g in part["outputs"]]
        for spec, group in zip(part["outputs"], out_groups):
            if spec["type"] == STRING:
                self._string_outputs += [(k, master.output_offset[k] + p, group, j) for j, p in enumerate(spec["positions"])]
        c.n_in_groups, c.n_out_groups = len(in_groups), len(out_groups)
        c.in_groups = (_Group * max(1, len(in_groups)))(*in_groups)
        c.out_groups = (_Group * max(1, len(out_groups)))(*out_groups)
        c.n_outputs = master.n_outputs[k]
        c.first_slot = master.output_offset[k]
        c.delayed = int(bool(master.delays[k]))
        self._pending[k] = pending = (_f64 * max(1, c.n_outputs))()
        c.pending = pending
        everies = sorted(set(self._everies[k]))
        c.n_every = len(everies)
        c.every = _array(_i64, everies)
        c.inputs = (_f64 * max(1, c.n_inputs))()
        c.outputs = (_f64 * max(1, c.n_outputs))()
        c.last_time = getattr(master.simulators[k], "_time", 0.0)
        self._keep += [c.in_groups, c.out_groups, c.pending, c.every, c.inputs, c.outputs]

    def _capacity_for(self, chunk: int) -> None:
        """Size the capture buffer for segments of `chunk` ticks; a chunk whose observed steps would
        not fit in MAX_CAPTURE_VALUES is halved until they do."""
        master = self.master

        def capacity(ticks: int) -> int:
            return sum((ticks // master.factors[k] + 1) * self._width for k in self.observed)

        while chunk > 1 and capacity(chunk) > MAX_CAPTURE_VALUES:
            chunk //= 2
        self.chunk = chunk
        needed = capacity(chunk)
        if self._captures is None or len(self._captures) < needed:
            self._captures = (_f64 * max(1, needed))()
            self.plan.captures = self._captures
            self.plan.capture_capacity = len(self._captures)

    def rebuild(self, sources: list[list[int]]) -> None:
        """Input slots and biases, after an action changed them (and at the start)."""
        master = self.master
        values = master.values
        # Slots holding Strings (an outsider's outputs and inputs, which change only in Python): C
        # never reads them (its members have no String), so it gets a number in their place.
        self._string_slots = [slot for slot, value in enumerate(values) if isinstance(value, str)]
        for position, k in enumerate(self.members):
            c = self.components[position]
            slots = list(sources[k])
            c.input_slots = _array(_i64, slots)
            biases = master.biases[k]
            c.n_biases = len(biases)
            c.bias_inputs = _array(_i32, list(biases))
            c.bias_values = _array(_f64, [float(v) for v in biases.values()])
            self._keep += [c.input_slots, c.bias_inputs, c.bias_values]
        self._input_fixes: list[list[tuple[int, Callable]]] = [[] for _ in master.simulators]
        for k in self.members:
            fixes = []
            for i, slot in enumerate(sources[k]):
                kind = self._kinds.get(slot, _kind_of(values[slot]) if slot < len(values) else None)
                if i in master.biases[k] and kind is not None:
                    kind = _kind_of(kind(0) + master.biases[k][i])
                if kind is not None:
                    fixes.append((i, kind))
            self._input_fixes[k] = fixes

    def run_segment(self, tick: int, end: int, steps: list[int], pending: list) -> tuple[int, StepBatch | None, Any]:
        """Step ticks [tick, end) in C. Returns the first tick not completed, the observed steps (a
        StepBatch, None: none), and the error to raise (or None) once the observed steps are delivered."""
        master, plan = self.master, self.plan
        values = master.values
        if len(values) != self.n_slots:
            self.n_slots = len(values)
            self.slots = (_f64 * self.n_slots)()
            plan.slots = self.slots
        if self._string_slots:
            numbers = list(values)
            for slot in self._string_slots:
                numbers[slot] = 0.0
            self.slots[:] = numbers
        else:
            self.slots[:] = values
        components = self.components
        for position, k in enumerate(self.members):
            c = components[position]
            c.steps = steps[k]
            if pending[k] is not None:
                self._pending[k][:c.n_outputs] = pending[k]
                c.has_pending = 1
            else:
                c.has_pending = 0
            # held inputs: C goes on from what the Python loop sent last (and hands it back after)
            for g, sent in enumerate(self._part(k)["sent_inputs"]()):
                group = c.in_groups[g]
                if sent is True:
                    group.has_last = 0
                elif sent is not None:
                    self._last[k][g][:group.n] = [int(v) for v in sent]
                    group.has_last = 1
        failed = self._run(ctypes.byref(plan), tick, end)
        reached = plan.tick
        # write back what C wrote: outputs and Jacobi connection slots, as the Python values they were
        slots = self.slots
        for first, end_slot in self._ranges:
            values[first:end_slot] = slots[first:end_slot]
        for slot, kind in self._output_fixes:
            values[slot] = kind(values[slot])
        for destination, _ in self._transfer_pairs:
            values[destination] = slots[destination]
        for destination, kind in self._transfer_fixes:
            values[destination] = kind(values[destination])
        for _, slot, group, j in self._string_outputs:  # what the FMU gave last (valid until its next call)
            text = group.strings[j]
            values[slot] = text.decode("utf-8") if text else ""
        for destination, source, period in self._python_transfers:
            if reached // period > tick // period:  # (t + 1) % period == 0 for some t in [tick, reached)
                values[destination] = values[source]
        for position, k in enumerate(self.members):
            c = components[position]
            steps[k] = c.steps
            if c.delayed and c.has_pending:
                pending[k] = self._outputs(k, self._pending[k][:c.n_outputs])
            part = self._part(k)
            part["sync_time"](c.last_time)
            part["restore_sent"]([None if last is None else last[:c.in_groups[g].n] if c.in_groups[g].has_last else True
                                  for g, last in enumerate(self._last[k])])
        error = self._error() if failed else None
        return reached, self._captured(), error

    def adapt(self, ticks: int, elapsed: float) -> None:
        """After a segment of `ticks` that took `elapsed` s of wall time with its observers: when the
        chunk bound it, keep the next one in the SEGMENT_WALL_S band."""
        if ticks != self.chunk:
            return
        if elapsed < SEGMENT_WALL_S[0] and self.chunk < MAX_CHUNK_TICKS:
            self._capacity_for(self.chunk * 2)
        elif elapsed > SEGMENT_WALL_S[1] and self.chunk > 1:
            self.chunk //= 2

    @staticmethod
    @contextlib.contextmanager
    def signals_held() -> Iterator[None]:
        """SIGINT and SIGTERM wait while a segment runs and its steps reach the observers: the handler
        then acts on them at the segment's end, with every step done so far delivered (Python's default
        handler would raise in the middle of the bookkeeping; a C FMU cannot run Python's handler)."""
        if not hasattr(signal, "pthread_sigmask"):
            yield
            return
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    def _outputs(self, k: int, raw: list) -> list:
        for position, code in self._part(k)["output_kinds"]:
            kind = _KINDS[code]
            if kind is not None:
                raw[position] = kind(raw[position])
        return raw

    def _captured(self) -> StepBatch | None:
        """The segment's captured steps (None: none), as a view of the capture buffer."""
        count = self.plan.n_captures
        if not count:
            return None
        master = self.master
        records = np.ctypeslib.as_array(self._captures)[:count].reshape(-1, self._width)
        output_kinds = self._output_kinds
        if self._string_outputs:  # a String output's value is its offset in the captured texts
            captured = self.plan.strings.contents
            texts = ctypes.string_at(captured.data, captured.size) if captured.size else b""
            decode = functools.partial(_text_at, texts)
            output_kinds = [list(kinds) for kinds in output_kinds]
            for k, slot, _, _ in self._string_outputs:
                output_kinds[k].append((slot - master.output_offset[k], decode))
        return StepBatch(records, self.members, master.n_inputs, master.n_outputs, master.periods, master.base_tick,
                         self._input_fixes, output_kinds, texts if self._string_outputs else b"")

    def _error(self) -> Exception:
        """The error the Python loop would raise for the failure fcs_run reported."""
        plan, master = self.plan, self.master
        position, call = plan.failed, plan.failed_call
        k = self.members[position]
        part = self._part(k)
        t_ns = plan.tick * master.base_tick
        if call == NON_FINITE:
            c = self.components[position]
            outputs = self._outputs(k, c.outputs[:c.n_outputs])
            fixed = c.fixed_h
            time_s = t_ns / 1e9 + (fixed or (t_ns + master.periods[k]) / 1e9 - t_ns / 1e9)
            try:
                master._raise_non_finite(k, outputs, time_s)
            except SimulationError as error:
                return error
            return RuntimeError(f"compiled master: {master.names[k]} output {plan.failed_output} taken for "
                                f"non-finite, but it is {outputs[plan.failed_output]!r}")
        if call == CAPTURES_FULL:
            return RuntimeError(f"compiled master: the capture buffer of {len(self._captures)} values overflowed")
        name = "fmi2DoStep" if call == DO_STEP_CALL else part["calls"][call]
        try:
            if call == DO_STEP_CALL:
                part["step_failed"](plan.status, t_ns / 1e9)
            else:
                part["call_failed"](plan.status, name)
        except CosimError as error:  # SimulationError, SimulationTerminated: as the Python loop raises them
            return error
        return SimulationError(master.names[k], f"{name} returned status {plan.status}", t_ns / 1e9)


def _text_at(texts: bytes, offset: float) -> str:
    """The captured String at `offset` in the segment's texts (NUL-ended)."""
    start = int(offset)
    return texts[start:texts.index(b"\0", start)].decode("utf-8")


def _kind_of(value: Any) -> Callable | None:
    if isinstance(value, bool):
        return bool
    if isinstance(value, int):
        return int
    return None
