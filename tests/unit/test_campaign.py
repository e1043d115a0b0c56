"""Campaign files: parsing (every error names the file and the key), sweep expansion, criteria,
resolution onto a system, run hashes, filters and the JUnit report. No FMU is run or read:
variables come from a small fake table of the FMUs' model descriptions."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from forklift_cosim.orchestration import campaign as cp
from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.cli.campaign import add_campaign_parser, cmd_campaign
from forklift_cosim.orchestration.campaign.judged import judged_rows as _rows
from forklift_cosim.orchestration.campaign.report import write_junit, write_reports
from forklift_cosim.orchestration.engine.system import BadInput
from forklift_cosim.orchestration.forklift.app import load_system
from fake_fmus import fake_variables  # tests/fake_fmus.py

CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"
JUNIT_XSD = Path(__file__).resolve().parents[1] / "data" / "junit" / "junit.xsd"


def parse(text: str, warn=None, source="test.toml") -> cp.Campaign:
    return cp.parse_campaign(tomllib.loads(text), source, Path("."), warn)


def points(text: str) -> list[cp.RunPoint]:
    return cp.expand(parse(text))


# --- the fake model descriptions (tests/fake_fmus.py) and the system ------------------------------

@pytest.fixture(scope="module")
def forklift():
    return load_system("forklift")


def resolved(text: str, forklift, index: int = 0):
    return cp.resolve(points(text)[index], forklift, fake_variables)


# --- parse errors ------------------------------------------------------------------------------

BAD_FILES = [
    ("[scenario]\nname = 'x'", ["test.toml", "'scenario'", "did you mean 'scenarios'"]),
    ("[campaign]\ncriterion = []", ["test.toml: campaign.criterion", "did you mean 'criteria'"]),
    ("[defaults]\npayloads = 1000", ["test.toml: defaults.payloads", "did you mean 'payload'"]),
    ("[defaults]\npayload = 'heavy'", ["test.toml: defaults.payload", "expected a number"]),
    ("[defaults]\npayload = -1.0", ["defaults.payload", ">= 0"]),
    ("[defaults]\ntracker = 'pdi'", ["defaults.tracker", "not one of lqr, mpc, mppi, pid"]),
    ("[defaults]\nslope = 0.01\ngrade = 1.0", ["defaults", "'slope' [rad] or 'grade' [%], not both"]),
    ("[[scenarios]]\nname = 'a'\nslope = 0.01\ngrid = {grade = [1.0]}", ["scenarios[0]", "both 'slope' [rad] and"]),
    ("[defaults]\nrates = {tracker = -50}", ["defaults.rates.tracker", "> 0"]),
    ("[defaults]\nset = {kp = 1.0}", ["defaults.set.kp", "instance.variable"]),
    ("[defaults]\nevents = [{time = 1.0, action = 'explode', target = 'plant.slope'}]",
     ["defaults.events[0].action", "override"]),
    ("[[scenarios]]\nname = 'a'\ngrid = {payload = 1500}", ["scenarios[0].grid.payload", "non-empty list"]),
    ("[[scenarios]]\nname = 'a'\ngrid = {payload = []}", ["scenarios[0].grid.payload", "non-empty list"]),
    ("[[scenarios]]\nname = 'a'\ngrid = {payload = [0, 'x']}", ["scenarios[0].grid.payload[1]", "expected a number"]),
    ("[[scenarios]]\nname = 'a'\ngrid = {payload = [0, 0]}", ["scenarios[0].grid.payload", "listed twice"]),
    ("[[scenarios]]\nname = 'a'\ngrid = {paylod = [0]}", ["scenarios[0].grid.paylod", "did you mean 'payload'"]),
    ("[[scenarios]]\nname = 'a'\nzip = {payload = [0, 1], slope = [0.0, 0.01, 0.02]}",
     ["scenarios[0].zip", "equal lengths", "payload has 2", "slope has 3"]),
    ("[[scenarios]]\nname = 'a'\npayload = 5.0\ngrid = {payload = [0, 1]}",
     ["scenarios[0].grid.payload", "also set at test.toml: scenarios[0].payload"]),
    ("[[scenarios]]\nname = 'a'\ngrid = {payload = [0, 1]}\nzip = {payload = [2, 3]}",
     ["scenarios[0].zip.payload", "also set at"]),
    ("[[scenarios]]\nname = 'a'\nlist = [1, 2]", ["scenarios[0].list", "array of tables"]),
    ("[[scenarios]]\nname = 'a'\nlist = [{payloat = 1}]", ["scenarios[0].list[0].payloat", "did you mean 'payload'"]),
    ("[[scenarios]]\nname = 'a'\nrepeats = 0", ["scenarios[0].repeats", ">= 1"]),
    ("[[scenarios]]\nname = 'a/b'", ["scenarios[0].name", "letters, digits"]),
    ("[[scenarios]]\nname = 'a'\n[[scenarios]]\nname = 'a'", ["scenarios[1].name", "defined twice"]),
    ("[campaign]\ncriteria = ['max_lateral_error =< 0.05']",
     ["test.toml: campaign.criteria[0]", "'=<' is not an operator"]),
    ("[campaign]\ncriteria = ['max_lateral_error ~ 0.05']", ["campaign.criteria[0]", "metric OP value"]),
    ("[campaign]\ncriteria = ['max_lateral_error < fast']", ["campaign.criteria[0]", "'fast' is not a number"]),
    ("[campaign]\ncriteria = ['fork_tip_in_pocket < true']", ["campaign.criteria[0]", "compares numbers"]),
    ("[campaign]\ncriteria = 'status == \"ok\"'", ["campaign.criteria", "list of strings"]),
    ("[[scenarios]]\nname = 'a'\ncriteria = [3]", ["scenarios[0].criteria[0]", "a criterion is a string"]),
    ("[campaign]\ntimeout = 0", ["campaign.timeout", "> 0"]),
]


@pytest.mark.parametrize("text, expected", BAD_FILES, ids=[e[0][0] for e in BAD_FILES])
def test_a_bad_campaign_file_names_the_file_and_the_key(text, expected):
    with pytest.raises(BadInput) as error:
        parse(text)
    for part in expected:
        assert part in str(error.value)


def test_unreadable_and_missing_files_are_bad_input(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\nname = 'x'")
    with pytest.raises(BadInput, match=r"bad.toml: not valid TOML"):
        cp.load_campaign(bad)
    with pytest.raises(BadInput, match=r"nothere.toml: no such campaign file"):
        cp.load_campaign(tmp_path / "nothere.toml")


def test_an_unknown_metric_is_warned_with_a_suggestion_not_rejected():
    warnings = []
    campaign = parse("[[scenarios]]\nname = 'a'\ncriteria = ['max_lateral_eror < 0.1', 'saturation_time_fork < 1']",
                     warn=warnings.append)
    assert len(campaign.scenarios[0].criteria) == 2
    assert len(warnings) == 1
    assert "scenarios[0].criteria[0]" in warnings[0] and "did you mean 'max_lateral_error'" in warnings[0]


# --- expansion ---------------------------------------------------------------------------------

def test_a_grid_is_the_cartesian_product_with_the_last_key_fastest():
    runs = points("[[scenarios]]\nname = 'g'\n[scenarios.grid]\npath = ['straight', 's_curve']\n"
                  "payload = [0.0, 750.0, 1500.0]")
    assert [(p.settings["path"].value, p.settings["payload"].value) for p in runs] == [
        ("straight", 0.0), ("straight", 750.0), ("straight", 1500.0),
        ("s_curve", 0.0), ("s_curve", 750.0), ("s_curve", 1500.0)]
    assert runs[1].id == "g-path=straight-payload=750"
    assert len({p.id for p in runs}) == 6


def test_a_zip_pairs_its_lists_and_multiplies_with_the_grid():
    runs = points("[[scenarios]]\nname = 'z'\n"
                  "zip = {'rates.steer_current' = [1000, 2000, 5000], 'rates.drive_current' = [1000, 2000, 5000]}\n"
                  "grid = {payload = [0, 1500]}")
    assert len(runs) == 6
    pairs = {(p.settings["rates.steer_current"].value, p.settings["rates.drive_current"].value) for p in runs}
    assert pairs == {(1000, 1000), (2000, 2000), (5000, 5000)}


def test_toml_dotted_keys_in_sweeps_and_set_tables_are_flattened():
    runs = points("[[scenarios]]\nname = 'd'\nset = {steer_pid.kp = 250.0}\n"
                  "[scenarios.grid]\nrates.tracker = [20, 50]\nspeed_pid.kp = [500.0, 700.0]")
    assert len(runs) == 4
    assert runs[0].settings["steer_pid.kp"].value == 250.0
    assert {p.settings["rates.tracker"].value for p in runs} == {20, 50}
    assert {p.settings["speed_pid.kp"].value for p in runs} == {500.0, 700.0}


def test_list_cases_carry_their_own_settings_and_events_and_names():
    runs = points("""
[defaults]
events = [{time = 0.5, action = "override", target = "fork.height_ref", value = 0.2}]
[[scenarios]]
name = "faults"
grid = {payload = [0, 1000]}
list = [
  {name = "nominal"},
  {name = "stuck_fork", events = [{time = 2.0, action = "override", target = "plant.fork_stuck", value = true}]},
  {name = "slippery", set = {"plant.friction_coefficient" = 0.3}},
]
""")
    assert [p.id for p in runs] == ["faults-nominal-payload=0", "faults-nominal-payload=1000",
                                   "faults-stuck_fork-payload=0", "faults-stuck_fork-payload=1000",
                                   "faults-slippery-payload=0", "faults-slippery-payload=1000"]
    assert [len(p.events) for p in runs] == [1, 1, 2, 2, 1, 1]  # the defaults' event, then the case's
    assert runs[2].events[1].target == "plant.fork_stuck"
    assert runs[4].settings["plant.friction_coefficient"].value == 0.3
    assert "plant.friction_coefficient" not in runs[0].settings


def test_repeats_give_consecutive_seeds_and_distinct_ids():
    runs = points("[campaign]\nseed = 10\nrepeats = 3\n[[scenarios]]\nname = 'r'\ngrid = {payload = [0, 1]}\n"
                  "[[scenarios]]\nname = 'once'\nrepeats = 1\nseed = 4")
    assert [(p.scenario, p.settings["payload"].value if "payload" in p.settings else None, p.seed) for p in runs] == [
        ("r", 0, 10), ("r", 0, 11), ("r", 0, 12), ("r", 1, 10), ("r", 1, 11), ("r", 1, 12), ("once", None, 4)]
    assert runs[1].id == "r-payload=0-seed=11"
    assert runs[-1].id == "once"


def test_defaults_apply_to_every_scenario_and_a_scenario_overrides_them():
    runs = points("[defaults]\nstop_time = 5.0\npath = 'straight'\ngrade = 2.0\n"
                  "[[scenarios]]\nname = 'a'\n[[scenarios]]\nname = 'b'\npath = 's_curve'\nslope = 0.01")
    assert runs[0].settings["path"].value == "straight" and runs[0].settings["grade"].value == 2.0
    assert runs[1].settings["path"].value == "s_curve" and runs[1].settings["stop_time"].value == 5.0
    assert "grade" not in runs[1].settings and runs[1].settings["slope"].value == 0.01


def test_slope_and_grade_are_one_setting_and_the_later_wins():
    runs = points("[defaults]\ngrade = 2.0\n[[scenarios]]\nname = 'a'\ngrid = {slope = [0.0, 0.05]}\n"
                  "[[scenarios]]\nname = 'b'\nlist = [{slope = 0.01}, {name = 'graded'}]")
    assert [sorted(k for k in p.settings if k in ("slope", "grade")) for p in runs] == [
        ["slope"], ["slope"], ["slope"], ["grade"]]


def test_a_campaign_without_scenarios_is_one_run_of_its_defaults():
    runs = points("[campaign]\nname = 'single'\n[defaults]\npayload = 800.0")
    assert [p.id for p in runs] == ["single"]


def test_criteria_of_the_campaign_and_the_scenario_add_up():
    runs = points("[campaign]\ncriteria = ['status == \"ok\"']\n"
                  "[[scenarios]]\nname = 'a'\ncriteria = ['max_lateral_error < 0.05']")
    assert [c.text for c in runs[0].criteria] == ['status == "ok"', "max_lateral_error < 0.05"]


# --- criteria ------------------------------------------------------------------------------------

TRUTH_TABLE = [
    ("x < 1", 0.5, True), ("x < 1", 1.0, False), ("x < 1", 1.5, False),
    ("x <= 1", 1.0, True), ("x <= 1", 1.0001, False),
    ("x > -2.5", -2.0, True), ("x > -2.5", -2.5, False),
    ("x >= 2e-3", 0.002, True), ("x >= 2e-3", 0.0019, False),
    ("x == 3", 3, True), ("x == 3", 3.0, True), ("x == 3", 3.1, False),
    ("x != 3", 3.1, True), ("x != 3", 3, False),
    ("x < inf", 1e300, True), ("x < inf", math.inf, False), ("x > -inf", -1e300, True),
    ("x < 1", math.nan, False), ("x > 1", math.nan, False), ("x != 1", math.nan, True),
    ("x == true", True, True), ("x == true", False, False), ("x != true", False, True),
    ("x == false", False, True),
    ("x == true", 1, False),  # a number is not a boolean
    ("x < 1", True, False),  # nor is a boolean a number
    ('x == "ok"', "ok", True), ("x == 'ok'", "failed", False), ('x != "ok"', "failed", True),
    ('x == "1"', 1.0, False),
]


@pytest.mark.parametrize("text, value, expected", TRUTH_TABLE)
def test_criteria_truth_table(text, value, expected):
    verdict = cp.Criterion.parse(text, "test").judge({"x": value, "status": "ok"})
    assert verdict.passed is expected
    if not expected:
        assert verdict.reason.startswith(text.strip())


def test_a_missing_metric_fails_its_criterion_and_says_why():
    verdict = cp.Criterion.parse("max_lateral_error < 0.05", "test").judge({"status": "failed"})
    assert not verdict.passed
    assert "metric 'max_lateral_error' is missing" in verdict.reason and "status failed" in verdict.reason


def test_a_failed_run_does_not_pass_even_if_its_criteria_do(forklift):
    run = cp.Run(points("[[scenarios]]\nname = 'a'\ncriteria = ['x < 1']")[0], forklift, "h")
    assert cp.judge(run, {"status": "ok", "metrics": {"x": 0.5}})[0] is True
    assert cp.judge(run, {"status": "failed", "metrics": {"x": 0.5}})[0] is False
    assert cp.judge(run, None)[0] is False



def test_a_stalled_tracking_run_fails_though_its_own_criteria_pass(forklift):
    """Every tracking run (its metrics have longest_stall) carries the default progress criterion."""
    run = cp.Run(points("[[scenarios]]\nname = 'a'\ncriteria = ['x < 1']")[0], forklift, "h")
    moving = {"x": 0.5, "final_progress": 0.4, "longest_stall": 0.1}
    assert cp.judge(run, {"status": "ok", "metrics": moving})[0] is True
    passed, verdicts = cp.judge(run, {"status": "ok", "metrics": {**moving, "longest_stall": 7.5}})
    assert passed is False and "longest_stall <= 2.0: longest_stall = 7.5" in verdicts[-1].reason
    assert [row["criterion"] for row in _rows([run], {run.id: {"status": "ok", "metrics": moving}})[0]["criteria"]] \
        == ["x < 1", cp.spec.STALL_CRITERION]
    # a campaign's own stall criterion replaces the default
    own = cp.Run(points("[[scenarios]]\nname = 'a'\ncriteria = ['longest_stall < 10']")[0], forklift, "h")
    assert cp.judge(own, {"status": "ok", "metrics": {**moving, "longest_stall": 7.5}})[0] is True


# --- resolution ------------------------------------------------------------------------------------

def test_settings_become_inputs_or_parameters_by_the_fmus_causality(forklift):
    system = resolved("[defaults]\npath = 's_curve'\npayload = 1500\ngrade = 5.0\ny0 = 0.2\nyaw0 = 0.05\n"
                      "speed = 1.2\nstop_time = 7.5\nset = {'steer_pid.kp' = 300, 'plant.model' = 'dynamic'}",
                      forklift)
    plant, tracker, steer = (system.component(n) for n in ("plant", "tracker", "steer_pid"))
    assert plant.inputs["payload_mass"] == 1500.0 and isinstance(plant.inputs["payload_mass"], float)
    assert plant.inputs["slope"] == pytest.approx(math.atan(0.05), abs=0)
    assert plant.parameters["y0"] == 0.2 and plant.parameters["yaw0"] == 0.05
    assert plant.parameters["model"] == "dynamic"
    assert "payload_mass" not in plant.parameters
    assert tracker.parameters["path"] == "s_curve" and tracker.parameters["cruise_speed"] == 1.2
    assert steer.parameters["kp"] == 300.0 and isinstance(steer.parameters["kp"], float)
    assert system.stop_time_ns == 7_500_000_000


def test_rates_set_periods_and_the_trackers_sample_time_follows_its_rate(forklift):
    system = resolved("[defaults]\nrates = {tracker = 25, steer_current = 20000}", forklift)
    assert system.component("tracker").period_ns == 40_000_000
    assert system.component("tracker").parameters["sample_time"] == 0.04
    assert system.component("steer_current").period_ns == 50_000
    explicit = resolved("[defaults]\nrates = {tracker = 25}\nset = {'tracker.sample_time' = 0.02}", forklift)
    assert explicit.component("tracker").parameters["sample_time"] == 0.02


def test_the_seed_goes_into_every_seed_parameter_unless_set(forklift):
    systems = [cp.resolve(p, forklift, fake_variables) for p in
               points("[defaults]\ntracker = 'mppi'\n[[scenarios]]\nname = 's'\nrepeats = 2\nseed = 7")]
    assert [s.component("plant").parameters["noise_seed"] for s in systems] == [7, 8]
    assert [s.component("tracker").parameters["seed"] for s in systems] == [7, 8]
    assert systems[0].component("tracker").fmu == "PathMPPI"
    pinned = resolved("[defaults]\nset = {'plant.noise_seed' = 99}", forklift)
    assert pinned.component("plant").parameters["noise_seed"] == 99


def test_events_are_appended_to_the_systems_events(forklift):
    system = resolved("[defaults]\nevents = [{time = 1.5, action = 'ramp', target = 'plant.slope', value = 0.05, "
                      "duration = 2.0}]", forklift)
    event = system.events[-1]
    assert (event.time_ns, event.action, event.target, event.value, event.duration_ns) == (
        1_500_000_000, "ramp", "plant.slope", 0.05, 2_000_000_000)


@pytest.mark.parametrize("text, expected", [
    ("[defaults]\nset = {'plant.mass_emty' = 1}", ["test.toml: defaults.set.plant.mass_emty", "has no variable",
                                                    "did you mean 'mass_empty'"]),
    ("[defaults]\nset = {'plnt.mass_empty' = 1}", ["defaults.set.plnt.mass_empty", "no component 'plnt'",
                                                    "did you mean 'plant'"]),
    ("[defaults]\nset = {'plant.x' = 1}", ["defaults.set.plant.x", "is an output"]),
    ("[defaults]\nset = {'plant.mass_empty' = 'heavy'}", ["defaults.set.plant.mass_empty", "type Real"]),
    ("[defaults]\nrates = {trackr = 20}", ["defaults.rates.trackr", "did you mean 'tracker'"]),
    ("[defaults]\nrates = {tracker = 30}", ["defaults.rates.tracker", "not a whole number of"]),
    ("[defaults]\nevents = [{time = 1.0, action = 'override', target = 'plnt.slope', value = 1.0}]",
     ["defaults.events[0].target", "no component 'plnt'"]),
])
def test_resolution_errors_name_the_campaign_key(text, expected, forklift):
    with pytest.raises(BadInput) as error:
        resolved(text, forklift)
    for part in expected:
        assert part in str(error.value)


# --- hashing -----------------------------------------------------------------------------------

SWEEP = "[[scenarios]]\nname = 'h'\nrepeats = 2\ngrid = {payload = [0, 1500]}\ncriteria = ['x < 1']"


def _hashes(text: str, forklift) -> list[str]:
    campaign = parse(text)
    return [r.hash for r in cp.resolve_all(campaign, cp.expand(campaign), fake_variables, forklift)]


def test_hashes_differ_between_runs_and_ignore_criteria_and_key_order(forklift):
    hashes = _hashes(SWEEP, forklift)
    assert len(set(hashes)) == 4  # payloads and seeds all matter
    assert _hashes(SWEEP.replace("x < 1", "x < 2"), forklift) == hashes  # judged from metrics, not rerun
    reordered = "[defaults]\nset = {'steer_pid.kp' = 1.0, 'speed_pid.kp' = 2.0}"
    assert _hashes(reordered, forklift) == _hashes(
        "[defaults]\nset = {'speed_pid.kp' = 2.0, 'steer_pid.kp' = 1.0}", forklift)
    assert _hashes("[defaults]\npayload = 1500", forklift) == _hashes("[defaults]\npayload = 1500.0", forklift)
    assert _hashes("[defaults]\npayload = 1500", forklift) != _hashes("[defaults]\npayload = 1500.5", forklift)


def test_a_runs_hash_is_the_same_in_another_process(forklift, tmp_path):
    (tmp_path / "c.toml").write_text(SWEEP)
    script = f"""
import json, sys
from pathlib import Path
sys.path.insert(0, {str(Path(__file__).parents[1])!r})
from forklift_cosim.orchestration import campaign as cp
from forklift_cosim.orchestration.forklift.app import load_system
from fake_fmus import fake_variables
c = cp.load_campaign(Path({str(tmp_path / 'c.toml')!r}))
print(json.dumps([r.hash for r in cp.resolve_all(c, cp.expand(c), fake_variables, load_system('forklift'))]))
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                         cwd=tmp_path, env={**os.environ, "PYTHONHASHSEED": "12345"})
    assert json.loads(out.stdout) == _hashes(SWEEP, forklift)


# --- filters -------------------------------------------------------------------------------------

def test_filters_select_by_id_substring_and_by_key_value():
    runs = points("[[scenarios]]\nname = 'f'\nrepeats = 2\n"
                  "grid = {path = ['straight', 's_curve'], payload = [0, 1500]}")
    assert len(cp.select(runs, ["payload=1500"])) == 4
    assert len(cp.select(runs, ["payload=1500.0", "path=s_curve"])) == 2
    assert [p.id for p in cp.select(runs, ["seed=1", "straight-payload=0"])] == ["f-path=straight-payload=0-seed=1"]
    assert cp.select(runs, ["scenario=f"]) == runs
    with pytest.raises(BadInput, match=r"--filter paylod=1: no run id .* no run has the key 'paylod'.*"
                                       r"did you mean 'payload'"):
        cp.select(runs, ["paylod=1"])


# --- the shipped campaigns -----------------------------------------------------------------------

# rates.toml sweeps each loop around the default cascade, so the default appears in two sweeps
@pytest.mark.parametrize("name, count, distinct", [("smoke", 4, 4), ("loads_and_slopes", 12, 12), ("rates", 13, 12),
                                                   ("trackers", 14, 14)])
def test_the_shipped_campaigns_parse_and_expand(name, count, distinct, forklift):
    campaign = cp.load_campaign(CAMPAIGNS / f"{name}.toml", warn=pytest.fail)
    runs = cp.expand(campaign)
    assert len(runs) == len({r.id for r in runs}) == count
    resolved_runs = cp.resolve_all(campaign, runs, fake_variables, forklift)
    assert len({r.hash for r in resolved_runs}) == distinct


def test_the_rates_campaign_keeps_every_period_a_whole_number_of_ns(forklift):
    campaign = cp.load_campaign(CAMPAIGNS / "rates.toml")
    for run in cp.resolve_all(campaign, cp.expand(campaign), fake_variables, forklift):
        tracker = run.system.component("tracker")
        assert tracker.parameters.get("sample_time", 0.02) == tracker.period_ns / 1e9
        currents = {run.system.component(n).period_ns for n in ("steer_current", "drive_current")}
        assert min(currents) >= 50_000  # 20 kHz at most


# --- reports -------------------------------------------------------------------------------------

def _fabricated(forklift):
    campaign = parse("[campaign]\nname = 'fab'\ncriteria = ['status == \"ok\"', 'x < 1']\n"
                     "[[scenarios]]\nname = 's'\ngrid = {payload = [0, 1, 2, 3, 4]}")
    runs = [cp.Run(p, forklift, f"hash{i}") for i, p in enumerate(cp.expand(campaign))]
    records = {
        runs[0].id: {"status": "ok", "wall_time": 1.25, "metrics": {"status": "ok", "x": 0.5}},
        runs[1].id: {"status": "ok", "wall_time": 1.5, "metrics": {"status": "ok", "x": 2.0, "y": math.inf}},
        runs[2].id: {"status": "failed", "wall_time": 0.5, "error": "plant at t=1 s: NaN <input>\x1b[31m\x00",
                     "metrics": {"status": "failed"}},
        runs[3].id: {"status": "crashed", "wall_time": 0.1, "error": "worker process killed by SIGSEGV",
                     "metrics": {"status": "crashed"}},
    }  # runs[4] was not run
    return campaign, runs, records


def test_the_junit_report_is_valid_against_the_schema_ci_tools_read(tmp_path, forklift):
    etree = pytest.importorskip("lxml.etree")
    schema = etree.XMLSchema(etree.parse(str(JUNIT_XSD)))
    campaign, runs, records = _fabricated(forklift)
    path = tmp_path / "junit.xml"
    write_junit(campaign, _rows(runs, records), path)
    document = etree.parse(str(path))
    assert schema.validate(document), schema.error_log
    suite = document.getroot()[0]
    counts = tuple(suite.get(name) for name in ("tests", "failures", "errors", "skipped"))
    assert counts == ("5", "1", "2", "1")
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == [r.id for r in runs]
    failure = cases[1].find("failure")
    assert failure.get("type") == "criteria" and "x < 1" in failure.get("message") and "x = 2" in failure.text
    assert cases[2].find("error").get("type") == "failed" and "\x1b" not in cases[2].find("error").text
    assert cases[3].find("error").get("type") == "crashed"
    assert cases[4].find("skipped") is not None
    assert cases[0].find("failure") is None and cases[0].find("error") is None


def test_the_schema_rejects_what_ci_tools_reject(tmp_path):
    etree = pytest.importorskip("lxml.etree")
    schema = etree.XMLSchema(etree.parse(str(JUNIT_XSD)))
    def suite(attributes: str, time: str) -> bytes:
        return (f"<testsuites><testsuite {attributes} tests='1' failures='0' errors='0'>"
                f"<testcase name='a' classname='c' time='{time}'/></testsuite></testsuites>").encode()

    assert schema.validate(etree.fromstring(suite("name='s'", "1.5")))
    assert not schema.validate(etree.fromstring(suite("", "1.5")))  # a testsuite has a name
    assert not schema.validate(etree.fromstring(suite("name='s'", "-1")))  # times are not negative


def test_summaries_hold_every_run_with_its_verdicts(tmp_path, forklift):
    campaign, runs, records = _fabricated(forklift)
    write_reports(campaign, runs, records, tmp_path, html_report=False)
    summary = json.loads((tmp_path / "summary.json").read_text())  # strict JSON: inf as a string
    assert summary["totals"] == {"runs": 5, "passed": 1, "failed_criteria": 1, "failed_runs": 2, "not_run": 1}
    assert summary["runs"][1]["metrics"]["y"] == "inf"
    assert [c["passed"] for c in summary["runs"][1]["criteria"]] == [True, False]
    lines = (tmp_path / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("id,scenario,seed,status,passed,failed_criteria")
    assert len(lines) == 6 and ",not run," in lines[5]


# --- the command line ------------------------------------------------------------------------------

def test_the_command_exits_2_on_a_bad_file_and_names_it(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[defaults]\npayload = 'heavy'\n")
    assert main(["campaign", str(bad)]) == 2
    assert f"{bad}: defaults.payload: expected a number" in capsys.readouterr().err


def test_add_campaign_parser_wires_the_command_into_a_parent_parser():
    import argparse

    parser = argparse.ArgumentParser()
    add_campaign_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["campaign", "c.toml", "--workers", "2", "--dask", "local", "--filter", "payload=0",
                              "--filter", "s_curve", "--resume", "--out", "o"])
    assert (args.file, args.workers, args.dask, args.filter, args.resume, args.out) == (
        "c.toml", 2, "local", ["payload=0", "s_curve"], True, Path("o"))
    assert args.handler is cmd_campaign


def test_the_hash_follows_the_sources_the_fmus_were_built_from(forklift):
    campaign = cp.parse_campaign(tomllib.loads(SWEEP), "sweep.toml")
    points = cp.expand(campaign)
    before = [r.hash for r in cp.resolve_all(campaign, points, fake_variables, forklift, "digest-a")]
    after = [r.hash for r in cp.resolve_all(campaign, points, fake_variables, forklift, "digest-b")]
    assert before == [r.hash for r in cp.resolve_all(campaign, points, fake_variables, forklift, "digest-a")]
    assert all(a != b for a, b in zip(before, after))


def test_a_metric_is_plotted_only_when_two_runs_have_it():
    from forklift_cosim.orchestration.campaign.report_page import metric_figure as _metric_figure

    def row(name, metrics):
        return {"id": name, "scenario": "s", "settings": {"scenario": "s"}, "passed": True, "metrics": metrics}

    assert _metric_figure([row("a", {"e": 1.0, "f": 2.0})]) is None
    names, png = _metric_figure([row("a", {"e": 1.0, "f": 2.0}), row("b", {"e": 3.0})])
    assert names == ["e"] and png.startswith("data:image/png;base64,")


SHARED_AND_VARYING = """
[campaign]
name = 'table'
criteria = ['status == "ok"', 'rms_lateral_error < 0.1']
[defaults]
path = 'straight'
[[scenarios]]
name = 'loads'
speed = 1.0
grid = {payload = [0, 1500]}
[[scenarios]]
name = 'gains'
repeats = 2
list = [{set = {"tracker.kp" = 1.0}}, {set = {"tracker.kp" = 2.0}, y0 = 0.5}]
"""


def test_the_runs_table_shows_per_run_what_varies_within_its_group_and_the_rest_in_its_heading(tmp_path, forklift):
    """The report's runs table (report.html): a table per scenario, a column per setting that varies
    within it, what its runs share in its heading, and no column of another group's settings."""
    from forklift_cosim.orchestration.campaign.report_page import run_groups

    campaign = parse(SHARED_AND_VARYING)
    runs = [cp.Run(p, forklift, f"hash{i}") for i, p in enumerate(cp.expand(campaign))]
    records = {run.id: {"status": "ok", "wall_time": 1.0,
                        "metrics": {"status": "ok", "rms_lateral_error": 0.01, "final_progress": 1.0}} for run in runs}
    loads, gains = run_groups(_rows(runs, records))
    assert (loads.name, loads.varying, loads.shared) == ("loads", ["payload"], {"path": "straight", "speed": 1.0})
    assert (gains.varying, gains.shared) == (["seed", "tracker.kp", "y0"], {"path": "straight"})
    assert loads.metrics == gains.metrics == ["rms_lateral_error", "final_progress"]
    assert [loads.label(row) for row in loads.rows] == ["payload=0", "payload=1500"]

    write_reports(campaign, runs, records, tmp_path, plots=False)  # the tables: its figures go unread
    page = (tmp_path / "report.html").read_text()
    tables = re.findall(r"<table class='runs'><tr>(.*?)</tr>", page)
    headers = [[re.sub("<[^>]+>", "", h) for h in re.findall(r"<th>(.*?)</th>", t)] for t in tables]
    tail = ["rms_lateral_error", "final_progress", "task", "wall [s]", "why it failed"]
    assert headers == [["run", "verdict", "payload", *tail], ["run", "verdict", "seed", "tracker.kp", "y0", *tail]]
    assert "path = straight &middot; speed = 1</p>" in page  # the group's heading holds what its runs share
