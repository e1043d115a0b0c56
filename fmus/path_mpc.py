"""PathMPC: the path tracker as a constrained linear MPC solved by OSQP each period (article §12;
law in forklift_cosim.controllers.mpc). Its parameters are PathMPCSettings' setting() fields (PathLQR's
shared ones and the MPC's own); the host's Python needs osqp (README, "What a host needs")."""

from __future__ import annotations

from forklift_cosim.controllers.mpc import PathMPCSettings, PathMPCTracker
from forklift_cosim.fmus.base import OUTPUT, real
from forklift_cosim.fmus.tracker import (TRACKER_INPUTS, TRACKER_OUTPUTS, TrackerFmu, setting_parameters,
                                         settings_from_parameters)


class PathMPC(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: linear MPC (OSQP) on PathLQR's error model, "
                   "time-varying along the path's preview, with steer, steer-rate and lateral-acceleration "
                   "constraints, DARE terminal cost, and a shifted-plan then LQR fallback (article §5, §9-§12)")
    step_size = 0.02
    variables = (
        *setting_parameters(PathMPCSettings),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        real("curvature", OUTPUT, 0.0, "1/m", "path curvature at the foot point"),
        real("steer_ff", OUTPUT, 0.0, "rad", "curvature feedforward at the truck"),
        real("integral", OUTPUT, 0.0, "m.s", "LQI integral of e_y"),
        real("gain_speed", OUTPUT, 0.0, "m/s", "the model's speed at the first step"),
        real("solve_time", OUTPUT, 0.0, "s", "wall time of the QP update and solve (0 unless report_solve_time)"),
        real("iterations", OUTPUT, 0.0, "1", "OSQP iterations"),
        real("solver_status", OUTPUT, 0.0, "1", "OSQP status value (1 solved, 2 solved inaccurate, 7 max iter, "
                                                 "8 time limit; osqp.SolverStatus)"),
        real("fallback", OUTPUT, 0.0, "1", "0 none, 1 shifted previous plan, 2 LQR"),
        real("max_slack", OUTPUT, 0.0, "rad", "largest lateral-acceleration slack of the plan"),
    )

    def make_tracker(self, p):
        return PathMPCTracker(settings_from_parameters(PathMPCSettings, p))

    def extra_outputs(self, out):
        # Wall clock only on request: off, two runs (and the C host against fmpy) give the same outputs.
        solve_time = out.solve_time if self.law.settings.report_solve_time else 0.0
        return [out.curvature, out.steer_ff, out.integral, out.gain_speed, solve_time, float(out.iterations),
                float(out.solver_status), float(out.fallback), out.max_slack]
