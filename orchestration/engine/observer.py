"""What the master tells its observers, and the interface an observer implements.

An observer only reads: the master calls it after each completed step it subscribed to, for
each scenario event, and once at the end. It never changes the simulation. The records below
are plain data built by the master from the system description; observers (the MCAP
recorder, metrics, progress) need nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Sequence

if TYPE_CHECKING:  # batch.py imports numpy; an observer module need not
    from forklift_cosim.orchestration.engine.batch import StepBatch

EVENT_LEVELS = ("info", "warning", "error")
FINISH_STATUSES = ("ok", "terminated", "failed", "interrupted")  # terminated: an FMU ended the run (fmi2Terminated)


@dataclass(frozen=True)
class ComponentInfo:
    """One simulated component (an FMU instance) as the observers see it.

    The order of `input_names` and `output_names` is the order of the value lists that
    `Observer.on_step` receives.
    """

    name: str  # instance name in the system, e.g. "plant"
    model_name: str  # FMU model name, e.g. "ForkliftPlant"
    period_ns: int  # communication step [ns]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    units: dict[str, str] = field(default_factory=dict)  # variable name -> unit, '' when none
    types: dict[str, str] = field(default_factory=dict)  # variable name -> FMI type (Real when not given)
    parameters: dict[str, object] = field(default_factory=dict)  # parameter values in force
    role: str | None = None  # the component's role (ComponentSpec.role): the application's name, e.g. the forklift's "plant"


# (t_ns, the pose component's outputs) -> entities in foxglove.TRUCK_FRAME for one /scene message, or None when the
# outputs cannot be drawn (then that scene step writes neither /tf nor /scene).
BodyDrawer = Callable[[int, Sequence[float]], "list[dict] | None"]


class SceneDrawing:
    """How an application draws its run in the 3D view: the hook the recorder calls.

    The engine draws what every system has: the body frame foxglove.TRUCK_FRAME on /tf (posed by the
    x, y, yaw outputs of RunInfo.pose_component), the reference path (RunInfo.scene["path"]) on /scene/static and
    the lines given to the recorder's add_line on /scene. An application adds its own entities
    by passing a subclass as RunInfo.drawing (the forklift's: orchestration/forklift/scene.py).
    This base adds nothing.
    """

    def static_entities(self, scene: dict) -> list[dict]:
        """Entities in foxglove.MAP_FRAME for /scene/static (written once, at t = 0), from the run's scene.

        Called before the trace file is created; raise to reject the run.
        """
        return []

    def body(self, component: ComponentInfo) -> BodyDrawer | None:
        """What draws the pose component in its own frame at each /scene step; None: nothing."""
        return None


@dataclass(frozen=True)
class RunInfo:
    """A run about to start.

    `scene` describes what a 3D view draws (all lengths in m, angles in rad):
    - "path": [[x, y], ...] in the map frame, or None;
    - what the application's `drawing` reads (the forklift's "pallet": orchestration/forklift/scene.py).
    `drawing` is the application's hook that draws its own entities (SceneDrawing);
    None draws only the path, the body frame and added lines.
    `pose_component` names the component whose outputs x, y, yaw pose the body frame (base_link), the
    one of the role ComponentRoles.pose; None: no body frame.
    """

    system_name: str
    components: tuple[ComponentInfo, ...]
    base_tick_ns: int
    stop_time_ns: int
    metadata: dict[str, str] = field(default_factory=dict)  # run metadata: scenario, seed, versions, commit
    attachments: dict[str, bytes] = field(default_factory=dict)  # e.g. {"system.toml": b"..."}
    scene: dict = field(default_factory=dict)
    drawing: SceneDrawing | None = None
    pose_component: str | None = None


class Observer:
    """Base class of everything that watches a run. Every method defaults to doing nothing.

    Call order: subscriptions(run), start(run), then on_step / on_event as the run goes, and
    finish(status) exactly once from the master's `finally`, whatever happened.
    """

    def subscriptions(self, run: RunInfo) -> dict[int, int]:
        """Component index -> call on_step every n-th step of that component (n >= 1).

        Components left out are never reported to this observer.
        """
        return {}

    def start(self, run: RunInfo) -> None:
        """The run is about to take its first step."""

    def on_step(self, component: int, t_ns: int, inputs: Sequence[float], outputs: Sequence[float]) -> None:
        """Component `component` has completed a step ending at `t_ns` [ns].

        `inputs` and `outputs` are the values in force over that step and at its end, in the
        order of the component's input_names and output_names. They may be reused buffers:
        copy what you keep.
        """

    def on_batch(self, batch: StepBatch) -> None:
        """Optional: an observer that defines it gets the steps the compiled tick loop captured in one
        segment at once (numpy arrays, engine/batch.py) instead of an on_step call per step; the
        steps the Python tick loop takes still come through on_step, in order with the batches.
        It filters its own steps: a step is in the batch when any observer's decimation is due."""

    def on_initial(self, component: int, inputs: Sequence, outputs: Sequence) -> None:
        """The values at t = 0, after initialization and before the first step: the inputs held at 0
        and the outputs the component published on leaving initialization mode."""

    def on_event(self, t_ns: int, level: str, source: str, message: str) -> None:
        """A scenario event, warning or error at simulation time `t_ns` [ns].

        `level` is one of EVENT_LEVELS; `source` names the component (or "scenario", "master").
        """

    def finish(self, status: str) -> None:
        """The run has ended with `status`, one of FINISH_STATUSES. Release every resource."""
