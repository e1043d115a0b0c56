"""StepBatch: the steps one segment of the compiled tick loop captured, handed to the observers at once.

Why: delivering each captured step to Python as lists, one on_step call at a time, cost more than
the native FMUs' own steps (benchmarks/native_tick_split.py). An observer that defines
Observer.on_batch gets the segment's steps as numpy arrays instead; every other observer still
gets on_step per step, from `rows`, in the order the steps were taken.

The records are the C loop's capture buffer (engine/fastloop.c), one row per captured step:
[position in the loop's components, tick, the component's step count, inputs..., outputs..., padding].
A step is captured when any observer's decimation of its component is due, so an observer filters
its own steps (`count % every == 0`). Integer and Boolean values are floats in the arrays (exact:
FMI 2.0 Integers are 32-bit); `rows` gives them back as int and bool. The arrays are valid during
the on_batch call only: the loop reuses the buffer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import numpy as np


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
                 output_kinds: Sequence[Sequence[tuple[int, Callable]]]):
        self.records = records  # [rows, width] float64
        self.components = list(components)
        self.n_inputs, self.n_outputs = n_inputs, n_outputs  # by component index
        self.periods_ns, self.base_tick_ns = periods_ns, base_tick_ns
        self.input_kinds, self.output_kinds = input_kinds, output_kinds  # by component index: (position, int|bool)
        self._positions = records[:, 0].astype(np.int64)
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
        index = np.flatnonzero(self._positions == self.components.index(k))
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
        chosen = [p for p, k in enumerate(self.components) if wanted[k]]
        if not chosen:
            return
        records = self.records if len(chosen) == len(self.components) else \
            self.records[np.isin(self._positions, chosen)]
        for record in records.tolist():
            k, inputs, outputs = self._values(record)
            yield k, int(record[1]), int(record[2]), inputs, outputs
