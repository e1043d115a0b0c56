"""What the path trackers (PathLQR, PathMPPI, PathPID, PathMPC) share: the contract inputs and
outputs, the parameter table derived from each tracker's settings dataclass (declared once, in
controllers/tracker_settings.py), and a path_geometry output the orchestrator draws in the trace's
3D view."""

from __future__ import annotations

import json
import math
from abc import abstractmethod
from operator import attrgetter
from types import SimpleNamespace
from typing import Any, ClassVar, Sequence, TypeVar

from pythonfmu.variables import Boolean, Real

from forklift_cosim.controllers.path import Path
from forklift_cosim.controllers.tracker_settings import PathTracker, setting_fields, settings_from_values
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


def setting_parameters(settings_cls: type) -> tuple[Var, ...]:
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


def settings_from_parameters(settings_cls: type[SettingsT], params: SimpleNamespace) -> SettingsT:
    """The tracker's settings from the FMU's parameter values (the inverse of setting_parameters)."""
    return settings_from_values(settings_cls, vars(params))


SettingsT = TypeVar("SettingsT")

PATH_POINTS_MAX = 400  # decimation of the path drawn in the trace
PALLET = {"width": 0.8, "depth": 1.2, "height": 0.144, "pocket_height": 0.1, "pocket_bottom": 0.022}  # EPAL


# Outputs that more than one tracker has, declared once: each tracker lists the ones it has by name
# (diagnostics()) after the contract outputs. Its law's output has a field of each name.
DIAGNOSTICS: dict[str, Var] = {var.name: var for var in (
    real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
    real("steer_ff", OUTPUT, 0.0, "rad", "curvature feedforward at the truck"),
    real("integral", OUTPUT, 0.0, "m.s", "LQI integral of e_y"),
    real("gain_speed", OUTPUT, 0.0, "m/s", "speed the gains (PathMPC: the model of the first step) were "
         "scheduled at"),
)}


def diagnostics(*names: str) -> tuple[Var, ...]:
    """The shared output rows of these names (DIAGNOSTICS), in this order."""
    return tuple(DIAGNOSTICS[name] for name in names)


class TrackerFmu(FmuBase):
    """Base of the tracker FMUs: builds the law (a controllers.tracker_settings.PathTracker), steps
    it, publishes the path geometry. The law's state is saved by FmuBase's default (self.law).

    Every output but path_geometry and own_outputs is the field of the same name of the law's step
    result (a NamedTuple): the Reals in the table's order, the others set as they change."""

    own_outputs: ClassVar[tuple[str, ...]] = ()  # outputs the FMU class sets itself (beside path_geometry)
    law: PathTracker  # made by initialize()

    @abstractmethod
    def make_tracker(self, params: SimpleNamespace) -> PathTracker:
        """The tracking law for these parameters."""

    def law_output(self, out: Any) -> Any:
        """The law's step result as the outputs take it (default: as it is)."""
        return out

    def initialize(self, params: SimpleNamespace) -> None:
        self.law = self.make_tracker(params)
        self.set_value("path_geometry", json.dumps(path_geometry(self.law.path)))
        own = {"path_geometry", *self.own_outputs}
        self._reals = attrgetter(*self._output_names)
        self._others = tuple((var.name, var.fmi_type is Boolean) for var in self.table
                             if var.causality == OUTPUT and var.fmi_type is not Real and var.name not in own)

    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        x, y, yaw, v, steer_angle, payload_mass, fork_height = inputs
        out = self.law_output(self.law.step(x, y, yaw, v, steer_angle, payload_mass, h, fork_height))
        for name, boolean in self._others:
            value = getattr(out, name)
            self.set_value(name, bool(value) if boolean else value)
        return list(self._reals(out))


def path_geometry(path: Path) -> dict[str, Any]:
    """The path as a decimated polyline, and the pallet (centre of its footprint) if the path has one."""
    stride = max(1, math.ceil(len(path.x) / PATH_POINTS_MAX))
    points = [[round(float(x), 4), round(float(y), 4)] for x, y in zip(path.x[::stride], path.y[::stride])]
    points.append([round(float(path.x[-1]), 4), round(float(path.y[-1]), 4)])
    geometry: dict[str, Any] = {"path": points, "pallet": None}
    if path.pallet is not None:
        face_x, face_y, heading = path.pallet
        geometry["pallet"] = {
            "x": face_x + math.cos(heading) * PALLET["depth"] / 2,
            "y": face_y + math.sin(heading) * PALLET["depth"] / 2,
            "yaw": heading, **PALLET,
        }
    return geometry
