"""The live view (LiveView over the Foxglove SDK's WebSocket server), the SDK trace writer, and
plots of failed or unfinished traces. Synthetic runs: no FMU."""

from __future__ import annotations

import json
import struct
import time

import orjson
import pytest

from forklift_cosim.orchestration.engine.observer import ComponentInfo, RunInfo
from forklift_cosim.orchestration.engine.recorder import McapFileWriter, McapRecorder
from forklift_cosim.orchestration.trace.reader import Trace

foxglove = pytest.importorskip("foxglove", reason="the live extra (foxglove-sdk) is not installed")
websockets_client = pytest.importorskip("websockets.sync.client")

from forklift_cosim.orchestration.engine.live import LiveServer, LiveView, RealTimePacer  # noqa: E402
from forklift_cosim.orchestration.engine.sdk_writer import SdkWriter  # noqa: E402

PERIOD_NS = 10_000_000
SUBPROTOCOL = "foxglove.sdk.v1"  # the protocol the SDK's server speaks (Foxglove's WebSocket protocol)


def synthetic_run() -> RunInfo:
    components = (
        ComponentInfo("loop", "PID", PERIOD_NS, ("ref", "meas"), ("u",), {"u": "A"}),
        ComponentInfo("plant", "Toy", PERIOD_NS, ("u",), ("x", "y", "yaw", "fork_height"),
                      {"x": "m", "y": "m", "yaw": "rad", "fork_height": "m"}),
    )
    return RunInfo("toy", components, PERIOD_NS, 100 * PERIOD_NS,
                   scene={"path": [[0.0, 0.0], [5.0, 0.0]]}, pose_component="plant")


def step(observer, k: int) -> None:
    t_ns = k * PERIOD_NS
    observer.on_step(0, t_ns, [1.0, 0.5], [0.1 * k])
    observer.on_step(1, t_ns, [0.1 * k], [0.01 * k, 0.0, 0.0, 0.2])


class Client:
    """A minimal Foxglove WebSocket client: advertisements, subscriptions, binary message data."""

    def __init__(self, socket):
        self.socket = socket
        self.channels: dict[str, dict] = {}
        self.by_subscription: dict[int, str] = {}

    def read_advertisements(self, topics: set[str], timeout: float = 5.0) -> None:
        deadline = time.monotonic() + timeout
        while not topics <= set(self.channels):
            message = self.socket.recv(timeout=max(0.01, deadline - time.monotonic()))
            if isinstance(message, str):
                data = json.loads(message)
                if data["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in data["channels"]})

    def subscribe(self, topics) -> None:
        subscriptions = []
        for number, topic in enumerate(topics, start=1):
            subscriptions.append({"id": number, "channelId": self.channels[topic]["id"]})
            self.by_subscription[number] = topic
        self.socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def subscribe_again(self, topics) -> None:
        """Subscribe again, with the same subscription ids, to those of `topics` this client subscribed."""
        number_of = {topic: number for number, topic in self.by_subscription.items()}
        again = [{"id": number_of[t], "channelId": self.channels[t]["id"]} for t in topics if t in number_of]
        if again:
            self.socket.send(json.dumps({"op": "subscribe", "subscriptions": again}))

    def messages(self, quiet: float = 1.0) -> list[tuple[str, int, dict]]:
        """(topic, log time [ns], decoded JSON) of every message data frame until `quiet` s pass without one."""
        received = []
        while True:
            try:
                frame = self.socket.recv(timeout=quiet)
            except TimeoutError:
                return received
            if isinstance(frame, bytes) and frame[0] == 0x01:  # message data
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                received.append((self.by_subscription[subscription], log_time, orjson.loads(frame[13:])))


def wait_for_subscribers(view: LiveView, client: "Client", timeout: float = 5.0, count: int | None = None) -> None:
    """Until the server has subscribed `count` (default: every) channel of the live view. It does
    so asynchronously, and it advertises a new channel a moment before it accepts subscriptions
    to it ("Unknown channel ID"): the client subscribes again to those it was refused."""
    deadline = time.monotonic() + timeout
    channels = view._writer._channels
    while sum(channel.has_sinks() for channel in channels) < (len(channels) if count is None else count):
        assert time.monotonic() < deadline, "the server did not subscribe the channels"
        time.sleep(0.05)
        client.subscribe_again([channel.topic() for channel in channels if not channel.has_sinks()])


def test_live_view_serves_the_trace_topics_and_schemas_to_a_subscribed_client(tmp_path):
    run = synthetic_run()
    live = LiveServer(port=0)
    view = LiveView(live)
    trace_path = tmp_path / "run.mcap"
    recorder = McapRecorder(trace_path)
    try:
        for observer in (view, recorder):
            observer.subscriptions(run)
            observer.start(run)
        with websockets_client.connect(live.url, subprotocols=[SUBPROTOCOL], open_timeout=5) as socket:
            client = Client(socket)
            topics = {"/signals/loop", "/signals/plant", "/tf", "/scene", "/scene/static", "/events"}
            client.read_advertisements(topics)
            client.subscribe(sorted(topics))
            wait_for_subscribers(view, client)
            for k in range(1, 101):
                step(view, k)
                step(recorder, k)
            view.on_event(50 * PERIOD_NS, "warning", "loop", "saturated")
            recorder.on_event(50 * PERIOD_NS, "warning", "loop", "saturated")
            received = client.messages()
            with websockets_client.connect(live.url, subprotocols=[SUBPROTOCOL], open_timeout=5) as late_socket:
                late = Client(late_socket)  # connects after the last step: only the latch can give it the scene
                late.read_advertisements({"/scene/static"})
                late.subscribe(["/scene/static"])
                late_received = late.messages(quiet=0.5)
    finally:
        view.finish("ok")
        recorder.finish("ok")
        live.stop(linger_s=0)  # the messages were read before
    trace = Trace(trace_path)
    schemas = {c["topic"]: c["schema"] for c in trace.info()["channels"]}
    assert {topic: client.channels[topic]["schemaName"] for topic in topics} == schemas
    for topic in ("/signals/loop", "/signals/plant"):
        assert json.loads(client.channels[topic]["schema"])["properties"] == \
            {name: spec for name, spec in trace._signal_properties(topic.rpartition("/")[2]).items()}
    by_topic: dict[str, list] = {}
    for topic, log_time, data in received:
        by_topic.setdefault(topic, []).append((log_time, data))
    loop = by_topic["/signals/loop"]
    assert [t for t, _ in loop] == [k * PERIOD_NS for k in range(1, 101)]
    assert loop[9][1] == {"t": 0.1, "ref": 1.0, "meas": 0.5, "u": pytest.approx(1.0)}
    assert [data for _, data in loop] == [dict(zip(["t", "ref", "meas", "u"], row))
                                          for row in zip(*(trace.signals("loop")[n].tolist()
                                                           for n in ("t", "ref", "meas", "u")))]
    assert by_topic["/tf"][0][1]["child_frame_id"] == "base_link"
    # the static scene was sent before the client subscribed; the live view sends it again as it subscribes
    assert any(e["id"] == "path" for _, data in by_topic["/scene/static"] for e in data["entities"])
    assert [data["message"] for _, data in by_topic["/events"]] == ["saturated"]
    assert [(topic, log_time) for topic, log_time, _ in late_received] == [("/scene/static", 0)]
    assert late_received[0][2] == by_topic["/scene/static"][-1][1]


def listening_addresses(port: int) -> set[str]:
    """Local addresses with a listening TCP socket on `port`, from /proc/net/tcp{,6} (Linux)."""
    addresses = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, _, hex_port = local.partition(":")
            if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                addresses.add(address)
    return addresses


def test_live_server_binds_localhost_only():
    live = LiveServer(port=0)
    try:
        assert live.url == f"ws://127.0.0.1:{live.port}"
        addresses = listening_addresses(live.port)
        if not addresses:
            pytest.skip("no /proc/net/tcp to read the listening sockets from")
        assert addresses == {"0100007F"}  # 127.0.0.1, little-endian hex: not 0.0.0.0, not ::
    finally:
        live.stop(linger_s=0)  # the messages were read before


def test_realtime_pacer_holds_the_run_to_the_wall_clock():
    run = synthetic_run()
    pacer = RealTimePacer()
    assert pacer.subscriptions(run) == {0: 2}  # every 20 ms of simulated time
    pacer.start(run)
    begin = time.monotonic()
    for k in range(1, 16):
        pacer.on_step(0, 2 * k * PERIOD_NS, [], [])
    assert time.monotonic() - begin >= 0.29  # 0.3 s simulated


@pytest.mark.parametrize("writer", [SdkWriter, McapFileWriter])
def test_both_writers_write_the_same_trace(tmp_path, writer):
    path = tmp_path / "run.mcap"
    run = synthetic_run()
    recorder = McapRecorder(path, writer_factory=writer)
    recorder.subscriptions(run)
    recorder.start(run)
    for k in range(1, 101):
        step(recorder, k)
    recorder.finish("ok")
    trace = Trace(path)
    assert trace.components() == ["loop", "plant"]
    assert trace.info()["complete"] and trace.metadata()["status"]["status"] == "ok"
    assert trace.signals("plant")["x"].tolist() == pytest.approx([0.01 * k for k in range(1, 101)])
    assert [c["messages"] for c in trace.info()["channels"] if c["topic"] == "/tf"] == [25]


def test_sdk_writer_killed_keeps_its_complete_chunks(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "killed.mcap"
    script = f"""
import os, signal
from forklift_cosim.orchestration.engine.sdk_writer import SdkWriter
writer = SdkWriter({str(path)!r}, chunk_size=16384)
writer.add_metadata("run", {{"system": "x"}})
schema = writer.register_schema("s", "jsonschema", b'{{"type": "object", "properties": {{"t": {{"type": "number"}}}}}}')
channel = writer.register_channel("/signals/c", "json", schema, {{}})
for k in range(5000):
    writer.add_message(channel, k * 1000, b'{{"t": %f}}' % (k * 1e-6), k * 1000)
os.kill(os.getpid(), signal.SIGKILL)
"""
    subprocess.run([sys.executable, "-c", script], check=False, timeout=60)
    trace = Trace(path)
    assert not trace.info()["complete"]
    assert trace.metadata()["run"] == {"system": "x"}
    assert 4000 < len(trace.signals("c")["t"]) < 5000


def test_failed_and_unfinished_traces_plot_to_their_end(tmp_path):
    from forklift_cosim.orchestration.trace.plots import plot

    run = synthetic_run()
    failed = tmp_path / "failed.mcap"
    recorder = McapRecorder(failed)
    recorder.subscriptions(run)
    recorder.start(run)
    for k in range(1, 41):
        step(recorder, k)
    recorder.on_event(40 * PERIOD_NS, "error", "plant", "diverged")
    recorder.finish("failed")
    assert plot(failed, signals=["plant.x"], out=tmp_path / "failed.png").stat().st_size > 5000

    unfinished = tmp_path / "unfinished.mcap"
    recorder = McapRecorder(unfinished, chunk_size=2048, writer_factory=McapFileWriter)
    recorder.subscriptions(run)
    recorder.start(run)
    for k in range(1, 101):
        step(recorder, k)
    recorder._writer.flush()  # as a killed process leaves it: no summary, no footer, still .partial
    partial = recorder._partial
    trace = Trace(partial)
    assert trace.info()["status"] == "incomplete"
    out = plot(partial, patterns=["plant.*"], out=tmp_path / "unfinished.svg")
    text = out.read_text()
    assert "status incomplete" in text and "ends at t = " in text


def test_a_taken_port_is_a_clear_error():
    from forklift_cosim.orchestration.engine.errors import BadInput
    from forklift_cosim.orchestration.engine.live import LiveUnavailable

    first = LiveServer(port=0)
    try:
        with pytest.raises(LiveUnavailable, match=f"cannot serve on 127.0.0.1:{first.port} .*in use") as error:
            LiveServer(port=first.port)
        assert isinstance(error.value, BadInput)  # the command line exits 2
    finally:
        first.stop(linger_s=0)


def test_a_client_that_falls_behind_still_gets_the_static_scene():
    # More messages than a client's backlog while it reads nothing: the oldest, the static scene
    # among them, are dropped; the live view sends it again when the run ends.
    from forklift_cosim.orchestration.engine.live import BACKLOG_MESSAGES

    run = synthetic_run()
    live = LiveServer(port=0)
    view = LiveView(live)
    try:
        view.subscriptions(run)
        view.start(run)
        # a client that reads nothing: its library stops taking frames off the socket once 4 wait
        with websockets_client.connect(live.url, subprotocols=[SUBPROTOCOL], open_timeout=5,
                                       max_queue=4) as socket:
            client = Client(socket)
            client.read_advertisements({"/signals/plant", "/scene/static"})
            client.subscribe(["/signals/plant", "/scene/static"])
            wait_for_subscribers(view, client, count=2)
            flood = BACKLOG_MESSAGES + 100_000  # beyond the backlog and the socket's buffers
            for k in range(1, flood + 1):
                view.on_step(1, k * PERIOD_NS, [0.1], [0.01 * k, 0.0, 0.0, 0.2])
            view.finish("ok")
            received = client.messages(quiet=1.0)
    finally:
        live.stop(linger_s=0)
    topics = [topic for topic, _, _ in received]
    assert topics.count("/signals/plant") < flood  # some were dropped: it fell behind
    assert "/scene/static" in topics
