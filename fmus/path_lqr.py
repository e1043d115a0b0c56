"""PathLQR: the path tracker, discrete LQR/LQI with curvature feedforward and a gain schedule
over signed speed and payload (law in forklift_cosim.controllers.path_lqr)."""

from __future__ import annotations

from dataclasses import replace

from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker
from forklift_cosim.fmus.base import OUTPUT, PARAMETER, Var, real
from forklift_cosim.fmus.tracker import (SPEED_PROFILE_PARAMETERS, TRACKER_INPUTS, TRACKER_OUTPUTS,
                                         TrackerFmu, speed_profile)

_LQR = PathLQRSettings()


class PathLQR(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: discrete LQR (DARE) on the lateral error model "
                   "with LQI integral and curvature feedforward, gain-scheduled over signed speed and payload "
                   "(article §5, §8.2, §9, §10, §11)")
    step_size = 0.02
    variables = (
        Var("path", PARAMETER, _LQR.path, description="a built-in path name or a .csv/.json waypoint file"),
        Var("model", PARAMETER, _LQR.model,
            description="design model: kinematic [e_y, e_theta] or dynamic single-track [e_y, de_y, e_theta, de_theta]"),
        real("lateral_error_max", PARAMETER, _LQR.lateral_error_max, "m", "Bryson allowance of e_y (Q = 1/max^2)",
             min=0.0),
        real("heading_error_max", PARAMETER, _LQR.heading_error_max, "rad", "Bryson allowance of e_theta", min=0.0),
        real("integral_max", PARAMETER, _LQR.integral_max, "m.s", "Bryson allowance of the e_y integral", min=0.0),
        real("steer_max", PARAMETER, _LQR.steer_max, "rad", "Bryson allowance of the steer command (R)", min=0.0),
        Var("use_integral", PARAMETER, _LQR.use_integral, description="LQI: integral of e_y in the state (§8.2)"),
        Var("use_feedforward", PARAMETER, _LQR.use_feedforward,
            description="curvature feedforward delta_ff = -atan(L*kappa) (§9.3)"),
        real("steer_time_constant", PARAMETER, _LQR.steer_time_constant, "s",
             "lag of the closed steer loop in the design model (0 = none)", min=0.0),
        real("sample_time", PARAMETER, _LQR.sample_time, "s", "sampling period the gains are designed for", min=0.0),
        real("speed_floor", PARAMETER, _LQR.speed_floor, "m/s", "below this speed the gain at the floor is used",
             min=0.0),
        *SPEED_PROFILE_PARAMETERS,
        real("wheelbase", PARAMETER, 0.0, "m", "design wheelbase (0 = the default plant's)", min=0.0),
        real("steer_angle_max", PARAMETER, 0.0, "rad", "steer command limit (0 = the default plant's)", min=0.0),
        real("steer_share_max", PARAMETER, 0.0, "1",
             "cap of e_y's share of the steer command, fraction of the steer limit (0 = no cap)", min=0.0, max=1.0),
        real("goal_tolerance", PARAMETER, _LQR.goal_tolerance, "m", "distance to the end that counts as arrived",
             min=0.0),
        Var("gain_design", PARAMETER, _LQR.gain_design,
            description="scheduled, fixed_forward (forward gains in reverse, §10.3), fixed_payload (§11.2) or "
                        "continuous (CARE gains in the sampled loop, §5.4)"),
        real("fixed_payload_mass", PARAMETER, _LQR.fixed_payload_mass, "kg",
             "the payload every gain is taken at with gain_design fixed_payload", min=0.0),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
        real("steer_ff", OUTPUT, 0.0, "rad", "curvature feedforward"),
        real("integral", OUTPUT, 0.0, "m.s", "LQI integral of e_y"),
        real("gain_speed", OUTPUT, 0.0, "m/s", "speed the gain was scheduled at"),
    )

    def make_tracker(self, p):
        settings = replace(
            _LQR, path=p.path, model=p.model, lateral_error_max=p.lateral_error_max,
            heading_error_max=p.heading_error_max, integral_max=p.integral_max, steer_max=p.steer_max,
            use_integral=bool(p.use_integral), use_feedforward=bool(p.use_feedforward),
            steer_time_constant=p.steer_time_constant, sample_time=p.sample_time, speed_floor=p.speed_floor,
            wheelbase=p.wheelbase or None, steer_angle_max=p.steer_angle_max or None,
            goal_tolerance=p.goal_tolerance, gain_design=p.gain_design,
            fixed_payload_mass=p.fixed_payload_mass, steer_share_max=p.steer_share_max or None,
            speed_profile=speed_profile(p))
        return PathLQRTracker(settings)

    def extra_outputs(self, out):
        return [out.curvature, out.steer_ff, out.integral, out.gain_speed]


