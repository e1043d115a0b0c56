"""Claim 14 in closed loop (issue 25, ask 6): PathMPC without constraints equals PathLQR step by step, to
1e-6 rad, when the two solve the same problem: the same design model, the truck at a speed of the LQR's
schedule grid and held there, the speed reference constant along the MPC's whole horizon. Each law drives
its own truck (rear-steer kinematics with the steer lag, the speed held exactly), so a mismatch in any
step shows up in every later one. The controls break one condition each and must miss by far more."""

import math

import pytest

from forklift_cosim.controllers.mpc import FALLBACK_NONE, PathMPCSettings, PathMPCTracker
from forklift_cosim.controllers.path import SpeedProfileSettings
from forklift_cosim.controllers.path_lqr import PathLQRTracker
from forklift_cosim.plant.params import PlantParams

T = 0.02
STEER_LAG = 0.15  # s, the trackers' default steer-axis model
UNCONSTRAINED = dict(lateral_accel_constraint=False, eps_abs=1e-9, eps_rel=1e-9,
                     max_iter=4000, time_limit=None)
GRID_SPEED = 1.2  # m/s, in PathLQRSettings.speeds
START = 3.0  # m along the straight: the acceleration envelope sqrt(2 a s) = 1.73 m/s is above the cruise speed


def steer_commands(tracker, speed: float, start: float, offset: float = 0.02, steps: int = 60) -> list[float]:
    """The steer commands of `tracker` driving a truck from `offset` [m] left of its path at arc length
    `start` [m], the speed held at `speed` [m/s]. 60 steps (1.2 s): the largest command is the 11th, the
    largest mismatch of every control by the 31st (measured; the same maxima as over 150 steps)."""
    wheelbase = PlantParams().wheelbase
    x, y, yaw = tracker.path.pose_at(start)
    x, y = x - offset * math.sin(yaw), y + offset * math.cos(yaw)
    delta, substeps = 0.0, 4
    h = T / substeps
    commands = []
    for _ in range(steps):
        out = tracker.step(x, y, yaw, speed, delta, 0.0, T)
        assert not getattr(out, "fallback", FALLBACK_NONE) != FALLBACK_NONE, "the QP failed"
        commands.append(out.steer_ref)
        for _ in range(substeps):
            x += h * speed * math.cos(yaw)
            y += h * speed * math.sin(yaw)
            yaw -= h * speed * math.tan(delta) / wheelbase
            delta += h * (out.steer_ref - delta) / STEER_LAG
    return commands


def mismatch(model: str, speed: float, start: float = START, cruise: float = GRID_SPEED) -> tuple[float, float]:
    """(largest |MPC - LQR| steer command [rad], largest |LQR command| [rad]) over the run."""
    settings = PathMPCSettings(path="straight", model=model, speed_profile=SpeedProfileSettings(cruise_speed=cruise),
                               **UNCONSTRAINED)
    mpc = steer_commands(PathMPCTracker(settings), speed, start)
    lqr = steer_commands(PathLQRTracker(settings.lqr_settings()), speed, start)
    # Unconstrained: the rate bound (the MPC's hard constraint, the LQR's clamp) is never reached.
    rate = max(abs(b - a) / T for a, b in zip(lqr, lqr[1:]))
    assert rate < 0.9 * settings.steer_rate, rate
    return max(abs(a - b) for a, b in zip(mpc, lqr)), max(abs(b) for b in lqr)


# The kinematic design (~0.3 s of CPU) is slow: the dynamic one runs the same MPC and LQR code on a larger
# model, and test_mpc's test_lqr_is_the_unconstrained_special_case[*-kinematic-0.0] keeps the kinematic step.
MODELS = [pytest.param("kinematic", marks=pytest.mark.slow), "dynamic"]


@pytest.mark.parametrize("model", MODELS)
def test_unconstrained_mpc_equals_lqr_at_a_grid_speed(model):
    worst, largest = mismatch(model, GRID_SPEED)
    assert largest > 0.02  # the run steers: a 2 cm offset is corrected, not a trivial zero command
    assert worst < 1e-6, worst  # measured 1.3e-13 rad (kinematic), 1.2e-13 (dynamic)


@pytest.mark.parametrize("model", MODELS)  # the kinematic controls (~0.4 s) slow with their comparison
def test_the_comparison_fails_off_the_grid_or_with_a_speed_change_ahead(model):
    """The controls: the same comparison must fail when the problems differ."""
    # Off the grid the LQR blends its neighbours' gains; the MPC's model is the one at 1.3 m/s.
    assert mismatch(model, 1.3, cruise=1.3)[0] > 1e-4  # measured 1.1e-3 rad (kinematic), 0.9e-3 (dynamic)
    # From the path's start the profile's acceleration envelope (0 at s = 0) is below the truck's
    # speed: the MPC previews braking along its horizon, the LQR sees only the present speed (c14's old setup).
    assert mismatch(model, GRID_SPEED, start=0.0)[0] > 1e-4  # measured 2.4e-2, 2.3e-2 rad
