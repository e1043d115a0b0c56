"""Discrete LQR design (article §5.4), Bryson weights (§4.3) and a gain schedule over speed and payload (§11.2).

The design is offline and numpy/scipy; the schedule's online lookup is plain Python floats,
because it runs every 20 ms inside an FMU and numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import LinAlgError, solve_discrete_are

from forklift_cosim.plant.params import ParameterError


def _check_weights(Q: np.ndarray, R: np.ndarray, n: int, m: int) -> None:
    """Q symmetric positive semi-definite (n x n), R symmetric positive definite (m x m) (§4.3 pitfall one)."""
    if Q.shape != (n, n) or not np.all(np.isfinite(Q)) or not np.allclose(Q, Q.T):
        raise ParameterError("Q", Q.tolist(), f"a finite symmetric {n}x{n} matrix")
    if np.linalg.eigvalsh(Q).min() < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ParameterError("Q", Q.tolist(), "positive semi-definite")
    if R.shape != (m, m) or not np.all(np.isfinite(R)) or not np.allclose(R, R.T):
        raise ParameterError("R", R.tolist(), f"a finite symmetric {m}x{m} matrix")
    if np.linalg.eigvalsh(R).min() <= 0.0:
        raise ParameterError("R", R.tolist(), "positive definite (a free input gives K -> infinity)")


def dlqr(Ad: ArrayLike, Bd: ArrayLike, Q: ArrayLike, R: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR: minimise sum x'Qx + u'Ru subject to x+ = Ad x + Bd u.

    Returns (K, P, closed_loop_eigs) with u = -K x, K = (R + Bd'P Bd)^-1 Bd'P Ad and P the
    stabilising solution of the DARE. Raises scipy.linalg.LinAlgError when there is none.
    """
    Ad = np.atleast_2d(np.asarray(Ad, dtype=float))
    Bd = np.asarray(Bd, dtype=float).reshape(Ad.shape[0], -1)
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    key = tuple((a.shape, a.tobytes()) for a in (Ad, Bd, Q, R))
    design = _DESIGNS.get(key)
    if design is None:
        _check_weights(Q, R, *Bd.shape)
        P = solve_discrete_are(Ad, Bd, Q, R)
        K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        design = K, P, np.linalg.eigvals(Ad - Bd @ K)
        if len(_DESIGNS) >= _DESIGNS_KEPT:
            _DESIGNS.clear()
        _DESIGNS[key] = design
    K, P, eigs = design
    return K.copy(), P.copy(), eigs.copy()


# dlqr's solutions by their exact inputs (shape and bytes): every tracker built solves its whole grid
# again (~20 DAREs, 0.1-0.3 s), and a campaign worker, a study or a test process builds the same
# trackers many times. The same inputs give the same bits; the callers get copies.
_DESIGNS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_DESIGNS_KEPT = 1024


def dare_residual(Ad: ArrayLike, Bd: ArrayLike, Q: ArrayLike, R: ArrayLike, P: ArrayLike) -> float:
    """Largest |entry| of Ad'P Ad - P - Ad'P Bd (R + Bd'P Bd)^-1 Bd'P Ad + Q, relative to max(1, max|P|)."""
    Ad, Bd, Q, R, P = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (Ad, Bd, Q, R, P))
    Bd = Bd.reshape(Ad.shape[0], -1)
    gain_term = Ad.T @ P @ Bd @ np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    residual = Ad.T @ P @ Ad - P - gain_term + Q
    return float(np.abs(residual).max() / max(1.0, np.abs(P).max()))


def bryson(max_values: Sequence[float]) -> np.ndarray:
    """Bryson's rule (§4.3): diag(1/x_max^2). An infinite allowance gives weight 0 (state not penalised)."""
    weights = []
    for i, x_max in enumerate(max_values):
        if not (isinstance(x_max, (int, float)) and x_max > 0.0) or math.isnan(x_max):
            raise ParameterError(f"max_values[{i}]", x_max, "a value > 0 (math.inf for no penalty)")
        weights.append(0.0 if math.isinf(x_max) else 1.0 / x_max**2)
    return np.diag(weights)


def _strictly_increasing(name: str, values: Sequence[float], allowed: str) -> tuple[float, ...]:
    grid = tuple(float(v) for v in values)
    if not grid or not all(math.isfinite(v) for v in grid) or any(b <= a for a, b in zip(grid, grid[1:])):
        raise ParameterError(name, list(values), allowed)
    return grid


def bracket(grid: tuple[float, ...], value: float) -> tuple[int, float]:
    """Index i and weight w so value ~ (1 - w)*grid[i] + w*grid[i + 1]; held constant outside the grid."""
    if len(grid) == 1 or value <= grid[0]:
        return 0, 0.0
    if value >= grid[-1]:
        return len(grid) - 2, 1.0
    i = bisect_right(grid, value) - 1
    return i, (value - grid[i]) / (grid[i + 1] - grid[i])


class GainSchedule:
    """LQR gains solved offline on a grid of signed speed x payload mass, bilinear interpolation online.

    design(v, m) returns the discrete (Ad, Bd) at speed v [m/s] and payload m [kg]; Q and R are the
    same at every grid point, so K varies smoothly across the grid (§11.2's second condition).
    Forward and reverse speeds are interpolated separately: a gain is never blended across v = 0,
    where B's steering column changes sign.
    """

    def __init__(self, speeds: Sequence[float], payloads: Sequence[float],
                 design: Callable[[float, float], tuple[np.ndarray, np.ndarray]],
                 Q: ArrayLike, R: ArrayLike, speed_floor: float = 0.2) -> None:
        if not (isinstance(speed_floor, (int, float)) and math.isfinite(speed_floor) and speed_floor > 0.0):
            raise ParameterError("speed_floor", speed_floor, "a finite value > 0 m/s")
        self.speed_floor = float(speed_floor)
        speeds = _strictly_increasing("speeds", speeds, "a strictly increasing list of finite speeds [m/s]")
        if any(abs(v) < speed_floor for v in speeds):
            raise ParameterError("speeds", list(speeds), f"speeds with |v| >= speed_floor = {speed_floor:g} m/s")
        if not (speeds[0] < 0.0 < speeds[-1]):
            raise ParameterError("speeds", list(speeds), "at least one reverse (< 0) and one forward (> 0) speed")
        self.payloads = _strictly_increasing(
            "payloads", payloads, "a strictly increasing list of finite payload masses >= 0 kg")
        if self.payloads[0] < 0.0:
            raise ParameterError("payloads", list(payloads), "payload masses >= 0 kg")
        self.speeds = speeds
        self._reverse_speeds = tuple(v for v in speeds if v < 0.0)
        self._forward_speeds = tuple(v for v in speeds if v > 0.0)
        self.Q = np.atleast_2d(np.asarray(Q, dtype=float))
        self.R = np.atleast_2d(np.asarray(R, dtype=float))

        gains = np.empty((len(speeds), len(self.payloads)), dtype=object)
        self.residuals = np.empty((len(speeds), len(self.payloads)))
        self.spectral_radii = np.empty_like(self.residuals)
        for i, v in enumerate(speeds):
            for j, m in enumerate(self.payloads):
                Ad, Bd = design(v, m)
                try:
                    K, P, eigs = dlqr(Ad, Bd, self.Q, self.R)
                    radius = float(np.abs(eigs).max())
                    failure = "" if (np.all(np.isfinite(P)) and radius < 1.0) else \
                        f"a stabilising design: closed-loop spectral radius {radius:.6g} >= 1"
                except (LinAlgError, ValueError) as error:
                    radius = float(np.abs(np.linalg.eigvals(np.atleast_2d(Ad))).max())
                    failure = (f"a stabilisable design: the Riccati equation has no stabilising solution "
                               f"({error}; open-loop spectral radius {radius:.6g})")
                if failure:
                    raise ParameterError("gain schedule grid point", f"(v={v:g} m/s, m={m:g} kg)", failure)
                gains[i, j] = tuple(float(k) for k in K[0])
                self.residuals[i, j] = dare_residual(Ad, Bd, self.Q, self.R, P)
                self.spectral_radii[i, j] = radius
        n_reverse = len(self._reverse_speeds)
        self._reverse_gains = [list(row) for row in gains[:n_reverse]]
        self._forward_gains = [list(row) for row in gains[n_reverse:]]
        self.gains = np.array(gains.tolist(), dtype=float)  # [speed, payload, state]

    def gain_values(self, v: float, m: float) -> list[float]:
        """The interpolated gain row as a list of floats (the fast path the tracker uses)."""
        if v >= 0.0:
            grid, table = self._forward_speeds, self._forward_gains
            v = max(v, self.speed_floor)
        else:
            grid, table = self._reverse_speeds, self._reverse_gains
            v = min(v, -self.speed_floor)
        i, wv = bracket(grid, v)
        j, wm = bracket(self.payloads, m)
        row_lo, row_hi = table[i], table[min(i + 1, len(grid) - 1)]
        j_hi = min(j + 1, len(self.payloads) - 1)
        w00, w01 = (1.0 - wv) * (1.0 - wm), (1.0 - wv) * wm
        w10, w11 = wv * (1.0 - wm), wv * wm
        return [w00 * a + w01 * b + w10 * c + w11 * d
                for a, b, c, d in zip(row_lo[j], row_lo[j_hi], row_hi[j], row_hi[j_hi])]

    def gain(self, v: float, m: float) -> np.ndarray:
        """K at signed speed v [m/s] and payload m [kg], u = -K x.

        |v| below the speed floor uses the gain at +/- floor (v = 0 counts as forward); speed and
        payload outside the grid hold the edge values.
        """
        return np.array(self.gain_values(v, m))
