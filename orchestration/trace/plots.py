"""`trace plot`: named presets, one preset per component, signals picked by name or by glob pattern.

- named presets that an application brings, such as the forklift's `cascade` (forklift/layout.py:
  the panels of its Foxglove layout), drawn next to the x-y track over the path and the pallet
  (what the layout's 3D panel shows from above);
- a component's name (e.g. `plant`, `steer_current`): each of its recorded variables on its own axis;
- `--signals` patterns (fnmatch globs on "component.variable", e.g. `plant.*current`).

Every time axis marks the warnings (orange) and errors (red) of /events. A failed, interrupted or
unfinished trace is drawn up to its last message, with the end marked and the first error's text
in the title. The image format follows the output's suffix (.png, .svg, .pdf).
"""

from __future__ import annotations

import fnmatch
import math
from pathlib import Path
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from forklift_cosim.orchestration.engine.recorder import SIGNALS_TOPIC_PREFIX, STATIC_SCENE_TOPIC
from forklift_cosim.orchestration.trace.reader import Trace, TraceError

IMAGE_SUFFIXES = (".png", ".svg", ".pdf")
Preset = Callable[[Trace], "list[PlotPanel]"]  # the panels it draws from a trace (those it has)


@dataclass(frozen=True)
class Series:
    """One curve: the signal "component.variable" and its legend label; reference curves are dashed."""

    signal: str
    label: str
    reference: bool = False

    @property
    def component(self) -> str:
        return self.signal.partition(".")[0]

    @property
    def variable(self) -> str:
        return self.signal.partition(".")[2]

    @property
    def message_path(self) -> str:
        """Foxglove's message path: the topic, then the field."""
        return f"{SIGNALS_TOPIC_PREFIX}{self.component}.{self.variable}"


@dataclass(frozen=True)
class PlotPanel:
    """A time plot; `limits` is the symmetric bound ±value drawn with it (None: none)."""

    key: str
    title: str
    series: tuple[Series, ...]
    limits: float | None = None
    limits_label: str = ""


def presets(trace: Trace, named: Mapping[str, Preset] | None = None) -> list[str]:
    """The named presets (an application's, e.g. the forklift's `cascade`), then one per component."""
    return [*(named or {}), *trace.components()]


def _all_signals(trace: Trace) -> list[str]:
    return [f"{c}.{v}" for c in trace.components() for v in trace.variables(c)[1:]]


def match_signals(trace: Trace, patterns: Sequence[str]) -> list[str]:
    """The trace's signals matching any pattern, in trace order; a pattern matching none is an error."""
    available = _all_signals(trace)
    chosen: list[str] = []
    for pattern in patterns:
        matches = fnmatch.filter(available, pattern)
        if not matches:
            raise TraceError(f"{trace.path}: --signals '{pattern}' matches no signal; the trace has "
                             f"{', '.join(available[:40])}{' ...' if len(available) > 40 else ''}")
        chosen += [signal for signal in matches if signal not in chosen]
    return chosen


def preset_panels(trace: Trace, preset: str, named: Mapping[str, Preset] | None = None) -> list[PlotPanel]:
    """The panels of a named preset (keeping the series the trace has) or of a component."""
    named = named or {}
    if preset in named:
        panels = named[preset](trace)
        if not panels:
            raise TraceError(f"{trace.path}: preset '{preset}' finds none of its signals; "
                             f"try --preset <component> or --signals")
        return panels
    if preset not in trace.components():
        raise TraceError(f"{trace.path}: unknown preset '{preset}'; presets: {', '.join(presets(trace, named))}")
    return signal_panels(trace, [f"{preset}.{v}" for v in trace.variables(preset)[1:]])


def signal_panels(trace: Trace, signals: Sequence[str]) -> list[PlotPanel]:
    panels = []
    for signal in signals:
        component, _, variable = signal.partition(".")
        unit = trace.units(component).get(variable, "")
        panels.append(PlotPanel(signal, signal + (f" [{unit}]" if unit else ""), (Series(signal, variable),)))
    return panels


def _pallet_outline(trace: Trace) -> list[tuple[float, float]] | None:
    """Corners of the pallet's footprint from /scene/static, or None."""
    import orjson

    for _, message in trace.messages([STATIC_SCENE_TOPIC]):
        for entity in orjson.loads(message.data).get("entities", []):
            if entity.get("id") == "pallet" and entity.get("cubes"):
                cube = entity["cubes"][0]  # the bottom deck spans the footprint
                x, y = cube["pose"]["position"]["x"], cube["pose"]["position"]["y"]
                q = cube["pose"]["orientation"]
                yaw = 2.0 * math.atan2(q["z"], q["w"])
                half_depth, half_width = 0.5 * cube["size"]["x"], 0.5 * cube["size"]["y"]
                c, s = math.cos(yaw), math.sin(yaw)
                corners = [(dx, dy) for dx, dy in ((1, 1), (-1, 1), (-1, -1), (1, -1), (1, 1))]
                return [(x + c * dx * half_depth - s * dy * half_width, y + s * dx * half_depth + c * dy * half_width)
                        for dx, dy in corners]
    return None


def plot_path(trace_path: Path, out: str | Path | None = None) -> Path:
    """Where plot() writes: `out` (with .png added when it has no suffix) or the trace's name as .png."""
    if not out:
        return Path(trace_path).with_suffix(".png")
    out = Path(out)
    if not out.suffix:
        return out.with_name(out.name + ".png")
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        raise TraceError(f"--out {out}: the image format comes from the suffix, one of {', '.join(IMAGE_SUFFIXES)}, "
                         f"not '{out.suffix}'")
    return out


def plot_panels(trace: Trace, panels: Sequence[PlotPanel], out: str | Path, *, track: bool = False) -> Path:
    """Draw `panels` (one time axis each, shared t) into `out`; `track` adds the x-y view on the left."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        raise TraceError(f"--out {out}: the image format comes from the suffix, one of {', '.join(IMAGE_SUFFIXES)}")
    components = sorted({s.component for p in panels for s in p.series} | ({"plant"} if track else set()))
    components = [c for c in components if c in trace.components()]
    data = trace.all_signals(components)
    track = track and "plant" in data and {"x", "y"} <= set(data["plant"])
    info = trace.info()
    status = info["status"]
    events = trace.events()
    notable = [e for e in events if e["level"] not in ("info", "debug")]
    errors = [e for e in notable if e["level"] in ("error", "fatal")]

    rows = max(1, len(panels))
    figure = plt.figure(figsize=(14 if track else 9.5, max(3.5, 1.7 * rows)), constrained_layout=True)
    grid = figure.add_gridspec(rows, 2 if track else 1, width_ratios=[1, 1.5] if track else [1])
    if track:
        axes_xy = figure.add_subplot(grid[:, 0])
        reference = trace.scene_path()
        if reference:
            axes_xy.plot(*zip(*reference), "--", color="0.3", lw=1, label="path")
        pallet = _pallet_outline(trace)
        if pallet:
            axes_xy.fill(*zip(*pallet), color="#9e7340", alpha=0.6, label="pallet")
        axes_xy.plot(data["plant"]["x"], data["plant"]["y"], "C0", lw=1.6, label="front axle (driven)")
        if {"fork_tip_x", "fork_tip_y"} <= set(data["plant"]):
            axes_xy.plot(data["plant"]["fork_tip_x"], data["plant"]["fork_tip_y"], "C1", lw=0.8, alpha=0.7,
                         label="fork tip")
        if status not in ("ok",) and len(data["plant"]["x"]):
            axes_xy.plot(data["plant"]["x"][-1], data["plant"]["y"][-1], "rx", ms=10, mew=2, label=f"end ({status})")
        axes_xy.set(xlabel="x [m]", ylabel="y [m]", title="track")
        axes_xy.set_aspect("equal", adjustable="datalim")
        axes_xy.legend(loc="best", fontsize=8)
    axes = None
    for row, panel in enumerate(panels):
        axes = figure.add_subplot(grid[row, -1], sharex=axes)
        if row < len(panels) - 1:  # one shared time axis: its tick labels under the lowest panel only
            axes.tick_params(labelbottom=False)
        for index, series in enumerate(panel.series):
            values = data[series.component]
            axes.plot(values["t"], values[series.variable], color=f"C{index}", lw=1.0 if series.reference else 1.3,
                      ls="--" if series.reference else "-", label=series.label)
        if panel.limits is not None:
            for bound in (-panel.limits, panel.limits):
                axes.axhline(bound, color="0.45", lw=0.9, ls="-.")
            axes.plot([], [], color="0.45", lw=0.9, ls="-.", label=panel.limits_label)
        axes.set_ylabel(panel.title, fontsize=8)
        axes.grid(True, alpha=0.3)
        if len(panel.series) > 1 or panel.limits is not None:
            axes.legend(loc="upper right", fontsize=7, ncol=3)
        for event in notable:
            axes.axvline(event["t"], color="red" if event in errors else "orange", lw=0.8, ls=":")
        if status != "ok":
            axes.axvline(info["end_s"], color="red", lw=1.6)
    if axes is not None:
        axes.set_xlabel("t [s]")
    system = info["metadata"].get("run", {}).get("system", "")
    title = f"{trace.path.name}: {system}, status {status}"
    if status != "ok":
        title += f", ends at t = {info['end_s']:.3f} s"
        if errors:
            title += f"\nerror at t = {errors[0]['t']:.3f} s: {errors[0]['source']}: {errors[0]['message']}"[:220]
    figure.suptitle(title, fontsize=10, color="black" if status == "ok" else "darkred")
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)
    return out


def plot(path: str | Path, preset: str | None = None, signals: Sequence[str] = (), patterns: Sequence[str] = (),
         out: str | Path | None = None,
         named: Mapping[str, Preset] | None = None) -> Path:
    """`trace plot`: a preset, explicit signals and/or glob patterns.

    named: the application's presets ({name: Preset}); with none of preset, signals, patterns,
    the first named preset that finds its signals, else the first component's first outputs.
    Named presets are drawn next to the x-y track when the trace has a plant with x and y.
    """
    trace = Trace(path)
    if not trace.components():
        raise TraceError(f"{trace.path}: no signals recorded")
    out = plot_path(trace.path, out)  # .png added when out has no suffix; a bad suffix is refused
    named = dict(named or {})
    panels: list[PlotPanel] = []
    if preset:
        panels += preset_panels(trace, preset, named)
    chosen = list(signals)
    available = set(_all_signals(trace))
    for signal in chosen:
        component, dot, variable = signal.partition(".")
        if not (dot and component and variable):
            raise TraceError(f"signal '{signal}' must be written component.variable, e.g. plant.v")
        if signal not in available:
            if component not in trace.components():
                raise TraceError(f"{trace.path}: no component '{component}'; recorded: {', '.join(trace.components())}")
            raise TraceError(f"{trace.path}: component '{component}' has no variable '{variable}'; "
                             f"it has {', '.join(trace.variables(component)[1:])}")
    if patterns:
        chosen += [s for s in match_signals(trace, patterns) if s not in chosen]
    panels += signal_panels(trace, chosen)
    track = preset in named
    if not panels:
        for name, make in named.items():
            panels, track = make(trace), True
            if panels:
                break
    if not panels:
        first = trace.components()[0]
        panels, track = signal_panels(trace, [f"{first}.{v}" for v in trace.variables(first)[1:7]]), False
    return plot_panels(trace, panels, out, track=track)
