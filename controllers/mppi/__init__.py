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
# The package: settings.py (CriticWeights, PathMPPISettings), model.py (the rollouts), critics.py (the
# critics and the path segment they look at), optimizer.py (PathMPPITracker); the costmap and the
# footprint are controllers/obstacles.py's.
from __future__ import annotations

from ..obstacles import FLOAT, Costmap, Footprint, OccupancyGrid, parse_obstacles
from .critics import CRITICS, Critic, CriticContext, PathMatch, SegmentGeometry, default_critics
from .model import ForkliftModel, Rollouts
from .optimizer import (SAVITZKY_GOLAY, SAVITZKY_GOLAY_HISTORY, MPPIOutput, PathMPPITracker, savitzky_golay,
                        softmax_weights)
from .settings import CriticWeights, PathMPPISettings

__all__ = ["CRITICS", "FLOAT", "SAVITZKY_GOLAY", "SAVITZKY_GOLAY_HISTORY", "Costmap", "Critic", "CriticContext",
           "CriticWeights", "Footprint", "ForkliftModel", "MPPIOutput", "OccupancyGrid", "PathMPPISettings",
           "PathMPPITracker", "PathMatch", "Rollouts", "SegmentGeometry", "default_critics", "parse_obstacles",
           "savitzky_golay", "softmax_weights"]
