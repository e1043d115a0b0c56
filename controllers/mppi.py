"""MPPI path tracking for the rear-steer forklift (article §13), after Nav2's nav2_mppi_controller.

One control period (``PathMPPITracker.step``); steps 1-7 are repeated ``iteration_count`` times
before the first control is sent:

1. noise: eps ~ N(0, diag(speed_std^2, steer_rate_std^2)) is added to the nominal control
   sequence u_t = (speed reference [m/s], steer-reference rate [rad/s]), t = 0..T-1, one model_dt
   each (§13.1);
2. limits, on the noised samples before they are costed (as Nav2's motion model bounds its
   samples): each speed within accel_max*dt of the one before; each steer rate within
   +-steer_rate_max, and the steer reference it integrates to within +-steer_angle_max; both
   start from the control sent last, and dt is the control period for t = 0 (the first control
   is held that long), model_dt after. Speed limits stay soft, as in Nav2 (constraint critic);
3. rollout: the references drive the rear-steer kinematics of the FRONT-axle point (§7, §10:
   x' = v cos(yaw), y' = v sin(yaw), yaw' = -v tan(delta)/L, v < 0 in reverse) through first-order
   lags standing for the closed speed and steer loops (speed_time_constant, steer_time_constant),
   from the measured v and steer angle;
4. cost: S_k = sum of the critics (table below) + the control cost of §13.5,
   (gamma/sigma^2) * sum_t eps_k,t * u_t per axis, eps being the BOUNDED noise;
5. weights: w_k = exp(-(S_k - min S)/lambda) / sum_j exp(-(S_j - min S)/lambda), the softmax of
   §13.3 with the min-normalisation that keeps the exponent from underflowing;
6. update: u_t <- sum_k w_k (u_t + eps_k,t), the weighted average of the bounded samples (§13.4);
7. smoothing: the 9-tap quadratic Savitzky-Golay filter [-21, 14, 39, 54, 59, 54, 39, 14, -21]/231,
   the sequence padded in front with the four controls sent before (sampled at model_dt) and at
   the end with its last value; then the limits of step 2, and the speed limits, applied to it
   (Nav2's applyControlSequenceConstraints);
8. send and warm start: speed_ref = u_0's speed, steer_ref = the steer reference sent last +
   u_0's rate * dt; the sequence is shifted by the control period (a fraction dt/model_dt of a
   model step, by linear interpolation; the last value is held).

Controls: speed and steer-RATE references. The forklift's inputs are speed and steer angle (§7);
the steer loop gets the angle, integrated here from the rate. Sampling the rate makes the
steer-rate limit a plain clamp of the samples and each sample's steer a random walk, smooth and
able to hold a deviation over the horizon. Sampling the angle (Nav2's Ackermann wz is the analogue:
a curvature) with the rate clamp makes samples that jitter about the nominal: measured on s_curve
(path_align weight 10), a max |e_y| of 2.6-4 cm against 1.7 cm; and before path_align learnt to give
way to obstacles (below), such samples never passed a 1 m box on the straight path; rate samples did.
A curvature limit needs no clamp: |delta| <= steer_angle_max is the minimum turning radius
L/tan(delta_max) (§7.1).

Critics (all costs per rollout, added to S; weight 0 removes a critic). Default weights are Nav2's
source defaults but for path_align: Nav2 has 10 (14 in its nav2_params.yaml); a forklift must hold
its line, and the max |e_y| in the 90-degree aisle turn is 2.6, 1.9 and 1.5 cm with 10, 14 and 20
(kinematic loop of the tests), 3.8, 3.4 and 2.8 cm in the full FMI cascade. The last column names
the Nav2 critic followed.

| critic         | weight | cost per rollout (details: the critic's docstring)                          | Nav2                |
|----------------|-------:|-----------------------------------------------------------------------------|---------------------|
| path_align     |  20.0  | mean distance of the poses to the path; off while the path ahead is blocked | PathAlignCritic     |
| path_follow    |   5.0  | mean distance of the poses to where the speed profile puts the truck then   | PathFollowCritic    |
| path_angle     |   2.2  | when the truck points > 45 deg off the path-follow target: heading error    | PathAngleCritic     |
| goal           |   5.0  | within 1.4 m of the stop point (cusp or end): mean distance to it           | GoalCritic          |
| goal_angle     |   3.0  | within 0.5 m of the stop point: mean heading error to the path there        | GoalAngleCritic     |
| obstacle       |   3.81 | footprint hit: collision_cost; else mean inflation cost of the clearance    | CostCritic          |
| constraint     |   4.0  | sum dt * speed beyond the speed limits and the lateral-acceleration limit   | ConstraintCritic    |
| path_speed     |   4.0  | sum dt * speed reference above the path's speed profile                     | (forklift addition) |
| prefer_forward |   5.0  | sum dt * speed against the segment's direction (off within 0.5 m of stop)   | PreferForwardCritic |
| twirling       |   0.0  | mean abs(yaw rate); off, as in Nav2's default critic list                   | TwirlingCritic      |

Deviations from Nav2, and why:
- Nav2 aims path_follow's last pose at the path point just beyond the furthest point any rollout
  reached (so the robot runs at vx_max). A forklift path carries a speed profile (tip-over,
  approach, stops at cusps, controllers/path.py), so path_follow compares the poses with where
  that profile, driven from the truck's foot point, puts it at their times (the horizon's end only
  while obstacles block the path, as Nav2), and path_speed charges speed references beyond the
  profile. With the last pose alone (and accel_max 1.5 m/s^2) the truck crept the last 7 cm to a
  cusp at 1-3 cm/s, too slow for the cascade's speed loop to move it; without path_speed the goal
  critic rushed the last 1.4 m at 0.47 m/s where the profile allows 0.3 m/s.
- Controls (v, steer rate), see above; the rollout models the speed and steer loops' lags.
- Stops: the local path is the current direction segment, its end (a cusp or the path's end) the
  goal of the goal critics (Nav2's enforce_path_inversion); the segment changes when the truck
  has stopped at the cusp, as in PathLQR. prefer_forward means "the segment's direction".
- model_dt need not equal the control period (Nav2 requires it for shifting): the shift is
  fractional and the Savitzky-Golay history is the sent controls sampled at model_dt.
- The Savitzky-Golay filter is a plain convolution; Nav2 filters in place, so its taps before
  the current sample see already-smoothed values. The history is updated once per sent control,
  not once per iteration.
- Noise is drawn anew each control period from a seeded generator (Nav2's default reuses one
  noise draw, regenerate_noises = false).
- Footprint collision, coarse to fine: the circumscribed circle, a cover of circles on the
  distance transform, then the outline samples only where the circles come close (Nav2 checks
  the footprint only above the circumscribed cost). The outline is sampled every
  footprint_sample_spacing and counts as lethal within half that spacing of an obstacle, on a
  clearance that is a lower bound, so a pose passed as free is free. As in Nav2 only every
  trajectory_point_step-th pose is checked: an obstacle thinner than the travel between two
  checked poses (15 cm at cruise) can slip between them.
- Path samples count as blocked where the footprint, posed on the path, would hit an obstacle
  (Nav2 tests the cost at the path point; a forklift is 3.6 m long). path_align skips them and
  switches off, as Nav2's does, while they are more than 7 % of the path ahead; path_follow aims
  at the first free sample.
- When every rollout collides, Nav2 resets and retries, then fails; here the tracker commands a
  stop (speed 0, steer held), resets the sequence and reports ``blocked``.
- No latency prediction of the pose (the master's Gauss-Seidel step has no computational delay).

Units: SI. Arrays inside are time-major: (T, K) (time step, sample), controls (T, 2, K); float32,
which takes 4.8 ms a step at K = 1000, T = 56 against 7.8 ms in float64 (benchmarks/mppi.py).
"""

from __future__ import annotations

import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields
from pathlib import Path as FilePath
from typing import Any, NamedTuple, Sequence

import numpy as np
from scipy.ndimage import distance_transform_edt

from forklift_cosim.plant.params import ParameterError, PlantParams

from .path import SpeedProfileSettings, load_path, shared_setting, wrap_angle
from .tracker_settings import check_finite, check_positive_or_none, nested, setting

FLOAT = np.float32
SAVITZKY_GOLAY = np.array([-21.0, 14.0, 39.0, 54.0, 59.0, 54.0, 39.0, 14.0, -21.0]) / 231.0
SAVITZKY_GOLAY_HISTORY = 4  # controls sent before the sequence that pad the filter in front
# rad: beyond this heading error the truck is joining its path and keeps to Path.join_speed, as PathLQR and
# PathMPC do beyond their heading allowance (PathLQRSettings.heading_error_max, 0.2 rad)
JOIN_HEADING_ERROR = 0.2


# --- settings ----------------------------------------------------------------------------------------------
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


# --- the pieces of the update: softmax, Savitzky-Golay -------------------------------------------------------
def softmax_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """w_k = exp(-(S_k - min S)/lambda), normalised to sum 1 (§13.3). Float64."""
    shifted = np.asarray(costs, dtype=float) - np.min(costs)
    weights = np.exp(-shifted / temperature)
    return weights / weights.sum()


def savitzky_golay(sequence: np.ndarray, history: np.ndarray) -> np.ndarray:
    """The 9-tap quadratic Savitzky-Golay smoothing of each row of `sequence` (n, T).

    history (n, 4): the four values before the sequence, oldest first; the end is padded with the
    last value (as Nav2 does)."""
    tail = np.repeat(sequence[:, -1:], 4, axis=1)
    padded = np.concatenate([history, sequence, tail], axis=1)
    windows = np.lib.stride_tricks.sliding_window_view(padded, 9, axis=1)
    return windows @ SAVITZKY_GOLAY


# --- obstacles and the costmap -------------------------------------------------------------------------------
OBSTACLES_ALLOWED = ("'' (none), JSON polygons [[[x, y], ...], ...] (m), or a .json file holding "
                     "{\"polygons\": [...]} and/or {\"grid\": {\"resolution\": m, \"origin\": [x, y], "
                     "\"occupied\": [[0/1, ...], ...]}}")


class OccupancyGrid(NamedTuple):
    """Occupied cells: occupied[j, i] covers x in origin_x + [i, i+1)*resolution, y likewise with j."""

    occupied: np.ndarray  # bool (ny, nx)
    origin: tuple[float, float]  # m, corner of cell [0, 0]
    resolution: float  # m


def parse_obstacles(spec: str) -> tuple[list[np.ndarray], list[OccupancyGrid]]:
    """Polygons ((n, 2) arrays, n >= 3, m) and occupancy grids from the `obstacles` parameter.

    '' means none. A string starting with '[' is a JSON list of polygons. Otherwise it names a .json
    file with "polygons" (same list) and/or "grid": {"resolution": r, "origin": [x0, y0],
    "occupied": rows}, row j holding the cells at y0 + j*r (the first row is the lowest y), non-zero
    meaning occupied."""
    text = spec.strip()
    if not text:
        return [], []
    try:
        if text.startswith("["):
            data = {"polygons": json.loads(text)}
        else:
            file = FilePath(text)
            if file.suffix.lower() != ".json" or not file.is_file():
                raise ValueError("not a readable .json file")
            data = json.loads(file.read_text())
            if not isinstance(data, dict) or not ({"polygons", "grid"} & set(data)):
                raise ValueError("the file has neither 'polygons' nor 'grid'")
        polygons = []
        for polygon in data.get("polygons", []):
            points = np.asarray(polygon, dtype=float)
            if points.ndim != 2 or points.shape[1] != 2 or len(points) < 3 or not np.all(np.isfinite(points)):
                raise ValueError(f"polygon {polygon!r:.60} is not a list of >= 3 finite [x, y]")
            polygons.append(points)
        grids = []
        if "grid" in data:
            grid = data["grid"]
            occupied = np.asarray(grid["occupied"], dtype=float) != 0.0
            resolution = float(grid["resolution"])
            origin = (float(grid["origin"][0]), float(grid["origin"][1]))
            if occupied.ndim != 2 or occupied.size == 0 or not resolution > 0.0:
                raise ValueError("grid needs a 2-D 'occupied' and a 'resolution' > 0")
            grids.append(OccupancyGrid(occupied, origin, resolution))
    except (OSError, ValueError, KeyError, IndexError, TypeError) as error:
        raise ParameterError("obstacles", _short(spec), f"{OBSTACLES_ALLOWED} ({error})") from error
    return polygons, grids


def _points_in_polygon(px: np.ndarray, py: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which points (px, py) lie inside the polygon."""
    inside = np.zeros(px.shape, dtype=bool)
    for (x1, y1), (x2, y2) in zip(polygon, np.roll(polygon, -1, axis=0)):
        crosses = (y1 > py) != (y2 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (px < x_cross)
    return inside


class Costmap:
    """Occupied cells and their distance field on a regular grid covering the path and the obstacles.

    A cell is occupied when its centre lies in a polygon or a polygon's edge crosses it, so the
    polygons lie within the occupied cells. clearance(x, y): the distance [m] between the centres of
    the point's cell and of the nearest occupied cell, less a cell diagonal: a lower bound of the
    point's distance to the obstacles, 0 in and next to an occupied cell, FAR off the map (the map
    reaches well beyond the path and the obstacles; nothing is known out there)."""

    FAR = 1.0e3  # m, clearance off the map

    def __init__(self, polygons: Sequence[np.ndarray], grids: Sequence[OccupancyGrid],
                 bounds: tuple[float, float, float, float], resolution: float):
        x_min, y_min, x_max, y_max = bounds
        for polygon in polygons:
            x_min, y_min = min(x_min, polygon[:, 0].min()), min(y_min, polygon[:, 1].min())
            x_max, y_max = max(x_max, polygon[:, 0].max()), max(y_max, polygon[:, 1].max())
        for grid in grids:
            ny, nx = grid.occupied.shape
            x_min, y_min = min(x_min, grid.origin[0]), min(y_min, grid.origin[1])
            x_max = max(x_max, grid.origin[0] + nx * grid.resolution)
            y_max = max(y_max, grid.origin[1] + ny * grid.resolution)
        self.resolution = resolution
        self.origin = (x_min, y_min)
        nx = int(math.ceil((x_max - x_min) / resolution)) + 1
        ny = int(math.ceil((y_max - y_min) / resolution)) + 1
        occupied = np.zeros((ny, nx), dtype=bool)
        for polygon in polygons:
            self._rasterise_polygon(occupied, polygon)
        centres_x = x_min + (np.arange(nx) + 0.5) * resolution
        centres_y = y_min + (np.arange(ny) + 0.5) * resolution
        for grid in grids:
            gi = np.floor((centres_x - grid.origin[0]) / grid.resolution).astype(int)
            gj = np.floor((centres_y - grid.origin[1]) / grid.resolution).astype(int)
            ok_i = (gi >= 0) & (gi < grid.occupied.shape[1])
            ok_j = (gj >= 0) & (gj < grid.occupied.shape[0])
            block = grid.occupied[np.ix_(gj[ok_j], gi[ok_i])]
            occupied[np.ix_(ok_j, ok_i)] |= block
        self.occupied = occupied
        distance = (distance_transform_edt(~occupied) * resolution if occupied.any()
                    else np.full(occupied.shape, self.FAR))
        clearance = np.maximum(distance - math.sqrt(2.0) * resolution, 0.0)
        # A border of FAR cells: indices clipped into it read "free, far" for any point off the map.
        self._clearance = np.pad(clearance, 1, constant_values=self.FAR).astype(FLOAT)
        self._flat = self._clearance.ravel()
        self._nx = nx + 2
        self._shape = (ny, nx)

    def _rasterise_polygon(self, occupied: np.ndarray, polygon: np.ndarray) -> None:
        res = self.resolution
        x0, y0 = self.origin
        i0 = max(int((polygon[:, 0].min() - x0) / res) - 1, 0)
        j0 = max(int((polygon[:, 1].min() - y0) / res) - 1, 0)
        i1 = min(int((polygon[:, 0].max() - x0) / res) + 2, occupied.shape[1])
        j1 = min(int((polygon[:, 1].max() - y0) / res) + 2, occupied.shape[0])
        cx, cy = np.meshgrid(x0 + (np.arange(i0, i1) + 0.5) * res, y0 + (np.arange(j0, j1) + 0.5) * res)
        occupied[j0:j1, i0:i1] |= _points_in_polygon(cx, cy, polygon)
        # The edges too, so a polygon thinner than a cell still blocks.
        for start, end in zip(polygon, np.roll(polygon, -1, axis=0)):
            count = max(2, int(math.ceil(np.hypot(*(end - start)) / (0.5 * res))) + 1)
            t = np.linspace(0.0, 1.0, count)[:, None]
            points = start + t * (end - start)
            i = np.floor((points[:, 0] - x0) / res).astype(int)
            j = np.floor((points[:, 1] - y0) / res).astype(int)
            occupied[j, i] = True

    def clearance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Clearance [m] at the points (any shape, float32)."""
        inv = FLOAT(1.0 / self.resolution)
        # Column and row in the bordered grid, clipped into the border (truncation = floor once >= 0).
        i = (x - FLOAT(self.origin[0] - self.resolution)) * inv
        np.clip(i, 0.0, FLOAT(self._nx - 1), out=i)
        j = (y - FLOAT(self.origin[1] - self.resolution)) * inv
        np.clip(j, 0.0, FLOAT(self._shape[0] + 1), out=j)
        flat = j.astype(np.intp)
        flat *= self._nx
        flat += i.astype(np.intp)
        return self._flat.take(flat)


class Footprint:
    """The truck's outline in its own frame (x forward along the heading, y left), from the fork tips
    to the counterweight, and the views of it that the collision check uses:

    - the circumscribed circle about the rectangle's centre;
    - circles of equal radius centred on the long axis that together cover the rectangle, each
      covering one slice of it;
    - outline samples every `spacing` m (corners included), grouped by the slice they lie in."""

    def __init__(self, front: float, rear: float, half_width: float, spacing: float):
        self.front, self.rear, self.half_width, self.spacing = front, rear, half_width, spacing
        length = front + rear
        self.centre_offset = FLOAT(0.5 * (front - rear))
        self.circumscribed_radius = math.hypot(0.5 * length, half_width)
        count = max(1, math.ceil(length / half_width))
        pitch = length / count
        self.circle_offsets = (-rear + pitch * (np.arange(count) + 0.5)).astype(FLOAT)
        self.circle_radius = float(math.hypot(0.5 * pitch, half_width))
        sides = []
        for start, end in zip(self._corners_local(), np.roll(self._corners_local(), -1, axis=0)):
            samples = max(1, math.ceil(np.hypot(*(end - start)) / spacing))
            sides.append(start + (np.arange(samples)[:, None] / samples) * (end - start))
        outline = np.concatenate(sides).astype(FLOAT)
        owner = np.clip(np.floor((outline[:, 0] + rear) / pitch).astype(int), 0, count - 1)
        self.outline_slices = [(outline[owner == k, 0], outline[owner == k, 1]) for k in range(count)]

    @classmethod
    def of_truck(cls, plant: PlantParams, settings: PathMPPISettings, wheelbase: float) -> "Footprint":
        """Forks: fork tip at -fork_heel_x + fork_length ahead of the front axle; body to
        wheelbase + body_rear_overhang behind it, body_width wide."""
        return cls(-plant.fork_heel_x + plant.fork_length, wheelbase + settings.body_rear_overhang,
                   0.5 * settings.body_width, settings.footprint_sample_spacing)

    def _corners_local(self) -> np.ndarray:
        front, rear, half = self.front, self.rear, self.half_width
        return np.array([[front, half], [-rear, half], [-rear, -half], [front, -half]])

    def corners(self, x: float, y: float, yaw: float) -> np.ndarray:
        """(4, 2) world corners at a pose."""
        c, s = math.cos(yaw), math.sin(yaw)
        local = self._corners_local()
        return np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]])

    def check(self, costmap: "Costmap", x: np.ndarray, y: np.ndarray, yaw: np.ndarray, reach: float):
        """(clearance, near, lethal) for poses (any shape), coarse to fine:

        1. the circumscribed circle: poses farther than `reach` from every obstacle are done;
        2. the circle cover: each circle's clearance bounds its slice's from below;
        3. the outline samples of the slices whose circle comes within spacing/2 of an obstacle:
           the slice's clearance is then their least clearance less spacing/2 (every outline point
           is that close to a sample). clearance: the least over the slices, a lower bound of the
           footprint's. lethal: clearance < 0, or a circle centre in (or next to) an occupied cell,
           so a pose passed as free is free. near: clearance < spacing/2."""
        cos, sin = np.cos(yaw).ravel(), np.sin(yaw).ravel()
        x, y, shape = x.ravel(), y.ravel(), x.shape
        clearance = costmap.clearance(x + self.centre_offset * cos, y + self.centre_offset * sin)
        clearance -= FLOAT(self.circumscribed_radius)
        lethal = np.zeros(clearance.shape, dtype=bool)
        close = np.flatnonzero(clearance < FLOAT(reach))
        if close.size:
            cx, cy, cc, cs = x[close], y[close], cos[close], sin[close]
            band = FLOAT(0.5 * self.spacing)
            slices = np.stack([costmap.clearance(cx + offset * cc, cy + offset * cs)
                               for offset in self.circle_offsets])
            hit = (slices <= 0.0).any(axis=0)
            slices -= FLOAT(self.circle_radius)
            for (px, py), slice_clearance in zip(self.outline_slices, slices):
                flagged = np.flatnonzero((slice_clearance < band) & ~hit)
                if flagged.size:
                    fx, fy, fc, fs = cx[flagged, None], cy[flagged, None], cc[flagged, None], cs[flagged, None]
                    points = costmap.clearance(fx + fc * px - fs * py, fy + fs * px + fc * py)
                    slice_clearance[flagged] = points.min(axis=1) - band
            clearance[close] = slices.min(axis=0)
            lethal[close] = hit | (clearance[close] < 0.0)
        near = clearance < FLOAT(0.5 * self.spacing)
        return clearance.reshape(shape), near.reshape(shape), lethal.reshape(shape)


# --- the motion model ------------------------------------------------------------------------------------------
class Rollouts(NamedTuple):
    """K rollouts of T steps, time-major (T, K), float32. Poses at the END of each step; speed, steer
    and yaw rate are the step's mean values; commands are the bounded noised controls."""

    x: np.ndarray  # m, front-axle centre
    y: np.ndarray
    yaw: np.ndarray  # rad, unwrapped
    speed: np.ndarray  # m/s
    steer: np.ndarray  # rad
    yaw_rate: np.ndarray  # rad/s
    curvature: np.ndarray  # 1/m, -tan(steer)/L: yaw per metre of signed travel
    progress: np.ndarray  # m, sigma * integral of v dt: arc travelled along the segment's direction
    speed_ref: np.ndarray  # m/s, the bounded speed controls
    steer_rate: np.ndarray  # rad/s, the bounded steer-rate controls
    steer_ref: np.ndarray  # rad, the steer reference they integrate to
    dt: float  # s per step


class ForkliftModel:
    """Rear-steer kinematics of the front-axle point, with first-order speed and steer loops.

    Controls are (T, 2, K) arrays: time step, axis (0: speed reference [m/s], 1: steer-reference
    RATE [rad/s]), sample. The steer reference is the integral of its rate from the one sent last.
    Per step of dt: v_{t+1} = v_t + a_v (u_v,t - v_t), delta likewise towards the steer reference,
    with a = 1 - exp(-dt/tau) (the exact discretisation of a first-order lag; a = 1 with no lag).
    Over the step the mean speed and steer give yaw' = -v tan(delta)/L, and the position moves
    along the mid-step heading."""

    def __init__(self, wheelbase: float, steer_angle_max: float, settings: PathMPPISettings):
        self.wheelbase = wheelbase
        self.steer_angle_max = steer_angle_max
        self.dt = settings.model_dt
        self.accel_max = settings.accel_max
        self.steer_rate_max = settings.steer_rate_max
        self._gains = np.array([[_lag_gain(settings.speed_time_constant, self.dt)],
                                [_lag_gain(settings.steer_time_constant, self.dt)]], dtype=FLOAT)

    def bound(self, controls: np.ndarray, last_speed: float, last_steer: float, first_dt: float) -> np.ndarray:
        """Nav2's sample bounds, in place, and the references they give, (T, 2, K): speed, steer angle.

        Each speed within accel_max*dt of the one before, from the speed sent last; each steer rate
        within +-steer_rate_max, and its integral, the steer reference, within +-steer_angle_max
        from the steer reference sent last (a rate that would pass the stop is cut to reach it).
        dt = first_dt (the control period: the first control is sent and held that long) for t = 0,
        model_dt after."""
        rate_max, limit = FLOAT(self.steer_rate_max), FLOAT(self.steer_angle_max)
        speed, rate = controls[:, 0], controls[:, 1]
        np.clip(rate, -rate_max, rate_max, out=rate)
        references = np.empty_like(controls)
        steer = references[:, 1]
        previous_speed = np.full(controls.shape[2], last_speed, dtype=FLOAT)
        previous_steer = np.full(controls.shape[2], last_steer, dtype=FLOAT)
        bound = np.empty(controls.shape[2], dtype=FLOAT)
        # (dt, speed change allowed, 1/dt) for the first step and for the others
        steps = [(FLOAT(dt), FLOAT(self.accel_max * dt), FLOAT(1.0 / dt)) for dt in (first_dt, self.dt)]
        minimum, maximum = np.minimum, np.maximum
        for t in range(controls.shape[0]):
            dt, change, inverse = steps[0 if t == 0 else 1]
            row = speed[t]
            np.add(previous_speed, change, out=bound)
            minimum(row, bound, out=row)
            np.subtract(previous_speed, change, out=bound)
            maximum(row, bound, out=row)
            previous_speed = row
            angle = steer[t]
            np.multiply(rate[t], dt, out=angle)
            angle += previous_steer
            minimum(angle, limit, out=angle)
            maximum(angle, -limit, out=angle)
            np.subtract(angle, previous_steer, out=rate[t])
            np.multiply(rate[t], inverse, out=rate[t])
            previous_steer = angle
        references[:, 0] = speed
        return references

    def rollout(self, pose: tuple[float, float, float], speed0: float, steer0: float,
                controls: np.ndarray, references: np.ndarray, sigma: int) -> Rollouts:
        """Roll bounded controls out (T, 2, K; `references` from bound()) from the pose [m, m, rad],
        measured speed and steer angle; sigma (+1/-1) is the direction of the path segment (the
        sign of `progress`)."""
        initial = np.array([[speed0], [steer0]], dtype=FLOAT)
        means = _step_means(_first_order(references, initial, self._gains), initial)
        speed, steer = means[:, 0], means[:, 1]
        dt = FLOAT(self.dt)
        curvature = np.tan(steer)
        curvature *= FLOAT(-1.0 / self.wheelbase)
        yaw_rate = speed * curvature
        dyaw = yaw_rate * dt
        yaw = _cumulative_sum(dyaw, FLOAT(pose[2]))
        mid_yaw = yaw - FLOAT(0.5) * dyaw
        step = speed * dt
        moves = np.empty((references.shape[0], 3, references.shape[2]), dtype=FLOAT)
        np.multiply(step, np.cos(mid_yaw), out=moves[:, 0])
        np.multiply(step, np.sin(mid_yaw), out=moves[:, 1])
        np.multiply(step, FLOAT(sigma), out=moves[:, 2])
        travel = _cumulative_sum(moves, np.array([[pose[0]], [pose[1]], [0.0]], dtype=FLOAT))
        return Rollouts(travel[:, 0], travel[:, 1], yaw, speed, steer, yaw_rate, curvature, travel[:, 2],
                        references[:, 0], controls[:, 1], references[:, 1], self.dt)


def _lag_gain(time_constant: float, dt: float) -> float:
    return 1.0 - math.exp(-dt / time_constant) if time_constant > 0.0 else 1.0


def _first_order(commands: np.ndarray, initial: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """State at the end of each step of first-order lags driven by commands (T, n, K), gains (n, 1)."""
    out = np.empty_like(commands)
    state = np.broadcast_to(initial, commands.shape[1:])
    keep = FLOAT(1.0) - gains
    for t in range(commands.shape[0]):
        state = np.multiply(state, keep, out=out[t])
        state += gains * commands[t]
    return out


def _step_means(ends: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """Mean over each step (trapezoid) of a state given at the steps' ends (T, ...)."""
    means = np.empty_like(ends)
    np.add(ends[0], initial, out=means[0])
    np.add(ends[1:], ends[:-1], out=means[1:])
    means *= FLOAT(0.5)
    return means


def _cumulative_sum(steps: np.ndarray, initial) -> np.ndarray:
    """initial + cumulative sum over the first axis. Row by row: numpy's cumsum along axis 0 is
    about three times slower on (T, K) float32."""
    out = np.empty_like(steps)
    np.add(steps[0], initial, out=out[0])
    for t in range(1, steps.shape[0]):
        np.add(out[t - 1], steps[t], out=out[t])
    return out


# --- path geometry for the critics ---------------------------------------------------------------------------
class SegmentGeometry:
    """One direction segment of the path as float32 arrays for vectorised look-ups.

    Samples are uniform in arc length; chords (dx, dy) and their unit vectors (tx, ty) point along
    increasing s, the direction of travel. free[i]: the truck's footprint, posed on the path at
    sample i, clears the obstacles (Nav2 tests the path point's cost; a forklift is long)."""

    def __init__(self, path, segment: int, costmap: Costmap | None, footprint: Footprint, lookahead: float):
        first, last = path.segment_bounds(segment)
        sl = slice(first, last + 1)
        self.segment = segment
        self.first, self.last = first, last
        self.direction = int(path.direction[first])
        self.s_first, self.s_last = float(path.s[first]), float(path.s[last])
        self.spacing = (self.s_last - self.s_first) / (last - first)
        self.x = path.x[sl].astype(FLOAT)
        self.y = path.y[sl].astype(FLOAT)
        dx, dy = np.diff(path.x[sl]), np.diff(path.y[sl])
        chord = np.hypot(dx, dy)
        # One more chord than needed (a copy of the last) so index n-1 with weight 0 is valid.
        self.dx, self.dy = np.append(dx, dx[-1]).astype(FLOAT), np.append(dy, dy[-1]).astype(FLOAT)
        self.tx, self.ty = (np.append(dx / chord, dx[-1] / chord[-1]).astype(FLOAT),
                            np.append(dy / chord, dy[-1] / chord[-1]).astype(FLOAT))
        if costmap is None:
            self.free = np.ones(last - first + 1, dtype=bool)
        else:
            _, near, lethal = footprint.check(costmap, self.x, self.y, path.heading[sl].astype(FLOAT), 0.0)
            self.free = ~(near | lethal)
        self.end_xy = (float(path.x[last]), float(path.y[last]))
        self.end_heading = float(path.heading[last])
        self.lookahead = lookahead
        self.refresh_speed(path)

    def refresh_speed(self, path) -> None:
        """Read the path's speed profile again (it changes with the load, Path.update_load)."""
        samples = path.s[self.first:self.last + 1].tolist()
        # |reference speed| at each sample (the acceleration envelope read `lookahead` ahead).
        self._reference = [abs(path.reference_speed(s, self.segment, self.lookahead)) for s in samples]
        self.speed_limit = np.array(self._reference + self._reference[-1:], dtype=FLOAT)  # one extra, as dx

    def index(self, s: np.ndarray):
        """(i, w): sample index and weight of arc length s [m] (clamped to the segment)."""
        u = (s - FLOAT(self.s_first)) * FLOAT(1.0 / self.spacing)
        np.clip(u, 0.0, FLOAT(self.last - self.first), out=u)
        whole = np.floor(u)
        return whole.astype(np.intp), u - whole

    def point(self, s: np.ndarray):
        i, w = self.index(s)
        return self.x[i] + w * self.dx[i], self.y[i] + w * self.dy[i], i

    def profile_schedule(self, s0: float, steps: int, dt: float, speeds: list | None = None) -> np.ndarray:
        """(steps,) arc length [m] the speed profile reaches from s0 at the end of each step of dt
        (Euler): where the truck would be if it drove the profile from here. speeds, if given, gets
        the profile's |speed| [m/s] during each step."""
        reference, s_first, s_last, inv = self._reference, self.s_first, self.s_last, 1.0 / self.spacing
        last = len(reference) - 1
        s = min(max(s0, s_first), s_last)
        schedule = []
        for _ in range(steps):
            u = (s - s_first) * inv
            i = min(int(u), last - 1)
            speed = reference[i] + (u - i) * (reference[i + 1] - reference[i])
            if speeds is not None:
                speeds.append(speed)
            s = min(s + speed * dt, s_last)
            schedule.append(s)
        return np.array(schedule, dtype=FLOAT)

    def first_free_from(self, s: float) -> float:
        """The arc length of the first free sample at or after s (the segment's end if none)."""
        i = int(min(max(round((s - self.s_first) / self.spacing), 0), self.last - self.first))
        free = np.flatnonzero(self.free[i:])
        return self.s_first + (i + free[0]) * self.spacing if free.size else self.s_last


class PathMatch(NamedTuple):
    """The strided rollout poses matched to the path: foot arc length, distance, whether the matched
    sample is free of obstacles, and the profile speed there. (T', K) each."""

    s: np.ndarray
    distance: np.ndarray
    free: np.ndarray
    speed_limit: np.ndarray


@dataclass
class CriticContext:
    """What the critics know besides the rollouts, for one control period."""

    segment: SegmentGeometry
    pose: tuple[float, float, float]  # measured front-axle pose
    s0: float  # m, the truck's foot point on the path
    distance_to_stop: float  # m, along the path to the segment's end (cusp or path end)
    target_s: float  # m, where the speed profile puts the truck at the horizon's end (first free sample)
    target_xy: tuple[float, float]  # m, the path point there
    schedule_x: np.ndarray  # (T',) m, where the profile puts the truck at the strided poses' times,
    schedule_y: np.ndarray  # the last one at the target
    schedule_free: np.ndarray  # (T',) bool: that path sample is free (the target always is)
    blocked_ahead: bool  # obstacles block the path ahead (PathAlignCritic.max_blocked_ratio)
    stride: int  # critics that look at poses look at every stride-th one (ending at the last)
    settings: PathMPPISettings
    costmap: Costmap | None
    footprint: Footprint
    _match: tuple[Rollouts, PathMatch] | None = None

    @property
    def direction(self) -> int:
        return self.segment.direction

    def strided(self, array: np.ndarray) -> np.ndarray:
        """Every stride-th row of a (T, ...) array, the last one included."""
        return array[(len(array) - 1) % self.stride::self.stride]

    def path_match(self, rollouts: Rollouts) -> PathMatch:
        """The foot points of the strided poses: first guess s0 + the arc travelled, then one
        Gauss-Newton step along the chord (cached for the other critics of these rollouts)."""
        if self._match is None or self._match[0] is not rollouts:
            seg = self.segment
            px, py = self.strided(rollouts.x), self.strided(rollouts.y)
            s = self.strided(rollouts.progress) + FLOAT(self.s0)
            rx, ry, i = seg.point(s)
            s += (px - rx) * seg.tx[i] + (py - ry) * seg.ty[i]
            rx, ry, i = seg.point(s)
            self._match = rollouts, PathMatch(s, _distance(px - rx, py - ry), seg.free[i], seg.speed_limit[i])
        return self._match[1]


# --- critics ---------------------------------------------------------------------------------------------------
class Critic(ABC):
    """A weighted cost per rollout. Subclasses set `name` (the weight's name in CriticWeights)."""

    name: str = ""

    def __init__(self, weight: float):
        self.weight = weight

    @abstractmethod
    def cost(self, rollouts: Rollouts, context: CriticContext) -> np.ndarray:
        """Weighted cost of each rollout, shape (K,)."""


class PathAlignCritic(Critic):
    """Mean distance of the strided poses to the path; poses matched to blocked samples skipped.

    Off while obstacles block the path ahead (context.blocked_ahead: more than max_blocked_ratio of
    the samples from the truck to check_distance ahead, or to the path-follow target if that is
    farther; Nav2's max_path_occupancy_ratio and occupancy_check_min_distance): then the way around
    matters, not the path."""

    name = "path_align"
    max_blocked_ratio = 0.07
    check_distance = 2.0  # m

    @classmethod
    def blocked_ahead(cls, segment: "SegmentGeometry", s0: float, target_s: float) -> bool:
        first, last = segment.index(np.array([s0, max(s0 + cls.check_distance, target_s)], dtype=FLOAT))[0]
        blocked = np.count_nonzero(~segment.free[first:last + 1])
        return bool(blocked > 2 and blocked > cls.max_blocked_ratio * (last - first + 1))

    def cost(self, rollouts, context):
        if context.blocked_ahead:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        match = context.path_match(rollouts)
        counted = match.free.sum(axis=0)
        total = np.where(match.free, match.distance, FLOAT(0.0)).sum(axis=0)
        return self.weight * total / np.maximum(counted, 1)


class PathFollowCritic(Critic):
    """Mean distance of the strided poses to where the speed profile puts the truck at their times,
    the last one to the horizon's target; schedule points on blocked samples skipped, and only the
    last one counted while obstacles block the path ahead (Nav2: the last pose to its target)."""

    name = "path_follow"

    def cost(self, rollouts, context):
        if context.blocked_ahead:
            tx, ty = context.target_xy
            return self.weight * _distance(rollouts.x[-1] - FLOAT(tx), rollouts.y[-1] - FLOAT(ty))
        distance = _distance(context.strided(rollouts.x) - context.schedule_x[:, None],
                             context.strided(rollouts.y) - context.schedule_y[:, None])
        free = context.schedule_free
        return self.weight * distance[free].mean(axis=0)


class PathAngleCritic(Critic):
    """When the truck's travel heading points away from the target by more than max_angle: the
    last pose's travel-heading error to the target (0 otherwise)."""

    name = "path_angle"
    max_angle = math.pi / 4  # Nav2's max_angle_to_furthest
    threshold = 0.5  # m from the stop point: off there (Nav2's threshold_to_consider)

    def cost(self, rollouts, context):
        if context.distance_to_stop < self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        tx, ty = context.target_xy
        x, y, yaw = context.pose
        reverse = math.pi if context.direction < 0 else 0.0
        if abs(wrap_angle(math.atan2(ty - y, tx - x) - yaw - reverse)) < self.max_angle:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        bearing = np.arctan2(FLOAT(ty) - rollouts.y[-1], FLOAT(tx) - rollouts.x[-1])
        return self.weight * np.abs(_wrap(bearing - rollouts.yaw[-1] - FLOAT(reverse)))


class GoalCritic(Critic):
    """Within threshold of the stop point: mean distance of the strided poses to it."""

    name = "goal"
    threshold = 1.4  # m along the path, Nav2's threshold_to_consider

    def cost(self, rollouts, context):
        if context.distance_to_stop > self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        gx, gy = context.segment.end_xy
        distance = _distance(context.strided(rollouts.x) - FLOAT(gx), context.strided(rollouts.y) - FLOAT(gy))
        return self.weight * distance.mean(axis=0)


class GoalAngleCritic(Critic):
    """Within threshold of the stop point: mean heading error to the path heading there."""

    name = "goal_angle"
    threshold = 0.5  # m, Nav2's threshold_to_consider

    def cost(self, rollouts, context):
        if context.distance_to_stop > self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        error = _wrap(context.strided(rollouts.yaw) - FLOAT(context.segment.end_heading))
        return self.weight * np.abs(error).mean(axis=0)


class ObstacleCritic(Critic):
    """Footprint against the costmap at the strided poses (Nav2's CostCritic with consider_footprint).

    A lethal pose costs the rollout collision_cost; a pose within spacing/2 (footprint_sample_spacing)
    critical_cost; a clear one exp(-cost_scaling*clearance) within inflation_radius (not within near_goal_distance
    of the stop point, where the goal may well sit next to obstacles). The costs are averaged
    over the poses and weighted; collision_cost is added unweighted."""

    name = "obstacle"
    near_goal_distance = 0.5  # m, Nav2's near_goal_distance

    def cost(self, rollouts, context):
        st = context.settings
        x, y, yaw = context.strided(rollouts.x), context.strided(rollouts.y), context.strided(rollouts.yaw)
        clearance, near, lethal = context.footprint.check(context.costmap, x, y, yaw, st.inflation_radius)
        if context.distance_to_stop > self.near_goal_distance:
            pose_cost = np.where(clearance < FLOAT(st.inflation_radius),
                                 np.exp(FLOAT(-st.cost_scaling) * np.maximum(clearance, FLOAT(0.0))), FLOAT(0.0))
        else:
            pose_cost = np.zeros_like(clearance)
        pose_cost = np.where(near, FLOAT(st.critical_cost), pose_cost)
        return self.weight * pose_cost.mean(axis=0) + np.where(lethal.any(axis=0), st.collision_cost, 0.0)


class ConstraintCritic(Critic):
    """sum_t dt * (speed beyond [speed_min, speed_max] + |v| beyond the lateral-acceleration limit
    sqrt(a_lat * L / |tan delta|)) [m]."""

    name = "constraint"

    def cost(self, rollouts, context):
        st = context.settings
        v = rollouts.speed
        excess = np.maximum(v - FLOAT(st.speed_max), FLOAT(0.0)) + np.maximum(FLOAT(st.speed_min) - v, FLOAT(0.0))
        with np.errstate(divide="ignore"):  # straight ahead the limit is infinite
            speed_limit = np.sqrt(FLOAT(st.lateral_accel_max) / np.abs(rollouts.curvature))
        excess += np.maximum(np.abs(v) - speed_limit, FLOAT(0.0))
        return self.weight * FLOAT(rollouts.dt) * excess.sum(axis=0)


class PathSpeedCritic(Critic):
    """sum over the strided poses of stride*dt * speed reference above the path's speed profile at
    the foot point [m] (a forklift addition: the profile carries the tip-over, approach and stop
    limits; like PathLQR, the reference is held to it, and the speed loop's lag stays below)."""

    name = "path_speed"

    def cost(self, rollouts, context):
        match = context.path_match(rollouts)
        excess = np.maximum(np.abs(context.strided(rollouts.speed_ref)) - match.speed_limit, FLOAT(0.0))
        return self.weight * FLOAT(rollouts.dt * context.stride) * excess.sum(axis=0)


class PreferForwardCritic(Critic):
    """sum_t dt * speed against the segment's direction [m], farther than threshold from the stop."""

    name = "prefer_forward"
    threshold = 0.5  # m, Nav2's threshold_to_consider

    def cost(self, rollouts, context):
        if context.distance_to_stop < self.threshold:
            return np.zeros(rollouts.x.shape[1], dtype=FLOAT)
        against = np.maximum(FLOAT(-context.direction) * rollouts.speed, FLOAT(0.0))
        return self.weight * FLOAT(rollouts.dt) * against.sum(axis=0)


class TwirlingCritic(Critic):
    """Mean |yaw rate| [rad/s]."""

    name = "twirling"

    def cost(self, rollouts, context):
        return self.weight * np.abs(rollouts.yaw_rate).mean(axis=0)


CRITICS: tuple[type[Critic], ...] = (PathAlignCritic, PathFollowCritic, PathAngleCritic, GoalCritic,
                                     GoalAngleCritic, ObstacleCritic, ConstraintCritic, PathSpeedCritic,
                                     PreferForwardCritic, TwirlingCritic)


def default_critics(weights: CriticWeights, with_obstacles: bool) -> list[Critic]:
    """One instance of every registered critic whose weight is > 0 (the obstacle critic only with a costmap)."""
    critics = []
    for cls in CRITICS:
        weight = getattr(weights, cls.name)
        if weight > 0.0 and (cls is not ObstacleCritic or with_obstacles):
            critics.append(cls(weight))
    return critics


def _distance(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """sqrt(dx^2 + dy^2); np.hypot is five times slower in float32."""
    return np.sqrt(dx * dx + dy * dy)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + FLOAT(math.pi)) % FLOAT(2.0 * math.pi) - FLOAT(math.pi)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


# --- the tracker -----------------------------------------------------------------------------------------------
class MPPIOutput(NamedTuple):
    steer_ref: float  # rad, within +-steer_angle_max
    speed_ref: float  # m/s, signed
    lateral_error: float  # m, e_y (left of the path heading positive), from the path projection
    heading_error: float  # rad, wrap(yaw - path heading)
    progress: float  # s/length, 0..1
    done: bool  # reached the end and stopped (latched until reset)
    curvature: float  # 1/m, at the foot point
    path_index: int  # nearest path sample
    segment: int  # direction segment (changes at cusps)
    effective_sample_size: float  # 1/sum(w^2), 1..K
    best_cost: float  # min_k S_k of the last iteration (critics + control cost)
    mean_cost: float  # mean_k S_k
    blocked: bool  # every rollout collided: the tracker commands a stop


class PathMPPITracker:
    """MPPI path tracker (module docstring). Same step() signature and contract outputs as
    PathLQRTracker; lateral_error, heading_error, progress and done come from the same path projection.

    critics: the critic instances (default: default_critics(settings.weights)); adding a critic is
    adding a Critic subclass to CRITICS (and its weight to CriticWeights) or passing an instance here.
    """

    def __init__(self, settings: PathMPPISettings | None = None, plant: PlantParams | None = None,
                 critics: Sequence[Critic] | None = None):
        self.settings = settings = settings or PathMPPISettings()
        settings.validate()
        self.plant = plant = plant or PlantParams()
        plant.validate()
        self.wheelbase = settings.wheelbase or plant.wheelbase
        self.steer_angle_max = settings.steer_angle_max or plant.steer_angle_max
        self.path = path = load_path(settings.path, settings.speed_profile, plant)
        self.model = ForkliftModel(self.wheelbase, self.steer_angle_max, settings)
        self.footprint = Footprint.of_truck(plant, settings, self.wheelbase)
        polygons, grids = parse_obstacles(settings.obstacles)
        self.costmap = None
        if polygons or grids:
            margin = self.footprint.front + self.footprint.rear + settings.inflation_radius + 2.0
            bounds = (path.x.min() - margin, path.y.min() - margin, path.x.max() + margin, path.y.max() + margin)
            self.costmap = Costmap(polygons, grids, bounds, settings.costmap_resolution)
        self.segments = [SegmentGeometry(path, k, self.costmap, self.footprint, settings.speed_lookahead)
                         for k in range(path.segment_count)]
        self.critics = list(critics) if critics is not None else default_critics(settings.weights,
                                                                                  self.costmap is not None)
        self._std = np.array([[settings.speed_std], [settings.steer_rate_std]], dtype=FLOAT)
        self._gamma_over_variance = (settings.gamma / self._std.astype(float) ** 2).astype(FLOAT)
        self.optimal_trajectory: np.ndarray | None = None  # (T, 2) x, y [m] when publish_trajectory
        self.reset()

    # --- state -----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self._hint: int | None = None
        self._done = False
        self._sequence: np.ndarray | None = None  # (2, T): speed [m/s], steer rate [rad/s]; None until the first step
        self._sent: list[list[float]] = []  # [age s, speed, steer rate, steer] of the controls sent, newest last
        self._rng = np.random.default_rng(self.settings.seed)
        self.optimal_trajectory = None

    def get_state(self) -> dict:
        """The mutable state as plain values and arrays (for FMU state save)."""
        return {"hint": self._hint, "done": self._done,
                "sequence": None if self._sequence is None else self._sequence.copy(),
                "sent": [list(entry) for entry in self._sent], "rng": self._rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        self._hint = state["hint"]
        self._done = bool(state["done"])
        self._sequence = None if state["sequence"] is None else np.array(state["sequence"], dtype=float)
        self._sent = [list(entry) for entry in state["sent"]]
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = state["rng"]

    # --- one control period ----------------------------------------------------------------------------------
    def step(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
             dt: float, fork_height: float = 0.0) -> MPPIOutput:
        """One control period: pose [m, rad] of the front axle, signed speed [m/s], measured steer
        angle [rad], payload [kg] and fork height [m] (the speed profile's tip-over limit; the
        kinematic rollout model does not depend on them), time since the last step dt [s] (the
        control is held that long; the warm start shifts by it)."""
        if not dt > 0.0:
            raise ParameterError("dt", dt, "a time step > 0 s")
        st = self.settings
        path = self.path
        if path.update_load(self.plant, payload_mass, fork_height):
            for segment in self.segments:
                segment.refresh_speed(path)
        proj, _, arrived = path.follow(x, y, v, self._hint, st.goal_tolerance, st.stop_speed)
        self._hint = proj.index
        e_theta = wrap_angle(yaw - proj.heading)
        progress = path.progress(proj)
        self._done = self._done or arrived
        last_speed, last_steer = (self._sent[-1][1], self._sent[-1][3]) if self._sent else (v, steer_angle)
        if self._done:
            return MPPIOutput(last_steer, 0.0, proj.e_y, e_theta, progress, True, proj.curvature,
                              proj.index, proj.segment, 0.0, 0.0, 0.0, False)
        segment = self.segments[proj.segment]
        if self._sequence is None:
            self._sequence = self.initial_sequence(proj)
        context = self._context(segment, (x, y, yaw), proj)
        history = self._history(v)
        state = ((x, y, yaw), v, steer_angle, last_speed, last_steer, dt)
        for _ in range(st.iteration_count):
            costs, weights = self._iterate(self._sequence, context, state, history)
        # The control cost is tiny next to collision_cost, and may be negative.
        blocked = self.costmap is not None and costs.min() >= 0.5 * st.collision_cost
        if blocked:  # stop where the truck is, steer held; start afresh from rest
            self._sequence = np.zeros((2, st.time_steps))
        speed_ref, steer_rate = (float(u) for u in self._sequence[:, 0])
        steer_ref = last_steer + steer_rate * dt  # within the stops: _constrain saw to it
        if abs(e_theta) > JOIN_HEADING_ERROR:
            # The kinematic rollouts know no tyre grip: joining, the sequence keeps to the join speed
            # (issue 25: loaded, forks high, it joined at 1.6 m/s, the steer tyre saturated, and hunted +-0.2 m).
            cap = path.join_speed_command(math.inf, v, steer_ref, self.wheelbase, st.steer_rate_max)
            speed_ref = math.copysign(min(abs(speed_ref), cap), speed_ref)
            np.clip(self._sequence[0], -cap, cap, out=self._sequence[0])
        if st.publish_trajectory:
            self.optimal_trajectory = self._optimal_trajectory(self._sequence, state, proj.direction)
        self._send(speed_ref, steer_rate, steer_ref, dt)
        self._sequence = self._shifted(self._sequence, dt)
        return MPPIOutput(steer_ref, speed_ref, proj.e_y, e_theta, progress, False, proj.curvature, proj.index,
                          proj.segment, float(1.0 / np.sum(weights**2)), float(costs.min()), float(costs.mean()),
                          blocked)

    def initial_sequence(self, proj) -> np.ndarray:
        """The first step's warm start (2, T): the path's profile speed driven from the foot point
        (signed), steer rate 0. From rest that is the acceleration envelope, not a zero-speed
        sequence the samples would have to drag up to speed."""
        st = self.settings
        speeds: list[float] = []
        self.segments[proj.segment].profile_schedule(proj.s, st.time_steps, st.model_dt, speeds)
        return np.array([[proj.direction * speed for speed in speeds], [0.0] * st.time_steps])

    def _context(self, segment: SegmentGeometry, pose, proj) -> CriticContext:
        st = self.settings
        stride = st.trajectory_point_step
        schedule = segment.profile_schedule(proj.s, st.time_steps, st.model_dt)[(st.time_steps - 1) % stride::stride]
        target = segment.first_free_from(float(schedule[-1]))
        schedule[-1] = target
        schedule_x, schedule_y, index = segment.point(schedule)
        free = segment.free[index]
        free[-1] = True
        blocked = self.costmap is not None and PathAlignCritic.blocked_ahead(segment, proj.s, target)
        return CriticContext(segment, pose, proj.s, proj.distance_to_stop, target,
                             (float(schedule_x[-1]), float(schedule_y[-1])), schedule_x, schedule_y, free,
                             blocked, stride, st, self.costmap, self.footprint)

    def _iterate(self, sequence: np.ndarray, context, state, history):
        """One MPPI iteration on `sequence` (self._sequence), which it replaces: noise, bound, roll out, cost,
        softmax, average, smooth."""
        st = self.settings
        pose, v, steer_angle, last_speed, last_steer, dt = state
        nominal = sequence.T[:, :, None].astype(FLOAT)  # (T, 2, 1)
        controls = self._rng.standard_normal((st.time_steps, 2, st.batch_size), dtype=FLOAT)
        controls *= self._std
        controls += nominal
        references = self.model.bound(controls, last_speed, last_steer, dt)
        rollouts = self.model.rollout(pose, v, steer_angle, controls, references, context.direction)
        costs = np.zeros(st.batch_size)
        for critic in self.critics:
            costs += critic.cost(rollouts, context)
        # §13.5: (gamma/sigma^2) sum_t eps_t u_t per axis, eps the bounded noise.
        control_cost = ((controls - nominal) * nominal).sum(axis=0)
        costs += (self._gamma_over_variance * control_cost).sum(axis=0)
        weights = softmax_weights(costs, st.temperature)
        averaged = (controls @ weights.astype(FLOAT)).T.astype(float)
        self._sequence = self._constrain(savitzky_golay(averaged, history), last_speed, last_steer, dt)
        return costs, weights

    def _constrain(self, sequence: np.ndarray, last_speed: float, last_steer: float, dt: float) -> np.ndarray:
        """Nav2's applyControlSequenceConstraints on a (2, T) sequence: speed within [speed_min,
        speed_max], then the sample bounds (rates, steer stops)."""
        st = self.settings
        controls = sequence.T[:, :, None].astype(FLOAT)
        np.clip(controls[:, 0], st.speed_min, st.speed_max, out=controls[:, 0])
        self.model.bound(controls, last_speed, last_steer, dt)
        return controls[:, :, 0].T.astype(float)

    def _history(self, v: float) -> np.ndarray:
        """(2, 4): the (speed, steer rate) in force 4, 3, 2, 1 model steps ago ((v, 0) before the first)."""
        dt = self.settings.model_dt
        history = np.empty((2, SAVITZKY_GOLAY_HISTORY))
        for column, steps_ago in enumerate(range(SAVITZKY_GOLAY_HISTORY, 0, -1)):
            age = steps_ago * dt - 1e-9
            # The newest control sent at least `age` ago was in force then.
            entry = next((e for e in reversed(self._sent) if e[0] >= age), None)
            history[:, column] = (v, 0.0) if entry is None else entry[1:3]
        return history

    def _send(self, speed: float, steer_rate: float, steer: float, dt: float) -> None:
        """Record a sent control; ages count from when each was sent, as of the next step."""
        for entry in self._sent:
            entry[0] += dt
        self._sent.append([dt, speed, steer_rate, steer])
        horizon = SAVITZKY_GOLAY_HISTORY * self.settings.model_dt
        while len(self._sent) > 1 and self._sent[1][0] >= horizon:
            self._sent.pop(0)

    def _shifted(self, sequence: np.ndarray, dt: float) -> np.ndarray:
        """The warm start advanced by dt: u(t) <- u(t + dt/model_dt steps), the last value held."""
        steps = self.settings.time_steps
        grid = np.arange(steps, dtype=float)
        shifted = np.minimum(grid + dt / self.settings.model_dt, steps - 1)
        return np.stack([np.interp(shifted, grid, row) for row in sequence])

    def _optimal_trajectory(self, sequence: np.ndarray, state, direction) -> np.ndarray:
        """(T, 2) front-axle positions of the optimal `sequence` rolled out from the measured state."""
        pose, v, steer_angle, last_speed, last_steer, dt = state
        controls = sequence.T[:, :, None].astype(FLOAT)
        references = self.model.bound(controls, last_speed, last_steer, dt)
        rollout = self.model.rollout(pose, v, steer_angle, controls, references, direction)
        return np.column_stack([rollout.x[:, 0], rollout.y[:, 0]]).astype(float)
