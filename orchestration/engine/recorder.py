"""McapRecorder: the observer that writes a run's trace as one MCAP file.

Layout of the file (docs/architecture.md, "Traces"):
- metadata `run` (system, base tick, stop time, then the master's run metadata), metadata
  `parameters` ("<component>.<parameter>" -> value in force) and, written by finish(),
  metadata `status` (ok | failed | interrupted, end time);
- the run's attachments (the system description);
- `/signals/<component>`: JSON {"t": s, "<var>": value, ...} per recorded step, inputs then
  outputs; its JSON schema gives every variable's unit (a "unit" keyword and the description);
  non-finite values are written as null (JSON has no NaN) and read back as NaN by trace.py;
- `/tf` (foxglove.FrameTransform map -> base_link, the pose of the run's pose component, e.g. the
  forklift's plant) and `/scene` (foxglove.SceneUpdate: what the run's drawing draws of that
  component, e.g. the forklift's truck with its forks at their current height, plus the lines
  given to add_line), both at `scene_rate_hz` from that component's steps;
- `/scene/static` (foxglove.SceneUpdate): the path and what the drawing adds (the forklift's
  pallet), once, at t = 0. They live on their own topic because Foxglove restores only the
  latest message of each topic after a seek: on /scene they would vanish; on their own topic
  that latest message is them;
- `/events` (foxglove.Log): scenario events, warnings and errors, and the final status.
Every message has log_time = publish_time = simulation time [ns].

Writer: the Foxglove SDK's MCAP writer (sdk_writer.SdkWriter, Rust) when foxglove-sdk is
installed, the `mcap` package's (McapFileWriter) otherwise; the SDK-backed recorder takes about
half the time (benchmarks/recording_sdk.py). Both write the same channels, schemas, chunks and
summary; the SDK stores channel records in first-message order, so each /signals channel carries
its component's index in the system ("index" metadata), which Trace.components() sorts by.

Atomic: the file is written as `<path>.<pid>.partial` and renamed to `path` by finish(), so a
reader of `path` never sees a run in progress, and a run that fails to start leaves the previous
trace in place.

Crash safety: messages go into zstd chunks of `chunk_size` bytes (uncompressed), each written to
disk when full. A process killed before finish() leaves its .partial file without summary or footer; its
header, metadata, attachments and every complete chunk remain readable (trace.Trace reads
such files in a lenient streaming mode). What is lost is the chunk in progress (with the TraceWriter
also the full one its thread was writing, if any), a few seconds of simulated time at the default rates.
"""

from __future__ import annotations

import math
import mimetypes
import os
from pathlib import Path
from math import gcd
from typing import TYPE_CHECKING, Any, Callable, Sequence

import orjson
from mcap.writer import CompressionType, Writer

from . import foxglove
from .errors import BadInput
from .files import partial_path
from .values import JSON_TYPES
from .observer import EVENT_LEVELS, FINISH_STATUSES, ComponentInfo, Observer, RunInfo, SceneDrawing

if TYPE_CHECKING:  # numpy only where a batch is written: the trace commands import this module without it
    import numpy as np

    from .batch import StepBatch

SIGNALS_TOPIC_PREFIX = "/signals/"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
STATIC_SCENE_TOPIC = "/scene/static"
EVENTS_TOPIC = "/events"

DEFAULT_RECORD_PERIOD_NS = 10_000_000  # 100 Hz
POSE_OUTPUTS = ("x", "y", "yaw")

_JSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY
_KIND_CODES = {"Integer": 1, "Enumeration": 1, "Boolean": 2, "String": 3}  # tracewrite.c's value kinds; Real 0
_STATUS_LEVEL = {"ok": "info", "terminated": "info", "failed": "error", "interrupted": "warning"}


def signal_schema(component: ComponentInfo) -> dict:
    """JSON schema of a component's /signals messages, with each variable's unit."""
    properties = {"t": {"type": "number", "description": "simulation time [s]", "unit": "s"}}
    for causality, names in (("input", component.input_names), ("output", component.output_names)):
        for name in names:
            if name in properties:
                raise ValueError(f"component '{component.name}': variable name '{name}' appears twice "
                                 "(or is 't', which the trace reserves for time)")
            unit = component.units.get(name, "")
            fmi_type = component.types.get(name, "Real")
            properties[name] = {
                "type": JSON_TYPES[fmi_type],  # a non-finite Real is written null (JSON has no NaN)
                "description": f"{causality} [{unit}]" if unit else causality,
                "unit": unit,
                "causality": causality,
                "fmi_type": fmi_type,
            }
    return {
        "title": f"{component.model_name} signals",
        "description": f"{component.name}: every variable of one recorded step",
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _media_type(name: str) -> str:
    if name.endswith(".toml"):
        return "application/toml"
    return mimetypes.guess_type(name)[0] or "application/octet-stream"


class McapFileWriter(Writer):
    """The `mcap` package's Writer on a file it owns: zstd chunks written out as each fills."""

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20):
        self._file = open(path, "wb")
        super().__init__(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def default_writer_factory() -> Callable:
    """TraceWriter (messages in C, the fastest: benchmarks/recording.py) where the compiled loop's library
    builds; else SdkWriter when the Foxglove SDK is installed (it writes the same file faster than
    McapFileWriter), else McapFileWriter."""
    from . import trace_writer
    from .sdk_writer import SdkWriter, sdk_available

    if trace_writer.available():
        return trace_writer.TraceWriter
    return SdkWriter if sdk_available() else McapFileWriter


class _BodyView:
    """Where the pose component's pose sits in its output list, and what draws it (the run's drawing)."""

    def __init__(self, component: ComponentInfo, drawing: SceneDrawing, tf_channel: int):
        self.tf_channel = tf_channel
        outputs = component.output_names
        self.pose_indices = tuple(outputs.index(name) for name in POSE_OUTPUTS)
        self.body = drawing.body(component)

    @staticmethod
    def has_pose(component: ComponentInfo) -> bool:
        return all(name in component.output_names for name in POSE_OUTPUTS)


class McapRecorder(Observer):
    """Writes a run to one MCAP file at `path`.

    decimation: component name -> record every n-th step of it (0: do not record its signals);
        components not named are recorded every max(1, round(record_period_ns / period)) steps,
        i.e. about 100 Hz by default: a 10 kHz loop every 100th step, 50-100 Hz loops every step.
    scene_rate_hz: rate of /tf and /scene, taken from the steps of the run's pose component
        (RunInfo.pose_component: its outputs x, y, yaw [m, m, rad] pose base_link, and the run's
        drawing draws it there). Without one, or one without those outputs, there is no /tf and no body.
    chunk_size: uncompressed bytes per zstd chunk: what a crash can lose.
    writer_factory: (path, chunk_size) -> the writer; default: the Foxglove SDK's (SdkWriter, the
        faster, benchmarks/recording_sdk.py) when installed, else the `mcap` package's (McapFileWriter).
    """

    def __init__(
        self,
        path: str | Path | None,
        decimation: dict[str, int] | None = None,
        record_period_ns: int = DEFAULT_RECORD_PERIOD_NS,
        scene_rate_hz: float = 25.0,
        chunk_size: int = 1 << 20,
        writer_factory: Callable | None = None,
    ):
        if not (isinstance(record_period_ns, int) and record_period_ns > 0):
            raise ValueError(f"record_period_ns must be an integer > 0, got {record_period_ns!r}")
        if not (math.isfinite(scene_rate_hz) and scene_rate_hz > 0):
            raise ValueError(f"scene_rate_hz must be > 0, got {scene_rate_hz!r}")
        for name, every in (decimation or {}).items():
            if not (isinstance(every, int) and every >= 0):
                raise ValueError(f"decimation of '{name}' must be an integer >= 0, got {every!r}")
        self.path = path
        self.decimation = dict(decimation or {})
        self.record_period_ns = record_period_ns
        self.scene_period_ns = round(1e9 / scene_rate_hz)
        self.chunk_size = chunk_size
        self.writer_factory = writer_factory or default_writer_factory()
        self._writer: Any = None  # the writer_factory's (duck-typed: McapFileWriter, SdkWriter, ...) once started
        self._tf_channel: int | None = None  # set when a pose component paces /tf and /scene
        self._handlers: list[Callable] = []
        self._plan_by_index: dict[int, tuple[int, int, int]] = {}
        self._signal_channels: dict[int, int] = {}  # component index -> its /signals channel
        self._body_view: _BodyView | None = None
        self._components: tuple[ComponentInfo, ...] = ()
        self._pose_k: int | None = None  # the pose component's index
        self._batch_keep: list = []  # what the batch formats point into
        self._batch_formats: tuple[tuple[int, ...], Any] | None = None  # (the batch's components, their formats)
        self._initial_writers: dict[int, Callable] = {}
        self._lines: dict[str, list] = {}
        self._last_t_ns = 0
        self._finished = False

    # --- planning: which steps of which component are recorded ---------------------------------
    def _signal_every(self, component: ComponentInfo) -> int:
        if component.name in self.decimation:
            return self.decimation[component.name]
        return max(1, round(self.record_period_ns / component.period_ns))

    def _pose_index(self, run: RunInfo) -> int | None:
        names = [component.name for component in run.components]
        for name in self.decimation:
            if name not in names:
                raise ValueError(f"decimation names unknown component '{name}'; components: {', '.join(names)}")
        if run.pose_component is None:
            return None
        if run.pose_component not in names:
            raise ValueError(f"pose component '{run.pose_component}' is not a component; components: {', '.join(names)}")
        index = names.index(run.pose_component)
        return index if _BodyView.has_pose(run.components[index]) else None

    def _plan(self, run: RunInfo) -> tuple[int | None, dict[int, tuple[int, int, int]]]:
        """(pose component's index or None, {component index: (call every n-th step, signals every k-th call, scene every m-th call)}).

        k or m is 0 when that output is not produced. The pose component is called at the gcd of its
        signal and scene decimations so one subscription serves both.
        """
        body = self._pose_index(run)
        plan = {}
        for index, component in enumerate(run.components):
            signal_every = self._signal_every(component)
            scene_every = max(1, round(self.scene_period_ns / component.period_ns)) if index == body else 0
            call_every = gcd(signal_every, scene_every)
            if call_every:
                plan[index] = (call_every, signal_every // call_every, scene_every // call_every)
        return body, plan

    def subscriptions(self, run: RunInfo) -> dict[int, int]:
        return {index: call_every for index, (call_every, _, _) in self._plan(run)[1].items()}

    # --- writing ---------------------------------------------------------------------------------
    def start(self, run: RunInfo) -> None:
        # Everything that can reject the run is checked before the file is created.
        body, plan = self._plan(run)
        self._components, self._plan_by_index, self._signal_channels, self._pose_k = run.components, plan, {}, body
        schemas = {index: signal_schema(run.components[index]) for index, (_, signal_stride, _) in plan.items()
                   if signal_stride}
        drawing = run.drawing or SceneDrawing()
        static = []
        if run.scene.get("path"):
            static.append(foxglove.path_entity(0, run.scene["path"]))
        static += drawing.static_entities(run.scene)

        self._partial = None if self.path is None else partial_path(Path(self.path))  # None: a live view
        try:
            writer = self._writer = self.writer_factory(self._partial, self.chunk_size)
        except OSError as error:
            raise BadInput(f"{self.path}: cannot write the trace: {error.strerror or error}") from None
        writer.start(library="forklift-cosim")
        writer.add_metadata("run", {
            "system": run.system_name,
            "base_tick_ns": str(run.base_tick_ns),
            "stop_time_ns": str(run.stop_time_ns),
            **{key: str(value) for key, value in run.metadata.items()},
        })
        parameters = {f"{c.name}.{key}": str(value) for c in run.components for key, value in c.parameters.items()}
        if parameters:
            writer.add_metadata("parameters", parameters)
        for name, data in run.attachments.items():
            writer.add_attachment(create_time=0, log_time=0, name=name, media_type=_media_type(name), data=data)

        schema_ids: dict[tuple[str, bytes], int] = {}

        def channel(topic: str, schema: dict, metadata: dict[str, str] | None = None) -> int:
            key = (schema["title"], orjson.dumps(schema))
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(key[0], "jsonschema", key[1])
            return writer.register_channel(topic, "json", schema_ids[key], metadata or {})

        self._events_channel = channel(EVENTS_TOPIC, foxglove.LOG_SCHEMA)
        self._scene_channel = channel(SCENE_TOPIC, foxglove.SCENE_UPDATE_SCHEMA)
        handlers: list[Callable] = [self._ignore] * len(run.components)  # (mypy 2.5 took the list for list[Never])
        self._handlers = handlers
        self._initial_writers = {}
        for index, (call_every, signal_stride, scene_stride) in plan.items():
            component = run.components[index]
            write_signals = None
            if signal_stride:
                channel_id = channel(SIGNALS_TOPIC_PREFIX + component.name, schemas[index], {
                    "component": component.name,
                    "model_name": component.model_name,
                    "period_ns": str(component.period_ns),
                    "record_every": str(call_every * signal_stride),
                    "index": str(index),  # the system's order; writers may store channels otherwise
                })
                self._signal_channels[index] = channel_id
                write_signals = self._signal_writer(channel_id, ("t", *component.input_names, *component.output_names))
                self._initial_writers[index] = write_signals
            if index == body:
                self._tf_channel = channel(TF_TOPIC, foxglove.FRAME_TRANSFORM_SCHEMA)
                self._body_view = _BodyView(component, drawing, self._tf_channel)
                self._handlers[index] = self._body_writer(self._body_view, write_signals, signal_stride, scene_stride,
                                                          component.period_ns * call_every)
            elif write_signals is not None:  # always: a component is planned for its signals or as the body
                self._handlers[index] = write_signals
        if static:
            self._write(channel(STATIC_SCENE_TOPIC, foxglove.SCENE_UPDATE_SCHEMA), 0, foxglove.scene_update(static))
        # Put header, metadata and attachments on disk now, so even an early crash leaves them.
        writer.flush()

    @staticmethod
    def _ignore(t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
        """Handler of components this recorder did not subscribe to."""

    def _write(self, channel_id: int, t_ns: int, message: dict) -> None:
        self._writer.add_message(channel_id, t_ns, orjson.dumps(message, option=_JSON_OPTIONS), t_ns)

    def _signal_writer(self, channel_id: int, keys: tuple[str, ...]) -> Callable:
        """The hot path: one dict, one orjson call, one add_message per recorded step."""
        add_message = self._writer.add_message
        dumps = orjson.dumps

        def write_signals(t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
            row = dict(zip(keys, (t_ns / 1e9, *inputs, *outputs), strict=True))
            add_message(channel_id, t_ns, dumps(row, option=_JSON_OPTIONS), t_ns)

        return write_signals

    def _body_writer(self, body: _BodyView, write_signals: Callable | None, signal_stride: int,
                     scene_stride: int, call_period_ns: int) -> Callable:
        def write_body(t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
            calls = t_ns // call_period_ns  # the calls so far: every call_every-th step (a step ends at n * period)
            if write_signals is not None and calls % signal_stride == 0:
                write_signals(t_ns, inputs, outputs)
            if calls % scene_stride == 0:
                self._write_scene(t_ns, body, outputs)

        return write_body

    def _write_scene(self, t_ns: int, view: _BodyView, outputs: Sequence[float]) -> None:
        x, y, yaw = (float(outputs[i]) for i in view.pose_indices)
        if not all(math.isfinite(value) for value in (x, y, yaw)):
            return  # a diverged model: the signals show it; Foxglove cannot draw NaN
        body = view.body(t_ns, outputs) if view.body is not None else []
        if body is None:
            return  # the drawing cannot draw these outputs (non-finite)
        self._write(view.tf_channel, t_ns, foxglove.frame_transform(t_ns, foxglove.MAP_FRAME, foxglove.TRUCK_FRAME, x, y, yaw))
        entities = body + [foxglove.line_entity(t_ns, name, points) for name, points in self._lines.items()]
        self._write(self._scene_channel, t_ns, foxglove.scene_update(entities))

    def on_initial(self, component: int, inputs: Sequence, outputs: Sequence) -> None:
        """The t = 0 row of every recorded component (its signals only; the scene starts with the steps)."""
        writer = self._initial_writers.get(component)
        if writer is not None:
            writer(0, inputs, outputs)

    def on_step(self, component: int, t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
        if t_ns > self._last_t_ns:
            self._last_t_ns = t_ns
        self._handlers[component](t_ns, inputs, outputs)

    def on_batch(self, batch: StepBatch) -> None:
        """A segment's steps at once: with a writer that takes rows (TraceWriter), the /signals messages
        of the recorded steps in one orjson call and one C call between the scene's steps; with the other
        writers, on_step per recorded step. Either way the same messages in the same order."""
        import numpy as np

        from .batch import SMALL_BATCH

        if len(batch) < SMALL_BATCH or not hasattr(self._writer, "add_rows"):
            batch.deliver([[(self.on_step, self._plan_by_index[k][0])] if k in self._plan_by_index else []
                           for k in range(len(self._handlers))])
            return
        formats, signal_every, scene_every, channels, periods = self._formats_for(batch)
        records, positions = batch.records, batch.positions
        count = records[:, 2].astype(np.int64)
        signals = (signal_every[positions] > 0) & (count % np.maximum(signal_every[positions], 1) == 0)
        scene = (scene_every[positions] > 0) & (count % np.maximum(scene_every[positions], 1) == 0)
        chosen = np.flatnonzero(signals | scene)
        if not len(chosen):
            return
        chosen_positions = positions[chosen]
        t_ns = records[chosen, 1].astype(np.int64) * batch.base_tick_ns + periods[chosen_positions]
        table = np.empty((len(chosen), records.shape[1] - 2))
        table[:, 0] = t_ns / 1e9
        table[:, 1:] = records[chosen, 3:]
        text = orjson.dumps(table.reshape(-1), option=_JSON_OPTIONS)
        row_channels = np.where(signals[chosen], channels[chosen_positions], -1).astype(np.int32)
        row_positions = chosen_positions.astype(np.int32)
        cursor, start = [0], 0
        for row in np.flatnonzero(scene[chosen]).tolist():  # the scene after its step's signals, as on_step
            self._writer.add_rows(text, table.shape[1], row_positions, row_channels, t_ns, formats, start, row + 1, cursor,
                                  batch.texts)
            assert self._body_view is not None  # a scene is planned for the body only
            self._write_scene(int(t_ns[row]), self._body_view, batch.values(int(chosen[row]))[2])
            start = row + 1
        self._writer.add_rows(text, table.shape[1], row_positions, row_channels, t_ns, formats, start, len(chosen), cursor,
                              batch.texts)
        self._last_t_ns = max(self._last_t_ns, int(t_ns.max()))

    def _formats_for(self, batch: StepBatch) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """By the batch's positions: the RowFormats, the signal and scene decimations (0: none), the
        /signals channels (-1: none) and the periods; made once per run (a run's batches share them)."""
        import numpy as np

        key = tuple(batch.components)
        if self._batch_formats is None or self._batch_formats[0] != key:
            from .trace_writer import RowFormat, row_format

            formats, keep, planned = (RowFormat * max(1, len(key)))(), [], []
            for position, k in enumerate(key):
                component = self._components[k]
                call_every, signal_stride, scene_stride = self._plan_by_index.get(k, (0, 0, 0))
                channel = self._signal_channels.get(k, -1)
                names = (*component.input_names, *component.output_names)
                kinds = [_KIND_CODES.get(component.types.get(name, "Real"), 0) for name in names]
                formats[position], kept = row_format(channel, names, kinds)
                keep.append(kept)
                scene = call_every * scene_stride if self._body_view is not None and k == self._pose_k else 0
                planned.append((call_every * signal_stride if channel >= 0 else 0, scene, channel, component.period_ns))
            arrays = [np.array(column, dtype=np.int64) for column in zip(*planned)]
            self._batch_formats = (key, (formats, *arrays))
            self._batch_keep = keep
        return self._batch_formats[1]

    def add_line(self, t_ns: int, name: str, points: Sequence[Sequence[float]]) -> None:
        """Draw a line (e.g. a tracker's predicted trajectory) through `points` ([x, y] or [x, y, z], m, map frame).

        It replaces the previous line of that name and appears in every /scene message from the
        next one on. Without a pose component to pace /scene it is written at once, at `t_ns`.
        """
        self._lines[name] = [[float(value) for value in point] for point in points]
        if self._writer is not None and self._tf_channel is None:
            self._write(self._scene_channel, t_ns, foxglove.scene_update([foxglove.line_entity(t_ns, name, self._lines[name])]))

    def on_event(self, t_ns: int, level: str, source: str, message: str) -> None:
        if level not in EVENT_LEVELS:
            raise ValueError(f"event level must be one of {', '.join(EVENT_LEVELS)}, got {level!r}")
        self._last_t_ns = max(self._last_t_ns, t_ns)
        self._write(self._events_channel, t_ns, foxglove.log(t_ns, level, source, message))

    def finish(self, status: str) -> None:
        """Write the final status and the summary, and close the file. Safe to call twice."""
        if self._finished or self._writer is None:
            return
        self._finished = True
        try:
            level = _STATUS_LEVEL.get(status, "error")
            self._write(self._events_channel, self._last_t_ns,
                        foxglove.log(self._last_t_ns, level, "recorder", f"run finished: {status}"))
            self._writer.add_metadata("status", {"status": str(status), "end_time_ns": str(self._last_t_ns)})
            self._writer.finish()
        finally:
            self._writer.close()
            if self._partial is not None and self.path is not None:  # None: a live view
                os.replace(self._partial, self.path)
        if status not in FINISH_STATUSES:
            raise ValueError(f"finish status must be one of {', '.join(FINISH_STATUSES)}, got {status!r}")
