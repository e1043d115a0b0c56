"""The forklift's scene for the trace's 3D view.

`forklift_scene` (passed to the engine as Execution(scene=...)) reads what to draw from the
tracker's `path_geometry` output (JSON): the path, which the engine draws, and the pallet.
`ForkliftDrawing` (RunInfo.drawing, the engine's observer.SceneDrawing hook) draws the truck in
its own frame `base_link` (x forward, towards the forks; y left; z up; origin at the front-axle
centre, the plant's pose point) with its forks at the plant's fork_height, and the pallet in
the fixed frame `map`.

RunInfo.scene["pallet"]: {"x", "y": centre of its footprint, "yaw": direction of its pockets,
"width": across the pockets, "depth": along the pockets, "height": overall, "pocket_height":
vertical opening of each pocket} [m, rad], or None.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from forklift_cosim.orchestration.engine.foxglove import MAP_FRAME, TRUCK_FRAME, Color, cube, entity, pose
from forklift_cosim.orchestration.engine.observer import BodyDrawer, ComponentInfo, SceneDrawing
from forklift_cosim.orchestration.engine.simulators import Simulator
from forklift_cosim.orchestration.forklift.roles import SCENE_OUTPUT
from forklift_cosim.plant.params import ParameterError, PlantParams

FORK_HEIGHT_OUTPUT = "fork_height"  # the plant output that raises the forks [m]

TRUCK_COLOR: Color = (1.0, 0.72, 0.1, 1.0)
MAST_COLOR: Color = (0.35, 0.35, 0.38, 1.0)
FORK_COLOR: Color = (0.15, 0.15, 0.17, 1.0)
PALLET_COLOR: Color = (0.62, 0.45, 0.25, 1.0)


def forklift_scene(simulators: dict[str, Simulator]) -> dict[str, Any]:
    scene: dict[str, Any] = {}
    for simulator in simulators.values():
        info = simulator.variables.get(SCENE_OUTPUT)
        if info is not None and info.type == "String":
            try:
                geometry = json.loads(simulator.get_string(SCENE_OUTPUT) or "{}")
            except (ValueError, RuntimeError):
                continue
            if geometry.get("path"):
                scene["path"] = geometry["path"]
            if geometry.get("pallet"):
                scene["pallet"] = geometry["pallet"]
    return scene


class ForkliftDrawing(SceneDrawing):
    """The truck on /scene at every scene step, the pallet on /scene/static."""

    def static_entities(self, scene: dict) -> list[dict]:
        return [pallet_entity(0, scene["pallet"])] if scene.get("pallet") else []

    def body(self, plant: ComponentInfo) -> BodyDrawer | None:
        outputs = plant.output_names
        fork_index = outputs.index(FORK_HEIGHT_OUTPUT) if FORK_HEIGHT_OUTPUT in outputs else None
        shape = TruckShape.from_parameters(plant.parameters)

        def draw(t_ns: int, values: Sequence[float]) -> list[dict] | None:
            fork_height = float(values[fork_index]) if fork_index is not None else 0.0
            if not math.isfinite(fork_height):
                return None  # a diverged plant: the signals show it; Foxglove cannot draw NaN
            return [truck_entity(t_ns, fork_height, shape)]

        return draw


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
    def from_parameters(cls, parameters: Mapping[str, Any]) -> "TruckShape":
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
