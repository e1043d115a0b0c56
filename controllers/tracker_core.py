"""What every path tracker does around its law, declared once: the tracker core.

PathLQR, PathPID, PathMPC and PathMPPI are TrackerCore subclasses; each keeps its law (the steer
and speed it commands) and takes the rest from here:
- validation: the settings' own validate() and the plant's, before anything is built;
- fallbacks: the wheelbase and the steer limit a setting leaves None are the plant's;
- the path: loaded once from the settings (controllers/path.py), or shared with another tracker
  (PathMPC's LQR special case steers on the MPC's path);
- each step's projection (track()): the path's load (payload, fork height) updated, the foot point
  followed from the last one (Path.follow), e_y, e_theta = wrap(yaw - path heading), sigma (the
  segment's direction), the progress, and `crossed`: the truck stopped at a cusp and moved on to the
  next segment, so a law resets what it learnt driving the other way (PathLQR's integral, PathMPC's
  plan); the end of the path latches `done`;
- the held steer: the command sent last, the measured steer (within the limit) before the first; a
  done tracker holds it (stopped(): speed 0, the errors and progress still reported);
- the steer limit of a step (the setting or the plant's, and the tip-over bound of a turn at this
  speed, Path.steer_bound) and the kinematic curvature feedforward -atan(sigma L kappa) (rear steer,
  controllers/path_lqr.py's module docstring).

Sign conventions as controllers/path_lqr.py: pose = centre of the front axle, e_y left of the path
heading positive, v < 0 in reverse. SI units.
"""

from __future__ import annotations

import functools
import math
import typing
from typing import Any, Generic, NamedTuple, Protocol, TypeVar

from forklift_cosim.plant.params import PlantParams

from .path import Path, Projection, SpeedProfileSettings, load_path, wrap_angle


class CoreSettings(Protocol):
    """What the core reads of a tracker's settings (each tracker's settings dataclass has these)."""

    @property
    def path(self) -> str: ...

    @property
    def speed_profile(self) -> SpeedProfileSettings: ...

    @property
    def goal_tolerance(self) -> float: ...

    @property
    def stop_speed(self) -> float: ...

    @property
    def steer_angle_max(self) -> float | None: ...

    def validate(self) -> None: ...


SettingsT = TypeVar("SettingsT", bound=CoreSettings)
OutputT = TypeVar("OutputT", bound=tuple)


class Tracking(NamedTuple):
    """The core's part of one control period: where the truck is on the path."""

    projection: Projection
    sigma: int  # +1 forward, -1 reverse: the segment's direction
    e_y: float  # m, left of the path heading positive
    e_theta: float  # rad, wrap(yaw - path heading)
    progress: float  # arc length done / path length, 0..1
    crossed: bool  # stopped at a cusp, moved on to the next segment at this step
    done: bool  # the end reached and stopped (latched until reset)
    load_changed: bool  # the path's speed profile changed with the load at this step
    held_steer: float  # rad, the command sent last (before the first, the measured steer within the limit)


class TrackerOutput(NamedTuple):
    """The output of PathLQR and PathPID (PathMPC's and PathMPPI's begin alike)."""

    steer_ref: float  # rad, saturated at steer_angle_max
    speed_ref: float  # m/s, signed
    lateral_error: float  # m, e_y (left of the path heading positive)
    heading_error: float  # rad, wrap(yaw - path heading)
    progress: float  # s/length, 0..1
    done: bool  # reached the end and stopped (latched until reset)
    curvature: float  # 1/m, at the foot point
    steer_ff: float  # rad, curvature feedforward
    integral: float  # m s, LQI state
    path_index: int  # nearest path sample
    segment: int  # direction segment (changes at cusps)
    gain_speed: float  # m/s, the speed the gain was scheduled at


@functools.cache
def _zeros(output: type) -> dict[str, Any]:
    """Each field of an output NamedTuple at its type's zero (0.0, 0, False): a done tracker's values."""
    return {name: hint() for name, hint in typing.get_type_hints(output).items()}


def clamp(value: float, bound: float) -> float:
    """value within [-bound, bound]."""
    return max(-bound, min(bound, value))


class TrackerCore(Generic[SettingsT]):
    """The base of the path trackers (module docstring). A subclass calls __init__ first, resets its
    own state in reset() after the core's, and starts its step with track()."""

    def __init__(self, settings: SettingsT, plant: PlantParams | None = None, wheelbase: float | None = None,
                 path: Path | None = None) -> None:
        """settings: the tracker's (validated here); plant: the truck (default PlantParams()); wheelbase:
        the tracker's design wheelbase setting (None: the plant's); path: an already loaded path to share
        (None: loaded from settings.path and settings.speed_profile)."""
        self.settings = settings
        settings.validate()
        self.plant = plant = plant or PlantParams()
        plant.validate()
        self.wheelbase = wheelbase or plant.wheelbase
        self.steer_angle_max = settings.steer_angle_max or plant.steer_angle_max
        self.path = path if path is not None else load_path(settings.path, settings.speed_profile, plant)

    def reset(self) -> None:
        self._hint: int | None = None
        self._done = False
        self._held_steer: float | None = None  # the command sent last (the measured steer before the first step)

    def core_state(self) -> dict[str, Any]:
        """The core's mutable state as plain values (a part of the tracker's get_state())."""
        return {"hint": self._hint, "done": self._done, "held_steer": self._held_steer}

    def set_core_state(self, state: dict[str, Any]) -> None:
        self._hint = state["hint"]
        self._done = bool(state["done"])
        self._held_steer = None if state["held_steer"] is None else float(state["held_steer"])

    def track(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
              fork_height: float) -> Tracking:
        """The start of every step: front-axle pose [m, rad], signed speed [m/s], measured steer angle
        [rad], payload [kg] and fork height [m] (the speed profile's tip-over limit)."""
        st, path = self.settings, self.path
        load_changed = path.update_load(self.plant, payload_mass, fork_height)
        projection, crossed, arrived = path.follow(x, y, v, self._hint, st.goal_tolerance, st.stop_speed)
        self._hint = projection.index
        self._done = self._done or arrived
        if self._held_steer is None:
            self._held_steer = clamp(steer_angle, self.steer_angle_max)
        return Tracking(projection, projection.direction, projection.e_y, wrap_angle(yaw - projection.heading),
                        path.progress(projection), crossed, self._done, load_changed, self._held_steer)

    def stopped(self, output: type[OutputT], tracking: Tracking, **values: Any) -> OutputT:
        """The output of a step once done: the held steer, speed 0, the errors, progress and the foot
        point's curvature, index and segment; every other field of `output` is 0 (False) unless in values."""
        p = tracking.projection
        known = {"steer_ref": tracking.held_steer, "speed_ref": 0.0, "lateral_error": tracking.e_y,
                 "heading_error": tracking.e_theta, "progress": tracking.progress, "done": True,
                 "curvature": p.curvature, "path_index": p.index, "segment": p.segment, **values}
        return output(**{name: known.get(name, zero) for name, zero in _zeros(output).items()})

    def steer_limit(self, v: float) -> float:
        """rad: the steer limit, and the tip-over bound of a turn at speed v [m/s] (Path.steer_bound)."""
        return min(self.steer_angle_max, self.path.steer_bound(v, self.wheelbase))

    def feedforward(self, sigma: int, curvature: float) -> float:
        """rad: the kinematic steer of the curvature [1/m] in direction sigma, -atan(sigma L kappa)."""
        return -math.atan(sigma * self.wheelbase * curvature)
