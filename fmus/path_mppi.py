"""PathMPPI: the path tracker by sampling (MPPI, after Nav2's nav2_mppi_controller), with critics for
the path, the goal, the limits and the obstacles (law in forklift_cosim.controllers.mppi)."""

from __future__ import annotations

import json
from dataclasses import fields, replace

from forklift_cosim.controllers.mppi import CriticWeights, PathMPPISettings, PathMPPITracker
from forklift_cosim.fmus.base import OUTPUT, PARAMETER, Var, real
from forklift_cosim.fmus.tracker import (SPEED_PROFILE_PARAMETERS, TRACKER_INPUTS, TRACKER_OUTPUTS,
                                         TrackerFmu, speed_profile)

_MPPI = PathMPPISettings()
_WEIGHTS = CriticWeights()
TRAJECTORY_STRIDE = 4  # optimal_trajectory keeps every 4th rollout pose, and the last


class PathMPPI(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift by model predictive path integral control (MPPI, "
                   "after Nav2's nav2_mppi_controller): sampled speed and steer-rate sequences rolled out on "
                   "the rear-steer kinematics, costed by critics (path, goal, limits, footprint against "
                   "obstacles), softmax-weighted and smoothed (article §13)")
    step_size = 0.02
    variables = (
        Var("path", PARAMETER, _MPPI.path, description="a built-in path name or a .csv/.json waypoint file"),
        Var("batch_size", PARAMETER, _MPPI.batch_size, description="K, rollouts per iteration"),
        Var("time_steps", PARAMETER, _MPPI.time_steps, description="T, steps per rollout"),
        real("model_dt", PARAMETER, _MPPI.model_dt, "s", "duration of a rollout step", min=0.0),
        Var("iteration_count", PARAMETER, _MPPI.iteration_count, description="MPPI iterations per control period"),
        real("temperature", PARAMETER, _MPPI.temperature, "1", "lambda of the softmax over the costs (§13.5)",
             min=0.0),
        real("gamma", PARAMETER, _MPPI.gamma, "1", "weight of the control cost (gamma/sigma^2) sum eps u (§13.5)",
             min=0.0),
        Var("seed", PARAMETER, _MPPI.seed, description="seed of the sampling noise (same seed, same outputs)"),
        real("speed_std", PARAMETER, _MPPI.speed_std, "m/s", "sampling noise of the speed reference", min=0.0),
        real("steer_rate_std", PARAMETER, _MPPI.steer_rate_std, "rad/s", "sampling noise of the steer rate",
             min=0.0),
        real("speed_max", PARAMETER, _MPPI.speed_max, "m/s", "forward speed limit (soft)", min=0.0),
        real("speed_min", PARAMETER, _MPPI.speed_min, "m/s", "reverse speed limit, < 0 (soft)"),
        real("accel_max", PARAMETER, _MPPI.accel_max, "m/s2", "rate limit of the speed reference", min=0.0),
        real("steer_rate_max", PARAMETER, _MPPI.steer_rate_max, "rad/s", "rate limit of the steer reference",
             min=0.0),
        real("steer_angle_max", PARAMETER, 0.0, "rad", "steer reference limit (0 = the default plant's)", min=0.0),
        real("wheelbase", PARAMETER, 0.0, "m", "model wheelbase (0 = the default plant's)", min=0.0),
        real("lateral_accel_limit", PARAMETER, _MPPI.lateral_accel_max, "m/s2",
             "lateral acceleration limit of the constraint critic (soft)", min=0.0),
        real("steer_time_constant", PARAMETER, _MPPI.steer_time_constant, "s",
             "lag of the closed steer loop in the rollout model (0 = none)", min=0.0),
        real("speed_time_constant", PARAMETER, _MPPI.speed_time_constant, "s",
             "lag of the closed speed loop in the rollout model (0 = none)", min=0.0),
        *(real(f"{f.name}_weight", PARAMETER, getattr(_WEIGHTS, f.name), "1",
               f"weight of the {f.name} critic (0 = off)", min=0.0) for f in fields(_WEIGHTS)),
        Var("obstacles", PARAMETER, _MPPI.obstacles,
            description="obstacles: '' (none), JSON polygons [[[x, y], ...], ...] [m], or a .json file with "
                        "'polygons' and/or 'grid' {resolution, origin, occupied}"),
        real("costmap_resolution", PARAMETER, _MPPI.costmap_resolution, "m", "cell size of the costmap", min=0.0),
        real("inflation_radius", PARAMETER, _MPPI.inflation_radius, "m",
             "footprint clearance beyond which obstacles cost nothing", min=0.0),
        *SPEED_PROFILE_PARAMETERS,
        real("goal_tolerance", PARAMETER, _MPPI.goal_tolerance, "m", "distance to the end that counts as arrived",
             min=0.0),
        Var("publish_trajectory", PARAMETER, _MPPI.publish_trajectory,
            description="publish the optimal trajectory in optimal_trajectory (costs a rollout per step)"),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("effective_sample_size", OUTPUT, 0.0, "1", "1/sum(w^2) of the softmax weights, 1..batch_size"),
        real("best_cost", OUTPUT, 0.0, "1", "lowest rollout cost of the last iteration"),
        real("mean_cost", OUTPUT, 0.0, "1", "mean rollout cost of the last iteration"),
        real("blocked", OUTPUT, 0.0, "1", "1 while every rollout collides and the tracker commands a stop"),
        real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
        Var("optimal_trajectory", OUTPUT, "",
            description="JSON [[x, y], ...] of the optimal rollout, every 4th pose (with publish_trajectory)"),
    )

    def make_tracker(self, p):
        weights = CriticWeights(**{f.name: getattr(p, f"{f.name}_weight") for f in fields(CriticWeights)})
        settings = replace(
            _MPPI, path=p.path, batch_size=p.batch_size, time_steps=p.time_steps, model_dt=p.model_dt,
            iteration_count=p.iteration_count, temperature=p.temperature, gamma=p.gamma, seed=p.seed,
            speed_std=p.speed_std, steer_rate_std=p.steer_rate_std, speed_max=p.speed_max, speed_min=p.speed_min,
            accel_max=p.accel_max, steer_rate_max=p.steer_rate_max, steer_angle_max=p.steer_angle_max or None,
            wheelbase=p.wheelbase or None, lateral_accel_max=p.lateral_accel_limit,
            steer_time_constant=p.steer_time_constant, speed_time_constant=p.speed_time_constant, weights=weights,
            obstacles=p.obstacles, costmap_resolution=p.costmap_resolution, inflation_radius=p.inflation_radius,
            goal_tolerance=p.goal_tolerance, publish_trajectory=bool(p.publish_trajectory),
            speed_profile=speed_profile(p))
        return PathMPPITracker(settings)

    def step(self, t, h, inputs):
        outputs = super().step(t, h, inputs)
        trajectory = self.law.optimal_trajectory
        if trajectory is not None:
            points = trajectory[::TRAJECTORY_STRIDE].round(3).tolist()
            if (len(trajectory) - 1) % TRAJECTORY_STRIDE:
                points.append(trajectory[-1].round(3).tolist())
            self.set_value("optimal_trajectory", json.dumps(points))
        return outputs

    def extra_outputs(self, out):
        return [out.effective_sample_size, out.best_cost, out.mean_cost, 1.0 if out.blocked else 0.0,
                out.curvature]
