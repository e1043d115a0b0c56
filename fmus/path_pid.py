"""PathPID: the path tracker as two independent PIDs on e_y and e_theta, summed into the steer
command (article §9.2; law in forklift_cosim.controllers.path_pid). The baseline PathLQR is
compared with: same inputs and outputs as PathLQR."""

from __future__ import annotations

from dataclasses import replace

from forklift_cosim.controllers.path_pid import PathPIDSettings, PathPIDTracker
from forklift_cosim.fmus.base import OUTPUT, PARAMETER, Var, real
from forklift_cosim.fmus.tracker import (SPEED_PROFILE_PARAMETERS, TRACKER_INPUTS, TRACKER_OUTPUTS,
                                         TrackerFmu, speed_profile)

_PID = PathPIDSettings()


class PathPID(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: two independent PIDs on the lateral and the heading "
                   "error, summed with the curvature feedforward (article §9.2, the design LQR replaces)")
    step_size = 0.02
    variables = (
        Var("path", PARAMETER, _PID.path, description="a built-in path name or a .csv/.json waypoint file"),
        real("lateral_kp", PARAMETER, _PID.lateral_kp, "1/m", "e_y PID: proportional gain [rad/m]", min=0.0),
        real("lateral_ki", PARAMETER, _PID.lateral_ki, "", "e_y PID: integral gain [rad/(m s)]", min=0.0),
        real("lateral_kd", PARAMETER, _PID.lateral_kd, "", "e_y PID: derivative gain [rad s/m]", min=0.0),
        real("heading_kp", PARAMETER, _PID.heading_kp, "1", "e_theta PID: proportional gain [rad/rad]", min=0.0),
        real("heading_ki", PARAMETER, _PID.heading_ki, "1/s", "e_theta PID: integral gain", min=0.0),
        real("heading_kd", PARAMETER, _PID.heading_kd, "s", "e_theta PID: derivative gain", min=0.0),
        Var("use_feedforward", PARAMETER, _PID.use_feedforward,
            description="curvature feedforward delta_ff = -atan(L*kappa) (§9.3)"),
        *SPEED_PROFILE_PARAMETERS,
        real("steer_angle_max", PARAMETER, 0.0, "rad", "steer command limit (0 = the default plant's)", min=0.0),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
        real("steer_ff", OUTPUT, 0.0, "rad", "curvature feedforward"),
    )

    def make_tracker(self, p):
        settings = replace(
            _PID, path=p.path, lateral_kp=p.lateral_kp, lateral_ki=p.lateral_ki, lateral_kd=p.lateral_kd,
            heading_kp=p.heading_kp, heading_ki=p.heading_ki, heading_kd=p.heading_kd,
            use_feedforward=bool(p.use_feedforward), steer_angle_max=p.steer_angle_max or None,
            speed_profile=speed_profile(p))
        return PathPIDTracker(settings)

    def extra_outputs(self, out):
        return [out.curvature, out.steer_ff]
