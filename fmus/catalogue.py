"""The catalogue of forklift-cosim's FMUs, declared once.

Every model is one Entry: its name, the module of fmus/ that defines its class, the role it plays
in the forklift application, its `--tracker` key (trackers only) and the line the README's table
of FMUs gives it. The builder builds the catalogue (fmus/builder.py), the native build's twins are
entries of it (fmus/native_build.py), the application's roles come from it
(orchestration/forklift/roles.py), and tests/unit/test_catalogue.py holds README.md's table to it.
Pure data: importing it imports no FMU (nor pythonfmu), so any layer above fmus/ may read it.

Adding a model is one Entry here (and its module fmus/<module>.py, and its README row).
"""

from __future__ import annotations

from dataclasses import dataclass

# The roles (the application's words; the engine knows none): the plant steps last in a tick and
# poses the truck's frame, a tracker follows the path (and `--tracker` swaps it), a controller is
# any other loop of the cascade.
PLANT, TRACKER, CONTROLLER = "plant", "tracker", "controller"
ROLES = (PLANT, TRACKER, CONTROLLER)


@dataclass(frozen=True)
class Entry:
    """One FMU of the catalogue."""

    model_name: str  # the FMU's model name, class name and file stem (fmu = "<name>" in a system file)
    module: str  # forklift_cosim.fmus.<module> defines the class
    role: str  # one of ROLES
    summary: str  # what it is, in one line (README.md's table of FMUs)
    tracker_key: str | None = None  # the --tracker choice, for trackers
    # Trackers: the settings dataclass (controllers/) whose setting() fields are the FMU's parameters,
    # as "module.Class" under forklift_cosim.controllers (named, not imported: this module stays data).
    settings: str | None = None


CATALOGUE: tuple[Entry, ...] = (
    Entry("ForkliftPlant", "plant", PLANT,
          "three-wheel counterbalance truck (or steer-drive reach truck): rear-steer kinematics or single-track "
          "dynamics with tyre saturation, DC/q-axis drive and steer motors, battery sag, hydraulic fork with dead "
          "zone, tip-over margin"),
    Entry("CurrentLoop", "current_loop", CONTROLLER,
          "PI current loops (FOC-rate stand-ins) with back-EMF feedforward, bus-voltage limit, back-calculation "
          "anti-windup"),
    Entry("PID", "pid", CONTROLLER,
          "steer-angle and speed loops: derivative on the measurement with filter, feedforward, limits, four "
          "anti-windup schemes"),
    Entry("ForkLoop", "fork_loop", CONTROLLER,
          "fork height PID with lift/lower gain sets, gravity, dead-zone and rate feedforward"),
    Entry("PathLQR", "path_lqr", TRACKER,
          "discrete LQR/LQI path tracker with curvature feedforward, gain-scheduled over signed speed and payload",
          "lqr", "path_lqr.PathLQRSettings"),
    Entry("PathMPC", "path_mpc", TRACKER,
          "constrained linear MPC tracker on PathLQR's error model, solved by OSQP "
          "([docs/pathmpc.md](docs/pathmpc.md))", "mpc", "mpc.PathMPCSettings"),
    Entry("PathMPPI", "path_mppi", TRACKER,
          "sampling MPC tracker following Nav2's MPPI (drop-in for PathLQR)", "mppi",
          "mppi.PathMPPISettings"),
    Entry("PathPID", "path_pid", TRACKER,
          "two independent PIDs on e_y and e_theta, for the article's §9.2 comparison", "pid",
          "path_pid.PathPIDSettings"),
)
BY_NAME: dict[str, Entry] = {entry.model_name: entry for entry in CATALOGUE}


def entry(model_name: str) -> Entry:
    """The catalogue's entry of a model (KeyError naming the known ones)."""
    try:
        return BY_NAME[model_name]
    except KeyError:
        raise KeyError(f"{model_name!r} is not in fmus/catalogue.py; models: {', '.join(BY_NAME)}") from None


def check(catalogue: tuple[Entry, ...]) -> None:
    """One name, module and tracker key per entry, a role of ROLES, a key for every tracker and none else."""
    for attribute in ("model_name", "module", "tracker_key"):
        values = [getattr(e, attribute) for e in catalogue if getattr(e, attribute) is not None]
        if len(values) != len(set(values)):
            raise ValueError(f"fmus/catalogue.py: a {attribute} is declared twice: {values}")
    for e in catalogue:
        if e.role not in ROLES:
            raise ValueError(f"fmus/catalogue.py: {e.model_name}'s role {e.role!r} is not one of {ROLES}")
        if not (e.role == TRACKER) == (e.tracker_key is not None) == (e.settings is not None):
            raise ValueError(f"fmus/catalogue.py: {e.model_name}: a tracker key and settings exactly for each tracker")


check(CATALOGUE)
