"""Foxglove message schemas and builders for the trace's /tf, /scene and /events channels.

The JSON schemas below reproduce Foxglove's published ones (foxglove.FrameTransform,
foxglove.SceneUpdate, foxglove.Log) field for field; a unit test checks that they equal the
published files in tests/data/foxglove/ once descriptions are removed. Foxglove recognises the
messages by schema name; the schema text lets other tools decode them.

The builders return plain dicts (serialised with orjson by the recorder) that fill every
field the published schemas require. Lengths in m, angles in rad, times in integer ns.

The scene: the engine draws the reference path and extra lines in the fixed frame `map` and
poses the body frame `base_link` (x forward, y left, z up, at the pose component's pose point);
what else is drawn (the truck, the pallet) is the application's, through observer.SceneDrawing.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

MAP_FRAME = "map"
TRUCK_FRAME = "base_link"

# ---------------------------------------------------------------------------------------------
# JSON schemas
# ---------------------------------------------------------------------------------------------

_NUMBER = {"type": "number"}
_STRING = {"type": "string"}
_BOOLEAN = {"type": "boolean"}
_INDEX = {"type": "integer", "minimum": 0}
_NSEC = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
# Published time types require neither field; we always write both.
_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": _NSEC}}
_DURATION = {"type": "object", "title": "duration", "properties": {"sec": {"type": "integer"}, "nsec": _NSEC}}


def _record(title: str, description: str, **properties: dict) -> dict:
    """An object schema in Foxglove's style: every field is required."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


def _enum(title: str, description: str, names: Sequence[str]) -> dict:
    return {"title": title, "description": description,
            "oneOf": [{"title": name, "const": value} for value, name in enumerate(names)]}


_VECTOR3 = _record("foxglove.Vector3", "A vector in 3D space", x=_NUMBER, y=_NUMBER, z=_NUMBER)
_POINT3 = _record("foxglove.Point3", "A point in 3D space", x=_NUMBER, y=_NUMBER, z=_NUMBER)
_QUATERNION = _record("foxglove.Quaternion", "A quaternion (x, y, z, w)", x=_NUMBER, y=_NUMBER, z=_NUMBER, w=_NUMBER)
_POSE = _record("foxglove.Pose", "A position and orientation", position=_VECTOR3, orientation=_QUATERNION)
_COLOR = _record("foxglove.Color", "An RGBA color, each channel in [0, 1]", r=_NUMBER, g=_NUMBER, b=_NUMBER, a=_NUMBER)

LINE_TYPES = ("LINE_STRIP", "LINE_LOOP", "LINE_LIST")
LOG_LEVELS = ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL")
DELETION_TYPES = ("MATCHING_ID", "ALL")

FRAME_TRANSFORM_SCHEMA = _record(
    "foxglove.FrameTransform", "A transform between two reference frames in 3D space",
    timestamp=_TIME, parent_frame_id=_STRING, child_frame_id=_STRING,
    translation=_VECTOR3, rotation=_QUATERNION,
)

LOG_SCHEMA = _record(
    "foxglove.Log", "A log message",
    timestamp=_TIME, level=_enum("foxglove.LogLevel", "Log level", LOG_LEVELS),
    message=_STRING, name=_STRING, file=_STRING, line=_INDEX,
)

_SCENE_ENTITY = _record(
    "foxglove.SceneEntity", "A visual element in a 3D scene, made of primitives sharing one frame",
    timestamp=_TIME, frame_id=_STRING, id=_STRING, lifetime=_DURATION, frame_locked=_BOOLEAN,
    metadata=_array(_record("foxglove.KeyValuePair", "A key with its value", key=_STRING, value=_STRING)),
    arrows=_array(_record(
        "foxglove.ArrowPrimitive", "An arrow", pose=_POSE, shaft_length=_NUMBER, shaft_diameter=_NUMBER,
        head_length=_NUMBER, head_diameter=_NUMBER, color=_COLOR)),
    cubes=_array(_record("foxglove.CubePrimitive", "A cube or rectangular prism", pose=_POSE, size=_VECTOR3, color=_COLOR)),
    spheres=_array(_record("foxglove.SpherePrimitive", "A sphere or ellipsoid", pose=_POSE, size=_VECTOR3, color=_COLOR)),
    cylinders=_array(_record(
        "foxglove.CylinderPrimitive", "A cylinder, cone or truncated cone", pose=_POSE, size=_VECTOR3,
        bottom_scale=_NUMBER, top_scale=_NUMBER, color=_COLOR)),
    lines=_array(_record(
        "foxglove.LinePrimitive", "A line strip, loop or list",
        type=_enum("foxglove.LineType", "How the points are connected", LINE_TYPES),
        pose=_POSE, thickness=_NUMBER, scale_invariant=_BOOLEAN, points=_array(_POINT3), color=_COLOR,
        colors=_array(_COLOR), indices=_array(_INDEX))),
    triangles=_array(_record(
        "foxglove.TriangleListPrimitive", "A set of triangles", pose=_POSE, points=_array(_POINT3),
        color=_COLOR, colors=_array(_COLOR), indices=_array(_INDEX))),
    texts=_array(_record(
        "foxglove.TextPrimitive", "A text label", pose=_POSE, billboard=_BOOLEAN, font_size=_NUMBER,
        scale_invariant=_BOOLEAN, color=_COLOR, text=_STRING)),
    models=_array(_record(
        "foxglove.ModelPrimitive", "A 3D model from a URL or embedded data", pose=_POSE, scale=_VECTOR3,
        color=_COLOR, override_color=_BOOLEAN, url=_STRING, media_type=_STRING,
        data={"type": "string", "contentEncoding": "base64"})),
)

SCENE_UPDATE_SCHEMA = _record(
    "foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene",
    deletions=_array(_record(
        "foxglove.SceneEntityDeletion", "Command to remove previously published entities",
        timestamp=_TIME, type=_enum("foxglove.SceneEntityDeletionType", "Type of deletion", DELETION_TYPES),
        id=_STRING)),
    entities=_array(_SCENE_ENTITY),
)

SCHEMAS = {schema["title"]: schema for schema in (FRAME_TRANSFORM_SCHEMA, SCENE_UPDATE_SCHEMA, LOG_SCHEMA)}

# ---------------------------------------------------------------------------------------------
# Message builders
# ---------------------------------------------------------------------------------------------

Color = tuple[float, float, float, float]


def timestamp(t_ns: int) -> dict:
    """Foxglove time {sec, nsec} of a non-negative simulation time [ns]."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def yaw_quaternion(yaw: float) -> dict:
    """Rotation by `yaw` [rad] about +z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw), "w": math.cos(0.5 * yaw)}


def pose(x: float, y: float, z: float, yaw: float = 0.0) -> dict:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": yaw_quaternion(yaw)}


def color(rgba: Color) -> dict:
    r, g, b, a = rgba
    return {"r": r, "g": g, "b": b, "a": a}


def frame_transform(t_ns: int, parent: str, child: str, x: float, y: float, yaw: float) -> dict:
    """foxglove.FrameTransform placing `child` at (x, y) [m], heading `yaw` [rad], in `parent`."""
    return {
        "timestamp": timestamp(t_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {"x": x, "y": y, "z": 0.0},
        "rotation": yaw_quaternion(yaw),
    }


def log(t_ns: int, level: str, name: str, message: str) -> dict:
    """foxglove.Log; `level` is a LOG_LEVELS name in any case, e.g. "warning"."""
    return {
        "timestamp": timestamp(t_ns),
        "level": LOG_LEVELS.index(level.upper()),
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    }


def cube(center_pose: dict, size: tuple[float, float, float], rgba: Color) -> dict:
    """foxglove.CubePrimitive of `size` (x, y, z) [m] centred on `center_pose`."""
    return {"pose": center_pose, "size": {"x": size[0], "y": size[1], "z": size[2]}, "color": color(rgba)}


def line_strip(points: Iterable[Sequence[float]], rgba: Color, thickness: float, z: float = 0.0) -> dict:
    """foxglove.LinePrimitive through `points` ([x, y] or [x, y, z], m); 2D points are raised to `z`."""
    return {
        "type": LINE_TYPES.index("LINE_STRIP"),
        "pose": pose(0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": False,
        "points": [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2]) if len(p) > 2 else z} for p in points],
        "color": color(rgba),
        "colors": [],
        "indices": [],
    }


def entity(t_ns: int, frame_id: str, entity_id: str, *, cubes: Sequence[dict] = (), lines: Sequence[dict] = (),
           frame_locked: bool = False) -> dict:
    """foxglove.SceneEntity that stays until replaced (zero lifetime)."""
    return {
        "timestamp": timestamp(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [],
        "cubes": list(cubes),
        "spheres": [],
        "cylinders": [],
        "lines": list(lines),
        "triangles": [],
        "texts": [],
        "models": [],
    }


def scene_update(entities: Sequence[dict]) -> dict:
    return {"deletions": [], "entities": list(entities)}


# ---------------------------------------------------------------------------------------------
# The scene: what the engine draws (the application's hook is observer.SceneDrawing)
# ---------------------------------------------------------------------------------------------

PATH_COLOR: Color = (0.1, 0.8, 0.9, 1.0)
LINE_COLOR: Color = (0.9, 0.2, 0.8, 1.0)

def path_entity(t_ns: int, points: Sequence[Sequence[float]]) -> dict:
    """The reference path as a line strip on the floor of the map frame."""
    return entity(t_ns, MAP_FRAME, "path", lines=[line_strip(points, PATH_COLOR, thickness=0.05, z=0.01)])


def line_entity(t_ns: int, name: str, points: Sequence[Sequence[float]]) -> dict:
    """An extra line in the map frame, e.g. a tracker's predicted trajectory; id "line/<name>"."""
    return entity(t_ns, MAP_FRAME, f"line/{name}", lines=[line_strip(points, LINE_COLOR, thickness=0.03, z=0.02)])
