"""Foxglove message schemas and builders for the trace's /tf, /scene and /events channels.

The JSON schemas below reproduce Foxglove's published ones (foxglove.FrameTransform,
foxglove.SceneUpdate, foxglove.Log) field for field; a unit test checks that they equal the
published files in tests/data/foxglove/ once descriptions are removed. Foxglove recognises the
messages by schema name; the schema text lets other tools decode them.

The builders return plain dicts (serialised with orjson by the recorder) that fill every
field the published schemas require. Lengths in m, angles in rad, times in integer ns.

The forklift drawing lives here too: the truck in its own frame `base_link` (x forward,
towards the forks; y left; z up; origin at the front-axle centre, the plant's pose point),
and the path, pallet and extra lines in the fixed frame `map`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

from forklift_cosim.plant.params import ParameterError, PlantParams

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
# The forklift scene
# ---------------------------------------------------------------------------------------------

TRUCK_COLOR: Color = (1.0, 0.72, 0.1, 1.0)
MAST_COLOR: Color = (0.35, 0.35, 0.38, 1.0)
FORK_COLOR: Color = (0.15, 0.15, 0.17, 1.0)
PATH_COLOR: Color = (0.1, 0.8, 0.9, 1.0)
PALLET_COLOR: Color = (0.62, 0.45, 0.25, 1.0)
LINE_COLOR: Color = (0.9, 0.2, 0.8, 1.0)

_DEFAULT_PLANT = PlantParams()


@dataclass(frozen=True)
class TruckShape:
    """Dimensions used to draw the truck [m]; the first four are plant parameters (PlantParams)."""

    wheelbase: float = _DEFAULT_PLANT.wheelbase
    track_front: float = _DEFAULT_PLANT.track_front
    fork_heel_x: float = _DEFAULT_PLANT.fork_heel_x  # plant convention: negative = ahead of the front axle
    fork_length: float = _DEFAULT_PLANT.fork_length
    fork_spread: float = 0.6  # centre to centre of the two forks
    rear_overhang: float = 0.45  # counterweight behind the steer axle
    mast_height: float = 2.2

    @classmethod
    def from_parameters(cls, parameters: dict[str, object]) -> "TruckShape":
        """Take the plant's geometry parameters where present, the defaults elsewhere."""
        names = ("wheelbase", "track_front", "fork_heel_x", "fork_length")
        return cls(**{name: float(parameters[name]) for name in names if name in parameters})


def truck_entity(t_ns: int, fork_height: float, shape: TruckShape) -> dict:
    """The truck in base_link: body, mast, carriage and two forks whose underside is at `fork_height` [m]."""
    heel = -shape.fork_heel_x  # base_link x points forwards, the plant's longitudinal axis backwards
    body_rear = -(shape.wheelbase + shape.rear_overhang)
    body_front = heel - 0.15
    body_width = shape.track_front + 0.15
    fork_size = (shape.fork_length, 0.12, 0.045)
    cubes = [
        cube(pose(0.5 * (body_front + body_rear), 0.0, 0.7), (body_front - body_rear, body_width, 1.1), TRUCK_COLOR),
        cube(pose(heel - 0.1, 0.0, 0.5 * shape.mast_height), (0.08, body_width - 0.2, shape.mast_height), MAST_COLOR),
        cube(pose(heel - 0.025, 0.0, fork_height + 0.25), (0.05, body_width - 0.1, 0.5), FORK_COLOR),
    ]
    for side in (-0.5, 0.5):
        center = pose(heel + 0.5 * shape.fork_length, side * shape.fork_spread, fork_height + 0.5 * fork_size[2])
        cubes.append(cube(center, fork_size, FORK_COLOR))
    return entity(t_ns, TRUCK_FRAME, "truck", cubes=cubes, frame_locked=True)


def path_entity(t_ns: int, points: Sequence[Sequence[float]]) -> dict:
    """The reference path as a line strip on the floor of the map frame."""
    return entity(t_ns, MAP_FRAME, "path", lines=[line_strip(points, PATH_COLOR, thickness=0.05, z=0.01)])


def line_entity(t_ns: int, name: str, points: Sequence[Sequence[float]]) -> dict:
    """An extra line in the map frame, e.g. a tracker's predicted trajectory; id "line/<name>"."""
    return entity(t_ns, MAP_FRAME, f"line/{name}", lines=[line_strip(points, LINE_COLOR, thickness=0.03, z=0.02)])


def pallet_entity(t_ns: int, pallet: dict) -> dict:
    """The pallet in the map frame: top and bottom decks joined by three stringers, leaving two pockets.

    The pockets run along the pallet's local x (its yaw), each a quarter of the width wide,
    centred a quarter width either side of the centre line; `pocket_height` is their opening.
    """
    x, y, yaw = (float(pallet[key]) for key in ("x", "y", "yaw"))
    width, depth, height, opening = (float(pallet[key]) for key in ("width", "depth", "height", "pocket_height"))
    for key, value in (("width", width), ("depth", depth), ("height", height), ("pocket_height", opening)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f"pallet.{key}", value, "a finite value > 0 m")
    if opening >= height:
        raise ParameterError("pallet.pocket_height", opening, f"< pallet height ({height:g} m)")
    deck = 0.5 * (height - opening)
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)

    def block(local_y: float, z_low: float, block_width: float, block_height: float) -> dict:
        center = pose(x - sin_yaw * local_y, y + cos_yaw * local_y, z_low + 0.5 * block_height, yaw)
        return cube(center, (depth, block_width, block_height), PALLET_COLOR)

    cubes = [block(0.0, 0.0, width, deck), block(0.0, height - deck, width, deck)]
    stringer = width / 8.0
    for local_y, stringer_width in ((-0.5 * width + 0.5 * stringer, stringer), (0.0, 2.0 * stringer),
                                    (0.5 * width - 0.5 * stringer, stringer)):
        cubes.append(block(local_y, deck, stringer_width, opening))
    return entity(t_ns, MAP_FRAME, "pallet", cubes=cubes)
