"""The forklift's scene for the trace's 3D view: the path and the pallet, from the tracker's
`path_geometry` output (JSON). Passed to the engine as Execution(scene=...)."""

from __future__ import annotations

import json
from typing import Any

from forklift_cosim.orchestration.engine.simulators import Simulator
from forklift_cosim.orchestration.forklift.roles import SCENE_OUTPUT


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
