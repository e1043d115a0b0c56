"""Accuracy of the plant's internal step against a 10x finer reference on one manoeuvre.

The step is the exponential midpoint rule (second order; the motor R-L circuits solved exactly
for a held back-EMF). The model itself holds some quantities over each internal step: the axle
loads (hence cornering stiffnesses and steer scrub) come from the previous internal step's
acceleration, and the inverters clamp against the previous step's battery voltage. Those holds
are first order, so the whole discretisation converges with order p = 1, err(h) ~ C h
(measured: the old RK4 step had the same errors to within 20 %, dominated by these holds).
Hence, with y_h the run at internal step h and y_ref one at h/10 (10 % of err(h) itself):
  * halving: err(h) <= 0.6 err(2h)  (order 1 gives 0.5; 0.6 covers the reference's own error);
  * size: err(h) <= 1.2 max|y_2h - y_h|, the order-1 Richardson estimate err(h) ~ (y_2h - y_h) / (2^p - 1)
    (1.2: the reference's 10 %, and the maxima of the two sides falling at different times).
"""

from __future__ import annotations

import math

import pytest

from forklift_cosim.plant.model import OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import PlantParams

OUT = {name: index for index, name in enumerate(OUTPUT_NAMES)}
SIGNALS = ("x", "y", "yaw", "v", "steer_angle", "steer_rate", "drive_current", "steer_current",
           "fork_height", "battery_voltage", "lateral_velocity")
# s, communication step: the inputs are held equally in every run. h = 2e-4 and 2h = 4e-4, twice the default
# max_step, still in the asymptotic range (measured: err(h)/err(2h) <= 0.52 and err(h)/estimate <= 1.06, against
# 0.50 and 0.98 at h = 1e-4), at half the steps of TICK = 2e-4 with h = 1e-4 (the reference at h/10 is 87 % of them).
TICK = 4e-4
H = 2e-4  # s, the internal step under test
DURATION = 1.6  # s


def manoeuvre(configuration: str, model: str, max_step: float) -> list[list[float]]:
    """Accelerate (full drive voltage clamps at the bus), steer a 1 Hz sine, lift 800 kg, brake."""
    plant = ForkliftPlantModel(PlantParams(configuration=configuration, model=model, max_step=max_step, v0=0.5))
    rows = []
    for k in range(round(DURATION / TICK)):
        t = k * TICK
        drive = 60.0 if t < 0.4 else (20.0 if t < 1.0 else -15.0)
        steer = 8.0 * math.sin(2.0 * math.pi * t)
        valve = 0.6 if 0.2 <= t < 1.2 else 0.0
        plant.step(TICK, [drive, steer, valve, 800.0, 0.0, 0.0, 1.0, 0.0, 0.0])
        row = plant.outputs()
        rows.append([row[OUT[name]] for name in SIGNALS])
    return rows


def max_deviation(a, b):
    return [max(abs(ra[i] - rb[i]) for ra, rb in zip(a, b)) for i in range(len(SIGNALS))]


# The step rule is one function for all four (ForkliftPlantModel._integrate): the default run keeps one case per
# model and per configuration; the other two (0.5-1 s of CPU each) are slow, those two guard them.
@pytest.mark.parametrize("model, configuration", [
    ("kinematic", "counterbalance"), ("dynamic", "steer_drive"),
    pytest.param("kinematic", "steer_drive", marks=pytest.mark.slow),
    pytest.param("dynamic", "counterbalance", marks=pytest.mark.slow)])
def test_step_converges_with_its_order_on_a_manoeuvre(model, configuration):
    h = H
    reference = manoeuvre(configuration, model, h / 10)
    fine, coarse = manoeuvre(configuration, model, h), manoeuvre(configuration, model, 2 * h)
    err_h, err_2h = max_deviation(fine, reference), max_deviation(coarse, reference)
    estimate = max_deviation(coarse, fine)
    for name, e1, e2, est in zip(SIGNALS, err_h, err_2h, estimate):
        if e2 == 0.0:  # the kinematic model has no lateral velocity
            assert e1 == 0.0, name
            continue
        assert e1 <= 0.6 * e2, (name, e1, e2)
        assert e1 <= 1.2 * est, (name, e1, est)
