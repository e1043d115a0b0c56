"""Looking at a run: the Foxglove layout against a demo trace, `trace plot` presets, `trace layout`."""

from __future__ import annotations

import json
from dataclasses import replace

import orjson
import pytest

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.forklift.demo import demo_system
from forklift_cosim.orchestration.forklift.layout import (PLOT_PRESETS, foxglove_layout, layout_leaves,
                                                         layout_references, trace_layout)
from forklift_cosim.orchestration.trace.plots import match_signals, plot, preset_panels, presets
from forklift_cosim.orchestration.forklift.app import run_system
from forklift_cosim.orchestration.engine.system import NS_PER_S
from forklift_cosim.orchestration.trace.reader import Trace, TraceError


@pytest.fixture(scope="module")
def demo_trace(fmu_dir, tmp_path_factory):
    """The demo's system and scenario, cut to its first second."""
    path = tmp_path_factory.mktemp("demo") / "trace.mcap"
    system = replace(demo_system(), stop_time_ns=NS_PER_S)
    result = run_system(system, trace_path=path, fmu_dir=fmu_dir, build=False)
    assert result.status == "ok", result.error
    return path


@pytest.fixture(scope="module")
def cascade_png(demo_trace, tmp_path_factory):
    """`trace plot --preset cascade` of the demo trace: drawn once for the tests of the preset and of the
    command (each cascade drawing costs ~1.4 CPU-s; three were drawn)."""
    out = tmp_path_factory.mktemp("cascade") / "cascade.png"
    assert main(["trace", "plot", str(demo_trace), "--preset", "cascade", "--out", str(out)]) == 0
    return out


def first_messages(trace: Trace) -> dict[str, dict]:
    """The first message of every channel, decoded."""
    seen: dict[str, dict] = {}
    topics = [c["topic"] for c in trace.info()["channels"]]
    for channel, message in trace.messages(topics):
        seen.setdefault(channel.topic, orjson.loads(message.data))
    return seen


def test_every_topic_and_message_path_of_the_layout_is_in_the_demo_trace(demo_trace):
    trace = Trace(demo_trace)
    channels = {c["topic"]: c for c in trace.info()["channels"]}
    messages = first_messages(trace)
    layout = trace_layout(trace)
    references = layout_references(layout)
    assert {"/scene", "/scene/static", "/tf", "/events", "/signals/plant", "/signals/tracker"} <= set(references)
    for topic, fields in references.items():
        assert topic in channels, f"layout names {topic}, which the trace lacks"
        assert channels[topic]["messages"] > 0, topic
        if fields:
            component = topic.rpartition("/")[2]
            assert fields <= set(trace.variables(component)), (topic, fields - set(trace.variables(component)))
            assert fields <= set(messages[topic]), topic
    # the layout's own structure: every leaf configured, every configured panel placed
    assert sorted(layout_leaves(layout["layout"])) == sorted(layout["configById"])
    assert layout["configById"]["3D!truck"]["followTf"] == "base_link"
    assert layout["configById"]["RosOut!events"]["topicToRender"] == "/events"


def test_layout_takes_the_steer_limit_from_the_trace(demo_trace):
    trace = Trace(demo_trace)
    limit = float(trace.metadata()["parameters"]["plant.steer_angle_max"])
    steer = trace_layout(trace)["configById"]["Plot!steer"]
    assert (steer["minYValue"], steer["maxYValue"]) == (-limit, limit)
    assert [p["value"] for p in steer["paths"]] == ["/signals/plant.steer_angle", "/signals/tracker.steer_ref"]


def test_trace_layout_command_writes_the_default_layout(tmp_path, capsys):
    """Without a trace: the plant's default steer limit and the default cascade's two current loops."""
    out = tmp_path / "sub" / "layout.json"
    assert main(["trace", "layout", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == json.loads(json.dumps(foxglove_layout()))
    assert str(out) in capsys.readouterr().out
    assert main(["trace", "layout", "--trace", str(tmp_path / "missing.mcap"), "--out", str(out)]) == 2
    assert "no such trace file" in capsys.readouterr().err


def test_cascade_preset_draws_the_layout_panels(demo_trace, cascade_png):
    trace = Trace(demo_trace)
    panels = preset_panels(trace, "cascade", PLOT_PRESETS)
    assert [p.key for p in panels] == [key.partition("!")[2] for key in trace_layout(trace)["configById"]
                                       if key.startswith("Plot!")]
    assert cascade_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and cascade_png.stat().st_size > 10_000


def test_one_preset_per_component(demo_trace, tmp_path):
    trace = Trace(demo_trace)
    assert presets(trace, PLOT_PRESETS) == ["cascade", *trace.components()]
    panels = preset_panels(trace, "steer_current")
    assert [p.series[0].signal for p in panels] == [f"steer_current.{v}" for v in trace.variables("steer_current")[1:]]
    assert plot(demo_trace, preset="fork", out=tmp_path / "fork.png").is_file()
    with pytest.raises(TraceError, match="unknown preset 'nope'; presets: cascade, "):
        preset_panels(trace, "nope", PLOT_PRESETS)


def test_signal_globs(demo_trace):
    trace = Trace(demo_trace)
    assert match_signals(trace, ["plant.*current"]) == ["plant.drive_current", "plant.steer_current",
                                                        "plant.battery_current"]
    assert match_signals(trace, ["*.i_ref", "plant.v"]) == ["steer_current.i_ref", "drive_current.i_ref", "plant.v"]
    with pytest.raises(TraceError, match="--signals 'plant.nothing\\*' matches no signal"):
        match_signals(trace, ["plant.nothing*"])


def test_trace_plot_command_presets_and_globs(demo_trace, cascade_png, tmp_path, capsys):
    out = tmp_path / "currents.svg"
    assert main(["trace", "plot", str(demo_trace), "--signals", "plant.*current", "--out", str(out)]) == 0
    assert out.read_text().lstrip().startswith("<?xml")  # the format follows the suffix
    assert cascade_png.is_file()  # `--preset cascade`: the application's presets reach the command
    assert main(["trace", "plot", str(demo_trace), "--preset", "nope"]) == 2
    assert "unknown preset 'nope'" in capsys.readouterr().err
    assert main(["trace", "plot", str(demo_trace), "--out", str(tmp_path / "x.txt")]) == 2
    assert "suffix" in capsys.readouterr().err
