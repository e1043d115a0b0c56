"""PathMPC: the path tracker as a constrained linear MPC solved by OSQP each period (article §12;
law in forklift_cosim.controllers.mpc). Its parameters are PathMPCSettings' setting() fields (PathLQR's
shared ones and the MPC's own); the host's Python needs osqp (docs/other-tools.md, "What a host needs")."""

from __future__ import annotations

from types import SimpleNamespace

from forklift_cosim.controllers.mpc import (FALLBACK_DESCRIPTIONS, FALLBACKS, SOLVER_STATUS_DESCRIPTIONS,
                                            SOLVER_STATUSES, MPCOutput, PathMPCSettings, PathMPCTracker)
from forklift_cosim.fmus.base import OUTPUT, Var, real
from forklift_cosim.fmus.tracker import (TRACKER_INPUTS, TRACKER_OUTPUTS, TrackerFmu, diagnostics,
                                         setting_parameters, settings_from_parameters)


class PathMPC(TrackerFmu):
    description = ("Path tracker for the rear-steer forklift: linear MPC (OSQP) on PathLQR's error model, "
                   "time-varying along the path's preview, with steer, steer-rate and lateral-acceleration "
                   "constraints, DARE terminal cost, and a shifted-plan then LQR fallback (article §5, §9-§12)")
    step_size = 0.02
    variables = (
        *setting_parameters(PathMPCSettings),
        *TRACKER_INPUTS,
        *TRACKER_OUTPUTS,
        *diagnostics("curvature", "steer_ff", "integral", "gain_speed"),
        real("solve_time", OUTPUT, 0.0, "s", "wall time of the QP update and solve (0 unless report_solve_time)"),
        real("max_slack", OUTPUT, 0.0, "rad", "largest lateral-acceleration slack of the plan"),
        Var("iterations", OUTPUT, 0, description="OSQP iterations of this step's solve (0: none)", min=0),
        # Enumerations, Integer-valued: the values are OSQP's status values and the law's fallback codes.
        Var("solver_status", OUTPUT, "unsolved", description="OSQP's status of this step's solve "
            "(osqp.SolverStatus, 1..11)", items=SOLVER_STATUSES, item_descriptions=SOLVER_STATUS_DESCRIPTIONS),
        Var("fallback", OUTPUT, "none", description="where the steer sent at this step came from",
            items=FALLBACKS, item_descriptions=FALLBACK_DESCRIPTIONS),
    )

    def make_tracker(self, p: SimpleNamespace) -> PathMPCTracker:
        return PathMPCTracker(settings_from_parameters(PathMPCSettings, p))

    def law_output(self, out: MPCOutput) -> MPCOutput:
        # Wall clock only on request: off, two runs (and the C host against fmpy) give the same outputs.
        return out if self.law.settings.report_solve_time else out._replace(solve_time=0.0)
