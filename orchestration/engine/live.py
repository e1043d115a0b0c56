"""The live view: a run served to Foxglove over its WebSocket protocol while it runs (`run --live`).

`LiveView` is the trace recorder (recorder.McapRecorder) writing into a Foxglove SDK WebSocket
server instead of a file, so the live view has the trace's topics, schemas, decimation and
scene. The trace itself is written as usual by its own recorder; `RealTimePacer` slows the
run down to the wall clock (`--realtime`), otherwise the run is free-running.

The server binds 127.0.0.1 only. It advertises the Time capability and broadcasts the
simulation time, so Foxglove's clock follows the run. A client that connects late still gets
the path and pallet: the last message of each of `LATCHED_TOPICS` is sent again to every
client as it subscribes (`_Latch`, the server's subscribe callback), every `clock_period_s`
and when the run ends. The repeats matter: a client that falls more than `BACKLOG_MESSAGES`
behind loses the oldest messages first, and the static scene is the oldest. (The SDK's server
also refuses, with the status "Unknown channel ID", a subscription that comes the instant a
channel is advertised: a client should subscribe again, as the tests' clients do.)
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Sequence

from .errors import BadInput
from .observer import Observer, RunInfo
from .recorder import STATIC_SCENE_TOPIC, McapRecorder
from .sdk_writer import SdkWriter

LOCALHOST = "127.0.0.1"
DEFAULT_PORT = 8765  # Foxglove's default for WebSocket connections
LATCHED_TOPICS = frozenset({STATIC_SCENE_TOPIC})
LINGER_S = 0.3  # served this long after the last message (LiveServer.stop); its queues drain in ms
BACKLOG_MESSAGES = 8192  # per client, before the oldest are dropped (the SDK's default is 1024: ~1 s of a run)
INSTALL_HINT = "pip install 'forklift-cosim[live]' (make installs it)"


class LiveUnavailable(BadInput):
    """The live view cannot start: the SDK is missing or the port is taken; the message says which."""


def _import_foxglove() -> Any:
    try:
        import foxglove
    except ImportError as error:
        raise LiveUnavailable(f"--live needs the Foxglove SDK (foxglove-sdk), which is not installed: {INSTALL_HINT}") from error
    return foxglove


class _Latch:
    """The server's listener: keeps the last message of each latched channel and logs it again
    when a client subscribes to that channel (the SDK delivers a log made in the callback to
    the new subscriber). Called from the server's thread, hence the lock."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kept: dict[int, tuple[Callable, bytes, int]] = {}  # SDK channel id -> (log, data, log_time)

    def keep(self, sdk_channel_id: int, log: Callable, data: bytes, log_time: int) -> None:
        with self._lock:
            self._kept[sdk_channel_id] = (log, data, log_time)

    def send_again(self, log_time: int) -> None:
        """Every kept message once more, at `log_time`, to whoever is subscribed."""
        with self._lock:
            kept = list(self._kept.values())
        for log, data, _ in kept:
            log(data, log_time)

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            kept = self._kept.get(channel.id)
        if kept is not None:
            log, data, log_time = kept
            log(data, log_time)


class LiveServer:
    """A Foxglove WebSocket server on 127.0.0.1:`port` (0: any free port) with its own channel context."""

    def __init__(self, port: int = DEFAULT_PORT, name: str = "forklift-cosim"):
        foxglove = _import_foxglove()
        from foxglove.websocket import Capability

        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise LiveUnavailable(f"--live port must be 0..65535, got {port!r}")
        from foxglove.websocket import ServerListener

        self.context = foxglove.Context()
        # the SDK's listener protocol gives every other callback a default that does nothing
        self.latch = type("LatchListener", (_Latch, ServerListener), {})()
        try:
            self.server = foxglove.start_server(name=name, host=LOCALHOST, port=port, context=self.context,
                                                capabilities=[Capability.Time], server_listener=self.latch,
                                                message_backlog_size=BACKLOG_MESSAGES)
        except Exception as error:  # the SDK raises its own error type for a port in use
            raise LiveUnavailable(f"--live: cannot serve on {LOCALHOST}:{port} ({error})") from error

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{LOCALHOST}:{self.port}"

    def stop(self, linger_s: float = LINGER_S) -> None:
        """Stop serving, `linger_s` after the run's last message: the server sends from its own
        queues, in its own thread, and stopping at once dropped the final messages (the client saw
        the run end at 1.99 s of 2 s)."""
        time.sleep(linger_s)
        self.server.stop()


class _ServerWriter(SdkWriter):
    """SdkWriter without a file, on the server's context; keeps latched topics, sends them again and
    sends the clock."""

    def __init__(self, live: LiveServer, clock_period_s: float):
        super().__init__(None, context=live.context)
        self._live = live
        self._clock_period_s = clock_period_s
        self._next_clock = 0.0
        self._last_time_ns = 0
        self._latched_ids: set[int] = set()

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        channel_id = super().register_channel(topic, message_encoding, schema_id, metadata)
        if topic in LATCHED_TOPICS:
            self._latched_ids.add(channel_id)
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        if channel_id in self._latched_ids:  # kept before it is sent: a client subscribing in between gets it twice, not never
            self._live.latch.keep(self._channels[channel_id].id(), self.loggers[channel_id], bytes(data), log_time)
        self.loggers[channel_id](data, log_time)
        if log_time > self._last_time_ns:
            self._last_time_ns = log_time
            now = time.monotonic()
            if now >= self._next_clock:
                self._next_clock = now + self._clock_period_s
                self._live.server.broadcast_time(log_time)
                self._live.latch.send_again(log_time)

    def finish(self) -> None:
        self._live.server.broadcast_time(self._last_time_ns)
        self._live.latch.send_again(self._last_time_ns)
        super().finish()


class LiveView(McapRecorder):
    """The recorder's channels, published to `live` instead of written to a file."""

    def __init__(self, live: LiveServer, clock_period_s: float = 1.0, **recorder_options: Any):
        super().__init__(None, writer_factory=lambda path, chunk_size: _ServerWriter(live, clock_period_s),
                         **recorder_options)
        self.live = live


class RealTimePacer(Observer):
    """Holds each step back until the wall clock has caught up with the simulation time (`--realtime`).

    It paces on the slowest component, every step that ends `period_ns` or more after the last
    pace, so it sleeps about every 20 ms of simulated time; a run slower than real time is not
    slowed further.
    """

    def __init__(self, period_ns: int = 20_000_000):
        self.period_ns = period_ns
        self._start_wall = 0.0

    def subscriptions(self, run: RunInfo) -> dict[int, int]:
        if not run.components:
            return {}
        index = max(range(len(run.components)), key=lambda i: run.components[i].period_ns)
        every = max(1, round(self.period_ns / run.components[index].period_ns))
        return {index: every}

    def start(self, run: RunInfo) -> None:
        self._start_wall = time.monotonic()

    def on_step(self, component: int, t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
        ahead = self._start_wall + t_ns / 1e9 - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
