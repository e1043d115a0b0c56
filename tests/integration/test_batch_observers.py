"""Observers that take the compiled loop's steps in batches (Observer.on_batch: the recorder with its
TraceWriter, the metrics) against the same observers fed step by step by the Python loop: the same
trace, message for message and byte for byte, and the same metrics, bit for bit."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from mcap.reader import make_reader

from forklift_cosim.orchestration.engine import compiled, trace_writer
from forklift_cosim.orchestration.engine.batch import SMALL_BATCH, StepBatch
from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.recorder import McapFileWriter, McapRecorder
from forklift_cosim.orchestration.engine.system import NS_PER_S, EventSpec
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
from forklift_cosim.orchestration.forklift.scene import ForkliftDrawing, forklift_scene
from test_compiled_master import numbers_system

pytestmark = pytest.mark.skipif(compiled.available() is not None or not trace_writer.available(),
                                reason=f"no compiled loop: {compiled.available()}")

ELECTRICAL = ("plant", "steer_current", "drive_current")


def cascade():
    """The cascade with its electrical layer at 2 kHz and its tracker at 1 Hz (a Python tracker's
    steps end the compiled loop's segments), so its batches are far above SMALL_BATCH; a bias event
    mid-run re-routes an input."""
    system = prepare_system("forklift", stop_time=2.5, assignments=["tracker.path=s_curve"])
    system = replace(system, components=tuple(
        replace(c, period_ns=500_000) if c.name in ELECTRICAL else
        replace(c, period_ns=NS_PER_S) if c.name == "tracker" else c for c in system.components))
    return replace(system, events=(EventSpec(time_ns=1_200_000_000, action="bias", instance="plant", variable="slope",
                                             value=0.02, key="events[0]"),))


class Batches(MetricsObserver):
    """The metrics, counting the batches they took and the largest."""

    sizes: list[int] = []

    def on_batch(self, batch: StepBatch) -> None:
        Batches.sizes.append(len(batch))
        super().on_batch(batch)


@pytest.fixture(autouse=True)
def long_segments(monkeypatch):
    """Segments of 2048 ticks whatever the machine's load: the compiled loop sizes them by the wall
    clock (10-50 ms), so on a busy machine they stay short and the batches below SMALL_BATCH."""
    monkeypatch.setattr(compiled, "FIRST_CHUNK_TICKS", 2048)
    monkeypatch.setattr(compiled, "SEGMENT_WALL_S", (0.0, math.inf))


def run(loop: str, path: Path, writer, monkeypatch) -> dict:
    monkeypatch.setenv(compiled.MODE_VARIABLE, loop)
    execution = Execution(cascade(), drawing=ForkliftDrawing(), scene=forklift_scene)
    metrics = Batches()
    execution.run(observers=[metrics, McapRecorder(path, writer_factory=writer)])
    assert execution.master.loop == loop
    return metrics.metrics


def messages(path: Path) -> list[tuple]:
    with open(path, "rb") as file:
        return [(channel.topic, message.log_time, message.publish_time, message.data)
                for _, channel, message in make_reader(file).iter_messages(log_time_order=False)]


def test_batched_observers_write_what_step_by_step_observers_write(tmp_path, monkeypatch):
    Batches.sizes = []
    stepwise = run("python", tmp_path / "python.mcap", McapFileWriter, monkeypatch)
    assert Batches.sizes == []  # the Python loop has no batches
    batched = run("compiled", tmp_path / "compiled.mcap", None, monkeypatch)  # the default writer: TraceWriter
    assert max(Batches.sizes) > 4 * SMALL_BATCH  # the numpy paths ran
    assert {k: repr(v) for k, v in batched.items()} == {k: repr(v) for k, v in stepwise.items()}
    python, native = messages(tmp_path / "python.mcap"), messages(tmp_path / "compiled.mcap")
    assert len(native) == len(python) > 1000
    assert native == python
    with open(tmp_path / "python.mcap", "rb") as a, open(tmp_path / "compiled.mcap", "rb") as b:
        reader_a, reader_b = make_reader(a), make_reader(b)
        summary_a, summary_b = reader_a.get_summary(), reader_b.get_summary()
        assert summary_b.statistics.message_count == summary_a.statistics.message_count
        assert ({c.topic: c.metadata for c in summary_b.channels.values()}
                == {c.topic: c.metadata for c in summary_a.channels.values()})
        assert ([(m.name, m.metadata) for m in reader_b.iter_metadata()]
                == [(m.name, m.metadata) for m in reader_a.iter_metadata()])


# test_compiled_master's system of every numeric type, 12 s long, its String component (an outsider of the
# compiled loop) stepped by Python every 5 s, and an Enumeration overridden at 3 s
BLUE_AT_3_S = """
[[events]]
time = 3.0
action = "override"
target = "a.e_in"
value = "blue"
"""


def test_integers_enumerations_and_booleans_are_written_as_their_json(tmp_path, monkeypatch, c_fmus):
    system = numbers_system(tmp_path, c_fmus, BLUE_AT_3_S, stop_time=12.0, strings_period=5.0)
    traces = {}
    for loop, writer in (("python", McapFileWriter), ("compiled", None)):
        monkeypatch.setenv(compiled.MODE_VARIABLE, loop)
        traces[loop] = tmp_path / f"{loop}.mcap"
        execution = Execution(system)
        execution.run(observers=[McapRecorder(traces[loop], record_period_ns=10_000_000, writer_factory=writer)])
    python, native = messages(traces["python"]), messages(traces["compiled"])
    assert native == python and len(python) > 1500
    a = [data for topic, _, _, data in native if topic == "/signals/a"]
    assert all(b'"b_in":true,' in data and b'"b_out":false}' in data for data in a)  # Booleans
    assert all(b'"i_out":8,' in data for data in a[1:]) and b'"e_out":3,' in a[0]  # Integers, Enumerations: no ".0"
