"""Run metrics: an observer that reduces a run to the numbers campaigns judge.

It reads the tracker's errors, the plant's state and every component's `saturated`
output, and the pallet from the run's scene. All names are plain strings so campaign
criteria can refer to them (docs/campaigns.md, "Metrics").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from forklift_cosim.orchestration.engine.batch import SMALL_BATCH, StepBatch
from forklift_cosim.orchestration.engine.observer import Observer, RunInfo
from forklift_cosim.orchestration.forklift.roles import PLANT, TRACKER

FORK_THICKNESS = 0.045  # m, ISO 2328 class II fork, for the pocket check
POCKET_LATERAL_CLEARANCE = 0.15  # m each side, EPAL pocket 555 mm wide vs ~180 mm fork
CURRENT_LOOP_INPUTS = ("i_ref", "i_meas")  # a component with these inputs (and a voltage output) is a current loop
# Current loops are sampled about every millisecond, on an odd number of their steps, so a limit
# cycle at the loop's Nyquist rate (sign flipping every step) cannot alias to a constant.
CURRENT_SAMPLE_PERIOD = 1e-3  # s
LATE_PROGRESS = 0.5  # share of the path after which a joined truck is judged holding it (late_lateral_error)
# A stall: the tracker not done and its progress up by less than this share of the path (0.1 %: 2 cm of a
# 20 m path, which a truck starting from rest at 0.5 m/s2 covers in 0.3 s) for longest_stall seconds.
STALL_PROGRESS = 1e-3


@dataclass(frozen=True)
class Metric:
    """A metric a run may report: its name (with <instance> for one per component), unit and meaning."""

    name: str
    unit: str
    meaning: str
    column: bool = True  # a value a report tabulates and plots (status and errors are not)

    @property
    def prefix(self) -> str | None:
        """A per-component metric's name before <instance>; None for a metric of the run."""
        return self.name.removesuffix(INSTANCE) if self.name.endswith(INSTANCE) else None


INSTANCE = "<instance>"
# Every metric MetricsObserver reports, in the order the reports list them; campaign criteria may
# name any of them (docs/campaigns.md, "Metrics", describes each; a test holds the two together).
METRICS = (
    Metric("status", "", "how the run ended: ok, failed, interrupted or terminated", column=False),
    Metric("rms_lateral_error", "m", "RMS of the tracker's lateral error e_y"),
    Metric("max_lateral_error", "m", "largest |e_y|"),
    Metric("settling_time", "s", "after which |e_y| stays below the settle band (inf: never)"),
    Metric("late_lateral_error", "m", "largest |e_y| over the second half of the path (inf: never got there)"),
    Metric("rms_heading_error", "rad", "RMS of the tracker's heading error"),
    Metric("max_heading_error", "rad", "largest |heading error|"),
    Metric("steer_effort_rms", "rad", "RMS of the steer command"),
    Metric("steer_ref_jitter", "rad", "RMS of the steer command's change per tracker period"),
    Metric("steer_rate_rms", "rad/s", "RMS of the plant's steer rate"),
    Metric("min_tip_margin", "", "smallest tip-over margin (1 - load transfer ratio)"),
    Metric("max_load_transfer_ratio", "", "largest lateral load transfer ratio"),
    Metric("drive_energy", "J", "mechanical energy the drive put in"),
    Metric("fork_tip_lateral_error", "m", "fork tip against the pallet pocket's centre, sideways"),
    Metric("fork_tip_vertical_error", "m", "fork tip against the pallet pocket's centre, vertically"),
    Metric("fork_tip_insertion", "m", "how far the fork tip is past the pallet's face"),
    Metric("fork_tip_in_pocket", "", "the fork tip within the pocket's room (true/false)"),
    Metric("final_progress", "", "the tracker's progress along its path at the end (0..1)"),
    Metric("path_done", "", "the tracker reached the end of its path (true/false)"),
    Metric("time_to_goal", "s", "when the tracker was done (inf: not done)"),
    Metric("longest_stall", "s", "longest time not done with progress rising < STALL_PROGRESS of the path"),
    Metric("saturation_time_" + INSTANCE, "s", "time a component's `saturated` output was set"),
    Metric("current_error_rms_" + INSTANCE, "A", "RMS of a current loop's error (i_ref - i_meas)"),
    Metric("current_error_max_" + INSTANCE, "A", "largest |error| of a current loop"),
    Metric("electrical_energy_" + INSTANCE, "J", "a current loop's electrical energy (voltage x current)"),
    Metric("errors", "", "the error events of the run, as text", column=False),
)


def metric_of(name: str) -> Metric | None:
    """The table's entry for a metric name (a per-component name matches its <instance> entry), or None."""
    for metric in METRICS:
        prefix = metric.prefix
        if name == metric.name or (prefix is not None and name.startswith(prefix) and len(name) > len(prefix)):
            return metric
    return None


class _Stats:
    """Running RMS and maximum magnitude of a signal, in constant memory."""

    __slots__ = ("count", "sum_squares", "max_abs")

    def __init__(self) -> None:
        self.count, self.sum_squares, self.max_abs = 0, 0.0, 0.0

    def add(self, value: float) -> None:
        self.count += 1
        self.sum_squares += value * value
        self.max_abs = max(self.max_abs, abs(value))

    def add_many(self, values: np.ndarray) -> None:
        """add() of each value in turn, with the same roundings (a sequential sum)."""
        if len(values):
            self.count += len(values)
            self.sum_squares = _sequential_sum(self.sum_squares, values * values)
            self.max_abs = max(self.max_abs, float(np.max(np.abs(values))))

    @property
    def rms(self) -> float:
        return math.sqrt(self.sum_squares / self.count)


def _sequential_sum(start: float, terms: np.ndarray) -> float:
    """start + terms[0] + terms[1] + ... left to right, as a Python loop adds (np.add.accumulate is
    sequential; np.sum would pair terms and round otherwise)."""
    return float(np.add.accumulate(np.concatenate(([start], terms)))[-1]) if len(terms) else start


class MetricsObserver(Observer):
    """Computes the metrics of one run; read `.metrics` after `finish`."""

    def __init__(self, settle_band: float = 0.05, sample_period: float = 0.01):
        self.settle_band = settle_band  # |e_y| [m] that counts as settled
        self.sample_period = sample_period  # s, plant and saturation sampling
        self.metrics: dict[str, Any] = {}

    def subscriptions(self, run: RunInfo) -> dict[int, int]:
        self.run = run
        # The roles were resolved once by the application (forklift.roles.resolve_roles).
        self.tracker = next((i for i, c in enumerate(run.components) if c.role == TRACKER), None)
        self.plant = next((i for i, c in enumerate(run.components) if c.role == PLANT), None)
        self.every = {}
        self.saturation: dict[int, int] = {}
        self.current_loops: dict[int, tuple[int, int, int | None]] = {}  # i_ref, i_meas input, voltage output
        for i, component in enumerate(run.components):
            every = max(1, round(self.sample_period * 1e9 / component.period_ns))
            if i == self.tracker:
                self.every[i] = 1
            elif i == self.plant:
                self.every[i] = every
            if "saturated" in component.output_names:
                self.every[i] = min(self.every.get(i, every), every)
                self.saturation[i] = component.output_names.index("saturated")
            if all(name in component.input_names for name in CURRENT_LOOP_INPUTS):
                fine = max(1, round(CURRENT_SAMPLE_PERIOD * 1e9 / component.period_ns)) | 1
                self.every[i] = min(self.every.get(i, fine), fine)
                self.current_loops[i] = (component.input_names.index("i_ref"), component.input_names.index("i_meas"),
                                         component.output_names.index("voltage")
                                         if "voltage" in component.output_names else None)
        return dict(self.every)

    def start(self, run: RunInfo) -> None:
        self._index = {i: {name: j for j, name in enumerate(c.output_names)} for i, c in enumerate(run.components)}
        # Everything is accumulated as it comes, so memory stays flat however long the run.
        self._lateral, self._heading, self._steer_ref, self._steer_step = _Stats(), _Stats(), _Stats(), _Stats()
        self._settled_at: float | None = None  # start of the current run of in-band |e_y| samples
        self._late_lateral: float | None = None  # max |e_y| over the path's second half (progress >= 0.5)
        self._previous_steer_ref: float | None = None
        self._saturated_samples = {i: 0 for i in self.saturation}
        self._tip_margin = math.inf
        self._load_transfer = 0.0
        self._energy = 0.0
        self._steer_rate_sq, self._steer_rate_n = 0.0, 0
        self._plant_last: Sequence[float] | None = None
        self._tracker_last: Sequence[float] | None = None
        self._plant_at_done: Sequence[float] | None = None
        self._events: list[str] = []
        self._done_at: float | None = None
        self._stall_from: tuple[float, float] | None = None  # (t, progress) when progress last rose
        self._longest_stall = 0.0
        self._current_error = {i: _Stats() for i in self.current_loops}
        self._electrical_energy = {i: 0.0 for i in self.current_loops}

    def on_step(self, component: int, t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
        names = self._index[component]
        if component in self.saturation and outputs[self.saturation[component]] > 0.5:
            self._saturated_samples[component] += 1
        if component in self.current_loops:
            ref, meas, volt = self.current_loops[component]
            self._current_error[component].add(inputs[ref] - inputs[meas])
            if volt is not None:  # electrical energy into the motor (copper losses of a ripple included)
                dt = self.every[component] * self.run.components[component].period_ns * 1e-9
                self._electrical_energy[component] += outputs[volt] * inputs[meas] * dt
        if component == self.tracker:
            t = t_ns * 1e-9
            if "lateral_error" in names:
                error = outputs[names["lateral_error"]]
                self._lateral.add(error)
                if abs(error) > self.settle_band:
                    self._settled_at = None
                elif self._settled_at is None:
                    self._settled_at = t
                if "progress" in names and outputs[names["progress"]] >= LATE_PROGRESS:
                    self._late_lateral = max(self._late_lateral or 0.0, abs(error))
            if "heading_error" in names:
                self._heading.add(outputs[names["heading_error"]])
            if "steer_ref" in names:
                steer_ref = outputs[names["steer_ref"]]
                self._steer_ref.add(steer_ref)
                if self._previous_steer_ref is not None:
                    self._steer_step.add(steer_ref - self._previous_steer_ref)
                self._previous_steer_ref = steer_ref
            self._tracker_last = list(outputs)
            if "progress" in names and not ("done" in names and outputs[names["done"]] > 0.5):
                self._track_stall(t, outputs[names["progress"]])
            if self._plant_at_done is None and "done" in names and outputs[names["done"]] > 0.5:
                self._plant_at_done = self._plant_last  # the approach is over: judge the fork tip here
                self._done_at = t
        if component == self.plant:
            if "tip_margin" in names:
                self._tip_margin = min(self._tip_margin, outputs[names["tip_margin"]])
            if "load_transfer_ratio" in names:
                self._load_transfer = max(self._load_transfer, outputs[names["load_transfer_ratio"]])
            dt = self.every[component] * self.run.components[component].period_ns * 1e-9
            plant_inputs = self.run.components[component].input_names
            if "drive_current" in names and "drive_voltage" in plant_inputs:
                self._energy += inputs[plant_inputs.index("drive_voltage")] * outputs[names["drive_current"]] * dt
            if "steer_rate" in names:
                self._steer_rate_sq += outputs[names["steer_rate"]] ** 2
                self._steer_rate_n += 1
            self._plant_last = list(outputs)

    def on_batch(self, batch: StepBatch) -> None:
        """The compiled loop's steps of a segment: what on_step does per step, with numpy for the fast
        components (the same sums in the same order, so the metrics are bit-identical); the tracker's
        steps (50 Hz) go through on_step, each seeing the plant sample that preceded it. A batch too small
        for numpy to pay (the segments between a Python tracker's steps) goes through on_step whole."""
        if len(batch) < SMALL_BATCH:
            batch.deliver([[(self.on_step, self.every[k])] if k in self.every else []
                           for k in range(len(self.run.components))])
            return
        plant_rows = None
        for k in self.every:
            steps = batch.steps_of(k)
            if steps is None or k == self.tracker:
                continue
            chosen = np.flatnonzero(steps.count % self.every[k] == 0)
            if not len(chosen):
                continue
            inputs, outputs = steps.inputs[chosen], steps.outputs[chosen]
            if k in self.saturation:
                self._saturated_samples[k] += int(np.count_nonzero(outputs[:, self.saturation[k]] > 0.5))
            if k in self.current_loops:
                ref, meas, volt = self.current_loops[k]
                self._current_error[k].add_many(inputs[:, ref] - inputs[:, meas])
                if volt is not None:
                    dt = self.every[k] * self.run.components[k].period_ns * 1e-9
                    self._electrical_energy[k] = _sequential_sum(self._electrical_energy[k],
                                                                 outputs[:, volt] * inputs[:, meas] * dt)
            if k == self.plant:
                self._plant_batch(k, inputs, outputs)
                plant_rows = steps.index[chosen]
        k_tracker = self.tracker
        tracker = batch.steps_of(k_tracker) if k_tracker is not None else None
        if tracker is not None and k_tracker is not None:
            plant_last, done = self._plant_last, self._index[k_tracker].get("done")
            for row, t_ns, count in zip(tracker.index.tolist(), tracker.t_ns.tolist(), tracker.count.tolist()):
                if count % self.every[k_tracker]:
                    continue
                _, inputs_list, outputs_list = batch.values(row)
                # on_step reads the plant's last sample only when the tracker first says done: then the
                # one before this step, in the order the steps were taken
                if plant_rows is not None and self._plant_at_done is None and done is not None \
                        and outputs_list[done] > 0.5:
                    before = int(np.searchsorted(plant_rows, row)) - 1
                    self._plant_last = batch.values(int(plant_rows[before]))[2] if before >= 0 else plant_last
                self.on_step(k_tracker, t_ns, inputs_list, outputs_list)
        if plant_rows is not None:
            self._plant_last = batch.values(int(plant_rows[-1]))[2]

    def _plant_batch(self, k: int, inputs: np.ndarray, outputs: np.ndarray) -> None:
        """The plant's part of on_step over the chosen steps of a batch (not its _plant_last)."""
        names = self._index[k]
        if "tip_margin" in names:
            self._tip_margin = min(self._tip_margin, float(np.min(outputs[:, names["tip_margin"]])))
        if "load_transfer_ratio" in names:
            self._load_transfer = max(self._load_transfer, float(np.max(outputs[:, names["load_transfer_ratio"]])))
        dt = self.every[k] * self.run.components[k].period_ns * 1e-9
        plant_inputs = self.run.components[k].input_names
        if "drive_current" in names and "drive_voltage" in plant_inputs:
            self._energy = _sequential_sum(self._energy, inputs[:, plant_inputs.index("drive_voltage")]
                                           * outputs[:, names["drive_current"]] * dt)
        if "steer_rate" in names:
            rate = outputs[:, names["steer_rate"]]
            self._steer_rate_sq = _sequential_sum(self._steer_rate_sq, rate * rate)
            self._steer_rate_n += len(rate)

    def _track_stall(self, t: float, progress: float) -> None:
        if self._stall_from is None or progress >= self._stall_from[1] + STALL_PROGRESS:
            self._stall_from = (t, progress)
        self._longest_stall = max(self._longest_stall, t - self._stall_from[0])

    def on_event(self, t_ns: int, level: str, source: str, message: str) -> None:
        if level == "error":
            self._events.append(f"{source}: {message}")

    def finish(self, status: str) -> None:
        m: dict[str, Any] = {"status": status}
        if self._lateral.count:
            m["rms_lateral_error"] = self._lateral.rms
            m["max_lateral_error"] = self._lateral.max_abs
            m["settling_time"] = self._settled_at if self._settled_at is not None else math.inf
            # a truck that joined its path holds it: a limit cycle or a stall shows here (inf: never got there)
            m["late_lateral_error"] = self._late_lateral if self._late_lateral is not None else math.inf
        if self._heading.count:
            m["rms_heading_error"] = self._heading.rms
            m["max_heading_error"] = self._heading.max_abs
        if self._steer_ref.count:
            m["steer_effort_rms"] = self._steer_ref.rms
            m["steer_ref_jitter"] = self._steer_step.rms if self._steer_step.count else 0.0
        if self._steer_rate_n:
            m["steer_rate_rms"] = math.sqrt(self._steer_rate_sq / self._steer_rate_n)
        if self.plant is not None and self._plant_last is not None:
            m["min_tip_margin"] = self._tip_margin
            m["max_load_transfer_ratio"] = self._load_transfer
            m["drive_energy"] = self._energy
            m.update(self._fork_tip_metrics())
        for i, samples in self._saturated_samples.items():
            component = self.run.components[i]
            m[f"saturation_time_{component.name}"] = samples * self.every[i] * component.period_ns * 1e-9
        if self._tracker_last is not None and self.tracker is not None:
            names = self._index[self.tracker]
            if "progress" in names:
                m["final_progress"] = self._tracker_last[names["progress"]]
                m["longest_stall"] = self._longest_stall
            if "done" in names:
                m["path_done"] = self._tracker_last[names["done"]] > 0.5
                m["time_to_goal"] = self._done_at if self._done_at is not None else math.inf
        for i, stats in self._current_error.items():
            if stats.count:
                name = self.run.components[i].name
                m[f"current_error_rms_{name}"] = stats.rms
                m[f"current_error_max_{name}"] = stats.max_abs
                m[f"electrical_energy_{name}"] = self._electrical_energy[i]
        if self._events:
            m["errors"] = self._events
        self.metrics = m

    def _fork_tip_metrics(self) -> dict[str, Any]:
        pallet = (self.run.scene or {}).get("pallet")
        last = self._plant_at_done or self._plant_last
        if self.plant is None or last is None:
            return {}
        names = self._index[self.plant]
        if not pallet or not all(k in names for k in ("fork_tip_x", "fork_tip_y", "fork_height")):
            return {}
        # Pocket entrance: the pallet face nearest the truck, at the pallet's centre line.
        yaw = pallet["yaw"]
        ux, uy = math.cos(yaw), math.sin(yaw)  # along the pockets, into the pallet
        face_x = pallet["x"] - ux * pallet["depth"] / 2
        face_y = pallet["y"] - uy * pallet["depth"] / 2
        dx, dy = last[names["fork_tip_x"]] - face_x, last[names["fork_tip_y"]] - face_y
        lateral = -uy * dx + ux * dy
        insertion = ux * dx + uy * dy
        pocket_bottom = pallet.get("pocket_bottom", 0.022)  # EPAL: bottom boards are 22 mm
        pocket_centre = pocket_bottom + pallet["pocket_height"] / 2
        vertical = last[names["fork_height"]] + FORK_THICKNESS / 2 - pocket_centre
        vertical_room = (pallet["pocket_height"] - FORK_THICKNESS) / 2
        return {
            "fork_tip_lateral_error": lateral,
            "fork_tip_vertical_error": vertical,
            "fork_tip_insertion": insertion,
            "fork_tip_in_pocket": bool(abs(lateral) <= POCKET_LATERAL_CLEARANCE and abs(vertical) <= vertical_room),
        }
