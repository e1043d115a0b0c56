"""PathPID: the path tracker as two independent PIDs on e_y and e_theta, summed into the steer
command (article §9.2; law in forklift_cosim.controllers.path_pid). The baseline PathLQR is
compared with: same inputs and outputs as PathLQR."""

from __future__ import annotations

from types import SimpleNamespace

from forklift_cosim.controllers.path_pid import PathPIDSettings, PathPIDTracker
from forklift_cosim.fmus.tracker import (TRACKER_INPUTS, TRACKER_OUTPUTS, TrackerFmu, diagnostics,
                                         setting_parameters, settings_from_parameters)


class PathPID(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: two independent PIDs on the lateral and the heading "
                   "error, summed with the curvature feedforward (article §9.2, the design LQR replaces)")
    step_size = 0.02
    variables = (
        *setting_parameters(PathPIDSettings),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        *diagnostics("curvature", "steer_ff"),
    )

    def make_tracker(self, p: SimpleNamespace) -> PathPIDTracker:
        return PathPIDTracker(settings_from_parameters(PathPIDSettings, p))
