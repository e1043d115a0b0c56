"""The panels a reviewer reads a cascade run with: one declaration for the Foxglove layout and the plot preset.

`cascade_panels()` lists the time plots of the default cascade (tracking errors, steer angle
against its reference and its limits, speed, each current loop's current and voltage, fork
height, tip margin). `foxglove_layout()` turns them, with a 3D panel that follows the truck and
a log panel on /events, into the JSON that Foxglove's "Import layout" accepts; `trace plot
--preset cascade` draws the same panels with matplotlib (`cascade_preset`, trace/plots.py).

Foxglove's layout format: "configById" maps panel ids "<Type>!<name>" to each panel's settings,
and "layout" is a binary tree of splits {"direction": "row" | "column", "first", "second",
"splitPercentage"} whose leaves are panel ids. A Plot series names a message path, the topic
then the field: "/signals/plant.steer_angle" is field steer_angle of the JSON messages on
/signals/plant (recorder.McapRecorder writes one field per variable). Series are drawn against
the log time, which in our traces is the simulation time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping

from forklift_cosim.orchestration.engine.foxglove import MAP_FRAME, TRUCK_FRAME
from forklift_cosim.orchestration.engine.recorder import (EVENTS_TOPIC, SCENE_TOPIC, STATIC_SCENE_TOPIC,
                                                          TF_TOPIC)
from forklift_cosim.orchestration.trace.plots import PlotPanel, Series
from forklift_cosim.orchestration.trace.reader import Trace

CURRENT_LOOP_MODEL = "CurrentLoop"
DEFAULT_CURRENT_LOOPS = ("steer_current", "drive_current")  # the default cascade's current loops
STEER_LIMIT_PARAMETER = "plant.steer_angle_max"

_COLORS = ("#4e98e2", "#f5774d", "#7fc97f", "#a27bd8", "#e8c547")


def current_loops(models: Mapping[str, str] | None) -> tuple[str, ...]:
    """The current-loop components among {component: model name}, or the default cascade's two."""
    if models is None:
        return DEFAULT_CURRENT_LOOPS
    return tuple(name for name, model in models.items() if model == CURRENT_LOOP_MODEL)


def steer_limit(parameters: Mapping[str, object] | None = None) -> float:
    """plant.steer_angle_max [rad] from a trace's "parameters" metadata, else the plant's default."""
    if parameters and STEER_LIMIT_PARAMETER in parameters:
        return float(str(parameters[STEER_LIMIT_PARAMETER]))  # metadata values are strings
    from forklift_cosim.plant.params import PlantParams

    return PlantParams().steer_angle_max


def cascade_panels(parameters: Mapping[str, object] | None = None,
                   models: Mapping[str, str] | None = None) -> list[PlotPanel]:
    """The default cascade's time plots, in reading order (outer loop first).

    parameters: a trace's "parameters" metadata ("component.parameter" -> value) for the limits;
    models: {component: model name} of the trace, to find every current loop.
    """
    limit = steer_limit(parameters)
    panels = [
        PlotPanel("lateral_error", "lateral error e_y [m]", (Series("tracker.lateral_error", "e_y"),)),
        PlotPanel("heading_error", "heading error e_θ [rad]", (Series("tracker.heading_error", "e_θ"),)),
        PlotPanel("steer", "steer angle [rad]", (
            Series("plant.steer_angle", "steer angle"),
            Series("tracker.steer_ref", "steer_ref", reference=True),
        ), limits=limit, limits_label=f"±steer_angle_max ({limit:g} rad)"),
        PlotPanel("speed", "speed [m/s]", (
            Series("plant.v", "v"),
            Series("tracker.speed_ref", "speed_ref", reference=True),
        )),
    ]
    for loop in current_loops(models):
        panels.append(PlotPanel(f"{loop}_current", f"{loop}: current [A]", (
            Series(f"{loop}.i_meas", "i"),
            Series(f"{loop}.i_ref", "i_ref", reference=True),
        )))
        panels.append(PlotPanel(f"{loop}_voltage", f"{loop}: voltage [V]", (
            Series(f"{loop}.voltage", "voltage"),
            Series(f"{loop}.v_bus", "v_bus (limit)", reference=True),
        )))
    panels += [
        PlotPanel("fork", "fork height [m]", (
            Series("plant.fork_height", "fork height"),
            Series("fork.height_ref", "height_ref", reference=True),
        )),
        PlotPanel("tip_margin", "tip margin [1] (0 = tipping)", (Series("plant.tip_margin", "tip margin"),)),
    ]
    return panels


# --- Foxglove -------------------------------------------------------------------------------
def _plot_config(panel: PlotPanel) -> dict:
    config = {
        "foxglovePanelTitle": panel.title,
        "paths": [
            {"value": series.message_path, "label": series.label, "enabled": True,
             "timestampMethod": "receiveTime", "color": _COLORS[index % len(_COLORS)],
             "lineSize": 1.0 if series.reference else 1.5}
            for index, series in enumerate(panel.series)
        ],
        "showLegend": True,
        "legendDisplay": "floating",
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
    }
    if panel.limits is not None:
        # The y axis spans the limits: Foxglove's Plot draws no constant lines, and it widens the
        # axis only when the data leave it, so the frame's edges are ±limit.
        config["minYValue"] = -panel.limits
        config["maxYValue"] = panel.limits
        config["foxglovePanelTitle"] = f"{panel.title}, axis = {panel.limits_label}"
    return config


def _three_d_config() -> dict:
    return {
        "foxglovePanelTitle": "truck, path and pallet",
        "followTf": TRUCK_FRAME,
        "followMode": "follow-position",
        "fixedFrame": MAP_FRAME,
        "scene": {},
        "transforms": {},
        "topics": {topic: {"visible": True} for topic in (SCENE_TOPIC, STATIC_SCENE_TOPIC)},
        "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": MAP_FRAME, "size": 40,
                            "divisions": 40, "lineWidth": 1, "color": "#248eff66", "position": [0, 0, 0],
                            "rotation": [0, 0, 0], "order": 1}},
        "cameraState": {"perspective": True, "distance": 14, "phi": 55, "thetaOffset": 45,
                        "target": [0, 0, 0], "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
                        "fovy": 45, "near": 0.5, "far": 5000},
    }


def _log_config() -> dict:
    return {"foxglovePanelTitle": "events", "topicToRender": EVENTS_TOPIC, "searchTerms": [], "minLogLevel": 1}


def _stack(ids: list[str], direction: str = "column") -> str | dict:
    """Equal shares: a, b, c -> {a, {b, c}} with a taking 1/3."""
    if len(ids) == 1:
        return ids[0]
    return {"direction": direction, "first": ids[0], "second": _stack(ids[1:], direction),
            "splitPercentage": round(100.0 / len(ids), 3)}


def foxglove_layout(parameters: Mapping[str, object] | None = None,
                    models: Mapping[str, str] | None = None) -> dict:
    """The layout: 3D view over the event log on the left, the cascade's plots in two columns."""
    plots = cascade_panels(parameters, models)
    config_by_id: dict[str, dict] = {"3D!truck": _three_d_config(), "RosOut!events": _log_config()}
    plot_ids = []
    for panel in plots:
        plot_ids.append(f"Plot!{panel.key}")
        config_by_id[plot_ids[-1]] = _plot_config(panel)
    half = (len(plot_ids) + 1) // 2
    layout = {
        "direction": "row",
        "first": {"direction": "column", "first": "3D!truck", "second": "RosOut!events", "splitPercentage": 70},
        "second": {"direction": "row", "first": _stack(plot_ids[:half]), "second": _stack(plot_ids[half:]),
                   "splitPercentage": 50},
        "splitPercentage": 38,
    }
    return {
        "configById": config_by_id,
        "globalVariables": {},
        "userNodes": {},
        "linkedGlobalVariables": [],
        "playbackConfig": {"speed": 1},
        "layout": layout,
    }


def layout_leaves(node: str | dict) -> list[str]:
    """The panel ids of a layout tree, left to right."""
    if isinstance(node, str):
        return [node]
    return layout_leaves(node["first"]) + layout_leaves(node["second"])


def layout_references(layout: dict) -> dict[str, set[str]]:
    """Every topic the layout names -> the message fields it reads there (empty: the topic itself)."""
    references: dict[str, set[str]] = {}
    for panel_id, config in layout["configById"].items():
        kind = panel_id.partition("!")[0]
        if kind == "Plot":
            for path in config["paths"]:
                topic, _, field = path["value"].rpartition(".")
                references.setdefault(topic, set()).add(field)
        elif kind == "3D":
            for topic in config["topics"]:
                references.setdefault(topic, set())
            references.setdefault(TF_TOPIC, set())  # followTf needs the truck's transform
        elif kind == "RosOut":
            references.setdefault(config["topicToRender"], set())
    return references


def trace_models(trace: Trace) -> dict[str, str] | None:
    """{component: model name} of a trace's /signals channels, or None when they do not say."""
    models = {c["metadata"]["component"]: c["metadata"].get("model_name", "")
              for c in trace.info()["channels"] if "component" in c["metadata"]}
    return models or None


def trace_layout(trace: Trace) -> dict:
    """The layout for one trace: its limits and its current loops."""
    return foxglove_layout(trace.metadata().get("parameters"), trace_models(trace))


def write_layout(path: str | Path, layout: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(layout if layout is not None else foxglove_layout(), indent=2, ensure_ascii=False) + "\n")
    return path


def cascade_preset(trace: Trace) -> list[PlotPanel]:
    """`trace plot --preset cascade`: the layout's plots with the series the trace has."""
    available = {f"{c}.{v}" for c in trace.components() for v in trace.variables(c)[1:]}
    panels = []
    for panel in cascade_panels(trace.metadata().get("parameters"), trace_models(trace)):
        series = tuple(s for s in panel.series if s.signal in available)
        if series:
            panels.append(PlotPanel(panel.key, panel.title, series, panel.limits, panel.limits_label))
    return panels


PLOT_PRESETS = {"cascade": cascade_preset}  # trace/plots.py draws them next to the x-y track
