"""PathMPPI's settings: the critics' weights and the tracker's parameters (their reasons: the
docstrings here and controllers/mppi/__init__.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from forklift_cosim.plant.params import ParameterError

from ..path import SpeedProfileSettings, shared_setting
from ..tracker_settings import check_finite, check_positive_or_none, nested, setting


def _weight(default: float, critic: str) -> Any:
    """The setting of one critic's weight (dimensionless, 0 disables it)."""
    return setting(default, "1", f"weight of the {critic} critic (0 = off)", min=0.0)


@dataclass
class CriticWeights:
    """Weight of each critic (Nav2's defaults but path_align; see the module docstring). 0 disables a critic."""

    path_align: float = _weight(20.0, "path_align")
    path_follow: float = _weight(5.0, "path_follow")
    path_angle: float = _weight(2.2, "path_angle")
    goal: float = _weight(5.0, "goal")
    goal_angle: float = _weight(3.0, "goal_angle")
    obstacle: float = _weight(3.81, "obstacle")
    constraint: float = _weight(4.0, "constraint")
    path_speed: float = _weight(4.0, "path_speed")
    prefer_forward: float = _weight(5.0, "prefer_forward")
    twirling: float = _weight(0.0, "twirling")

    def validate(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"{f.name}_weight", value, "a finite value >= 0")


@dataclass
class PathMPPISettings:
    """Parameters of the MPPI path tracker. SI units. Measured figures: closed loops as in
    tests/unit/test_mppi.py (kinematic truck, steer lag 0.15 s, speed lag 0.3 s, 50 Hz).

    Horizon: T*model_dt = 2.8 s (Nav2's 56 x 0.05 s) covers 4.2 m at the 1.5 m/s cruise speed, about
    one curve of the built-in paths; model_dt = 0.05 s is 7.5 cm of travel per step at cruise.
    speed_std: Nav2's vx_std = 0.2 m/s for vx_max = 0.5 m/s, scaled by the cruise speed (x3), which
    leaves the §13.5 term (gamma/sigma^2) eps u as it is in Nav2. With 0.3 m/s that term holds the
    truck at 1.2 m/s on the 1.5 m/s profile of s_curve (23.4 s to the end instead of 19.7 s).
    steer_rate_std: 0.6 rad/s, 40 % of steer_rate_max (Nav2: wz_std/wz_max = 21 %). From 0.4 to
    1.5 rad/s the truck passes the obstacle of the tests; in the 90-degree aisle turn the max |e_y|
    is 1.7 cm at 0.4, 1.5 cm at 0.6, 2.0 cm at 1.0 and 2.5 cm at 1.5 rad/s.
    accel_max: Nav2's ax_max, 3 m/s^2, on the speed REFERENCE: the speed loop's lag and the drive's
    current limit bound the truck's acceleration, and path_speed the reference's. With 1.5 m/s^2 the
    samples barely spread in speed and the truck starts slowly (s_curve: 20.6 s instead of 19.7 s).
    steer_rate_max: 1.5 rad/s, lock to lock (2.4 rad) in 1.6 s, within the steer motor's 3 rad/s.
    """

    path: str = shared_setting("path")
    batch_size: int = setting(1000, "", "K, rollouts per iteration", min=2)
    time_steps: int = setting(56, "", "T, steps per rollout", min=20, max=1000)
    model_dt: float = setting(0.05, "s", "duration of a rollout step", min=0.0)
    iteration_count: int = setting(1, "", "MPPI iterations per control period", min=1, max=100)
    temperature: float = setting(0.3, "1", "lambda of the softmax over the costs (§13.5)", min=0.0)
    gamma: float = setting(0.015, "1", "weight of the control cost (gamma/sigma^2) sum eps u (§13.5)", min=0.0)
    speed_std: float = setting(0.6, "m/s", "sampling noise of the speed reference", min=0.0)
    steer_rate_std: float = setting(0.6, "rad/s", "sampling noise of the steer rate", min=0.0)
    seed: int = setting(0, "", "seed of the sampling noise (same seed, same outputs)", min=0)
    speed_max: float = setting(2.0, "m/s", "forward speed limit (soft)", min=0.0)
    speed_min: float = setting(-1.2, "m/s", "reverse speed limit, < 0 (soft)", max=0.0)
    accel_max: float = setting(3.0, "m/s2", "rate limit of the speed reference", min=0.0)
    steer_rate_max: float = setting(1.5, "rad/s", "rate limit of the steer reference", min=0.0)
    steer_angle_max: float | None = setting(None, "rad", "steer reference limit (0 = the default plant's)",
                                            min=0.0, none_is_zero=True)
    wheelbase: float | None = setting(None, "m", "model wheelbase (0 = the default plant's)", min=0.0,
                                      none_is_zero=True)
    lateral_accel_max: float = setting(1.0, "m/s2", "lateral acceleration limit of the constraint critic (soft)",
                                       min=0.0, fmu_name="lateral_accel_limit")
    steer_time_constant: float = setting(0.15, "s", "lag of the closed steer loop in the rollout model "
                                         "(0 = none)", min=0.0)
    speed_time_constant: float = setting(0.3, "s", "lag of the closed speed loop in the rollout model "
                                         "(0 = none)", min=0.0)
    weights: CriticWeights = nested(CriticWeights, "{}_weight")
    trajectory_point_step: int = setting(2, "", "path, goal and obstacle critics look at every n-th pose",
                                          min=1)
    obstacles: str = setting("", "", "obstacles: '' (none), JSON polygons [[[x, y], ...], ...] [m], or a .json "
                             "file with 'polygons' and/or 'grid' {resolution, origin, occupied}")
    costmap_resolution: float = setting(0.05, "m", "cell size of the costmap", min=0.0)
    inflation_radius: float = setting(1.0, "m", "footprint clearance beyond which obstacles cost nothing", min=0.0)
    cost_scaling: float = setting(3.0, "1/m", "decay of the inflation cost (Nav2's cost_scaling_factor)", min=0.0)
    collision_cost: float = setting(1.0e6, "1", "added to a rollout whose footprint hits an obstacle", min=0.0)
    critical_cost: float = setting(300.0 / 254.0, "1", "per pose inside the check band (Nav2: 300 on its "
                                   "0..254 scale)", min=0.0)
    body_width: float = setting(1.1, "m", "truck body width of the footprint", min=0.0)  # the plant's track is 1.0 m
    body_rear_overhang: float = setting(0.45, "m", "counterweight behind the steer axle", min=0.0)
    footprint_sample_spacing: float = setting(0.1, "m", "outline sample spacing of the exact footprint check",
                                              min=0.0)
    speed_profile: SpeedProfileSettings = shared_setting("speed_profile")
    speed_lookahead: float = setting(0.3, "m", "the profile's acceleration envelope is read this far ahead",
                                     min=0.0)
    goal_tolerance: float = shared_setting("goal_tolerance")
    stop_speed: float = shared_setting("stop_speed")
    publish_trajectory: bool = setting(False, "", "publish the optimal trajectory in optimal_trajectory "
                                       "(costs a rollout per step)")

    def validate(self) -> None:
        for name in ("batch_size", "time_steps", "iteration_count", "trajectory_point_step", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(name, value, "an integer")
        if self.batch_size < 2:
            raise ParameterError("batch_size", self.batch_size, "an integer >= 2")
        if not 20 <= self.time_steps <= 1000:  # Nav2 skips the smoothing below 20 steps
            raise ParameterError("time_steps", self.time_steps, "an integer in [20, 1000]")
        if not 1 <= self.iteration_count <= 100:
            raise ParameterError("iteration_count", self.iteration_count, "an integer in [1, 100]")
        if not 1 <= self.trajectory_point_step <= self.time_steps:
            raise ParameterError("trajectory_point_step", self.trajectory_point_step, "an integer in [1, time_steps]")
        if self.seed < 0:
            raise ParameterError("seed", self.seed, "an integer >= 0")
        check_finite(self, ("model_dt", "temperature", "speed_std", "steer_rate_std", "speed_max", "accel_max",
                            "steer_rate_max", "lateral_accel_max", "costmap_resolution", "inflation_radius",
                            "cost_scaling", "collision_cost", "body_width", "footprint_sample_spacing",
                            "goal_tolerance", "stop_speed"), positive=True)
        check_finite(self, ("gamma", "steer_time_constant", "speed_time_constant", "critical_cost",
                            "body_rear_overhang", "speed_lookahead"), positive=False)
        if not (isinstance(self.speed_min, (int, float)) and math.isfinite(self.speed_min) and self.speed_min < 0.0):
            raise ParameterError("speed_min", self.speed_min, "a finite value < 0 (the reverse speed limit)")
        if self.model_dt > 0.5:
            raise ParameterError("model_dt", self.model_dt, "(0, 0.5] s")
        if not 0.005 <= self.costmap_resolution <= 1.0:
            raise ParameterError("costmap_resolution", self.costmap_resolution, "[0.005, 1] m")
        check_positive_or_none(self, ("wheelbase", "steer_angle_max"))
        if not isinstance(self.obstacles, str):
            raise ParameterError("obstacles", self.obstacles, "a string: JSON polygons, a .json file or ''")
        self.weights.validate()
        self.speed_profile.validate()
