"""--tracker X keeps every setting the system gives its tracker that X has, and names what it drops (issue 25)."""

import pytest

from forklift_cosim.orchestration.forklift.app import load_system, prepare_system, tracker_parameters
from forklift_cosim.orchestration.forklift.roles import resolve_roles


def _with_tracker_parameters(parameters: dict):
    system = resolve_roles(load_system("forklift"))
    return system.with_component("tracker", parameters=parameters)


def _tracker(system):
    return next(c for c in system.components if c.name == "tracker")


def test_the_swap_keeps_the_shared_settings_and_names_the_dropped_ones():
    system = _with_tracker_parameters({"path": "s_curve", "steer_share_max": 0.6, "lateral_error_max": 0.2,
                                       "gain_design": "fixed_forward"})
    warnings = []
    swapped = prepare_system(system, tracker="mpc", warn=warnings.append)
    tracker = _tracker(swapped)
    assert tracker.fmu == "PathMPC"
    assert tracker.parameters == {"path": "s_curve", "steer_share_max": 0.6, "lateral_error_max": 0.2}
    assert len(warnings) == 1
    assert "tracker.gain_design = 'fixed_forward'" in warnings[0] and "PathMPC" in warnings[0]


@pytest.mark.parametrize("tracker, model", [("lqr", "PathLQR"), ("pid", "PathPID"), ("mppi", "PathMPPI")])
def test_each_tracker_keeps_only_what_it_declares(tracker, model):
    system = _with_tracker_parameters({"path": "straight", "steer_share_max": 0.6})
    warnings = []
    kept = _tracker(prepare_system(system, tracker=tracker, warn=warnings.append)).parameters
    assert set(kept) == {"path", "steer_share_max"} & tracker_parameters(model)
    assert bool(warnings) == ("steer_share_max" not in kept)
