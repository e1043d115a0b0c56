"""Runs written straight through McapRecorder, without a master or an FMU: the recorder's own run
(a 10 kHz plant and a 100 Hz controller) and a typed one (every FMI type), and a child process that
writes one and dies. The SDK's writer is run in a new interpreter instead, which imports this module
and not a test module: importing pytest and a test module's readers cost a child ~0.6-0.9 s of CPU
more (measured)."""

from __future__ import annotations

import math
import os
import signal
import time
import traceback
from collections.abc import Callable, Sequence
from os import PathLike
from typing import Any, TypeVar

from forklift_cosim.orchestration.engine.observer import ComponentInfo, RunInfo
from forklift_cosim.orchestration.engine.recorder import McapRecorder

# --- the recorder's run: a 10 kHz plant and a 100 Hz controller --------------------------------------
PLANT_PERIOD_NS = 100_000  # 10 kHz
CONTROLLER_PERIOD_NS = 10_000_000  # 100 Hz
PLANT_OUTPUTS = ("x", "y", "yaw", "v", "fork_height")
PALLET = {"x": 12.0, "y": 3.0, "yaw": math.pi / 2, "width": 1.2, "depth": 0.8, "height": 0.15, "pocket_height": 0.1}
PATH = [[0.1 * i, 0.01 * i * i] for i in range(50)]
SYSTEM_TOML = b'[system]\nname = "forklift"\n'


def make_run(path: Sequence[Sequence[float]] = PATH, pallet: dict[str, float] | None = PALLET,
             controller_outputs: tuple[str, ...] = ("u",)) -> RunInfo:
    # imported here: the scene brings the application and the engine (~0.12 s), which a child
    # writing a typed trace does not need
    from forklift_cosim.orchestration.forklift.scene import ForkliftDrawing

    plant = ComponentInfo(
        name="plant", model_name="ForkliftPlant", period_ns=PLANT_PERIOD_NS,
        input_names=("drive_voltage",), output_names=PLANT_OUTPUTS,
        units={"drive_voltage": "V", "x": "m", "y": "m", "yaw": "rad", "v": "m/s", "fork_height": "m"},
        parameters={"wheelbase": 1.7, "configuration": "counterbalance"},
    )
    controller = ComponentInfo(
        name="speed_pid", model_name="PID", period_ns=CONTROLLER_PERIOD_NS,
        input_names=("ref", "meas"), output_names=controller_outputs, units={"ref": "m/s", "meas": "m/s", "u": ""},
        parameters={"kp": 2.0},
    )
    return RunInfo(
        system_name="forklift", components=(plant, controller), base_tick_ns=PLANT_PERIOD_NS,
        stop_time_ns=2_000_000_000, metadata={"scenario": "straight", "seed": "7", "git_commit": "abc123"},
        attachments={"system.toml": SYSTEM_TOML}, scene={"path": path, "pallet": pallet}, pose_component="plant",
        drawing=ForkliftDrawing(),
    )


def plant_outputs(t_ns: int) -> list[float]:
    t = t_ns / 1e9
    return [t, 0.5 * t * t, 0.1 * t, 1.0 + t, 0.1 + 0.2 * t]


def controller_values(t_ns: int) -> tuple[list[float], list[float]]:
    t = t_ns / 1e9
    return [1.0, t / 3.0], [math.sin(t)]


def drive(recorder: McapRecorder, run: RunInfo, ticks: int, event_at: int | None = None) -> None:
    """Step like the master: 10 kHz plant and 100 Hz controller, calling only subscribed steps."""
    subscriptions = recorder.subscriptions(run)
    recorder.start(run)
    for tick in range(1, ticks + 1):
        t_ns = tick * PLANT_PERIOD_NS
        if tick % 100 == 0 and 1 in subscriptions and (tick // 100) % subscriptions[1] == 0:
            recorder.on_step(1, t_ns, *controller_values(t_ns))
        if tick % subscriptions[0] == 0:
            recorder.on_step(0, t_ns, [12.0], plant_outputs(t_ns))
        if tick == event_at:
            recorder.on_event(t_ns, "error", "plant", "tip-over")


# --- the typed run: one component with an output of every FMI type ------------------------------------
P = TypeVar("P", str, PathLike[str])
PERIOD_NS = 10_000_000
TYPES = {"level": "Real", "count": "Integer", "mode": "Enumeration", "on": "Boolean", "label": "String"}


def switch_values(t_ns: int) -> list[Any]:
    """level, count, mode, on, label at t: a ramp, a counter, a switch every 0.5 s, a toggle, text."""
    k = t_ns / PERIOD_NS
    return [0.01 * k, int(k // 10), 1 + int(k // 50) % 2, k % 20 < 10, f"phase {int(k // 50)}"]


def write_typed(path: P, steps: int = 200, period_ns: int = PERIOD_NS,
                change: Callable[[int, list[Any]], list[Any]] | None = None, finish: str | None = "ok",
                alive: list[McapRecorder] | None = None, chunk_size: int = 1 << 12,
                writer_factory: Any = None) -> P:
    """A typed trace; finish=None leaves it unfinished, with the recorder kept in `alive` (its writer
    would finish the file when collected)."""
    info = ComponentInfo("switch", "Switch", period_ns, ("cmd",), tuple(TYPES), {"level": "m"},
                         {"cmd": "Real", **TYPES})
    run = RunInfo("typed", (info,), period_ns, steps * period_ns)
    recorder = McapRecorder(path, record_period_ns=period_ns, chunk_size=chunk_size, writer_factory=writer_factory)
    recorder.subscriptions(run)
    recorder.start(run)
    for step in range(1, steps + 1):
        values = switch_values(step * period_ns)
        recorder.on_step(0, step * period_ns, [0.5], change(step, values) if change else values)
    if finish:
        recorder.finish(finish)
    elif alive is not None:
        alive.append(recorder)
    return path


# --- a process that dies while writing -----------------------------------------------------------------
def in_a_dying_child(work: Callable[[], object], *, kill: bool = False, timeout_s: float = 60.0) -> int:
    """Run `work` in a forked child that then ends without any clean-up, as a killed run's process does:
    os._exit (or, with `kill`, its own SIGKILL); returns its exit code (-9 when killed). A fork, not a
    new interpreter: the child has the modules already (a new one spent ~0.3 CPU-s importing the
    recorder, measured). Not for the Foxglove SDK's writer: a process that ran the SDK's live server
    holds SDK threads, whose locks a fork may copy held."""
    pid = os.fork()
    if pid == 0:  # the child: it never returns into pytest
        code = 0
        try:
            work()
            if kill:
                os.kill(os.getpid(), signal.SIGKILL)
        except BaseException:
            traceback.print_exc()
            code = 1
        os._exit(code)
    deadline = time.monotonic() + timeout_s
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise TimeoutError(f"the writing child {pid} did not end within {timeout_s} s")
        time.sleep(0.002)
