"""StepBatch: the steps one segment of the compiled tick loop captured, handed to the observers at once.

Why: delivering each captured step to Python as lists, one on_step call at a time, cost more than
the native FMUs' own steps (benchmarks/native_tick_split.py). An observer that defines
Observer.on_batch gets the segment's steps as numpy arrays instead; every other observer still
gets on_step per step, from `rows`, in the order the steps were taken.

The records are the C loop's capture buffer (engine/fastloop.c), one row per captured step:
[position in the loop's components, tick, the component's step count, inputs..., outputs..., padding].
A step is captured when any observer's decimation of its component is due, so an observer filters
its own steps (`count % every == 0`). Integer and Boolean values are floats in the arrays (exact:
FMI 2.0 Integers are 32-bit); a String output's value is its offset in `texts` (UTF-8, NUL-ended).
`values`, `rows` and `deliver` give them back as int, bool and str. The arrays are valid during the
on_batch call only: the loop reuses the buffer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import numpy as np


# A batch observer's break-even: below this many steps, numpy's fixed cost per call (a few us, some
# ten of them per batch) is more than on_step costs for the steps one by one (measured with the
# Python tracker's 200-tick segments, which hold about 40 steps: numpy took twice the time).
SMALL_BATCH = 200


@dataclass(frozen=True)
class ComponentSteps:
    """One component's captured steps of a batch, in order (numpy arrays, one row per step)."""

    index: np.ndarray    # each step's row in the batch (its place in the order the steps were taken)
    t_ns: np.ndarray     # the end of each step [ns], int64
    count: np.ndarray    # the component's step count at each step (1 for its first), int64
    inputs: np.ndarray   # [steps, n_inputs]: the inputs in force over the step
    outputs: np.ndarray  # [steps, n_outputs]: the outputs at its end


class StepBatch:
    """The captured steps of one segment; `components[p]` is the component index of position p."""

    def __init__(self, records: np.ndarray, components: Sequence[int], n_inputs: Sequence[int],
                 n_outputs: Sequence[int], periods_ns: Sequence[int], base_tick_ns: int,
                 input_kinds: Sequence[Sequence[tuple[int, Callable]]],
                 output_kinds: Sequence[Sequence[tuple[int, Callable]]], texts: bytes = b""):
        self.records = records  # [rows, width] float64
        self.components = list(components)
        self.n_inputs, self.n_outputs = n_inputs, n_outputs  # by component index
        self.periods_ns, self.base_tick_ns = periods_ns, base_tick_ns
        self.input_kinds, self.output_kinds = input_kinds, output_kinds  # by component index: (position, int|bool|str)
        self.texts = texts  # the String outputs: each NUL-ended, its offset in the output's place
        self.positions = records[:, 0].astype(np.int64)
        self._cache: dict[int, ComponentSteps | None] = {}

    def __len__(self) -> int:
        return len(self.records)

    def steps_of(self, k: int) -> ComponentSteps | None:
        """Component k's steps in this batch, or None when it has none."""
        if k not in self._cache:
            self._cache[k] = self._steps_of(k)
        return self._cache[k]

    def _steps_of(self, k: int) -> ComponentSteps | None:
        if k not in self.components:
            return None
        index = np.flatnonzero(self.positions == self.components.index(k))
        if not len(index):
            return None
        rows = self.records[index]
        n_in, n_out = self.n_inputs[k], self.n_outputs[k]
        t_ns = rows[:, 1].astype(np.int64) * self.base_tick_ns + self.periods_ns[k]
        return ComponentSteps(index, t_ns, rows[:, 2].astype(np.int64), rows[:, 3:3 + n_in],
                              rows[:, 3 + n_in:3 + n_in + n_out])

    def values(self, row: int) -> tuple[int, list, list]:
        """Row `row` as (component index, inputs, outputs): Python lists, Integers as int, Booleans as bool."""
        return self._values(self.records[row].tolist())

    def _values(self, record: list) -> tuple[int, list, list]:
        k = self.components[int(record[0])]
        n_in = self.n_inputs[k]
        inputs = record[3:3 + n_in]
        outputs = record[3 + n_in:3 + n_in + self.n_outputs[k]]
        for i, kind in self.input_kinds[k]:
            inputs[i] = kind(inputs[i])
        for i, kind in self.output_kinds[k]:
            outputs[i] = kind(outputs[i])
        return k, inputs, outputs

    def rows(self, wanted: Sequence[Any]) -> Iterator[tuple[int, int, int, list, list]]:
        """(component, tick, step count, inputs, outputs) of each step of a component k with wanted[k]
        non-empty, in the order the steps were taken."""
        components, n_inputs, n_outputs = self.components, self.n_inputs, self.n_outputs
        input_kinds, output_kinds = self.input_kinds, self.output_kinds
        for record in self.records.tolist():
            k = components[int(record[0])]
            if not wanted[k]:
                continue
            middle = 3 + n_inputs[k]
            inputs, outputs = record[3:middle], record[middle:middle + n_outputs[k]]
            for i, kind in input_kinds[k]:
                inputs[i] = kind(inputs[i])
            for i, kind in output_kinds[k]:
                outputs[i] = kind(outputs[i])
            yield k, int(record[1]), int(record[2]), inputs, outputs

    def deliver(self, subscribers: Sequence[Sequence[tuple[Callable, int]]]) -> None:
        """Each step to the on_step functions of `subscribers[k]` ((on_step, every) pairs) whose every
        divides its step count, in the order the steps were taken: what the master does for observers
        without on_batch, and what an on_batch may do with a batch too small for numpy to pay."""
        base = self.base_tick_ns
        by_position = []  # per position: what a row of it needs (None: nobody wants its steps)
        for k in self.components:
            middle = 3 + self.n_inputs[k]
            by_position.append((k, middle, middle + self.n_outputs[k], self.input_kinds[k], self.output_kinds[k],
                                subscribers[k], self.periods_ns[k]) if subscribers[k] else None)
        width = max((entry[2] for entry in by_position if entry is not None), default=0)
        if not width:
            return
        for record in self.records[:, :width].tolist():
            entry = by_position[int(record[0])]
            if entry is None:
                continue
            k, middle, end, input_kinds, output_kinds, subscribed, period = entry
            inputs, outputs = record[3:middle], record[middle:end]
            for i, kind in input_kinds:
                inputs[i] = kind(inputs[i])
            for i, kind in output_kinds:
                outputs[i] = kind(outputs[i])
            count = int(record[2])
            t_ns = int(record[1]) * base + period
            for on_step, every in subscribed:
                if count % every == 0:
                    on_step(k, t_ns, inputs, outputs)
