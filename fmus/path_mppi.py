"""PathMPPI: the path tracker by sampling (MPPI, after Nav2's nav2_mppi_controller), with critics for
the path, the goal, the limits and the obstacles (law in forklift_cosim.controllers.mppi)."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Sequence

from forklift_cosim.controllers.mppi import PathMPPISettings, PathMPPITracker
from forklift_cosim.fmus.base import OUTPUT, Var, real
from forklift_cosim.fmus.tracker import (TRACKER_INPUTS, TRACKER_OUTPUTS, TrackerFmu, diagnostics,
                                         setting_parameters, settings_from_parameters)

TRAJECTORY_STRIDE = 4  # optimal_trajectory keeps every 4th rollout pose, and the last


class PathMPPI(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift by model predictive path integral control (MPPI, "
                   "after Nav2's nav2_mppi_controller): sampled speed and steer-rate sequences rolled out on "
                   "the rear-steer kinematics, costed by critics (path, goal, limits, footprint against "
                   "obstacles), softmax-weighted and smoothed (article §13)")
    step_size = 0.02
    variables = (
        *setting_parameters(PathMPPISettings),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("effective_sample_size", OUTPUT, 0.0, "1", "1/sum(w^2) of the softmax weights, 1..batch_size"),
        real("best_cost", OUTPUT, 0.0, "1", "lowest rollout cost of the last iteration"),
        real("mean_cost", OUTPUT, 0.0, "1", "mean rollout cost of the last iteration"),
        Var("blocked", OUTPUT, False, description="true while every rollout collides and the tracker commands a stop"),
        *diagnostics("curvature"),
        Var("optimal_trajectory", OUTPUT, "",
            description="JSON [[x, y], ...] of the optimal rollout, every 4th pose (with publish_trajectory)"),
    )

    own_outputs = ("optimal_trajectory",)
    law: PathMPPITracker

    def make_tracker(self, p: SimpleNamespace) -> PathMPPITracker:
        return PathMPPITracker(settings_from_parameters(PathMPPISettings, p))

    def step(self, t: float, h: float, inputs: list) -> Sequence[float]:
        outputs = super().step(t, h, inputs)
        trajectory = self.law.optimal_trajectory
        if trajectory is not None:
            points = trajectory[::TRAJECTORY_STRIDE].round(3).tolist()
            if (len(trajectory) - 1) % TRAJECTORY_STRIDE:
                points.append(trajectory[-1].round(3).tolist())
            self.set_value("optimal_trajectory", json.dumps(points))
        return outputs
