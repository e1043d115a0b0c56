"""The multi-rate master algorithm (docs/architecture.md, "Master semantics").

It knows simulators, periods in integer nanoseconds and resolved links; nothing of
files, FMUs, MCAP or campaigns.

- The base tick is the gcd of the periods, unless given; every period must be an
  integer multiple of it. Tick n is the time n * base_tick.
- Gauss-Seidel (default): at a tick, the due components step in `order` (outer loops
  first, the plant last). Each reads the latest values: the plant's outputs at t and
  the outer loops' outputs just computed. Zero computational delay.
- Jacobi (libcosim's fixed-step algorithm): the due components step on the values
  transferred so far; afterwards a connection is transferred when tick n+1 is a
  multiple of the lcm of its two ends' decimation factors.
- An optional one-sample computational delay per component: outputs computed at one
  step are published at its next step.
- Sample-and-hold everywhere: a consumer reads whatever its producer last published.

Values live in one flat list of slots. A component's outputs occupy a contiguous slice;
each input reads one slot (an output slot, a Jacobi connection slot, or a constant/
override slot), so a step is: gather, set, doStep, get, publish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from time import perf_counter as wallclock
from functools import reduce
from operator import itemgetter
from typing import Any, Callable, Sequence

from forklift_cosim.orchestration.engine import signals
from forklift_cosim.orchestration.engine.compiled import CompiledLoop
from forklift_cosim.orchestration.engine.observer import ComponentInfo, Observer, RunInfo
from forklift_cosim.orchestration.engine.errors import (BadInput, ObserverFailed, RunFailed, RunInterrupted,
                                                       SimulationError, SimulationTerminated)
from forklift_cosim.orchestration.engine.simulators import Simulator

MAX_HYPERPERIOD_TICKS = 1_000_000


@dataclass(frozen=True)
class Link:
    """Output `output` of component `source` feeds input `input` of component `target`."""

    source: int
    output: int
    target: int
    input: int


@dataclass(frozen=True)
class Action:
    """A scenario action on component `component`'s input `input` (or tunable `parameter`)."""

    tick: int
    kind: str  # override, bias, reset, ramp
    component: int
    input: int | None = None
    parameter: str | None = None
    value: float | None = None
    duration_ticks: int = 0
    description: str = ""




def signal_name(signum: int | None) -> str:
    import signal as signal_module

    return signal_module.Signals(signum).name if signum else "SIGINT"


def lcm(a: int, b: int) -> int:
    return a * b // math.gcd(a, b)


class Master:
    def __init__(
        self,
        simulators: Sequence[Simulator],
        periods_ns: Sequence[int],
        links: Sequence[Link],
        *,
        order: Sequence[int] | None = None,
        jacobi: bool = False,
        delays: Sequence[bool] | None = None,
        base_tick_ns: int | None = None,
        input_starts: Sequence[Sequence[float]] | None = None,
        names: Sequence[str] | None = None,
    ):
        self.simulators = list(simulators)
        count = len(self.simulators)
        self.names = list(names or [s.name for s in self.simulators])
        self.periods = [int(p) for p in periods_ns]
        for name, period in zip(self.names, self.periods):
            if period <= 0:
                raise BadInput(f"component '{name}': period must be > 0 ns, got {period}")
        self.base_tick = int(base_tick_ns or reduce(math.gcd, self.periods))
        for name, period in zip(self.names, self.periods):
            if period % self.base_tick:
                raise BadInput(f"component '{name}': period {period} ns is not an integer multiple of the "
                               f"base tick {self.base_tick} ns")
        self.factors = [p // self.base_tick for p in self.periods]
        self.hyperperiod = reduce(lcm, self.factors, 1)
        if self.hyperperiod > MAX_HYPERPERIOD_TICKS:
            raise BadInput(f"the periods {dict(zip(self.names, self.periods))} ns repeat only every "
                           f"{self.hyperperiod} base ticks of {self.base_tick} ns; choose commensurate rates")
        self.order = list(order) if order is not None else list(range(count))
        if sorted(self.order) != list(range(count)):
            raise BadInput(f"order {self.order} must list every component index once")
        self.jacobi = jacobi
        self.loop = "python"  # which tick loop the last run used: "python" or "compiled" (engine/compiled.py)
        self.compiled_ticks = 0  # of the last run, the ticks the compiled loop stepped
        self.delays = list(delays or [False] * count)
        self.links = list(links)

        # slot layout
        self.n_inputs = [len(getattr(s, "input_names", ())) for s in self.simulators]
        self.n_outputs = [len(getattr(s, "output_names", ())) for s in self.simulators]
        offsets = [0]
        for n in self.n_outputs:
            offsets.append(offsets[-1] + n)
        self.output_offset = offsets[:-1]
        self.values: list[float] = [0.0] * offsets[-1]
        self.input_source: list[list[int]] = []
        starts = input_starts or [[0.0] * n for n in self.n_inputs]
        for k in range(count):
            sources = []
            for i in range(self.n_inputs[k]):
                sources.append(self._new_slot(starts[k][i]))
            self.input_source.append(sources)
        self._transfers: list[list[tuple[int, int]]] = [[] for _ in range(self.hyperperiod)]
        self._initial_copies: list[tuple[int, int]] = []  # Jacobi: start values of connection slots
        for link in self.links:
            source_slot = self.output_offset[link.source] + link.output
            if jacobi:
                slot = self._new_slot(0.0)
                period = lcm(self.factors[link.source], self.factors[link.target])
                for phase in range(0, self.hyperperiod, period):
                    self._transfers[phase].append((slot, source_slot))
                self._initial_copies.append((slot, source_slot))
            else:
                slot = source_slot
            self.input_source[link.target][link.input] = slot
        self._original_source = [list(s) for s in self.input_source]
        self.biases: list[dict[int, float]] = [{} for _ in range(count)]  # scenario 'bias' actions
        self.due = [[k for k in self.order if phase % self.factors[k] == 0] for phase in range(self.hyperperiod)]

    def _new_slot(self, value: float) -> int:
        self.values.append(value)
        return len(self.values) - 1

    # --- scenario actions ---------------------------------------------------------------------
    def _apply(self, action: Action, tick: int, active: list) -> None:
        k, i, value = action.component, action.input, action.value
        if action.parameter is not None:
            self.simulators[k].set_parameter(action.parameter, value)
            return
        if i is None:
            raise ValueError(f"{action}: names neither an input nor a parameter")
        if value is None:
            if action.kind != "reset":
                raise ValueError(f"{action}: needs a value")
            value = 0.0  # a reset carries none
        current = self.values[self.input_source[k][i]]
        if i in self.biases[k]:
            current += self.biases[k][i]
        active[:] = [entry for entry in active if entry[0] != (k, i)]
        self.biases[k].pop(i, None)
        if action.kind == "reset":
            self.input_source[k][i] = self._original_source[k][i]
            return
        if action.kind == "bias":  # added when the input is read, so it follows a live source
            self.input_source[k][i] = self._original_source[k][i]
            self.biases[k][i] = value
            return
        slot = self._new_slot(current)
        self.input_source[k][i] = slot
        if action.kind == "override":
            self.values[slot] = value
        elif action.kind == "ramp":
            start, end, length = current, value, max(1, action.duration_ticks)

            def ramp(n: int, s: Any = slot, t0: int = tick) -> bool:
                """Set the ramp's value at tick n; True once it has reached its end value."""
                fraction = min(1.0, (n - t0) / length)
                self.values[s] = start + (end - start) * fraction
                return fraction >= 1.0

            active.append(((k, i), ramp))
            if ramp(tick):
                active.pop()

    def _bare_run_info(self, stop_ns: int) -> RunInfo:
        """What observers are told of a run whose caller gave no RunInfo: names, periods, variables."""
        return RunInfo("system", tuple(
            ComponentInfo(name, getattr(s, "model_name", name), period, tuple(getattr(s, "input_names", ())),
                          tuple(getattr(s, "output_names", ())))
            for name, period, s in zip(self.names, self.periods, self.simulators)), self.base_tick, stop_ns)

    # --- the run ------------------------------------------------------------------------------------
    def run(self, stop_ns: int, observers: Sequence[Observer] = (), actions: Sequence[Action] = (),
            run_info: RunInfo | None = None, event_log: Callable[[int, str, str, str], None] | None = None) -> int:
        """Step until stop_ns; return the number of ticks done. Observers are always finished."""
        if stop_ns % self.base_tick:
            raise BadInput(f"stop time {stop_ns} ns is not a multiple of the base tick {self.base_tick} ns")
        run = _Run(self, stop_ns // self.base_tick, observers, actions,
                   run_info if run_info is not None else self._bare_run_info(stop_ns))
        self.terminated: SimulationTerminated | None = None
        status = "failed"
        try:
            run.steps_until_stop()
            status = "ok"
        except SimulationTerminated as end:
            # FMI 2.0: the slave ended the simulation; every step up to this tick is complete.
            status = "terminated"
            self.terminated = end
            run.log_event("info", end.instance, str(end))
        except SimulationError as error:
            run.log_event("error", error.instance, str(error))
            raise RunFailed(error) from None
        except OSError as error:  # an observer could not write (a full disk): the run fails, cleanly
            failure = SimulationError("master", f"an observer could not write: {error.strerror or error}",
                                      run.tick * self.base_tick * 1e-9)
            raise RunFailed(failure) from None
        except KeyboardInterrupt as interrupt:
            status = "interrupted"
            by = f" by {interrupt.args[0]}" if interrupt.args else ""
            at = f"interrupted{by} at t={run.tick * self.base_tick * 1e-9:.6g} s"
            run.log_event("warning", "master", at)
            raise RunInterrupted(at) from None
        finally:
            # Every observer is finished even if one fails (its failure must not lose the others'
            # files); the failures are kept, and they fail a run that would otherwise have passed.
            self.finish_failures = []
            for observer in observers:
                try:
                    observer.finish(status)
                except Exception as error:
                    self.finish_failures.append(f"{type(observer).__name__}.finish: {error}")
        if self.finish_failures:
            raise ObserverFailed(self.finish_failures)
        return run.tick

    def _plans(self, sources: Sequence, subscribers: Sequence, fixed_h: Sequence[float | None],
               numeric: Sequence[int | None]) -> list[list[tuple]]:
        """Per phase of the hyperperiod, what each due component's step needs, in order: its index,
        a gatherer of its inputs from the slots, its bias dict (kept, the actions edit it), its bound
        set/step/get, period, fixed h, numeric output count, output slice, delay and subscribers.
        Rebuilt whenever an action re-routes an input."""
        steps = []
        for k, simulator in enumerate(self.simulators):
            first = self.output_offset[k]
            steps.append((k, _gatherer(sources[k]), self.biases[k], simulator.set_inputs, simulator.do_step,
                          simulator.get_outputs, self.periods[k], fixed_h[k], numeric[k], first,
                          first + self.n_outputs[k], self.delays[k], subscribers[k]))
        return [[steps[k] for k in due] for due in self.due]

    def _publish_initial_outputs(self) -> None:
        for k, simulator in enumerate(self.simulators):
            if self.n_outputs[k]:
                outputs = simulator.get_outputs()
                numeric = getattr(simulator, "numeric_outputs", None)
                total = sum(outputs if numeric is None else outputs[:numeric])
                if total - total != 0.0:
                    self._raise_non_finite(k, outputs, 0.0)
                self.values[self.output_offset[k]:self.output_offset[k] + self.n_outputs[k]] = outputs
        for destination, source in self._initial_copies:
            self.values[destination] = self.values[source]

    def _raise_non_finite(self, k: int, outputs: list[float], time: float) -> None:
        """Raise for the first non-finite output; none (a sum of large finite outputs overflowed): return."""
        names = getattr(self.simulators[k], "output_names", [str(i) for i in range(len(outputs))])
        found = next(((n, v) for n, v in zip(names, outputs) if not isinstance(v, str) and not math.isfinite(v)), None)
        if found is not None:
            name, value = found
            raise SimulationError(self.names[k], f"output '{name}' = {value} is not finite", time, name)


class _Run:
    """One Master.run's state and its parts: the observers' subscriptions, the actions due, the Python
    tick, the compiled segments and the delivery of their captured steps (docs/master.md)."""

    def __init__(self, master: Master, ticks: int, observers: Sequence[Observer], actions: Sequence[Action],
                 run_info: RunInfo):
        self.master, self.ticks, self.observers = master, ticks, list(observers)
        count = len(master.simulators)
        # per component: (on_step, every) of each observer that takes its steps one by one, and the
        # observers that take a segment's captured steps at once (Observer.on_batch)
        self.subscribers: list[list[tuple[Callable, int]]] = [[] for _ in range(count)]
        self.batch_observers: list[Observer] = []
        everies: list[set[int]] = [set() for _ in range(count)]
        for observer in observers:
            batched = type(observer).on_batch is not Observer.on_batch
            wanted = observer.subscriptions(run_info).items()
            for k, every in wanted:
                if not isinstance(every, int) or isinstance(every, bool):
                    raise BadInput(f"{type(observer).__name__}.subscriptions: component {k} every {every!r} "
                                   f"must be an integer number of steps")
                if every >= 1:
                    self.subscribers[k].append((observer.on_step, every))
                    everies[k].add(every)
            if batched and wanted:
                self.batch_observers.append(observer)
        # the per-step subscribers that are not batch observers (a captured step goes to these one by one)
        self.stepwise = [[(on_step, every) for on_step, every in subscribed
                          if getattr(on_step, "__self__", None) not in self.batch_observers]
                         for subscribed in self.subscribers]
        self.everies = [sorted(e) for e in everies]
        for observer in observers:
            observer.start(run_info)
        self.schedule = sorted(actions, key=lambda a: a.tick)
        self.next_action = 0
        self.active: list = []  # ramps in progress
        self.tick = 0
        self.steps = [0] * count
        self.pending: list[list[float] | None] = [None] * count

    def log_event(self, level: str, source: str, message: str) -> None:
        for observer in self.observers:
            observer.on_event(self.tick * self.master.base_tick, level, source, message)

    def steps_until_stop(self) -> None:
        master = self.master
        master._publish_initial_outputs()
        for k, subscribed in enumerate(self.subscribers):
            if subscribed:
                inputs = [master.values[i] for i in master.input_source[k]]
                outputs = master.values[master.output_offset[k]:master.output_offset[k] + master.n_outputs[k]]
                for observer in self.observers:
                    observer.on_initial(k, inputs, outputs)
        # An FMU that cannot handle variable communication step sizes gets h = period / 1e9, the
        # same double at every step; the others get libcosim's h (see _python_tick).
        self.fixed_h = [master.periods[k] / 1e9 if getattr(s, "fixed_step", False) else None
                        for k, s in enumerate(master.simulators)]
        numeric = [getattr(s, "numeric_outputs", None) for s in master.simulators]
        self.numeric = [None if n is None or n == master.n_outputs[k] else n for k, n in enumerate(numeric)]
        self.plans = master._plans(master.input_source, self.subscribers, self.fixed_h, self.numeric)
        # The tick loop in C for the components that can hand over their FMI calls (engine/compiled.py);
        # the Python tick runs the ticks it leaves: those where another component is due, those while
        # a ramp is in progress, and every tick without it.
        self.compiled = CompiledLoop.for_master(master, self.everies, self.fixed_h)
        master.loop = "python" if self.compiled is None else "compiled"
        master.compiled_ticks = 0
        self.next_tick = self.schedule[0].tick if self.schedule else self.ticks + 1
        interrupt = signals.PENDING  # a SIGINT/SIGTERM noted during an FMI call: acted on between ticks
        compiled = self.compiled
        while self.tick < self.ticks:
            if interrupt[0] is not None:
                raise KeyboardInterrupt(signal_name(signals.take()))
            if self.tick >= self.next_tick:
                self._apply_due_actions()
            tick = self.tick
            end = tick if compiled is None or self.active else \
                compiled.segment_end(tick, min(self.next_tick, self.ticks, tick + compiled.chunk))
            if compiled is not None and end > tick:
                self._compiled_segment(compiled, end)
            else:
                self._python_tick()

    def _apply_due_actions(self) -> None:
        master, schedule = self.master, self.schedule
        while self.next_action < len(schedule) and schedule[self.next_action].tick <= self.tick:
            action = schedule[self.next_action]
            master._apply(action, self.tick, self.active)
            self.log_event("info", master.names[action.component], action.description)
            self.next_action += 1
        self.next_tick = schedule[self.next_action].tick if self.next_action < len(schedule) else self.ticks + 1
        self.plans = master._plans(master.input_source, self.subscribers, self.fixed_h, self.numeric)
        if self.compiled is not None:
            self.compiled.rebuild(master.input_source)

    def _compiled_segment(self, compiled: CompiledLoop, end: int) -> None:
        """Ticks [tick, end) in C; then their captured steps to the observers, in order."""
        master = self.master
        started, first = wallclock(), self.tick
        with compiled.signals_held():
            reached, batch, error = compiled.run_segment(first, end, self.steps, self.pending)
            if batch is not None:
                for observer in self.batch_observers:
                    observer.on_batch(batch)
                batch.deliver(self.stepwise)  # to the other observers, the steps one by one
            self.tick = reached
        master.compiled_ticks += reached - first
        if error is not None:
            raise error
        compiled.adapt(end - first, wallclock() - started)

    def _python_tick(self) -> None:
        """One tick in Python: the due components in order (gather, set, doStep, get, publish)."""
        master, tick = self.master, self.tick
        values, steps, pending = master.values, self.steps, self.pending
        if self.active:  # a ramp that has reached its end value holds it: the slot keeps it
            self.active[:] = [entry for entry in self.active if not entry[1](tick)]
        t_ns = tick * master.base_tick
        t = t_ns / 1e9
        for k, gather, bias, set_inputs, do_step, get_outputs, period, h, n_numeric, first, end, delayed, \
                subscribed in self.plans[tick % master.hyperperiod]:
            inputs = gather(values)
            if bias:
                for i, value in bias.items():
                    inputs[i] += value
            set_inputs(inputs)
            # libcosim's arithmetic: t = n/1e9, h = (n + d)/1e9 - t, so Jacobi runs are bit-identical
            step = h or (t_ns + period) / 1e9 - t
            do_step(t, step)
            outputs = get_outputs()
            total = sum(outputs) if n_numeric is None else sum(outputs[:n_numeric])
            if total - total != 0.0:
                master._raise_non_finite(k, outputs, t + step)
            if delayed:
                if pending[k] is not None:
                    values[first:end] = pending[k]
                pending[k] = outputs
            else:
                values[first:end] = outputs
            if subscribed:
                steps[k] += 1
                for on_step, every in subscribed:
                    if steps[k] % every == 0:
                        on_step(k, t_ns + period, inputs, outputs)
        if master.jacobi:
            for destination, source in master._transfers[(tick + 1) % master.hyperperiod]:
                values[destination] = values[source]
        self.tick = tick + 1


def _gatherer(slots: Sequence[int]) -> Callable[[list], list]:
    """A function reading the given slots into a new list (itemgetter: no Python loop)."""
    if len(slots) >= 2:
        get = itemgetter(*slots)
        return lambda values: list(get(values))
    if len(slots) == 1:
        slot = slots[0]
        return lambda values: [values[slot]]
    return lambda values: []
