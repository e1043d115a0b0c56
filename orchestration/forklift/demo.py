"""`forklift-cosim demo`: the default cascade drives a pallet approach, then lifts the pallet.

Writes trace.mcap, summary.png (the path against the driven track, and the errors over
time) and layout.json (the Foxglove layout to read the trace with), and prints a short summary.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Callable

from forklift_cosim.orchestration.engine.execution import RunOutcome

from forklift_cosim.orchestration.forklift.app import prepare_system, run_system
from forklift_cosim.orchestration.engine.system import NS_PER_S, EventSpec, SystemSpec

POCKET_HEIGHT = 0.05  # m: fork underside for an EPAL pocket (22 mm boards, 100 mm opening, 45 mm forks)
LIFT_HEIGHT = 0.30  # m: lift the pallet clear of the floor


def demo_system(tracker: str | None = None) -> SystemSpec:
    system = prepare_system("forklift", tracker=tracker)
    events = (
        EventSpec(int(0.5 * NS_PER_S), "override", "fork", "height_ref", POCKET_HEIGHT, key="demo: align forks"),
        EventSpec(int(19 * NS_PER_S), "ramp", "fork", "height_ref", LIFT_HEIGHT, int(2 * NS_PER_S),
                  key="demo: lift the pallet"),
        EventSpec(int(19.5 * NS_PER_S), "override", "plant", "payload_mass", 800.0,
                  key="demo: pallet on the forks"),
    )
    return replace(system, events=system.events + events, stop_time_ns=24 * NS_PER_S)


def plot_summary(trace_path: Path, out_png: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from forklift_cosim.orchestration.trace.reader import Trace

    trace = Trace(trace_path)
    plant = trace.signals("plant")
    tracker = trace.signals("tracker")
    figure, (ax_xy, ax_err) = plt.subplots(1, 2, figsize=(13, 5.5))
    path = trace.scene_path()
    if path:
        ax_xy.plot([p[0] for p in path], [p[1] for p in path], "k--", lw=1, label="path")
    ax_xy.plot(plant["x"], plant["y"], "C0", lw=1.8, label="front axle (driven)")
    ax_xy.plot(plant["fork_tip_x"], plant["fork_tip_y"], "C1", lw=0.8, alpha=0.7, label="fork tip")
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.legend(loc="best")
    ax_xy.set_title("path and driven track")
    ax_err.plot(tracker["t"], 1000 * tracker["lateral_error"], label="lateral error [mm]")
    ax_err.plot(tracker["t"], 1000 * tracker["heading_error"], label="heading error [mrad]")
    ax_err.set_xlabel("t [s]")
    ax_err.grid(True, alpha=0.3)
    ax_speed = ax_err.twinx()
    ax_speed.plot(plant["t"], plant["v"], "C2", lw=0.8, label="speed [m/s]")
    ax_speed.plot(plant["t"], plant["fork_height"], "C3", lw=0.8, label="fork height [m]")
    ax_speed.set_ylabel("speed [m/s], fork height [m]")
    lines = ax_err.get_legend_handles_labels()
    more = ax_speed.get_legend_handles_labels()
    ax_err.legend(lines[0] + more[0], lines[1] + more[1], loc="upper right", fontsize=8)
    ax_err.set_title("tracking errors")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png, dpi=110)
    plt.close(figure)


def run_demo(out_dir: Path, *, tracker: str | None = None, fmu_dir: Path | None = None,
             warn: Callable[[str], None] = print,
             summary: Callable[[RunOutcome, Path], None] = lambda result, trace: None) -> RunOutcome:
    """Run the demo into out_dir; `summary(result, trace)` reports the run before the plot is made."""
    out_dir.mkdir(parents=True, exist_ok=True)
    system = demo_system(tracker)
    trace = out_dir / "trace.mcap"
    print(f"demo: {system.name} cascade, pallet approach then lift; "
          f"{system.stop_time_ns / NS_PER_S:g} s simulated")
    result = run_system(system, trace_path=trace, fmu_dir=fmu_dir, progress=True, warn=warn)
    summary(result, trace)
    if trace.exists():
        plot_summary(trace, out_dir / "summary.png",
                     f"forklift-cosim demo: {result.status}, {result.real_time_factor:.1f}x real time")
        print(f"summary plot: {out_dir / 'summary.png'}")
        from forklift_cosim.orchestration.forklift.layout import trace_layout, write_layout
        from forklift_cosim.orchestration.trace.reader import Trace

        layout = write_layout(out_dir / "layout.json", trace_layout(Trace(trace)))
        print(f"Foxglove layout: {layout} (open the trace in Foxglove, then import this layout)")
    return result
