"""A ranked run is held to its task (issue 17): a run that does not complete its path is
reported as failing and ranks after every run that did, however small its error."""

from __future__ import annotations

import math

from forklift_cosim.orchestration.campaign.judged import rank_runs, task_failure


def _row(name, rms, done, progress, status="ok"):
    return {"id": name, "status": status,
            "metrics": {"rms_lateral_error": rms, "path_done": done, "final_progress": progress}}


def test_a_truck_that_does_not_move_is_failing_not_best():
    rows = [_row("tracks", 0.002, True, 1.0), _row("parked", 1e-5, False, 0.0036),
            _row("worse", 0.004, True, 1.0), _row("crashed", 0.0, False, 0.1, status="failed")]
    ranked = rank_runs(rows, "rms_lateral_error")
    assert [row["id"] for row, _ in ranked] == ["tracks", "worse", "parked", "crashed"]
    assert [why is None for _, why in ranked] == [True, True, False, False]
    assert "did not complete its path (progress 0.4 %)" == ranked[2][1]
    assert ranked[3][1] == "the run failed"


def test_task_failure_reads_done_then_progress_then_nothing():
    assert task_failure("ok", {"path_done": True, "final_progress": 0.5}) is None
    assert task_failure("ok", {"path_done": False, "final_progress": 0.999}) is not None  # done decides
    assert task_failure("ok", {"final_progress": 0.99}) is None
    assert task_failure("ok", {"final_progress": 0.5}) is not None
    assert task_failure("ok", {"rms_lateral_error": 0.1}) is None  # no path task: held to its status
    assert task_failure("crashed", {"path_done": True}) == "the run crashed"


def test_a_missing_or_non_finite_metric_ranks_last_among_its_kind():
    rows = [_row("nan", math.nan, True, 1.0), _row("ok", 0.01, True, 1.0)]
    assert [row["id"] for row, _ in rank_runs(rows, "rms_lateral_error")] == ["ok", "nan"]
