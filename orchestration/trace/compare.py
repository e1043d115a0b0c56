"""`trace diff`: compare the signals of two traces, every FMI type a trace holds.

- Real: the largest |A - B|, B interpolated linearly onto A's times where they differ, against a
  tolerance; NaN against a number is an infinite difference, NaN against NaN none.
- Integer, Enumeration, Boolean (recorded as numbers, a Boolean as 0/1): the largest |A - B| too, but
  B is held (its last sample at or before each of A's times), never interpolated: a switch between
  1 and 2 has no 1.5.
- String: held the same way, compared for equality; any differing sample differs, whatever the
  tolerance, and the report says how many and the first pair of values.

Differing time ranges (an interrupted or recovered trace against a whole one), a signal on one side
only, or a signal whose type is text on one side and a number on the other are problems: reported,
and the rest is compared over the overlap.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from forklift_cosim.orchestration.engine.errors import TraceError
from forklift_cosim.orchestration.trace.reader import Trace

if TYPE_CHECKING:
    from numpy.typing import NDArray

HELD_TYPES = ("Integer", "Enumeration", "Boolean", "String")  # aligned by holding, not interpolating
SHOWN_TEXT = 40  # characters of a String value in the report


@dataclass(frozen=True)
class SignalDiff:
    """The largest difference of one signal between traces A and B."""

    signal: str  # "component.variable"
    max_abs: float  # inf where one trace is NaN and the other is not, or where a String differs
    t_at_max: float  # [s], on A's time axis: the largest difference, for a String the first
    tol: float
    fmi_type: str = "Real"
    differing: int = 0  # samples that differ beyond the tolerance
    samples: int = 0  # samples compared
    values: tuple[Any, ...] = ()  # (A, B) at t_at_max, for the types that are not Real

    @property
    def exceeded(self) -> bool:
        return not self.max_abs <= self.tol

    def text(self) -> str:
        where = f"at t = {self.t_at_max:.6g} s"
        if self.fmi_type == "String":
            a, b = (_short(value) for value in self.values)
            return (f"DIFFERS {self.signal} (String): {self.differing} of {self.samples} samples differ, "
                    f"first {where}: A {a}, B {b}")
        shown = f", A {self.values[0]:g}, B {self.values[1]:g}" if self.values else ""
        kind = "" if self.fmi_type == "Real" else f" ({self.fmi_type})"
        return f"DIFFERS {self.signal}{kind}: max |A-B| = {self.max_abs:.6g} {where}{shown} (tol {self.tol:g})"


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= SHOWN_TEXT else text[:SHOWN_TEXT - 4] + "...'"


@dataclass
class DiffResult:
    """Per-signal differences, and what could not be compared (a signal or a time range on one side only)."""

    signals: list[SignalDiff]
    problems: list[str]

    @property
    def exceeded(self) -> list[SignalDiff]:
        return [d for d in self.signals if d.exceeded]

    @property
    def ok(self) -> bool:
        return not self.exceeded and not self.problems

    def text(self) -> str:
        kinds = sorted({d.fmi_type for d in self.signals})
        lines = [f"{len(self.signals)} signals compared ({', '.join(kinds) or 'none'}), "
                 f"{len(self.exceeded)} beyond tolerance"]
        lines += [f"  {d.text()}" for d in sorted(self.exceeded, key=lambda d: d.signal)]
        lines += [f"  PROBLEM {problem}" for problem in self.problems]
        return "\n".join(lines)


def _tolerance(tol: float | dict[str, float], signal: str) -> float:
    if isinstance(tol, dict):
        component = signal.partition(".")[0]
        return float(tol.get(signal, tol.get(component, tol.get("*", 0.0))))
    return float(tol)


def _aligned(t_a: NDArray[Any], values_a: NDArray[Any], t_b: NDArray[Any], values_b: NDArray[Any],
             held: bool) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]] | None:
    """(t, A, B) on A's times within the overlap; None when the time ranges do not overlap."""
    import numpy as np

    if len(t_a) == len(t_b) and np.array_equal(t_a, t_b):
        return t_a, values_a, values_b
    inside = (t_a >= max(t_a[0], t_b[0])) & (t_a <= min(t_a[-1], t_b[-1]))
    if not inside.any():
        return None
    t = t_a[inside]
    if held:  # B's last sample at or before each time (t >= t_b[0] inside the overlap)
        return t, values_a[inside], values_b[np.searchsorted(t_b, t, side="right") - 1]
    return t, values_a[inside], np.interp(t, t_b, values_b)


def _compare(signal: str, fmi_type: str, tol: float, t_a: NDArray[Any], values_a: NDArray[Any],
             t_b: NDArray[Any], values_b: NDArray[Any]) -> SignalDiff | None:
    import numpy as np

    aligned = _aligned(t_a, values_a, t_b, values_b, held=fmi_type in HELD_TYPES)
    if aligned is None:
        return None
    t, a, b = aligned
    if fmi_type == "String":
        unequal = np.asarray(a != b, dtype=bool)
        first = int(np.argmax(unequal))
        differs = bool(unequal[first])
        return SignalDiff(signal, float("inf") if differs else 0.0, float(t[first]), tol, fmi_type,
                          int(unequal.sum()), len(t), (a[first], b[first]))
    both_nan = np.isnan(a) & np.isnan(b)
    difference = np.where(both_nan, 0.0, np.nan_to_num(np.abs(a - b), nan=np.inf))
    worst = int(np.argmax(difference))
    values = () if fmi_type == "Real" else (float(a[worst]), float(b[worst]))
    return SignalDiff(signal, float(difference[worst]), float(t[worst]), tol, fmi_type,
                      int(np.count_nonzero(~(difference <= tol))), len(t), values)


def _requested(signals: list[str] | None, components_a: list[str], components_b: list[str], trace_a: Trace,
               trace_b: Trace) -> dict[str, set[str] | None]:
    requested: dict[str, set[str] | None] = {}
    for name in signals or []:
        component, _, variable = name.partition(".")
        if component not in components_a and component not in components_b:
            raise TraceError(f"signal '{name}': no component '{component}' in {trace_a.path} or {trace_b.path}")
        if variable:
            wanted = requested.setdefault(component, set())
            if wanted is not None:  # None: the whole component, asked for already
                wanted.add(variable)
        else:
            requested[component] = None
    return requested


def diff(path_a: str | Path, path_b: str | Path, tol: float | dict[str, float] = 0.0, signals: list[str] | None = None) -> DiffResult:
    """Compare the signals of two traces (module docstring).

    tol: absolute tolerance, one for all, or {"component.variable" | "component" | "*": tol}.
    signals: "component.variable" or "component" names to compare (default: all).
    """
    import numpy as np

    trace_a, trace_b = Trace(path_a), Trace(path_b)
    components_a, components_b = trace_a.components(), trace_b.components()
    requested = _requested(signals, components_a, components_b, trace_a, trace_b)
    components = list(requested) if requested else sorted(set(components_a) | set(components_b))
    problems = [f"component '{c}' only in {(trace_a if c in components_a else trace_b).path}"
                for c in components if (c in components_a) != (c in components_b)]
    shared = [c for c in components if c in components_a and c in components_b]
    data_a, data_b = trace_a.all_signals(shared), trace_b.all_signals(shared)
    results = []
    for component in shared:
        a, b = data_a[component], data_b[component]
        types_a, types_b = trace_a.types(component), trace_b.types(component)
        names = requested.get(component) or (set(a) | set(b)) - {"t"}
        t_a, t_b = a["t"], b["t"]
        if len(t_a) == 0 or len(t_b) == 0:
            problems.append(f"component '{component}' has no samples in {trace_a.path if len(t_a) == 0 else trace_b.path}")
            continue
        step = float(np.max(np.diff(t_a))) if len(t_a) > 1 else 0.0
        if abs(t_a[0] - t_b[0]) > step or abs(t_a[-1] - t_b[-1]) > step:
            problems.append(f"component '{component}': A spans {t_a[0]:.6g} .. {t_a[-1]:.6g} s, "
                            f"B spans {t_b[0]:.6g} .. {t_b[-1]:.6g} s")
        for variable in sorted(names):
            signal = f"{component}.{variable}"
            if variable not in a or variable not in b:
                problems.append(f"signal '{signal}' only in {(trace_a if variable in a else trace_b).path}")
                continue
            type_a, type_b = types_a[variable], types_b[variable]
            if (type_a == "String") != (type_b == "String"):
                problems.append(f"signal '{signal}' is {type_a} in A, {type_b} in B")
                continue
            compared = _compare(signal, type_a, _tolerance(tol, signal), t_a, a[variable], t_b, b[variable])
            if compared is None:
                problems.append(f"signal '{signal}': the time ranges of A and B do not overlap")
                continue
            results.append(compared)
    return DiffResult(results, problems)
