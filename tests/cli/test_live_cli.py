"""`forklift-cosim run --live`: a Foxglove WebSocket client watches a real run, and the trace is still written."""

from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys
import time

import orjson
import pytest

from forklift_cosim.orchestration.trace.reader import Trace

pytest.importorskip("foxglove", reason="the live extra (foxglove-sdk) is not installed")
websockets_client = pytest.importorskip("websockets.sync.client")

SUBPROTOCOL = "foxglove.sdk.v1"
TOPICS = ("/signals/plant", "/signals/tracker", "/tf", "/scene", "/scene/static", "/events")


def test_live_run_serves_the_trace_channels_while_it_runs(fmu_dir, tmp_path):
    trace_path = tmp_path / "trace.mcap"
    arguments = ["run", "--stop-time", "1", "--live", "0", "--realtime", "--quiet", "--out", str(trace_path),
                 "--fmu-dir", str(fmu_dir)]
    command = [sys.executable, "-c", "import sys; from forklift_cosim.orchestration.cli import main; "
               f"sys.exit(main({arguments!r}))"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        first = process.stdout.readline()
        match = re.match(r"live: (ws://127\.0\.0\.1:\d+) ", first)
        assert match, first + process.stderr.read()
        channels: dict[str, dict] = {}
        advertised: list[tuple[str, int]] = []
        texts: list[str] = []
        received: dict[str, list] = {}
        with websockets_client.connect(match.group(1), subprotocols=[SUBPROTOCOL], open_timeout=10) as socket:
            deadline = time.monotonic() + 60  # FMUs load before the channels are advertised
            while not set(TOPICS) <= set(channels):
                message = socket.recv(timeout=max(0.01, deadline - time.monotonic()))
                if isinstance(message, str) and json.loads(message)["op"] == "advertise":
                    advertised.extend((c["topic"], c["id"]) for c in json.loads(message)["channels"])
                    channels.update({c["topic"]: c for c in json.loads(message)["channels"]})
            topic_of = {number: topic for number, topic in enumerate(TOPICS, start=1)}
            number_of = {channels[topic]["id"]: number for number, topic in topic_of.items()}

            def subscribe(channel_ids):
                socket.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": number_of[channel_id], "channelId": channel_id} for channel_id in channel_ids]}))

            subscribe(number_of)
            retries = 0
            try:
                while True:
                    frame = socket.recv(timeout=30)
                    if isinstance(frame, str):
                        texts.append(frame[:200])
                        # The SDK's server advertises a new channel a moment before it accepts
                        # subscriptions to it: a client that subscribes at once may be told
                        # "Unknown channel ID", and subscribes again, as a real client would.
                        unknown = re.fullmatch(r"Unknown channel ID: (\d+)", json.loads(frame).get("message", ""))
                        if unknown and int(unknown.group(1)) in number_of and retries < 50:
                            retries += 1
                            time.sleep(0.02)
                            subscribe([int(unknown.group(1))])
                    if isinstance(frame, bytes) and frame[0] == 0x01:
                        subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                        received.setdefault(topic_of[subscription], []).append((log_time, orjson.loads(frame[13:])))
            except Exception:  # the run ends, the server closes the connection
                pass
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    simulated, wall = map(float, re.search(r"simulated ([\d.]+) s in ([\d.]+) s", out).groups())
    assert simulated == 1.0 and wall >= 0.95  # --realtime: paced to the wall clock

    trace = Trace(trace_path)
    schemas = {c["topic"]: c["schema"] for c in trace.info()["channels"]}
    assert {topic: channels[topic]["schemaName"] for topic in TOPICS} == {topic: schemas[topic] for topic in TOPICS}
    plant = received["/signals/plant"]
    times = [t for t, _ in plant]
    assert len(plant) > 50 and times == sorted(times) and times[-1] == 1_000_000_000
    assert set(plant[-1][1]) == set(trace.variables("plant"))
    recorded = trace.signals("plant")
    index = list(recorded["t"]).index(plant[-1][1]["t"])
    assert plant[-1][1]["x"] == recorded["x"][index]  # the same values as the trace
    assert received["/tf"][-1][1]["child_frame_id"] == "base_link"
    assert "/scene/static" in received, (advertised, {t: len(m) for t, m in received.items()}, texts[:20],
                                         out[-2000:], err[-2000:])
    assert any(e["id"] == "path" for _, m in received["/scene/static"] for e in m["entities"])


def test_live_without_the_sdk_is_a_clear_error():
    code = ("import sys; sys.modules['foxglove'] = None\n"
            "from forklift_cosim.orchestration.cli import main\n"
            "sys.exit(main(['run', '--live', '--stop-time', '0.1', '--no-trace']))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "--live needs the Foxglove SDK (foxglove-sdk)" in result.stderr and "forklift-cosim[live]" in result.stderr
    assert "Traceback" not in result.stderr
