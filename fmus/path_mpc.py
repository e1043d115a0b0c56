"""PathMPC: the path tracker as a constrained linear MPC solved by OSQP each period (article §12;
law in forklift_cosim.controllers.mpc). DRAFT on the current tracker base (fmus/tracker.py): the
lead adapts it to the reworked tracker base and settings declaration when merging."""

from __future__ import annotations

import math
from dataclasses import replace

from forklift_cosim.controllers.mpc import PathMPCSettings, PathMPCTracker
from forklift_cosim.fmus.base import OUTPUT, PARAMETER, Var, real
from forklift_cosim.fmus.tracker import (SPEED_PROFILE_PARAMETERS, TRACKER_INPUTS, TRACKER_OUTPUTS,
                                         TrackerFmu, speed_profile)

_MPC = PathMPCSettings()


class PathMPC(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: linear MPC (OSQP) on PathLQR's error model, "
                   "time-varying along the path's preview, with steer, steer-rate and lateral-acceleration "
                   "constraints, DARE terminal cost, and a shifted-plan then LQR fallback (article §5, §9-§12)")
    step_size = 0.02
    variables = (
        Var("path", PARAMETER, _MPC.path, description="a built-in path name or a .csv/.json waypoint file"),
        Var("model", PARAMETER, _MPC.model,
            description="error model: kinematic [e_y, e_theta] or dynamic single-track [e_y, de_y, e_theta, de_theta]"),
        real("lateral_error_max", PARAMETER, _MPC.lateral_error_max, "m", "Bryson allowance of e_y (Q = 1/max^2)",
             min=0.0),
        real("heading_error_max", PARAMETER, _MPC.heading_error_max, "rad", "Bryson allowance of e_theta", min=0.0),
        real("integral_max", PARAMETER, _MPC.integral_max, "m.s", "Bryson allowance of the e_y integral", min=0.0),
        real("steer_max", PARAMETER, _MPC.steer_max, "rad", "Bryson allowance of the steer command (R)", min=0.0),
        Var("use_integral", PARAMETER, _MPC.use_integral, description="LQI: integral of e_y in the state (§8.2)"),
        Var("use_feedforward", PARAMETER, _MPC.use_feedforward,
            description="curvature feedforward delta_ff = -atan(L*kappa) along the horizon (§9.3)"),
        real("steer_time_constant", PARAMETER, _MPC.steer_time_constant, "s",
             "lag of the closed steer loop in the model (0 = none)", min=0.0),
        real("sample_time", PARAMETER, _MPC.sample_time, "s", "one horizon step (the tracker period)", min=0.0),
        real("speed_floor", PARAMETER, _MPC.speed_floor, "m/s", "the model's speed is at least this", min=0.0),
        *SPEED_PROFILE_PARAMETERS,
        real("wheelbase", PARAMETER, 0.0, "m", "model wheelbase (0 = the default plant's)", min=0.0),
        real("steer_angle_max", PARAMETER, 0.0, "rad", "steer command limit, hard (0 = the default plant's)",
             min=0.0),
        real("goal_tolerance", PARAMETER, _MPC.goal_tolerance, "m", "distance to the end that counts as arrived",
             min=0.0),
        Var("horizon", PARAMETER, _MPC.horizon, description="N, steps of sample_time in the prediction"),
        real("steer_rate_max", PARAMETER, _MPC.steer_rate_max, "rad/s", "rate of the steer command, hard",
             min=0.0),
        real("tip_accel_max", PARAMETER, 0.0, "m/s2",
             "lateral acceleration bound, soft (0 = the speed profile's tip limit)", min=0.0),
        real("slack_weight", PARAMETER, _MPC.slack_weight, "1", "charge of the lateral-acceleration slack [1/rad]",
             min=0.0),
        real("eps_abs", PARAMETER, _MPC.eps_abs, "1", "OSQP absolute tolerance", min=0.0),
        real("eps_rel", PARAMETER, _MPC.eps_rel, "1", "OSQP relative tolerance", min=0.0),
        Var("max_iter", PARAMETER, _MPC.max_iter, description="OSQP iteration cap"),
        real("time_limit", PARAMETER, _MPC.time_limit, "s", "OSQP time cap (0 = none: reproducible runs)",
             min=0.0),
        Var("shift_steps_max", PARAMETER, _MPC.shift_steps_max,
            description="the fallback uses the last plan while it is at most this many steps old"),
        Var("report_solve_time", PARAMETER, False,
            description="publish the wall-clock solve_time (off: 0, so that outputs and traces are reproducible)"),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
        real("steer_ff", OUTPUT, 0.0, "rad", "curvature feedforward at the truck"),
        real("integral", OUTPUT, 0.0, "m.s", "LQI integral of e_y"),
        real("gain_speed", OUTPUT, 0.0, "m/s", "the model's speed at the first step"),
        real("solve_time", OUTPUT, 0.0, "s", "wall time of the QP update and solve (with report_solve_time)"),
        real("iterations", OUTPUT, 0.0, "1", "OSQP iterations"),
        real("solver_status", OUTPUT, 0.0, "1", "OSQP status value (1 solved, 2 solved inaccurate, 7 max iter, "
                                                 "8 time limit)"),
        real("fallback", OUTPUT, 0.0, "1", "0 none, 1 shifted previous plan, 2 LQR"),
        real("max_slack", OUTPUT, 0.0, "rad", "largest lateral-acceleration slack of the plan"),
    )

    def make_tracker(self, p):
        settings = replace(
            _MPC, path=p.path, model=p.model, lateral_error_max=p.lateral_error_max,
            heading_error_max=p.heading_error_max, integral_max=p.integral_max, steer_max=p.steer_max,
            use_integral=bool(p.use_integral), use_feedforward=bool(p.use_feedforward),
            steer_time_constant=p.steer_time_constant, sample_time=p.sample_time, speed_floor=p.speed_floor,
            wheelbase=p.wheelbase or None, steer_angle_max=p.steer_angle_max or None,
            goal_tolerance=p.goal_tolerance, horizon=p.horizon, steer_rate_max=p.steer_rate_max,
            tip_accel_max=p.tip_accel_max or None, slack_weight=p.slack_weight, eps_abs=p.eps_abs,
            eps_rel=p.eps_rel, max_iter=p.max_iter, time_limit=p.time_limit or math.inf,
            shift_steps_max=p.shift_steps_max, speed_profile=speed_profile(p))
        self._report_solve_time = bool(p.report_solve_time)
        return PathMPCTracker(settings)

    def extra_outputs(self, out):
        solve_time = out.solve_time if self._report_solve_time else 0.0
        return [out.curvature, out.steer_ff, out.integral, out.gain_speed, solve_time, float(out.iterations),
                float(out.solver_status), float(out.fallback), out.max_slack]
