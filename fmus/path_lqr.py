"""PathLQR: the path tracker, discrete LQR/LQI with curvature feedforward and a gain schedule
over signed speed and payload (law in forklift_cosim.controllers.path_lqr)."""

from __future__ import annotations

from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker
from forklift_cosim.fmus.base import OUTPUT, real
from forklift_cosim.fmus.tracker import (TRACKER_INPUTS, TRACKER_OUTPUTS, TrackerFmu, setting_parameters,
                                         settings_from_parameters)


class PathLQR(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: discrete LQR (DARE) on the lateral error model "
                   "with LQI integral and curvature feedforward, gain-scheduled over signed speed and payload "
                   "(article §5, §8.2, §9, §10, §11)")
    step_size = 0.02
    variables = (
        *setting_parameters(PathLQRSettings),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
        real("steer_ff", OUTPUT, 0.0, "rad", "curvature feedforward"),
        real("integral", OUTPUT, 0.0, "m.s", "LQI integral of e_y"),
        real("gain_speed", OUTPUT, 0.0, "m/s", "speed the gain was scheduled at"),
    )

    def make_tracker(self, p):
        return PathLQRTracker(settings_from_parameters(PathLQRSettings, p))

    def extra_outputs(self, out):
        return [out.curvature, out.steer_ff, out.integral, out.gain_speed]
