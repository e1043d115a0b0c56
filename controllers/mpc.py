"""Constrained linear MPC path tracker (article §12), a QP solved by OSQP each control period.

The law extends PathLQR (controllers/path_lqr.py), which is its special case (§12.2): the same
error model (plant/linearise.py, kinematic or dynamic, with the steer-lag state and the LQI
integral), the same Bryson weights Q and R, the same curvature feedforward and e_y clamp, and a
terminal cost x_N' P x_N with P the DARE solution of that model. Without active constraints the
first move of the QP is then exactly the LQR move u = -K x, for any horizon N (dynamic
programming: with P as the cost-to-go at step N, the cost-to-go at every earlier step is P again).

What the MPC adds (§12.1, §12.2):
- preview: the model is linearised at each of the N steps along the path ahead, at the speed the
  truck will have there (from the measured speed towards the path's speed profile, within its
  acceleration limits) and about the feedforward steer of the curvature there, so it is
  time-varying. Coordinates are the LQR's deviations from the feedforward: states x_k (e_y,
  e_theta, [rates], delta - delta_ff_k, [integral], delta_c - delta_ff_k with delta_c the command
  sent at step k), input u_k the rate of the command's deviation (PathLQR's design: the steer axis
  in the model, the command a state; the feedforward passes straight to the command). Where
  delta_ff changes from one step to the next, the steer-lag state jumps by
  -(delta_ff_k+1 - delta_ff_k) (the affine term of the dynamics). With the dynamic model the
  feedforward and the heading reference are PathLQR's steady turn (understeer, slip angle theta_k,
  SteadyTurn) at each step, e_theta is taken about theta_k and jumps likewise, and the rates of the
  initial state are PathLQR's slip estimate. In the kinematic model the
  steer column is -v/(L cos^2 delta_ff): the exact linearisation of tan(delta) about delta_ff (on
  a straight path the LQR's -v/L);
- constraints at every step of the horizon, on the absolute steer:
    |delta_c_k| <= steer_angle_max                                     (hard, on the command state),
    |u_k| <= steer_rate_max, the identified axis' slew (steer_axis.py)   (hard),
    |delta_k| <= atan(a_lat L / v_k^2), i.e. v_k^2 tan|delta_k| / L <= a_lat           (soft),
  a_lat the tip-over limit of §11.1 of the truck as loaded (controllers/path.py tip_lateral_accel at
  the payload and fork height of this step, with the speed profile's tip_safety and braking margin:
  the function and settings the profile's own limit Path.lateral_accel_limit takes its tip part
  from). Not the profile's comfort limit lateral_accel_max: the profile shapes the speed with it,
  but as a steer bound it leaves no room to correct a truck running faster than the profile (at
  3 m/s on double_lane_change the bound atan(0.8 L/v^2) = 0.14 rad held the correction back, the
  slack took 0.08 rad and e_y reached 0.12 m, against 1.4 mm without it). It is
  soft, with one slack per step charged slack_weight*(s + s^2/slack_scale): the measured steer or an
  over-speed may make it infeasible. The hard ones are always feasible together (hold the last command);
- the terminal cost from the DARE at the horizon's END speed (and the measured payload),
  interpolated on the LQR's schedule grid (exact at grid points).

The QP (sparse formulation, OSQP's 1/2 z'Pz + q'z, l <= Az <= u) is set up once; each step
updates only l, u, the dynamics' values in A (Ax) and the terminal block of P (Px), and OSQP
refactors numerically. It is warm-started from the previous solution shifted by one step (the
first solve, or the first after a cusp, from the LQR's rollout through the step models); OSQP's
adapted rho is kept with the law's state, so a saved and restored state solves the same.
Iterations (max_iter) and time (time_limit) are capped. Fallback (§12.2, "an iteration cap and a
way out"): if OSQP does not return "solved", the previous plan shifted by one step (at most
shift_steps_max steps old), then the LQR move of the same state; either clipped to the hard
constraints. Diagnostics per step: solve time, iterations, OSQP status, fallback used.

The same sign conventions as controllers/path_lqr.py (rear steer: the steering entry of B is
-v/L; e_y left positive; v < 0 in reverse). SI units. Needs osqp >= 1.0 (the 1.x interface:
update(Px=, Ax=), solve(raise_error=False), info.status_val).
"""

from __future__ import annotations

import math
import time
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np
import osqp
import scipy.sparse as sparse

from forklift_cosim.plant.params import ParameterError, PlantParams

from .mpc_model import HorizonModel, TerminalCostSchedule
from .path import SpeedProfileSettings, tip_lateral_accel
from .path_lqr import PathLQRSettings, PathLQRTracker
from .tracker_core import TrackerCore, clamp
from .tracker_settings import check_finite, setting

_LQR_FIELDS = {f.name: f for f in fields(PathLQRSettings)}
# PathLQR settings the MPC does not take: it has no e_y share cap and no alternative gain designs
# (its special case is the scheduled DARE design).
_LQR_ONLY = ("gain_design", "fixed_payload_mass")


def _shared(name: str) -> Any:
    """PathLQR's own declaration of a shared setting (default, unit, description): declared once, there."""
    f = _LQR_FIELDS[name]
    if f.default_factory is not MISSING:
        return field(default_factory=f.default_factory, metadata=f.metadata)
    return field(default=f.default, metadata=f.metadata)


RHO = 0.1  # OSQP's default initial ADMM step size (adapted during the solves)
# Where a step's steer came from, with its code 1..3: the value of the FMU's Enumeration `fallback`.
FALLBACKS = ("none", "shifted", "lqr")
FALLBACK_DESCRIPTIONS = ("the QP's plan (solved)", "the last solved plan, shifted by the steps since",
                         "PathLQR's move on the same state (no plan young enough)")
FALLBACK_NONE, FALLBACK_SHIFTED, FALLBACK_LQR = 1, 2, 3
# OSQP's status values (osqp.SolverStatus, OSQP_ prefix dropped) are 1..11 in this order: the values of
# the FMU's Enumeration `solver_status`. Checked against the installed osqp at import.
SOLVER_STATUSES = ("solved", "solved_inaccurate", "primal_infeasible", "primal_infeasible_inaccurate",
                   "dual_infeasible", "dual_infeasible_inaccurate", "max_iter_reached", "time_limit_reached",
                   "non_cvx", "sigint", "unsolved")
SOLVER_STATUS_DESCRIPTIONS = (
    "solved to eps_abs/eps_rel", "solved to 10x the tolerances (used; the hard constraints are clipped after)",
    "primal infeasible (fallback)", "primal infeasible, inaccurate (fallback)", "dual infeasible (fallback)",
    "dual infeasible, inaccurate (fallback)", "max_iter reached (fallback)", "time_limit reached (fallback)",
    "non-convex problem (fallback)", "interrupted by SIGINT (fallback)",
    "no QP solved at this step: before the first step, or the path is done")
_OSQP_STATUSES = tuple(s.name.removeprefix("OSQP_").lower() for s in sorted(osqp.SolverStatus, key=int))
if _OSQP_STATUSES != SOLVER_STATUSES or sorted(int(s) for s in osqp.SolverStatus) != list(range(1, 12)):
    raise ImportError(f"osqp {osqp.__version__}: its SolverStatus {_OSQP_STATUSES} is not the 1..11 of "
                      "controllers/mpc.py SOLVER_STATUSES")
SOLVER_UNSOLVED = int(osqp.SolverStatus.OSQP_UNSOLVED)
# "Solved inaccurate" meets OSQP's tolerances x10; the hard constraints are clipped after it anyway.
_SOLVED = (int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))


@dataclass
class PathMPCSettings:
    """Parameters of the MPC path tracker. The first block is PathLQR's settings, declared there
    (the LQR special case is PathLQRSettings built from them, lqr_settings()). SI units."""

    # --- shared with PathLQR ------------------------------------------------------------------------
    path: str = _shared("path")
    model: str = _shared("model")
    lateral_error_max: float = _shared("lateral_error_max")
    heading_error_max: float = _shared("heading_error_max")
    lateral_rate_max: float = _shared("lateral_rate_max")
    heading_rate_max: float = _shared("heading_rate_max")
    steer_deviation_max: float = _shared("steer_deviation_max")
    integral_max: float = _shared("integral_max")
    steer_max: float = _shared("steer_max")
    steer_rate_max: float = _shared("steer_rate_max")  # a hard constraint here
    steer_share_max: float | None = _shared("steer_share_max")
    use_integral: bool = _shared("use_integral")
    integral_steer_limit: float = _shared("integral_steer_limit")
    approach_angle_max: float = _shared("approach_angle_max")
    use_feedforward: bool = _shared("use_feedforward")
    steer_time_constant: float = _shared("steer_time_constant")
    sample_time: float = _shared("sample_time")  # also one horizon step
    speeds: tuple = _shared("speeds")  # grid of the terminal cost and the fallback gains
    payloads: tuple = _shared("payloads")
    speed_floor: float = _shared("speed_floor")  # also the model's least speed (B ~ v)
    wheelbase: float | None = _shared("wheelbase")
    steer_angle_max: float | None = _shared("steer_angle_max")  # a hard constraint here
    speed_profile: SpeedProfileSettings = _shared("speed_profile")
    goal_tolerance: float = _shared("goal_tolerance")
    stop_speed: float = _shared("stop_speed")
    speed_lookahead: float = _shared("speed_lookahead")
    stop_time: float = _shared("stop_time")
    # --- the MPC's own ------------------------------------------------------------------------------
    # 0.4 s, 0.6 m at cruise (§12.2: 10-20 steps).
    horizon: int = setting(20, "", "N: steps of sample_time in the prediction, 1..500", min=1, max=500)
    # The bound is the tip-over limit of the truck as loaded (§11.1, tip_lateral_accel: payload and fork height
    # of each step), with the speed profile's tip_safety and braking margin (module docstring).
    lateral_accel_constraint: bool = setting(True, "", "constrain v^2 tan|delta|/L to the tip-over limit of the "
                                             "truck as loaded (the speed profile's tip limit), soft")
    slack_weight: float = setting(1.0e3, "1", "linear charge of the lateral-acceleration slack [1/rad]", min=0.0)
    slack_scale: float = setting(1.0, "rad", "the slack's quadratic charge equals the linear one here", min=0.0)
    eps_abs: float = setting(1.0e-4, "1", "OSQP absolute tolerance", min=0.0, max=0.1)
    eps_rel: float = setting(1.0e-4, "1", "OSQP relative tolerance", min=0.0, max=0.1)
    # Warm-started, the QP takes a median of 5-10 iterations, p99 35-75, at most ~400 on
    # double_lane_change at 2 m/s with a binding steer rate (tests' kinematic loop), ~6 us each at N = 20.
    max_iter: int = setting(400, "", "OSQP iteration cap (then the fallback)", min=1)
    # Off by default: a wall-clock cap trips on a loaded host and makes two runs of one system differ,
    # and a co-simulation reference must be reproducible; max_iter bounds the solve instead. On a
    # real-time target set it to the period (a longer solve misses the deadline).
    time_limit: float | None = setting(None, "s", "OSQP time cap (0 = none, the default: reproducible runs)",
                                       min=0.0, none_is_zero=True)
    polishing: bool = setting(True, "", "OSQP solution polishing (exact active-set refinement)")
    shift_steps_max: int = setting(5, "", "the fallback uses the last plan while it is at most this many steps old",
                                   min=0)
    # The FMU's output; the law always measures it.
    report_solve_time: bool = setting(False, "", "publish the wall-clock solve_time (off: 0, so that outputs and "
                                      "traces are reproducible)")

    def lqr_settings(self) -> PathLQRSettings:
        """The PathLQR settings of the LQR this MPC extends (its special case and its fallback)."""
        shared = {name: getattr(self, name) for name in _LQR_FIELDS if name not in _LQR_ONLY}
        return PathLQRSettings(**shared)

    def validate(self) -> None:
        self.lqr_settings().validate()
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or not 1 <= self.horizon <= 500:
            raise ParameterError("horizon", self.horizon, "an integer number of steps in [1, 500]")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ParameterError("max_iter", self.max_iter, "an integer >= 1")
        if (isinstance(self.shift_steps_max, bool) or not isinstance(self.shift_steps_max, int)
                or self.shift_steps_max < 0):
            raise ParameterError("shift_steps_max", self.shift_steps_max, "an integer >= 0")
        for name in ("time_limit",):
            value = getattr(self, name)
            if value is not None and (not (isinstance(value, (int, float)) and value > 0.0) or math.isnan(value)):
                raise ParameterError(name, value, "a value > 0 (None or math.inf for none)")
        check_finite(self, ("slack_weight", "slack_scale"), positive=True)
        for name in ("eps_abs", "eps_rel"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 < value <= 0.1):
                raise ParameterError(name, value, "a tolerance in (0, 0.1]")
        for name in ("polishing", "lateral_accel_constraint", "report_solve_time"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, getattr(self, name), "True or False")

    @property
    def steer_rate(self) -> float:
        """rad/s, the hard rate bound."""
        return float(self.steer_rate_max)


class MPCOutput(NamedTuple):
    steer_ref: float  # rad, within the hard constraints
    speed_ref: float  # m/s, signed
    lateral_error: float  # m, e_y
    heading_error: float  # rad
    progress: float  # 0..1
    done: bool
    curvature: float  # 1/m at the foot point
    steer_ff: float  # rad, feedforward at the truck
    integral: float  # m s, LQI state
    path_index: int
    segment: int
    gain_speed: float  # m/s, the model's speed at the first step
    solve_time: float  # s, QP update + solve (wall clock)
    iterations: int  # OSQP iterations
    solver_status: int  # OSQP status value 1..11 (SOLVER_STATUSES; SOLVER_UNSOLVED when no QP was solved)
    fallback: int  # 1 none, 2 shifted previous plan, 3 LQR (FALLBACKS)
    max_slack: float  # rad, largest lateral-acceleration slack of the plan (0: constraint kept)


class _Family(NamedTuple):
    """A block of variables or constraint rows repeated per step: offset, block size, block count."""

    offset: int
    size: int
    count: int  # type: ignore[assignment]  # shadows tuple.count, which nothing here calls


def _csc_with_positions(rows: list[int], cols: list[int], vals: list[float],
                        shape: tuple[int, int]) -> tuple[sparse.csc_matrix, np.ndarray]:
    """The CSC matrix of the (row, col, value) entries, and where each entry landed in its data (found by
    converting with the entry numbers as data), so that the values changed each step are written in place."""
    order = sparse.coo_matrix((np.arange(1, len(vals) + 1, dtype=float), (rows, cols)), shape=shape).tocsc()
    position = np.empty(len(vals), dtype=np.int64)
    position[order.data.astype(np.int64) - 1] = np.arange(len(vals))
    matrix = sparse.csc_matrix((np.array(vals)[order.data.astype(np.int64) - 1], order.indices, order.indptr),
                               shape=shape)
    return matrix, position


class PathMPCTracker(TrackerCore[PathMPCSettings]):
    """MPC path tracker with PathLQRTracker's step() signature and contract outputs (module docstring)."""

    def __init__(self, settings: PathMPCSettings | None = None, plant: PlantParams | None = None) -> None:
        st = settings or PathMPCSettings()
        super().__init__(st, plant, st.wheelbase)
        # The LQR special case, on this path: its schedule (fallback gains, e_y clamp) and design model.
        self.lqr = PathLQRTracker(st.lqr_settings(), self.plant, self.path)
        self.schedule = self.lqr.schedule
        self._lag = st.steer_time_constant > 0.0
        self._dynamic = st.model == "dynamic"
        self.terminal = TerminalCostSchedule(self.schedule, self.lqr.design_model, self.schedule.Q, self.schedule.R)
        self.lateral_accel_bound = math.inf  # m/s^2, the tip limit at the load of the last step (step())
        self._load: tuple | None = None
        n = self.schedule.Q.shape[0]
        self.n = n
        self._command_index = n - 1  # the command sent last: the design model's last state
        self._steer_index = (4 if self._dynamic else 2) if self._lag else None
        # The plant's steering column in [A | B] of the command model (PathLQR.command_model, n - 1
        # states): the lag state's column, or B.
        self._steer_column = self._steer_index if self._steer_index is not None else n - 1
        # The state the steer angle is: the lag's, or without one the command itself.
        self._angle_index = self._steer_index if self._steer_index is not None else self._command_index
        self.model = HorizonModel(self.lqr, st.horizon, self._steer_column, self._steer_index)
        self._build_qp()
        self.reset()

    # --- the QP, built once ------------------------------------------------------------------------------
    def _build_qp(self) -> None:
        """The QP's sparsity, fixed once (each step then only writes values): A, P, bounds, shift maps, OSQP."""
        st, n, N = self.settings, self.n, self.settings.horizon
        self._x = _Family(0, n, N + 1)
        self._u = _Family(self._x.offset + n * (N + 1), 1, N)
        self._s = _Family(self._u.offset + N, 1, N)
        nz = self._s.offset + N
        m = self._build_constraints(nz)
        self._build_cost(nz)
        self._q = np.zeros(nz)
        self._q[self._s.offset:self._s.offset + N] = st.slack_weight
        self._l, self._u_bounds = np.zeros(m), np.zeros(m)  # the slacks' lower bounds stay 0
        self._u_bounds[self._slack_rows.offset:self._slack_rows.offset + N] = np.inf
        self.m, self.nz = m, nz
        self._z_shift = self._shift_map((self._x, self._u, self._s), nz)  # warm start: block k <- k+1, last kept
        self._y_shift = self._shift_map((self._dyn, self._box, self._rate, self._lat_hi, self._lat_lo,
                                         self._slack_rows), m)
        self._setup_solver()

    def _build_constraints(self, nz: int) -> int:
        """A's pattern and the positions of the per-step model values in its CSC data; returns A's rows."""
        n, N = self.n, self.settings.horizon
        entries: tuple[list[int], list[int], list[float]] = ([], [], [])
        rows, cols, vals = entries
        row = 0

        def add(r: int, c: int, v: float = 1.0) -> None:
            rows.append(r)
            cols.append(c)
            vals.append(v)

        # Dynamics: x_0 = x_hat; x_k+1 - Ad_k x_k - Bd_k u_k = c_k. Ad, Bd dense (values set each step).
        self._dyn = _Family(row, n, N + 1)
        for i in range(n):
            add(row + i, i)
        row += n
        self._ad_entries, self._bd_entries = [], []
        for k in range(N):
            for i in range(n):
                add(row + i, self._x.offset + (k + 1) * n + i)
                for j in range(n):
                    self._ad_entries.append(len(vals))
                    add(row + i, self._x.offset + k * n + j, 0.0)
                self._bd_entries.append(len(vals))
                add(row + i, self._u.offset + k, 0.0)
            row += n
        # Steer command box (on the command state after each move) and rate (the input).
        self._box = _Family(row, 1, N)
        for k in range(N):
            add(row + k, self._x.offset + (k + 1) * n + self._command_index)
        row += N
        self._rate = _Family(row, 1, N)
        for k in range(N):
            add(row + k, self._u.offset + k)
        row += N
        # Lateral acceleration on the steer at steps 1..N: steer - s <= b and steer + s >= -b, s >= 0.
        self._lat_hi, self._lat_lo, self._slack_rows = (_Family(row + j * N, 1, N) for j in range(3))
        for k in range(N):
            steer_col = self._x.offset + (k + 1) * n + self._angle_index
            for r, sign in ((row + k, -1.0), (row + N + k, 1.0)):
                add(r, steer_col)
                add(r, self._s.offset + k, sign)
            add(row + 2 * N + k, self._s.offset + k)
        row += 3 * N
        self._A, position = _csc_with_positions(rows, cols, vals, (row, nz))
        self._Ax = self._A.data.copy()
        self._ad_pos = position[np.array(self._ad_entries)].reshape(N, n, n)
        self._bd_pos = position[np.array(self._bd_entries)].reshape(N, n)
        return row

    def _build_cost(self, nz: int) -> None:
        """P: Q on x_0..x_N-1, P_N on x_N (dense upper triangle, its positions kept), R on u, slack charges."""
        st, n, N = self.settings, self.n, self.settings.horizon
        Q, R = self.schedule.Q, float(self.schedule.R[0, 0])
        p_entries: tuple[list[int], list[int], list[float]] = ([], [], [])
        p_rows, p_cols, p_vals = p_entries
        for k in range(N):
            for i in range(n):
                p_rows.append(k * n + i)
                p_cols.append(k * n + i)
                p_vals.append(Q[i, i])
        self._pn_entries = []
        for j in range(n):
            for i in range(j + 1):
                self._pn_entries.append((i, j, len(p_vals)))
                p_rows.append(N * n + i)
                p_cols.append(N * n + j)
                p_vals.append(1.0 if i == j else 0.0)
        for k in range(N):
            p_rows.append(self._u.offset + k)
            p_cols.append(self._u.offset + k)
            p_vals.append(R)
        slack_quadratic = st.slack_weight / st.slack_scale
        for k in range(N):
            p_rows.append(self._s.offset + k)
            p_cols.append(self._s.offset + k)
            p_vals.append(slack_quadratic)
        if np.abs(Q - np.diag(np.diag(Q))).max() > 0.0:
            raise ParameterError("Q", Q.tolist(), "diagonal (Bryson weights)")
        self._P, p_position = _csc_with_positions(p_rows, p_cols, p_vals, (nz, nz))
        self._Px = self._P.data.copy()
        self._pn_i = np.array([i for i, _, _ in self._pn_entries])
        self._pn_j = np.array([j for _, j, _ in self._pn_entries])
        self._pn_pos = p_position[np.array([e for _, _, e in self._pn_entries])]

    def _setup_solver(self) -> None:
        st, N, m, nz = self.settings, self.settings.horizon, self.m, self.nz
        self.solver = osqp.OSQP()
        # A valid model for the setup (the first step overwrites it).
        self._set_model_values(np.full(N, self._nominal_speed()), np.ones(N), 0.0)
        self._Px[self._pn_pos] = self.terminal.at(self._nominal_speed(), 0.0)[self._pn_i, self._pn_j]
        self.solver.setup(P=sparse.csc_matrix((self._Px, self._P.indices, self._P.indptr), shape=(nz, nz)),
                          q=self._q, A=sparse.csc_matrix((self._Ax, self._A.indices, self._A.indptr), shape=(m, nz)),
                          l=np.full(m, -np.inf), u=np.full(m, np.inf),
                          eps_abs=st.eps_abs, eps_rel=st.eps_rel, max_iter=st.max_iter,
                          time_limit=st.time_limit if st.time_limit and math.isfinite(st.time_limit) else 1e10,
                          rho=RHO, polishing=st.polishing, warm_starting=True, verbose=False,
                          adaptive_rho=1, adaptive_rho_interval=25, check_termination=5)

    @staticmethod
    def _shift_map(families: tuple[_Family, ...], length: int) -> np.ndarray:
        index = np.arange(length)
        for fam in families:
            for k in range(fam.count):
                src = min(k + 1, fam.count - 1)
                index[fam.offset + k * fam.size:fam.offset + (k + 1) * fam.size] = \
                    np.arange(fam.offset + src * fam.size, fam.offset + (src + 1) * fam.size)
        return index

    def _nominal_speed(self) -> float:
        return max(self.settings.speed_profile.cruise_speed, self.settings.speed_floor)

    def _set_model_values(self, speeds: np.ndarray, steer_gain: np.ndarray, payload: float) -> None:
        Ad, Bd = self.model.discrete(speeds, steer_gain, payload)
        self._Ax[self._ad_pos] = -Ad
        self._Ax[self._bd_pos] = -Bd
        self._models = (Ad, Bd)

    # --- state -------------------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self._integral = 0.0
        self._held_ff: float | None = None  # the feedforward the held steer held
        self._plan: np.ndarray | None = None  # absolute steer commands of the last solved plan
        self._plan_age = 0
        self._last_z: np.ndarray | None = None
        self._last_y: np.ndarray | None = None
        self.prediction: dict | None = None  # the last solved plan (speeds, steer, bounds), for tests and views
        self._rho = RHO
        self._rho_pending: float | None = RHO  # the rho to set before the next solve, if any

    def get_state(self) -> dict[str, Any]:
        """The mutable state as plain values (for FMU state save): with the warm start (last_z, last_y)
        and OSQP's adapted rho, the next solve is the same as without the save and restore."""
        return {**self.core_state(), "integral": self._integral, "held_ff": self._held_ff,
                "plan": None if self._plan is None else self._plan.tolist(), "plan_age": self._plan_age,
                "last_z": None if self._last_z is None else self._last_z.tolist(),
                "last_y": None if self._last_y is None else self._last_y.tolist(), "rho": self._rho}

    def set_state(self, state: dict[str, Any]) -> None:
        self.set_core_state(state)
        self._integral = float(state["integral"])
        self._held_ff = None if state["held_ff"] is None else float(state["held_ff"])
        self._plan = None if state["plan"] is None else np.array(state["plan"], dtype=float)
        self._plan_age = int(state["plan_age"])
        self._last_z = None if state["last_z"] is None else np.array(state["last_z"], dtype=float)
        self._last_y = None if state["last_y"] is None else np.array(state["last_y"], dtype=float)
        self._rho = self._rho_pending = float(state["rho"])

    # --- one control period ------------------------------------------------------------------------------
    def step(self, x: float, y: float, yaw: float, v: float, steer_angle: float, payload_mass: float,
             dt: float, fork_height: float = 0.0) -> MPCOutput:
        """One control period, as PathLQRTracker.step: front-axle pose [m, rad], signed speed [m/s],
        measured steer angle [rad], payload [kg], time since the last step dt [s] (integrates the LQI
        state), fork height [m] (the speed profile's tip-over limit, which is also the lateral-acceleration
        bound here)."""
        st = self.settings
        t = self.track(x, y, yaw, v, steer_angle, payload_mass, fork_height)
        if st.lateral_accel_constraint and (payload_mass, fork_height) != self._load:
            profile = st.speed_profile
            self._load = (payload_mass, fork_height)
            self.lateral_accel_bound = max(1e-3, tip_lateral_accel(self.plant, payload_mass, fork_height,
                                                                   profile.decel_max, profile.tip_safety))
        if t.crossed:
            self._integral = 0.0
            self._plan, self._last_z, self._last_y = None, None, None  # the plan was for the other segment
        if t.done:
            return self.stopped(MPCOutput, t, integral=self._integral, solver_status=SOLVER_UNSOLVED,
                                fallback=FALLBACK_NONE)

        gain_speed = v if abs(v) >= st.speed_floor else t.sigma * st.speed_floor
        K = self.schedule.gain_values(gain_speed, payload_mass)
        speeds, ff, steer_gain, theta_ref = self.model.preview(t.projection, gain_speed, payload_mass)
        steer_ff = float(ff[0])
        # The state, as PathLQR's (e_y clamped so a far-off truck converges at approach_angle_max).
        approach_bound, e_y_bound, k_steer = self.lqr.e_y_bounds(K)
        state = [clamp(t.e_y, e_y_bound)]
        if self._dynamic:  # PathLQR's rate estimate (the steady response of the single-track model)
            e_y_rate, e_theta_rate = self.lqr.error_rates(t, v, steer_angle, payload_mass)
            state += [e_y_rate, t.e_theta - float(theta_ref[0]), e_theta_rate]
        else:
            state.append(t.e_theta)
        if self._lag:
            state.append(steer_angle - steer_ff)
        if st.use_integral:
            state.append(self._integral)
        # PathLQR's command state: the deviation sent last from the feedforward it held (the feedforward
        # passes straight to the command).
        deviation = t.held_steer - (steer_ff if self._held_ff is None else self._held_ff)
        state.append(deviation)
        x0 = np.array(state)

        t0 = time.perf_counter()
        status, iterations, z, solved = self._solve(x0, speeds, ff, theta_ref, steer_gain, payload_mass,
                                                    np.array(K))
        solve_time = time.perf_counter() - t0
        steer, fallback, max_slack = self._steer_of(solved, z, ff, K, x0, steer_ff + deviation)
        # The hard constraints, enforced on whatever is sent (a no-op on a solved plan, to tolerance): the
        # deviation's rate and the steer box.
        limit, rate_step = self.steer_angle_max, st.steer_rate * st.sample_time
        steer = steer_ff + max(deviation - rate_step, min(deviation + rate_step, steer - steer_ff))
        steer_ref = clamp(steer, limit)
        on_bound = (abs(steer_ref) >= limit - 1e-6
                    or abs(steer_ref - steer_ff - deviation) >= rate_step - 1e-6)
        if st.use_integral and not on_bound and abs(t.e_y) <= approach_bound:
            # PathLQR's conditional integration and clamp of the integral's share of the steer.
            k_integral = K[-2]
            bound = st.integral_steer_limit * abs(k_steer) / max(abs(k_integral), 1e-9)
            self._integral = clamp(self._integral + t.e_y * dt, bound)
        self._held_steer, self._held_ff = steer_ref, steer_ff

        speed_ref = self.path.speed_command(t.projection, st.speed_lookahead + abs(v) * st.sample_time, st.stop_time)
        if abs(t.e_theta) > st.heading_error_max:
            # PathLQR's join speed: no faster than the axis can swing the tail safely (Path.join_speed).
            speed_ref = self.path.join_speed_command(speed_ref, v, steer_ref, self.wheelbase, st.steer_rate)
        p = t.projection
        return MPCOutput(steer_ref, speed_ref, t.e_y, t.e_theta, t.progress, False, p.curvature, steer_ff,
                         self._integral, p.index, p.segment, gain_speed, solve_time, iterations, status,
                         fallback, max_slack)

    def _steer_of(self, solved: bool, z: np.ndarray, ff: np.ndarray, K: list[float], x0: np.ndarray,
                  held: float) -> tuple[float, int, float]:
        """(steer [rad], fallback code, max slack [rad]) of this step: the QP's plan when solved, else
        the last plan shifted while young enough, else PathLQR's move on the same state from the held
        steer (held = steer_ff + deviation)."""
        st = self.settings
        if solved:
            N, n_states = st.horizon, self.n
            commands = z[self._x.offset:self._x.offset + n_states * (N + 1)].reshape(N + 1, n_states)
            u_abs = commands[1:, self._command_index] + ff[:N]
            self._plan, self._plan_age = u_abs, 0
            return float(u_abs[0]), FALLBACK_NONE, float(max(0.0, z[self._s.offset:self._s.offset + N].max()))
        if self._plan is not None and self._plan_age + 1 <= min(st.shift_steps_max, st.horizon - 1):
            self._plan_age += 1
            return float(self._plan[self._plan_age]), FALLBACK_SHIFTED, 0.0
        self._plan = None
        rate = clamp(-sum(k * s for k, s in zip(K, x0)), st.steer_rate)
        return held + rate * st.sample_time, FALLBACK_LQR, 0.0

    def _lqr_rollout(self, c: np.ndarray, K: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray) -> np.ndarray:
        """A cold start: the plan of the LQR gain K (clipped to the steer box) through the step models."""
        Ad, Bd = self._models
        N, n = self.settings.horizon, self.n
        z = np.zeros(self.nz)
        xs = z[self._x.offset:self._x.offset + n * (N + 1)].reshape(N + 1, n)
        us = z[self._u.offset:self._u.offset + N]
        xs[0] = c[0]
        rate = self.settings.steer_rate
        for k in range(N):
            us[k] = min(rate, max(-rate, -float(K @ xs[k])))
            xs[k + 1] = Ad[k] @ xs[k] + Bd[k] * us[k] + c[k + 1]
            # the steer box, as the QP's (the command state)
            xs[k + 1, self._command_index] = min(u_hi[k], max(u_lo[k], xs[k + 1, self._command_index]))
        return z

    def _solve(self, x0: np.ndarray, speeds: np.ndarray, ff: np.ndarray, theta_ref: np.ndarray,
               steer_gain: np.ndarray, payload: float, K: np.ndarray) -> tuple[int, int, np.ndarray, bool]:
        """Update the QP to this step and solve it: (status value, iterations, z, solved)."""
        st, n, N = self.settings, self.n, self.settings.horizon
        self._set_model_values(speeds[:N], steer_gain, payload)
        P_N = self.terminal.at(float(speeds[N]), payload)
        self._Px[self._pn_pos] = P_N[self._pn_i, self._pn_j]
        l, u = self._l, self._u_bounds
        # Dynamics: x_0 = x0; jumps of the steer deviation where delta_ff changes.
        c = np.zeros((N + 1, n))
        c[0] = x0
        if self._lag:
            c[1:, self._steer_index] = -(ff[1:] - ff[:-1])
        if self._dynamic:  # and of the heading deviation where the steady turn's slip angle changes
            c[1:, 2] = -(theta_ref[1:] - theta_ref[:-1])
        dyn = slice(self._dyn.offset, self._dyn.offset + n * (N + 1))
        l[dyn] = u[dyn] = c.ravel()
        limit = self.steer_angle_max
        box = slice(self._box.offset, self._box.offset + N)
        l[box], u[box] = -limit - ff[:N], limit - ff[:N]  # the command sent at step k holds ff_k
        rate = slice(self._rate.offset, self._rate.offset + N)
        l[rate], u[rate] = -st.steer_rate, st.steer_rate
        # Lateral acceleration: |delta| <= atan(a L / v^2) at steps 1..N.
        steps = slice(1, N + 1)
        bound = np.arctan(self.lateral_accel_bound * self.wheelbase / speeds[steps] ** 2)
        hi = slice(self._lat_hi.offset, self._lat_hi.offset + N)
        lo = slice(self._lat_lo.offset, self._lat_lo.offset + N)
        l[hi], u[hi] = -np.inf, bound - ff[steps]
        l[lo], u[lo] = -bound - ff[steps], np.inf
        self.solver.update(l=l, u=u, Px=self._Px, Ax=self._Ax)
        if self._rho_pending is not None:  # after reset() or set_state(): the rho that goes with the state
            self.solver.update_settings(rho=self._rho_pending)
            self._rho_pending = None
        last_z, last_y = self._last_z, self._last_y  # set together
        if last_z is not None and last_y is not None:
            self.solver.warm_start(x=last_z[self._z_shift], y=last_y[self._y_shift])
        else:
            self.solver.warm_start(x=self._lqr_rollout(c, K, l[box], u[box]), y=np.zeros(self.m))
        result = self.solver.solve(raise_error=False)
        status = int(result.info.status_val)
        solved = status in _SOLVED and bool(np.all(np.isfinite(result.x)))
        # OSQP adapts rho within a solve and keeps it for the next: part of the law's state. osqp 1.x has
        # no public getter of the current settings (info.rho_estimate is the candidate, not the rho in
        # use), so this reads the extension object's get_settings().
        self._rho = float(self.solver._solver.get_settings().rho)
        if solved:
            self._last_z, self._last_y = np.array(result.x), np.array(result.y)
            self.prediction = {"speeds": speeds, "steer_ff": ff, "steer_bound": bound,
                               "steer": (result.x[self._x.offset:self._x.offset + n * (N + 1)].reshape(N + 1, n)
                                         [1:, self._angle_index] + (ff[1:] if self._lag else ff[:N]))}
        return status, int(result.info.iter), result.x, solved
