"""Path tracking by two independent PIDs, one on e_y and one on e_theta, summed into the steer
command with the curvature feedforward (article §9.2: the design the article warns against,
kept as the baseline LQR is compared with).

    steer_ref = delta_ff + PID_y(e_y) + sigma * PID_theta(e_theta),   clamped to steer_angle_max

Signs as controllers/path_lqr.py (rear steer, e_y left positive): a positive e_y needs a
positive steer (yaw_rate = -v tan(delta)/L turns the truck right), so each PID acts on
(meas - ref) = e; the heading term flips with the travel direction sigma (B's steering entry
is -v/L), the lateral term does not (the LQR's K has the same structure, see the gain schedule).
The speed reference is the path's profile, as PathLQR's.

Default gains, from the PIDs' own design (pid_design), not PathLQR's: on the straight-path kinematics
e_y'' = v e_theta' = -(v^2/L) delta, the two P terms delta = k_y e_y + k_theta e_theta close
    s^2 + (v k_theta / L) s + (v^2 k_y / L) = 0,   k_y = w^2 L / v^2,   k_theta = 2 zeta w L / v,
a natural frequency w that grows with v at a damping zeta that does not (fixed gains, no schedule).
The design speed is the fastest cruise of the shipped paths (2.5 m/s, double_lane_change), where w
is highest; w there is a quarter of the steer axis' bandwidth 1/tau (controllers/steer_axis.py), so
the axis lag costs ~14 deg of phase at crossover. (PathLQR's raw K_y and K_theta are no PID gains:
its law also feeds back the steer states, and its static gains are K/(K_delta + K_c).)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

from forklift_cosim.plant.params import PlantParams

from .path import SpeedProfileSettings, shared_setting
from .pid import PID
from .steer_axis import STEER_AXIS
from .tracker_core import TrackerCore, TrackerOutput, clamp
from .tracker_settings import check_finite, check_positive_or_none, setting

DESIGN_SPEED = 2.5  # m/s, the fastest cruise of the shipped paths
DESIGN_DAMPING = 0.9
AXIS_BANDWIDTH_FRACTION = 0.25  # w = this / tau at DESIGN_SPEED


def pid_design(speed: float = DESIGN_SPEED, wheelbase: float = PlantParams().wheelbase,
               steer_time_constant: float = STEER_AXIS.time_constant, damping: float = DESIGN_DAMPING,
               fraction: float = AXIS_BANDWIDTH_FRACTION) -> tuple[float, float]:
    """(k_y [rad/m], k_theta [rad/rad]) of the two P terms (module docstring)."""
    w = fraction / steer_time_constant
    return w * w * wheelbase / speed**2, 2.0 * damping * w * wheelbase / speed


_LATERAL_KP, _HEADING_KP = (round(k, 3) for k in pid_design())


@dataclass
class PathPIDSettings:
    """Gains of the two PIDs [rad/m, rad/(m s), rad s/m] and [rad/rad, rad/(rad s), s]; SI units."""

    path: str = shared_setting("path")
    # lateral_kp, heading_kp: pid_design() (module docstring)
    lateral_kp: float = setting(_LATERAL_KP, "rad/m", "e_y PID: proportional gain", min=0.0)
    lateral_ki: float = setting(0.0, "rad/(m.s)", "e_y PID: integral gain", min=0.0)
    lateral_kd: float = setting(0.0, "rad.s/m", "e_y PID: derivative gain", min=0.0)
    heading_kp: float = setting(_HEADING_KP, "1", "e_theta PID: proportional gain [rad/rad]", min=0.0)
    heading_ki: float = setting(0.0, "1/s", "e_theta PID: integral gain", min=0.0)
    heading_kd: float = setting(0.0, "s", "e_theta PID: derivative gain", min=0.0)
    derivative_filter: float = setting(10.0, "1", "N of each PID's derivative filter", min=0.0)
    use_feedforward: bool = setting(True, "", "curvature feedforward delta_ff = -atan(L*kappa) (§9.3)")
    steer_angle_max: float | None = shared_setting("steer_angle_max")
    speed_profile: SpeedProfileSettings = shared_setting("speed_profile")
    goal_tolerance: float = shared_setting("goal_tolerance")
    stop_speed: float = shared_setting("stop_speed")
    speed_lookahead: float = setting(0.3, "m", "where the acceleration envelope is read ahead (plus |v|*dt)",
                                     min=0.0)
    stop_time: float = shared_setting("stop_time")

    def validate(self) -> None:
        check_finite(self, ("lateral_kp", "lateral_ki", "lateral_kd", "heading_kp", "heading_ki", "heading_kd"),
                     positive=False, what="a finite gain >= 0")
        check_finite(self, ("goal_tolerance", "stop_speed", "stop_time", "derivative_filter"), positive=True)
        check_positive_or_none(self, ("steer_angle_max",))
        self.speed_profile.validate()


class PathPIDTracker(TrackerCore[PathPIDSettings]):
    """Two PIDs on the path errors, summed: step() as PathLQRTracker.step, the same TrackerOutput."""

    def __init__(self, settings: PathPIDSettings | None = None, plant: PlantParams | None = None) -> None:
        super().__init__(settings or PathPIDSettings(), plant)  # the plant's wheelbase: the PIDs know no model
        settings = self.settings
        # derivative on the error: the PIDs' set point is the path itself, it never steps
        pid = partial(PID, antiwindup="conditional", derivative_on="error", derivative_filter=settings.derivative_filter)
        self.lateral = pid(settings.lateral_kp, settings.lateral_ki, settings.lateral_kd)
        self.heading = pid(settings.heading_kp, settings.heading_ki, settings.heading_kd)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._held_steer = 0.0  # straight ahead until the first command (its C twin holds the same)
        self.lateral.reset()
        self.heading.reset()

    def get_state(self) -> dict[str, Any]:
        """The mutable state as plain values (for FMU state save)."""
        return {**self.core_state(), "lateral": self.lateral.get_state(), "heading": self.heading.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.set_core_state(state)
        self.lateral.set_state(state["lateral"])
        self.heading.set_state(state["heading"])

    def step(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
             dt: float, fork_height: float = 0.0) -> TrackerOutput:
        """One control period: front-axle pose [m, rad], signed speed [m/s], measured steer angle [rad]
        (unused: the PIDs know no model), payload [kg] and fork height [m] (the speed profile's
        tip-over limit only), dt [s] since the last step."""
        st = self.settings
        t = self.track(x, y, yaw, v, steer_angle, payload_mass, fork_height)
        if t.done:
            return self.stopped(TrackerOutput, t)
        p, sigma = t.projection, t.sigma
        steer_ff = self.feedforward(sigma, p.curvature) if st.use_feedforward else 0.0
        # PID.step(ref, meas) acts on ref - meas: with ref = e and meas = 0 it acts on +e.
        steer = steer_ff + self.lateral.step(t.e_y, 0.0, 0.0, dt) + sigma * self.heading.step(t.e_theta, 0.0, 0.0, dt)
        # the steer limit, and the tip-over bound of a turn at this speed (Path.steer_bound, as PathLQR's)
        steer_ref = clamp(steer, self.steer_limit(v))
        self._held_steer = steer_ref
        speed_ref = self.path.speed_command(p, st.speed_lookahead + abs(v) * dt, st.stop_time)
        return TrackerOutput(steer_ref, speed_ref, t.e_y, t.e_theta, t.progress, False, p.curvature, steer_ff, 0.0,
                             p.index, p.segment, 0.0)
