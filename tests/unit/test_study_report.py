"""The study report's pieces: all.toml is the claim files combined, every claim has its file,
and the analysis helpers against closed forms."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from forklift_cosim.orchestration.campaign import analysis, studies
from forklift_cosim.orchestration.campaign.analyses_loops import analyse_antiwindup
from forklift_cosim.orchestration.campaign.results import RunRecord
from forklift_cosim.orchestration.campaign.expand import expand
from forklift_cosim.orchestration.campaign.spec import load_campaign


def test_all_toml_is_the_claim_files_combined():
    assert (studies.STUDIES_DIR / studies.ALL_FILE).read_text() == studies.combine(studies.claim_files())


def test_every_claim_has_a_campaign_file_with_one_scenario_named_after_it():
    for claim in studies.CLAIMS:
        data = tomllib.loads((studies.STUDIES_DIR / f"{claim.key}.toml").read_text())
        assert [s["name"] for s in data["scenarios"]] == [claim.key]
        assert "defaults" not in data


def test_all_toml_is_a_valid_campaign_holding_every_claim_the_runner_can_run():
    from forklift_cosim.orchestration.forklift.roles import TRACKER_MODELS

    campaign = load_campaign(studies.STUDIES_DIR / studies.ALL_FILE)
    expected = set(studies.CLAIMS_BY_KEY) - ({"c03_two_pids"} if "pid" not in TRACKER_MODELS else set())
    assert {point.scenario for point in expand(campaign)} == expected


def test_double_integral_of_a_constant_is_a_parabola():
    t = np.linspace(0.0, 2.0, 201)
    y = analysis.double_integral(t, np.full_like(t, 3.0))
    assert y == pytest.approx(1.5 * t * t, abs=1e-12)


def test_settle_time_is_when_the_signal_enters_the_band_for_good():
    t = np.arange(0.0, 5.0, 0.01)
    value = np.where(t < 2.0, 0.0, 1.0) + np.where((t > 3.0) & (t < 3.5), 0.5, 0.0)
    assert analysis.settle_time(t, value, 1.0, 0.02, 1.0) == pytest.approx(3.5, abs=0.011)
    assert analysis.settle_time(t, np.zeros_like(t), 1.0, 0.02, 1.0) == math.inf


def test_a_claim_without_runs_or_with_a_failed_run_is_not_judged():
    assert analyse_antiwindup([]).held is None
    failed = RunRecord("c01-x", "c01_antiwindup", {}, "failed", {}, studies.STUDIES_DIR / "none.mcap", "boom")
    assert analyse_antiwindup([failed]).held is None


# --- the gain designs the studies compare (controllers/path_lqr.py, gain_design) ------------------

def _tracker(**settings):
    from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker

    # a small schedule grid keeps the Riccati solves few; the tests read gains at its nodes
    grid = dict(speeds=(-3.0, -1.2, 1.2, 3.0), payloads=(0.0, 1500.0))
    return PathLQRTracker(PathLQRSettings(path="straight", **grid, **settings))


def test_fixed_forward_uses_the_forward_gain_in_reverse():
    # the kinematic design, whose B has the closed-form steering entry -v/L used below
    scheduled, fixed = _tracker(model="kinematic"), _tracker(model="kinematic", gain_design="fixed_forward")
    for tracker in (scheduled, fixed):
        tracker.out = tracker.step(1.0, 0.002, 0.02, -1.2, 0.0, 0.0, 0.02)
    assert scheduled.out.gain_speed == pytest.approx(-1.2)
    assert fixed.out.gain_speed == pytest.approx(1.2)
    # the heading gain flips sign with v (B's steering entry is -v/L), so the steer differs
    forward, reverse = fixed.schedule.gain(1.2, 0.0), fixed.schedule.gain(-1.2, 0.0)
    assert forward[1] == pytest.approx(-reverse[1])
    assert fixed.out.steer_ref != pytest.approx(scheduled.out.steer_ref)


def test_fixed_payload_ignores_the_measured_payload():
    fixed = _tracker(model="dynamic", gain_design="fixed_payload", fixed_payload_mass=1500.0)
    full = _tracker(model="dynamic")
    a = fixed.step(1.0, 0.05, 0.0, 1.0, 0.0, 0.0, 0.02)
    b = full.step(1.0, 0.05, 0.0, 1.0, 0.0, 1500.0, 0.02)
    assert a.steer_ref == pytest.approx(b.steer_ref, abs=1e-12)


@pytest.mark.parametrize("settings", [{"gain_design": "adaptive"}, {"fixed_payload_mass": -1.0}])
def test_bad_gain_design_settings_are_rejected(settings):
    from forklift_cosim.plant.params import ParameterError

    with pytest.raises(ParameterError):
        _tracker(**settings)


def test_continuous_gain_is_the_scalar_care_closed_form():
    from forklift_cosim.controllers.path_lqr import continuous_lqr_gain

    a, b, q, r = 0.5, 2.0, 3.0, 0.7
    # 0 = 2aP - P^2 b^2 / r + q  =>  P = r (a + sqrt(a^2 + b^2 q / r)) / b^2, K = b P / r
    p = r * (a + math.sqrt(a * a + b * b * q / r)) / (b * b)
    K = continuous_lqr_gain(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert K[0, 0] == pytest.approx(b * p / r, rel=1e-10)


def test_care_gains_match_the_dare_in_a_fast_loop_and_destabilise_a_slow_one():
    def spectral_radius(sample_time, design, v=3.0):
        tracker = _tracker(sample_time=sample_time, gain_design=design)
        Ad, Bd = tracker.design_model(v, 0.0)
        return np.abs(np.linalg.eigvals(Ad - Bd @ tracker.schedule.gain(v, 0.0)[None, :])).max()

    assert spectral_radius(0.02, "continuous") == pytest.approx(spectral_radius(0.02, "scheduled"), abs=1e-3)
    assert spectral_radius(0.2, "scheduled") < 1.0 < spectral_radius(0.2, "continuous")


# --- PathPID, the two-PID tracker of claim 3 (controllers/path_pid.py) ----------------------------

def test_path_pid_steer_is_the_sum_of_the_two_proportional_terms_on_a_straight():
    from forklift_cosim.controllers.path_pid import PathPIDSettings, PathPIDTracker

    tracker = PathPIDTracker(PathPIDSettings(path="straight", lateral_kp=20.0, heading_kp=5.0))
    out = tracker.step(1.0, 0.004, 0.01, 1.0, 0.0, 0.0, 0.02)  # 4 mm left of the path, 0.01 rad to the left
    assert out.lateral_error == pytest.approx(0.004, abs=1e-9)
    assert out.steer_ref == pytest.approx(20.0 * 0.004 + 5.0 * 0.01, abs=1e-9)  # rear steer: +delta turns right


def test_path_pid_integral_accumulates_the_lateral_error():
    from forklift_cosim.controllers.path_pid import PathPIDSettings, PathPIDTracker

    tracker = PathPIDTracker(PathPIDSettings(path="straight", lateral_kp=0.0, lateral_ki=2.0, heading_kp=0.0))
    for _ in range(10):
        out = tracker.step(1.0, 0.01, 0.0, 1.0, 0.0, 0.0, 0.02)
    assert out.steer_ref == pytest.approx(2.0 * 0.01 * 0.02 * 10, rel=1e-9)


def test_path_pid_rejects_a_negative_gain():
    from forklift_cosim.controllers.path_pid import PathPIDSettings, PathPIDTracker
    from forklift_cosim.plant.params import ParameterError

    with pytest.raises(ParameterError):
        PathPIDTracker(PathPIDSettings(heading_kp=-1.0))


def test_the_campaign_hook_writes_a_page_only_for_study_campaigns(tmp_path):
    (tmp_path / "summary.json").write_text('{"runs": []}')
    assert studies.write_if_study(studies.STUDIES_DIR.parent / "smoke.toml", tmp_path) == []
    [page] = studies.write_if_study(studies.STUDIES_DIR / "c02_derivative_kick.toml", tmp_path)
    assert page.read_text().startswith("<!doctype html>")


# --- issue 17 helpers ------------------------------------------------------------------------------

def test_the_rear_axle_zero_fit_finds_v_over_L_and_its_sign():
    t = np.linspace(0.0, 2.0, 401)
    for v in (1.0, 0.5, -1.0):
        delta = np.where(t > 0.1, 0.1, 0.0) * (1.0 - np.exp(-np.maximum(t - 0.1, 0.0) / 0.15))  # a lagged step
        first = np.concatenate([[0.0], np.cumsum(np.diff(t) * (v * np.tan(delta))[1:])])
        rear = first - analysis.double_integral(t, v * v * np.tan(delta)) / 1.6  # v (L s - v)/(L s^2), L = 1.6 m
        plant = {"t": t, "v": np.full_like(t, v), "steer_angle": delta, "rear_axle_y": rear}
        zero, a, b = analysis.rear_axle_zero(plant, 0.0)
        assert zero == pytest.approx(v / 1.6, rel=0.02) and b == pytest.approx(1 / 1.6, rel=0.02)


def test_tracker_bandwidth_grows_with_speed_and_is_below_the_steer_loop():
    slow, fast = analysis.tracker_bandwidth(0.5), analysis.tracker_bandwidth(1.5)
    assert 0.1 < slow < fast < 2.0


def test_fit_lag_recovers_a_first_order_lag():
    t = np.arange(0.0, 5.0, 1e-3)
    ref = np.sin(2.0 * t) * 0.2
    y = np.zeros_like(t)
    for k in range(1, len(t)):  # y' = (ref - y)/0.15, explicit Euler at 1 ms
        y[k] = y[k - 1] + 1e-3 * (ref[k - 1] - y[k - 1]) / 0.15
    assert analysis.fit_lag(t, ref, t[::10], y[::10]) == pytest.approx(0.15, rel=0.05)


def _fork_alignment_runs(lever: float, loop_tip: float = 0.01) -> list:
    """c13's five runs, the parked tips displaced by lever x sin(heading) [m]."""
    runs = []
    for group, degrees in (("parked", 0), ("parked", 1), ("parked", 2), ("loop", 0), ("loop", 2)):
        tip = lever * math.sin(math.radians(degrees)) if group == "parked" else loop_tip * degrees
        runs.append(RunRecord(f"c13_fork_alignment-{group}_{degrees}deg", "c13_fork_alignment", {}, "ok",
                              {"fork_tip_lateral_error": tip, "fork_tip_in_pocket": True},
                              studies.STUDIES_DIR / "none.mcap"))
    return runs


def test_c13_is_judged_against_the_trucks_geometry_and_can_fail():
    """c13 (issue 25): the parked tip must move (front axle to tip) x sin, which the geometry predicts; the
    article's 1.2 m x sin (1.29 x low by construction) is reported, not judged."""
    from forklift_cosim.plant.params import PlantParams

    params = PlantParams()
    pivot_to_tip = abs(params.fork_heel_x) + params.fork_length
    analyse = next(c for c in studies.CLAIMS if c.key == "c13_fork_alignment").analyse
    held = analyse(_fork_alignment_runs(pivot_to_tip))
    assert held.held is True and "29 % low" in held.verdict
    # the article's lever, or a tip that moved 15 % further than the geometry says, contradicts it
    assert analyse(_fork_alignment_runs(params.fork_length)).held is False
    assert analyse(_fork_alignment_runs(1.15 * pivot_to_tip)).held is False


# --- the figures apart from the analyses (figures.py draws an analysis.Plot) ------------------------

def test_a_plot_of_every_kind_is_drawn_as_its_data_says():
    from matplotlib.figure import Figure

    from forklift_cosim.orchestration.campaign.analysis import Bars, Histogram, Line, Mark, Plot
    from forklift_cosim.orchestration.campaign.figures import draw, png

    x = np.arange(4.0)
    plot = Plot("x [m]", "y [m]", lines=[Line(x, x ** 2, "square", "o-", "k", 1.0), Line(x, -x, None, ":")],
                bars=[Bars(x - 0.2, x + 1.0, 0.4, "bars")], histograms=[Histogram(np.linspace(1, 9, 50), 10, "h")],
                marks=[Mark("band", (0.5, 1.5)), Mark("at 2", (2.0,)), Mark("level", level=3.0, color="r")],
                yscale="symlog", linthresh=0.5, xticks=(x, ["a", "b", "c", "d"]))
    ax = Figure().add_subplot()
    draw(plot, ax)
    assert [line.get_label() for line in ax.get_lines()][:2] == ["square", "_child1"]
    assert list(ax.get_lines()[0].get_ydata()) == [0.0, 1.0, 4.0, 9.0]
    assert ax.get_yscale() == "symlog" and ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["a", "b", "c", "d"]
    assert {t.get_text() for t in ax.get_legend().get_texts()} >= {"square", "bars", "h", "band", "at 2", "level"}
    assert png(Plot("t [s]", lines=[Line(x, x)], xscale="log", yscale="log", equal_aspect=True)).startswith(b"\x89PNG")


def test_an_analysis_returns_its_figure_as_data_and_draws_nothing():
    from forklift_cosim.orchestration.campaign.analysis import Plot

    runs = _fork_alignment_runs(1.55)
    analyse = next(c for c in studies.CLAIMS if c.key == "c13_fork_alignment").analyse
    finding = analyse(runs)
    assert isinstance(finding.plot, Plot) and [line.label for line in finding.plot.lines] == [
        "measured, parked", "measured, loop", "article: 1.2 m x sin"]


# --- the envelope campaign, judged on the studies page (claims.CAMPAIGN_CLAIMS) ---------------------

class _Traced(RunRecord):
    """A run whose tracker trace is a decaying e_y, without a trace file."""

    def signals(self, component: str) -> dict:
        t = np.linspace(0.0, 30.0, 301)
        return {"t": t, "lateral_error": np.exp(-t)}


def _envelope_run(tracker: str, case: str, passed: bool) -> RunRecord:
    metrics = {"status": "ok", "late_lateral_error": 0.004 if passed else 0.035, "max_lateral_error": 1.0,
               "path_done": True, "time_to_goal": 25.0, "max_load_transfer_ratio": 0.5}
    failures = () if passed else ("late_lateral_error < 0.02: late_lateral_error = 0.035",)
    return _Traced(f"join-{case}-tracker={tracker}", "join", {"tracker": tracker}, "ok", metrics,
                   studies.STUDIES_DIR / "none.mcap", passed=passed, failures=failures)


def test_the_envelope_holds_only_when_every_tracker_meets_the_campaigns_criteria_from_every_start():
    from forklift_cosim.orchestration.campaign.analyses_trackers import analyse_envelope

    runs = [_envelope_run(t, c, True) for t in ("lqr", "pid") for c in ("left_1m_parallel", "right_1m_away_30deg")]
    held = analyse_envelope(runs)
    assert held.held is True and "4/4 runs met" in held.verdict and len(held.plot.lines) == 4
    assert [row[:2] for row in held.rows][:2] == [["lqr", "left_1m_parallel"], ["lqr", "right_1m_away_30deg"]]
    runs[3] = _envelope_run("pid", "right_1m_away_30deg", False)
    failed = analyse_envelope(runs)
    assert failed.held is False and "pid right_1m_away_30deg: late_lateral_error < 0.02" in failed.verdict
    assert analyse_envelope([]).held is None


def test_the_studies_page_says_how_to_run_the_envelope_when_its_output_is_missing(tmp_path):
    (tmp_path / "summary.json").write_text('{"runs": []}')
    [(claim, runs, finding)] = studies.campaign_findings({"envelope": tmp_path / "nowhere"})
    assert claim.key == "envelope" and runs == [] and finding.held is None
    assert "forklift-cosim campaign envelope --out" in finding.verdict
    page = studies.write_studies(tmp_path, outputs={"envelope": tmp_path / "nowhere"}).read_text()
    assert "id='envelope'" in page and "campaign envelope: Join the path" in page


def test_an_unreadable_envelope_output_leaves_its_claim_inconclusive_and_the_page_written(tmp_path):
    (tmp_path / "summary.json").write_text('{"runs": []}')
    broken = tmp_path / "envelope"
    broken.mkdir()
    (broken / "summary.json").write_text('{"runs": [')  # half written
    [(_, _, finding)] = studies.campaign_findings({"envelope": broken})
    assert finding.held is None and finding.verdict.startswith(
        f"not judged: {broken / 'summary.json'}: not a campaign summary (JSONDecodeError")


def test_a_claim_is_judged_on_the_same_criteria_alone_and_in_all_toml():
    """all.toml carries each claim file's [campaign] criteria into its scenario (c01, c02 and c07 waive
    the stall criterion: their truck stands or reverses a few metres), so `studies` judges as `--claim` does."""
    combined = {p.scenario: {c.text for c in p.criteria}
                for p in expand(load_campaign(studies.STUDIES_DIR / studies.ALL_FILE))}
    for path in studies.claim_files():
        alone = {p.scenario: {c.text for c in p.criteria} for p in expand(load_campaign(path))}
        assert alone == {key: combined[key] for key in alone}, path.name
