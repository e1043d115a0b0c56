"""Every tracker drives a path's reverse segment backwards and finishes the path (controllers/path.py
Path.speed_command is the one speed reference of all of them)."""

from __future__ import annotations

import pytest
from fakes import kinematic_loop

from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker
from forklift_cosim.controllers.path_pid import PathPIDSettings, PathPIDTracker


@pytest.mark.parametrize("make", [lambda: PathLQRTracker(PathLQRSettings(path="reverse_to_pallet")),
                                  lambda: PathPIDTracker(PathPIDSettings(path="reverse_to_pallet"))],
                         ids=["PathLQR", "PathPID"])
def test_the_reverse_segment_is_driven_backwards_and_the_path_finished(make):
    tracker = make()
    assert [segment.direction for segment in tracker.path._segments] == [1, -1, 1]
    log = kinematic_loop(tracker, duration=60.0)
    assert log[-1].done, f"not done after 60 s (segments reached: {sorted({o.segment for o in log})})"
    reverse = [o.speed_ref for o in log if o.segment == 1]
    reverse_speed = tracker.settings.speed_profile.reverse_speed
    # backwards at the profile's reverse speed (near the cusp the stop loop may nudge either way)
    assert min(reverse) == pytest.approx(-reverse_speed, rel=1e-6)
    assert sum(v < 0.0 for v in reverse) > 0.9 * len(reverse)
