"""The metrics observer against hand-computed values on a synthetic run."""

from __future__ import annotations

import math

import pytest

from forklift_cosim.orchestration.forklift.metrics import MetricsObserver
from forklift_cosim.orchestration.engine.observer import ComponentInfo, RunInfo

TRACKER = ComponentInfo("tracker", "PathLQR", 20_000_000, ("x",), ("steer_ref", "lateral_error", "heading_error",
                                                                   "progress", "done"), role="tracker")
PID = ComponentInfo("steer_pid", "PID", 10_000_000, ("ref",), ("u", "saturated"))


def run(lateral, steer=None, saturated=()):
    observer = MetricsObserver(settle_band=0.05)
    info = RunInfo("test", (TRACKER, PID), 10_000_000, 10**9)
    subscriptions = observer.subscriptions(info)
    assert subscriptions == {0: 1, 1: 1}
    observer.start(info)
    for k, e in enumerate(lateral):
        u = steer[k] if steer else 0.0
        observer.on_step(0, (k + 1) * 20_000_000, [0.0], [u, e, 0.1 * e, k / len(lateral), 0.0])
    for k in range(10):
        observer.on_step(1, (k + 1) * 10_000_000, [0.0], [0.0, 1.0 if k in saturated else 0.0])
    observer.finish("ok")
    return observer.metrics


def test_rms_max_and_settling_time_match_hand_computation():
    lateral = [0.2, -0.1, 0.03, 0.06, 0.01, -0.02, 0.0]
    m = run(lateral, steer=[0.0, 0.1, 0.3, 0.2, 0.2, 0.1, 0.1], saturated=(2, 3, 4))
    assert m["rms_lateral_error"] == pytest.approx(math.sqrt(sum(e * e for e in lateral) / 7))
    assert m["max_lateral_error"] == 0.2
    assert m["max_heading_error"] == pytest.approx(0.02)
    # in band from the 5th sample on (t = 5 * 20 ms), after the 0.06 excursion
    assert m["settling_time"] == pytest.approx(0.1)
    steps = [0.1, 0.2, -0.1, 0.0, -0.1, 0.0]
    assert m["steer_ref_jitter"] == pytest.approx(math.sqrt(sum(d * d for d in steps) / 6))
    assert m["saturation_time_steer_pid"] == pytest.approx(0.03)
    assert m["final_progress"] == pytest.approx(6 / 7)
    assert m["path_done"] is False


def test_never_settling_is_infinite():
    assert run([0.0, 0.0, 0.3])["settling_time"] == math.inf


def test_current_loop_error_is_sampled_on_an_odd_step_so_a_nyquist_limit_cycle_shows():
    loop = ComponentInfo("steer_current", "CurrentLoop", 100_000, ("i_ref", "i_meas", "omega", "v_bus"),
                         ("voltage", "saturated"))
    observer = MetricsObserver()
    info = RunInfo("test", (TRACKER, loop), 100_000, 10**8)
    every = observer.subscriptions(info)[1]
    assert every % 2 == 1 and every * 100_000 <= 1.2e6  # about 1 ms, odd
    observer.start(info)
    for k in range(0, 1000, every):
        error = 2.0 if k % 2 else -2.0  # the current flips around its reference every step
        observer.on_step(1, (k + 1) * 100_000, [10.0, 10.0 - error, 0.0, 48.0], [5.0, 0.0])
    observer.on_step(0, 20_000_000, [0.0], [0.0, 0.0, 0.0, 1.0, 1.0])
    observer.finish("ok")
    m = observer.metrics
    assert m["current_error_rms_steer_current"] == pytest.approx(2.0)
    assert m["current_error_max_steer_current"] == pytest.approx(2.0)
    assert m["time_to_goal"] == pytest.approx(0.02) and m["path_done"] is True


def test_longest_stall_is_the_time_without_progress_before_done():
    observer = MetricsObserver()
    info = RunInfo("test", (TRACKER, PID), 10_000_000, 10**9)
    observer.subscriptions(info)
    observer.start(info)
    # 20 ms steps: moving 0.01 per step for 1 s, stalled at 0.5 for 3 s, moving again, then done and standing
    progress = [0.01 * k for k in range(51)] + [0.5] * 150 + [0.5 + 0.01 * k for k in range(1, 11)]
    for k, p in enumerate(progress):
        observer.on_step(0, (k + 1) * 20_000_000, [0.0], [0.0, 0.0, 0.0, p, 0.0])
    for k in range(200):  # done: standing at the goal is no stall
        observer.on_step(0, (len(progress) + k + 1) * 20_000_000, [0.0], [0.0, 0.0, 0.0, 0.6, 1.0])
    observer.finish("ok")
    assert observer.metrics["longest_stall"] == pytest.approx(150 * 0.02)


def test_every_metric_a_run_reports_is_in_the_one_table_and_the_docs_describe_each():
    from pathlib import Path

    from forklift_cosim.orchestration.forklift.metrics import INSTANCE, METRICS, metric_of

    reported = run([0.2, -0.1, 0.03], steer=[0.0, 0.1, 0.3], saturated=(1,))
    assert [name for name in reported if metric_of(name) is None] == []
    assert metric_of("saturation_time_steer_pid").name == "saturation_time_" + INSTANCE
    assert metric_of("saturation_time_") is None and metric_of("rms_lateral") is None
    docs = (Path(__file__).resolve().parents[2] / "docs" / "campaigns.md").read_text()
    assert [m.name for m in METRICS if f"`{m.name}`" not in docs] == []


def test_a_criterion_on_a_metric_of_the_table_is_not_warned_about_and_one_off_it_is():
    from forklift_cosim.orchestration.campaign.spec import Criterion

    warned: list[str] = []
    for text in ("current_error_rms_steer_current < 1", "late_lateral_error < 0.02", 'status == "ok"'):
        Criterion.parse(text, "c", warned.append)
    assert warned == []
    Criterion.parse("rms_lateral_eror < 1", "c", warned.append)
    assert len(warned) == 1 and "did you mean" in warned[0] and "rms_lateral_error" in warned[0]
