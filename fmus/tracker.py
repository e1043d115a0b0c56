"""What the path trackers (PathLQR, PathMPPI, PathPID, PathMPC) share: the contract inputs and
outputs, the parameter table derived from each tracker's settings dataclass (declared once, in
controllers/tracker_settings.py), and a path_geometry output the orchestrator draws in the trace's
3D view."""

from __future__ import annotations

import json
import math
from abc import abstractmethod
from typing import Any

from forklift_cosim.controllers.tracker_settings import setting_fields, settings_from_values
from forklift_cosim.fmus.base import INPUT, OUTPUT, PARAMETER, FmuBase, Var, real

TRACKER_INPUTS = (
    real("x", INPUT, 0.0, "m", "front-axle centre, world x"),
    real("y", INPUT, 0.0, "m", "front-axle centre, world y"),
    real("yaw", INPUT, 0.0, "rad", "truck heading"),
    real("v", INPUT, 0.0, "m/s", "front-axle speed, negative in reverse"),
    real("steer_angle", INPUT, 0.0, "rad", "measured rear steer angle"),
    real("payload_mass", INPUT, 0.0, "kg", "mass on the forks (gain schedule, tip-over limit)"),
    # 0 = forks lowered: unconnected, the speed profile's tip limit is the empty-mast one.
    real("fork_height", INPUT, 0.0, "m", "fork height above the floor (the speed profile's tip-over limit)"),
)
TRACKER_OUTPUTS = (
    real("steer_ref", OUTPUT, 0.0, "rad", "steer angle reference for the steer loop"),
    real("speed_ref", OUTPUT, 0.0, "m/s", "speed reference for the speed loop (signed)"),
    real("lateral_error", OUTPUT, 0.0, "m", "e_y: front axle left of the path positive"),
    real("heading_error", OUTPUT, 0.0, "rad", "e_theta = yaw - path heading"),
    real("progress", OUTPUT, 0.0, "1", "arc length done / path length"),
    Var("done", OUTPUT, False, description="true once the end of the path is reached and the truck stopped"),
    Var("path_geometry", OUTPUT, "",
        description="JSON {path: [[x, y], ...], pallet: {...}} for viewers; constant after initialization"),
)


def setting_parameters(settings_cls) -> tuple[Var, ...]:
    """The FMU parameter rows of a tracker's settings dataclass, one per setting() field (nested ones
    included), in declaration order: name, start, unit, description and range from the field."""
    rows = []
    for f in setting_fields(settings_cls):
        meta = f.meta
        if isinstance(f.default, float):
            rows.append(real(f.name, PARAMETER, f.default, meta.unit, meta.description, min=meta.min, max=meta.max))
        elif meta.choices:  # a string with a fixed set of values: an Enumeration
            rows.append(Var(f.name, PARAMETER, f.default, description=meta.description, items=meta.choices))
        else:  # str, bool, int: FMI 2.0 gives them no unit
            rows.append(Var(f.name, PARAMETER, f.default, description=meta.description, min=meta.min, max=meta.max))
    return tuple(rows)


def settings_from_parameters(settings_cls, params):
    """The tracker's settings from the FMU's parameter values (the inverse of setting_parameters)."""
    return settings_from_values(settings_cls, vars(params))


PATH_POINTS_MAX = 400  # decimation of the path drawn in the trace
PALLET = {"width": 0.8, "depth": 1.2, "height": 0.144, "pocket_height": 0.1, "pocket_bottom": 0.022}  # EPAL


class TrackerFmu(FmuBase):
    """Base of the tracker FMUs: builds the law (a controllers.tracker_settings.PathTracker), steps
    it, publishes the path geometry. The law's state is saved by FmuBase's default (self.law)."""

    @abstractmethod
    def make_tracker(self, params):
        """The tracking law for these parameters."""

    def extra_outputs(self, out) -> list[float]:
        """Real outputs declared after the contract ones, from the law's step result."""
        return []

    def initialize(self, params):
        self.law = self.make_tracker(params)
        self.set_value("path_geometry", json.dumps(path_geometry(self.law.path)))

    def step(self, t, h, inputs):
        x, y, yaw, v, steer_angle, payload_mass, fork_height = inputs
        out = self.law.step(x, y, yaw, v, steer_angle, payload_mass, h, fork_height)
        self.set_value("done", bool(out.done))
        return [out.steer_ref, out.speed_ref, out.lateral_error, out.heading_error, out.progress,
                *self.extra_outputs(out)]


def path_geometry(path) -> dict:
    """The path as a decimated polyline, and the pallet (centre of its footprint) if the path has one."""
    stride = max(1, math.ceil(len(path.x) / PATH_POINTS_MAX))
    points = [[round(float(x), 4), round(float(y), 4)] for x, y in zip(path.x[::stride], path.y[::stride])]
    points.append([round(float(path.x[-1]), 4), round(float(path.y[-1]), 4)])
    geometry: dict[str, Any] = {"path": points, "pallet": None}
    if getattr(path, "pallet", None) is not None:
        face_x, face_y, heading = path.pallet
        geometry["pallet"] = {
            "x": face_x + math.cos(heading) * PALLET["depth"] / 2,
            "y": face_y + math.sin(heading) * PALLET["depth"] / 2,
            "yaw": heading, **PALLET,
        }
    return geometry
