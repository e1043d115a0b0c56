"""McapRecorder: what it writes, read back through mcap's own readers and through Trace."""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path

import jsonschema
import orjson
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from forklift_cosim.orchestration.engine import foxglove
from forklift_cosim.orchestration.engine.observer import ComponentInfo, RunInfo
from forklift_cosim.orchestration.engine.files import partial_path
from forklift_cosim.orchestration.engine.recorder import McapRecorder, signal_schema
from forklift_cosim.orchestration.forklift.scene import pallet_entity
from forklift_cosim.orchestration.trace.reader import Trace
from forklift_cosim.plant.params import ParameterError
# tests/recorded.py
from recorded import (CONTROLLER_PERIOD_NS, PALLET, PATH, PLANT_OUTPUTS, PLANT_PERIOD_NS, SYSTEM_TOML,
                      controller_values, drive, in_a_dying_child, make_run, plant_outputs)

FOXGLOVE_SCHEMAS = Path(__file__).resolve().parents[1] / "data" / "foxglove"

def messages_by_topic(path: Path) -> dict[str, list]:
    """Every message with mcap's seeking reader, in log-time order."""
    topics: dict[str, list] = {}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            topics.setdefault(channel.topic, []).append(message)
    return topics


@pytest.fixture(scope="module")
def finished_trace(tmp_path_factory) -> Path:
    """Written once: its tests only read it."""
    path = tmp_path_factory.mktemp("finished") / "run.mcap"
    recorder = McapRecorder(path)
    drive(recorder, make_run(), ticks=20_000)  # 2 s
    recorder.on_event(1_000_000_000, "warning", "tracker", "off path by 0.4 m")
    recorder.finish("ok")
    return path


# --- decimation ------------------------------------------------------------------------------
def test_default_decimation_records_about_100_hz():
    run = make_run()
    # 10 kHz plant: signals every 100th step (100 Hz), scene every 400th (25 Hz): called at their gcd.
    assert McapRecorder("unused").subscriptions(run) == {0: 100, 1: 1}
    slow = ComponentInfo("tracker", "PathLQR", 20_000_000, (), ("steer_ref",))
    fast = ComponentInfo("current", "CurrentLoop", 100_000, (), ("voltage",))
    run = RunInfo("s", (slow, fast), 100_000, 1)
    assert McapRecorder("unused").subscriptions(run) == {0: 1, 1: 100}
    assert McapRecorder("unused", record_period_ns=1_000_000).subscriptions(run) == {0: 1, 1: 10}


def test_decimation_override_zero_and_unknown_names():
    run = make_run()
    # Plant signals every 300 steps and scene every 400: called every 100th step.
    assert McapRecorder("unused", decimation={"plant": 300, "speed_pid": 0}).subscriptions(run) == {0: 100}
    assert McapRecorder("unused", decimation={"plant": 0}, scene_rate_hz=50).subscriptions(run) == {0: 200, 1: 1}
    with pytest.raises(ValueError, match="unknown component 'tracker'"):
        McapRecorder("unused", decimation={"tracker": 2}).subscriptions(run)
    with pytest.raises(ValueError, match="decimation of 'plant'"):
        McapRecorder("unused", decimation={"plant": -1})


def test_plant_decimation_and_scene_share_one_subscription(tmp_path):
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path, decimation={"plant": 300})
    drive(recorder, make_run(), ticks=12_000)  # 1.2 s
    recorder.finish("ok")
    topics = messages_by_topic(path)
    assert [m.log_time for m in topics["/signals/plant"]] == [k * 300 * PLANT_PERIOD_NS for k in range(1, 41)]
    assert [m.log_time for m in topics["/tf"]] == [k * 400 * PLANT_PERIOD_NS for k in range(1, 31)]


# --- round trip --------------------------------------------------------------------------------
def test_round_trip_through_mcap_reader(finished_trace):
    topics = messages_by_topic(finished_trace)
    plant = topics["/signals/plant"]
    assert len(plant) == 200 and len(topics["/signals/speed_pid"]) == 200
    for k, message in enumerate(plant, start=1):
        t_ns = k * 100 * PLANT_PERIOD_NS
        assert message.log_time == message.publish_time == t_ns
        assert orjson.loads(message.data) == dict(zip(("t", "drive_voltage", *PLANT_OUTPUTS),
                                                      [t_ns / 1e9, 12.0, *plant_outputs(t_ns)]))
    assert [m.log_time for m in topics["/tf"]] == [k * 40_000_000 for k in range(1, 51)]  # 25 Hz

    with open(finished_trace, "rb") as stream:
        reader = make_reader(stream)
        metadata = {record.name: record.metadata for record in reader.iter_metadata()}
        attachments = {a.name: (a.media_type, a.data) for a in reader.iter_attachments()}
        summary = reader.get_summary()
    assert metadata["run"] == {"system": "forklift", "base_tick_ns": "100000", "stop_time_ns": "2000000000",
                               "scenario": "straight", "seed": "7", "git_commit": "abc123"}
    assert metadata["parameters"] == {"plant.wheelbase": "1.7", "plant.configuration": "counterbalance",
                                      "speed_pid.kp": "2.0"}
    assert metadata["status"] == {"status": "ok", "end_time_ns": "2000000000"}
    assert attachments == {"system.toml": ("application/toml", SYSTEM_TOML)}
    assert all(chunk.compression == "zstd" for chunk in summary.chunk_indexes)

    channels = {c.topic: c for c in summary.channels.values()}
    schema = summary.schemas[channels["/signals/plant"].schema_id]
    assert (schema.name, schema.encoding, channels["/signals/plant"].message_encoding) == \
        ("ForkliftPlant signals", "jsonschema", "json")
    properties = json.loads(schema.data)["properties"]
    assert list(properties) == ["t", "drive_voltage", *PLANT_OUTPUTS]
    assert properties["v"] == {"type": "number", "description": "output [m/s]", "unit": "m/s", "causality": "output",
                             "fmi_type": "Real"}
    assert properties["drive_voltage"]["unit"] == "V" and "[V]" in properties["drive_voltage"]["description"]
    assert json.loads(summary.schemas[channels["/signals/speed_pid"].schema_id].data)["properties"]["u"]["unit"] == ""
    assert channels["/signals/plant"].metadata["record_every"] == "100"


def test_round_trip_through_trace(finished_trace):
    trace = Trace(finished_trace)
    assert trace.components() == ["plant", "speed_pid"]
    signals = trace.signals("speed_pid")
    t_ns = [k * CONTROLLER_PERIOD_NS for k in range(1, 201)]
    assert signals["t"].tolist() == [t / 1e9 for t in t_ns]
    assert signals["meas"].tolist() == [controller_values(t)[0][1] for t in t_ns]
    assert signals["u"].tolist() == [controller_values(t)[1][0] for t in t_ns]
    assert trace.units("plant")["yaw"] == "rad"
    assert trace.metadata()["run"]["seed"] == "7"
    assert trace.attachments() == {"system.toml": SYSTEM_TOML}
    levels = [(e["level"], e["source"], e["message"]) for e in trace.events()]
    assert levels == [("warning", "tracker", "off path by 0.4 m"), ("info", "recorder", "run finished: ok")]


def test_non_finite_values_become_null_and_read_back_as_nan(tmp_path):
    path = tmp_path / "run.mcap"
    run = make_run()
    recorder = McapRecorder(path, scene_rate_hz=100)  # a scene at every recorded plant step
    recorder.subscriptions(run)
    recorder.start(run)
    recorder.on_step(1, 10_000_000, [1.0, math.nan], [math.inf])
    recorder.on_step(0, 10_000_000, [1.0], [math.nan, 0.0, 0.0, 0.0, 0.0])
    recorder.finish("failed")
    topics = messages_by_topic(path)
    assert orjson.loads(topics["/signals/speed_pid"][0].data) == {"t": 0.01, "ref": 1.0, "meas": None, "u": None}
    assert "/tf" not in topics  # Foxglove cannot place a NaN pose: skipped
    signals = Trace(path).signals("speed_pid")
    assert math.isnan(signals["meas"][0]) and math.isnan(signals["u"][0])


def test_bad_variable_names_are_rejected_before_the_file_exists(tmp_path):
    path = tmp_path / "run.mcap"
    with pytest.raises(ValueError, match="speed_pid.*'t'"):
        McapRecorder(path).start(make_run(controller_outputs=("t",)))
    with pytest.raises(ValueError, match="'ref' appears twice"):
        McapRecorder(path).start(make_run(controller_outputs=("ref",)))
    assert not path.exists()


def test_wrong_value_count_is_an_error(tmp_path):
    run = make_run()
    recorder = McapRecorder(tmp_path / "run.mcap")
    recorder.subscriptions(run)
    recorder.start(run)
    with pytest.raises(ValueError):
        recorder.on_step(1, 10_000_000, [1.0], [2.0])  # two inputs expected
    recorder.finish("failed")


# --- Foxglove messages -------------------------------------------------------------------------
def _published(name: str) -> dict:
    return json.loads((FOXGLOVE_SCHEMAS / f"{name}.json").read_text())


def _without_descriptions(schema):
    if isinstance(schema, dict):
        return {k: _without_descriptions(v) for k, v in schema.items() if k not in ("description", "$comment")}
    if isinstance(schema, list):
        return [_without_descriptions(v) for v in schema]
    return schema


@pytest.mark.parametrize("name", ["FrameTransform", "SceneUpdate", "Log"])
def test_embedded_schemas_equal_the_published_ones(name):
    assert _without_descriptions(foxglove.SCHEMAS[f"foxglove.{name}"]) == _without_descriptions(_published(name))


def test_foxglove_messages_validate_against_published_schemas(tmp_path):
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path)
    drive(recorder, make_run(), ticks=4_000, event_at=3_000)
    recorder.add_line(400_000_000, "prediction", [[0.0, 0.0], [1.0, 0.5, 0.2]])
    for t_ns in range(410_000_000, 440_000_001, 10_000_000):  # up to the next scene step
        recorder.on_step(0, t_ns, [12.0], plant_outputs(t_ns))
    recorder.finish("failed")
    validators = {f"foxglove.{n}": jsonschema.Draft202012Validator(_published(n))
                  for n in ("FrameTransform", "SceneUpdate", "Log")}
    counts = {}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if schema.name in validators:
                validators[schema.name].validate(orjson.loads(message.data))
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == {"/tf": 11, "/scene": 11, "/scene/static": 1, "/events": 2}


def test_tf_and_truck_follow_the_plant(finished_trace):
    topics = messages_by_topic(finished_trace)
    t_ns = 1_000_000_000
    tf = orjson.loads(next(m for m in topics["/tf"] if m.log_time == t_ns).data)
    x, y, yaw, _, fork_height = plant_outputs(t_ns)
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "base_link")
    assert tf["timestamp"] == {"sec": 1, "nsec": 0}
    assert tf["translation"] == {"x": x, "y": y, "z": 0.0}
    assert tf["rotation"]["z"] == pytest.approx(math.sin(yaw / 2)) and tf["rotation"]["w"] == pytest.approx(math.cos(yaw / 2))
    scene = orjson.loads(next(m for m in topics["/scene"] if m.log_time == t_ns).data)
    (truck,) = scene["entities"]
    assert (truck["id"], truck["frame_id"], truck["frame_locked"]) == ("truck", "base_link", True)
    forks = truck["cubes"][-2:]
    for fork in forks:
        assert fork["pose"]["position"]["z"] - fork["size"]["z"] / 2 == pytest.approx(fork_height)
        # ahead of the front axle (base_link x forwards), from the heel 0.35 m out by the fork length
        assert fork["pose"]["position"]["x"] - fork["size"]["x"] / 2 == pytest.approx(0.35)
        assert fork["size"]["x"] == pytest.approx(1.2)
    body = truck["cubes"][0]
    # body reaches back past the steer axle of the run's 1.7 m wheelbase
    assert body["pose"]["position"]["x"] - body["size"]["x"] / 2 < -1.7


def test_static_scene_holds_path_and_pallet(finished_trace):
    (static,) = messages_by_topic(finished_trace)["/scene/static"]
    assert static.log_time == 0
    entities = {e["id"]: e for e in orjson.loads(static.data)["entities"]}
    assert set(entities) == {"path", "pallet"}
    (line,) = entities["path"]["lines"]
    assert line["type"] == 0  # LINE_STRIP
    assert [[p["x"], p["y"]] for p in line["points"]] == PATH


def test_pallet_has_two_pockets_of_the_given_opening():
    pallet = dict(PALLET, yaw=0.0, x=0.0, y=0.0)
    cubes = pallet_entity(0, pallet)["cubes"]
    width, height, opening = pallet["width"], pallet["height"], pallet["pocket_height"]
    deck = (height - opening) / 2
    decks = [c for c in cubes if c["size"]["y"] == width]
    assert sorted(c["pose"]["position"]["z"] for c in decks) == pytest.approx([deck / 2, height - deck / 2])
    stringers = sorted((c["pose"]["position"]["y"] - c["size"]["y"] / 2, c["pose"]["position"]["y"] + c["size"]["y"] / 2)
                       for c in cubes if c["size"]["y"] != width)
    assert all(c["size"]["z"] == pytest.approx(opening) for c in cubes if c["size"]["y"] != width)
    gaps = [(right_of_previous, left) for (_, right_of_previous), (left, _) in zip(stringers, stringers[1:])]
    # two pockets, each a quarter of the width, centred a quarter width either side
    assert gaps == [pytest.approx((-3 * width / 8, -width / 8)), pytest.approx((width / 8, 3 * width / 8))]
    assert stringers[0][0] == pytest.approx(-width / 2) and stringers[-1][1] == pytest.approx(width / 2)


def test_pallet_is_placed_and_turned_by_its_pose():
    cubes = pallet_entity(0, dict(PALLET, x=12.0, y=3.0, yaw=math.pi / 2))["cubes"]
    # with yaw = 90 degrees, the pallet's local +y (across the pockets) points along world -x
    outer = [c for c in cubes if c["size"]["y"] == pytest.approx(PALLET["width"] / 8)]
    assert sorted(c["pose"]["position"]["x"] for c in outer) == pytest.approx([12.0 - 0.525, 12.0 + 0.525])
    assert all(c["pose"]["position"]["y"] == pytest.approx(3.0) for c in outer)
    assert cubes[0]["pose"]["orientation"]["z"] == pytest.approx(math.sin(math.pi / 4))


def test_pallet_pocket_taller_than_pallet_is_a_parameter_error(tmp_path):
    with pytest.raises(ParameterError, match="pallet.pocket_height"):
        McapRecorder(tmp_path / "run.mcap").start(make_run(pallet=dict(PALLET, pocket_height=0.2)))


def test_added_line_appears_in_every_later_scene(tmp_path):
    path = tmp_path / "run.mcap"
    run = make_run()
    recorder = McapRecorder(path, scene_rate_hz=100)
    recorder.subscriptions(run)
    recorder.start(run)
    points = [[1.0, 2.0], [3.0, 4.0]]
    recorder.on_step(0, 10_000_000, [12.0], plant_outputs(10_000_000))
    recorder.add_line(15_000_000, "prediction", points)
    for t_ns in (20_000_000, 30_000_000):
        recorder.on_step(0, t_ns, [12.0], plant_outputs(t_ns))
    recorder.finish("ok")
    scenes = messages_by_topic(path)["/scene"]
    assert [m.log_time for m in scenes] == [10_000_000, 20_000_000, 30_000_000]
    assert [e["id"] for e in orjson.loads(scenes[0].data)["entities"]] == ["truck"]
    for message in scenes[1:]:
        lines = [e for e in orjson.loads(message.data)["entities"] if e["id"] == "line/prediction"]
        assert [[p["x"], p["y"]] for p in lines[0]["lines"][0]["points"]] == points


def test_event_levels_map_to_foxglove_log_levels(tmp_path):
    run = make_run()
    recorder = McapRecorder(tmp_path / "run.mcap")
    recorder.subscriptions(run)
    recorder.start(run)
    for level in ("info", "warning", "error"):
        recorder.on_event(5, level, "scenario", level)
    with pytest.raises(ValueError, match="event level"):
        recorder.on_event(5, "fatal!", "scenario", "nope")
    recorder.finish("ok")
    logs = [orjson.loads(m.data) for m in messages_by_topic(tmp_path / "run.mcap")["/events"]]
    assert [(log["level"], log["message"]) for log in logs[:3]] == [(2, "info"), (3, "warning"), (4, "error")]


# --- failures --------------------------------------------------------------------------------
def test_failed_run_leaves_everything_up_to_the_error(tmp_path):
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path)
    drive(recorder, make_run(), ticks=7_000, event_at=7_000)
    recorder.finish("failed")
    recorder.finish("failed")  # the master's finally may call it again
    topics = messages_by_topic(path)
    assert topics["/signals/plant"][-1].log_time == 700_000_000 and len(topics["/signals/plant"]) == 70
    logs = [(m.log_time, orjson.loads(m.data)) for m in topics["/events"]]
    assert [(t, log["level"], log["name"], log["message"]) for t, log in logs] == [
        (700_000_000, 4, "plant", "tip-over"), (700_000_000, 4, "recorder", "run finished: failed")]
    assert Trace(path).info()["status"] == "failed"


def test_unknown_finish_status_still_closes_the_file(tmp_path):
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path)
    drive(recorder, make_run(), ticks=1_000)
    with pytest.raises(ValueError, match="finish status"):
        recorder.finish("exploded")
    assert Trace(path).info()["complete"]




def test_killed_writer_leaves_its_complete_chunks_readable(tmp_path):
    path = tmp_path / "killed.mcap"
    def write() -> None:  # 10 s, then SIGKILL: no finish(), no flush, no footer
        drive(McapRecorder(path, chunk_size=16384), make_run(), ticks=100_000)

    assert in_a_dying_child(write, kill=True) == -9
    # the trace is renamed into place only by finish(): a killed writer leaves its .partial file
    assert not path.exists()
    (path,) = tmp_path.glob("killed.mcap.*.partial")

    # mcap's seeking reader needs the footer; its stream reader reads on until the cut.
    with open(path, "rb") as stream, pytest.raises(Exception):
        list(make_reader(stream).iter_messages())
    times, topics = [], {}
    with open(path, "rb") as stream, pytest.raises(McapError):
        for record in StreamReader(stream).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message) and topics[record.channel_id] == "/signals/plant":
                times.append(record.log_time)
    assert times == [k * 10_000_000 for k in range(1, len(times) + 1)]  # a gap-free prefix
    assert len(times) > 900  # of 1000: only the chunk in progress (16 KiB) is lost

    trace = Trace(path)
    info = trace.info()
    assert (info["complete"], info["status"]) == (False, "incomplete")
    assert trace.metadata()["run"]["scenario"] == "straight"
    assert trace.attachments() == {"system.toml": SYSTEM_TOML}
    assert trace.signals("plant")["t"].tolist() == [t / 1e9 for t in times]


def test_writer_killed_before_its_first_chunk_keeps_header_and_metadata(tmp_path):
    path = tmp_path / "early.mcap"
    run = make_run()
    recorder = McapRecorder(path)
    recorder.subscriptions(run)
    recorder.start(run)  # then nothing: simulate the crash by reading the file as it is
    size = os.path.getsize(partial_path(path))
    assert size > 0 and not path.exists()
    trace = Trace(partial_path(path))
    assert trace.metadata()["run"]["system"] == "forklift"
    assert trace.info()["messages"] == 0
    recorder.finish("interrupted")
    assert path.exists() and not partial_path(path).exists()


def test_signal_schema_is_valid_json_schema_and_accepts_the_messages(finished_trace):
    schema = signal_schema(make_run().components[0])
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for message in messages_by_topic(finished_trace)["/signals/plant"][:20]:
        validator.validate(orjson.loads(message.data))
    broken = copy.deepcopy(orjson.loads(messages_by_topic(finished_trace)["/signals/plant"][0].data))
    del broken["v"]
    assert not validator.is_valid(broken)
