"""PathMPC's prediction model: PathLQR's design model along the horizon (controllers/mpc.py's module
docstring, "preview"), time-varying with the speed the truck will have at each step, and the DARE
terminal cost. Plain numpy: the QP that uses them is controllers/mpc.py's.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from forklift_cosim.plant.params import ParameterError

from .lqr import GainSchedule, bracket, dlqr
from .path import Projection
from .path_lqr import ErrorModel, PathLQRTracker


def expm_batch(M: np.ndarray) -> np.ndarray:
    """exp(M[i]) of a stack of small square matrices: scaling and squaring of a degree-18 Taylor series.

    scipy's expm costs ~50 us per small matrix here; this costs about that for the whole stack.
    With ||M/2^s||_1 <= 1/2 the truncation error is below 0.5^19/19! ~ 1.6e-23 (relative).
    """
    norm = float(np.abs(M).sum(axis=-2).max()) if M.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    X = M / 2.0**squarings
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    result = eye + X / 18.0
    for k in range(17, 0, -1):  # Horner: I + X/1 (I + X/2 (... (I + X/18)))
        result = eye + (X @ result) / k
    for _ in range(squarings):
        result = result @ result
    return result


class SpeedBasis:
    """The continuous design model as A(v) = M0 + v M1 + M2/v for one direction and payload.

    Both error models of plant/linearise.py have this form at a fixed sign of v (the kinematic one
    is linear in v, the tyre terms of the dynamic one go as 1/|v| and sign(v)). The matrices come
    from three evaluations and are checked at two more speeds, so a change of the models that
    breaks the form is caught here rather than steering the truck with a wrong model.
    """

    def __init__(self, model: Callable[[float], ErrorModel], sign: int, speed_floor: float) -> None:
        speeds = [sign * speed_floor * f for f in (1.0, 2.5, 8.0)]
        blocks = [np.hstack(model(v)) for v in speeds]
        basis = np.array([[1.0, v, 1.0 / v] for v in speeds])
        self.M = np.einsum("ij,jkl->ikl", np.linalg.inv(basis), np.array(blocks))
        for v in (sign * speed_floor * 1.7, sign * speed_floor * 15.0):
            error = np.abs(self.at(np.array([v]))[0] - np.hstack(model(v))).max()
            if error > 1e-9 * max(1.0, np.abs(self.M).max()):
                raise ParameterError("model", "design model", f"A(v) = M0 + v M1 + M2/v (off by {error:.3g})")

    def at(self, v: np.ndarray) -> np.ndarray:
        """[A | B] at each speed of v (same sign as the basis), shape (len(v), n, n + 1)."""
        return (self.M[0][None] + v[:, None, None] * self.M[1][None] + (1.0 / v)[:, None, None] * self.M[2][None])


class TerminalCostSchedule:
    """DARE solutions P on the LQR's grid of signed speed x payload, bilinear interpolation (exact on the grid).

    A convex combination of positive semi-definite matrices stays positive semi-definite, so the
    interpolated terminal cost is a valid one. Forward and reverse speeds are not blended.
    """

    def __init__(self, schedule: GainSchedule, design: Callable[[float, float], ErrorModel], Q: np.ndarray,
                 R: np.ndarray) -> None:
        self.speed_floor = schedule.speed_floor
        self.payloads = schedule.payloads
        self._forward = tuple(v for v in schedule.speeds if v > 0.0)
        self._reverse = tuple(v for v in schedule.speeds if v < 0.0)
        table = {v: [dlqr(*design(v, m), Q, R)[1] for m in self.payloads] for v in schedule.speeds}
        self._forward_P = [table[v] for v in self._forward]
        self._reverse_P = [table[v] for v in self._reverse]

    def at(self, v: float, m: float) -> np.ndarray:
        if v >= 0.0:
            grid, table, v = self._forward, self._forward_P, max(v, self.speed_floor)
        else:
            grid, table, v = self._reverse, self._reverse_P, min(v, -self.speed_floor)
        i, wv = bracket(grid, v)
        j, wm = bracket(self.payloads, m)
        i1, j1 = min(i + 1, len(grid) - 1), min(j + 1, len(self.payloads) - 1)
        return ((1 - wv) * ((1 - wm) * table[i][j] + wm * table[i][j1])
                + wv * ((1 - wm) * table[i1][j] + wm * table[i1][j1]))


class HorizonModel:
    """The design model of the LQR special case (PathLQRTracker.command_model, on its path and settings)
    at the steps of a horizon of N = horizon steps: the preview (speeds, feedforward, heading reference)
    and the discrete (Ad, Bd) at each step's speed.

    steer_column: the plant's steering column in [A | B] of the command model (the lag state's, or B);
    steer_index: the steer-lag state (None without a lag)."""

    def __init__(self, lqr: PathLQRTracker, horizon: int, steer_column: int, steer_index: int | None) -> None:
        self.lqr, self.settings, self.horizon = lqr, lqr.settings, horizon
        self.n = lqr.schedule.Q.shape[0] - 1  # states of the command model (the design model less the command)
        self._steer_column, self._steer_index = steer_column, steer_index
        self._dynamic = lqr.settings.model == "dynamic"
        self._lag = lqr.settings.steer_time_constant > 0.0
        self._bases: dict[tuple[int, float], SpeedBasis] = {}

    def basis(self, sign: int, payload: float) -> SpeedBasis:
        key = (sign, payload)
        basis = self._bases.get(key)
        if basis is None:
            if len(self._bases) > 8:  # payload changes: keep a few
                self._bases.clear()
            basis = self._bases[key] = SpeedBasis(
                lambda v: self.lqr.command_model(v, payload), sign, self.settings.speed_floor)
        return basis

    def discrete(self, speeds: np.ndarray, steer_gain: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) stacks at each step's speed, the steering column scaled by steer_gain: the command model
        held over a period (ZOH, exact), with the command as a state and its rate the input
        (plant/linearise.py with_steer_command, stacked)."""
        n = self.n
        key = np.column_stack([speeds, steer_gain])
        unique, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        sign = 1 if speeds[0] > 0.0 else -1
        AB = self.basis(sign, payload).at(unique[:, 0])
        if not self._dynamic:
            AB[:, :n, self._steer_column] *= unique[:, 1][:, None]
            if self._lag:  # only the plant rows (the lag row's own entries are not the plant's)
                AB[:, self._steer_index, self._steer_column] /= unique[:, 1]
        block = np.zeros((len(unique), n + 1, n + 1))
        block[:, :n, :] = AB * self.settings.sample_time
        phi = expm_batch(block)[inverse]
        T = self.settings.sample_time
        Ad = np.zeros((len(speeds), n + 1, n + 1))
        Ad[:, :n, :] = phi[:, :n, :]
        Ad[:, n, n] = 1.0
        Bd = np.empty((len(speeds), n + 1))
        Bd[:, :n] = T * phi[:, :n, n]
        Bd[:, n] = T
        return Ad, Bd

    def preview(self, proj: Projection, v_model: float,
                payload: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Speeds [m/s, signed], feedforward steer [rad] and heading reference [rad] at steps 0..N of the
        horizon, and the kinematic steering gain sec^2(delta_ff) at steps 0..N-1.

        The feedforward is PathLQR's at each step's curvature and speed: -atan(sigma L kappa) and, with
        the dynamic model, the steady turn of the same single-track model (SteadyTurn.cornering, here
        from the design model's rows, vectorised over the horizon): the understeer term and the
        front-axle slip angle theta the body crabs by (the heading reference of e_theta)."""
        st, path, N = self.settings, self.lqr.path, self.horizon
        sigma, segment = proj.direction, proj.segment
        profile = st.speed_profile
        T = st.sample_time
        sign = 1.0 if v_model > 0.0 else -1.0
        L = self.lqr.wheelbase
        speed_list: list[float] = []
        ff_list: list[float] = []
        kappas: list[float] = []
        s, w = proj.s, abs(v_model)
        end = proj.s + proj.distance_to_stop
        for _ in range(N + 1):
            speed_list.append(sign * w)
            kappa = path.curvature_at(s, segment)
            kappas.append(kappa)
            ff_list.append(self.lqr.feedforward(sigma, kappa) if st.use_feedforward else 0.0)
            target = sigma * path.reference_speed(s, segment, st.speed_lookahead)
            target = min(target, max(end - s, 0.0) / st.stop_time)
            s += w * T
            w = max(st.speed_floor, w + max(-profile.decel_max * T, min(profile.accel_max * T, target - w)))
        speeds, ff = np.array(speed_list), np.array(ff_list)
        theta = np.zeros(N + 1)
        if self._dynamic and st.use_feedforward:
            curvatures = np.array(kappas)
            AB = self.basis(int(sign), payload).at(speeds)
            col = self._steer_column
            a12, a13, b1 = AB[:, 1, 2], AB[:, 1, 3], AB[:, 1, col]
            a32, a33, b3 = AB[:, 3, 2], AB[:, 3, 3], AB[:, 3, col]
            r = curvatures * np.abs(speeds)  # the path's yaw rate
            r1, r3 = (speeds - a13) * r, -a33 * r
            det = a12 * b3 - b1 * a32
            ff = ff + (a12 * r3 - a32 * r1) / det + sigma * L * curvatures
            theta = (r1 * b3 - b1 * r3) / det
        gain = 1.0 / np.cos(ff[:N]) ** 2 if not self._dynamic else np.ones(N)
        return speeds, ff, gain, theta
