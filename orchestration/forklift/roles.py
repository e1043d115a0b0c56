"""The forklift application's models and the role each plays, declared once.

The roles: "plant" (the truck's physics: it steps last in a tick and its x, y, yaw pose the
truck's frame in the trace, which is what ENGINE_ROLES tells the engine, which names no role
itself), "tracker" (the path tracker: its errors are the metrics, its `path_geometry` output is
the scene, and `--tracker` swaps it) and "controller". `resolve_roles` gives every component of a
system its role once, from its model name, and the role then travels with the component
(ComponentSpec.role, ComponentInfo.role); nothing downstream compares model names again. Every
command-line choice list of models comes from MODELS, which is the FMU catalogue
(fmus/catalogue.py) seen by the application.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from forklift_cosim.fmus.catalogue import CATALOGUE, PLANT, ROLES, TRACKER, Entry
from forklift_cosim.orchestration.engine.errors import BadInput
from forklift_cosim.orchestration.engine.execution import locate_fmu
from forklift_cosim.orchestration.engine.system import ComponentRoles, ComponentSpec, SystemSpec, suggest

ENGINE_ROLES = ComponentRoles(steps_last=frozenset({PLANT}), pose=PLANT)


# The models and their roles: the FMU catalogue (fmus/catalogue.py), where each is declared once.
MODELS: tuple[Entry, ...] = CATALOGUE
PLANT_MODEL = next(m.model_name for m in MODELS if m.role == PLANT)
TRACKER_MODELS: dict[str, str] = {str(m.tracker_key): m.model_name for m in MODELS if m.role == TRACKER}  # key -> name
TRACKER_KEYS = tuple(TRACKER_MODELS)
SCENE_OUTPUT = "path_geometry"  # String output of a tracker: JSON with the path and the pallet
_ROLE_OF = {m.model_name: m.role for m in MODELS}


def role_of(model_name: str) -> str | None:
    return _ROLE_OF.get(model_name)


def tracker_model(key: str, where: str = "--tracker") -> str:
    """The model name of a tracker key, or BadInput naming the choices."""
    if key not in TRACKER_MODELS:
        raise BadInput(f"{where} {key!r}: choose one of {', '.join(TRACKER_KEYS)}{suggest(str(key), TRACKER_KEYS)}")
    return TRACKER_MODELS[key]


def tracker_names_text() -> str:
    """'PathLQR, PathMPC, PathMPPI or PathPID', for messages."""
    names = list(TRACKER_MODELS.values())
    return ", ".join(names[:-1]) + " or " + names[-1]


def model_name(component: ComponentSpec, system: SystemSpec) -> str | None:
    """The component's model name: a built-in name as written, else the FMU file's modelName."""
    if not (component.fmu.endswith(".fmu") or "/" in component.fmu):
        return component.fmu
    path = locate_fmu(component, system, Path("."))
    if not path.is_file():
        return None  # the Execution reports the missing file
    from fmpy import read_model_description

    try:
        return read_model_description(str(path)).modelName
    except Exception:  # noqa: BLE001  fmpy's errors vary; the Execution reports a bad FMU with its file
        return None


def resolve_roles(system: SystemSpec) -> SystemSpec:
    """Give each component without a role the role of its model (the plant and trackers), and the
    system what the roles mean to the engine (ENGINE_ROLES). A role a file gives must be one of ROLES."""
    system = replace(system, roles=ENGINE_ROLES)
    for component in system.components:
        if component.role is not None:
            if component.role not in ROLES:
                raise BadInput(f"{system.source}: components.{component.name}.role: {component.role!r} is not a "
                               f"role; roles: {', '.join(ROLES)}{suggest(component.role, ROLES)}")
            continue
        role = role_of(model_name(component, system) or "")
        if component.role is None and role in (PLANT, TRACKER):
            system = system.with_component(component.name, role=role)
    return system


def has_application_components(system: SystemSpec) -> bool:
    """Whether the forklift application has anything to say about this system (metrics, scene)."""
    return any(c.role in (PLANT, TRACKER) for c in system.components)
