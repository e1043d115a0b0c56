"""PathMPPI's motion model: the rear-steer kinematics of the front axle with the speed and steer loops'
lags, rolled out over a batch of bounded control samples (steps 2 and 3 of controllers/mppi/__init__.py)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..obstacles import FLOAT
from .settings import PathMPPISettings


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


def _cumulative_sum(steps: np.ndarray, initial: np.ndarray | np.float32) -> np.ndarray:
    """initial + cumulative sum over the first axis. Row by row: numpy's cumsum along axis 0 is
    about three times slower on (T, K) float32."""
    out = np.empty_like(steps)
    np.add(steps[0], initial, out=out[0])
    for t in range(1, steps.shape[0]):
        np.add(out[t - 1], steps[t], out=out[t])
    return out
