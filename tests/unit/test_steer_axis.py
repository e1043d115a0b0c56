"""The steer axis the trackers design with (controllers/steer_axis.py): identified from the cascade itself."""

import pytest

from forklift_cosim.controllers.steer_axis import STEER_AXIS, identify_steer_axis, voltage_limited_rate
from forklift_cosim.plant.params import PlantParams


def test_the_trackers_defaults_are_the_identified_axis():
    """Stepping the default steer PID, current loop and plant gives the lag and slew the trackers assume."""
    axis = identify_steer_axis()
    assert axis.time_constant == pytest.approx(STEER_AXIS.time_constant, abs=0.01)
    assert axis.rate_max == pytest.approx(STEER_AXIS.rate_max, rel=0.05)


def test_the_slew_is_the_voltage_limit():
    """The identified slew is the closed form's steady rate at the battery's voltage (within the
    battery's sag under the steer current), and a weaker battery slews slower."""
    plant = PlantParams()
    rate = voltage_limited_rate(plant)
    assert STEER_AXIS.rate_max == pytest.approx(rate, rel=0.15)
    assert voltage_limited_rate(plant, voltage=0.8 * plant.battery_open_circuit_voltage) < 0.85 * rate
