"""PathLQR: the path tracker, discrete LQR/LQI with curvature feedforward and a gain schedule
over signed speed and payload (law in forklift_cosim.controllers.path_lqr)."""

from __future__ import annotations

from types import SimpleNamespace

from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker
from forklift_cosim.fmus.tracker import (TRACKER_INPUTS, TRACKER_OUTPUTS, TrackerFmu, diagnostics,
                                         setting_parameters, settings_from_parameters)


class PathLQR(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: discrete LQR (DARE) on the lateral error model "
                   "with LQI integral and curvature feedforward, gain-scheduled over signed speed and payload "
                   "(article §5, §8.2, §9, §10, §11)")
    step_size = 0.02
    variables = (
        *setting_parameters(PathLQRSettings),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        *diagnostics("curvature", "steer_ff", "integral", "gain_speed"),
    )

    def make_tracker(self, p: SimpleNamespace) -> PathLQRTracker:
        return PathLQRTracker(settings_from_parameters(PathLQRSettings, p))
