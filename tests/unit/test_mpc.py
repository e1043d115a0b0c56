"""PathMPCTracker (article §12): the LQR special case, constraints in closed loop with the plant,
the fallback, determinism and parameter errors."""

import math
from dataclasses import replace

import numpy as np
import osqp
import pytest
from fakes import kinematic_loop, kinematic_run

from forklift_cosim.controllers.current_loop import CurrentLoop
from forklift_cosim.controllers.mpc import (FALLBACK_LQR, FALLBACK_NONE, FALLBACK_SHIFTED, FALLBACKS,
                                            SOLVER_STATUSES, SOLVER_UNSOLVED, PathMPCSettings,
                                            PathMPCTracker)
from forklift_cosim.controllers.mpc_model import expm_batch
from forklift_cosim.controllers.path import SpeedProfileSettings, tip_lateral_accel
from forklift_cosim.controllers.path_lqr import PathLQRSettings, PathLQRTracker
from forklift_cosim.controllers.pid import PID
from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES, ForkliftPlantModel
from forklift_cosim.plant.params import ParameterError, PlantParams

T = 0.02
L = PlantParams().wheelbase
UNCONSTRAINED = dict(lateral_accel_constraint=False, eps_abs=1e-9, eps_rel=1e-9,
                     max_iter=4000, time_limit=None)
REPRODUCIBLE = dict(time_limit=None)  # no wall-clock cap: the run cannot depend on the host's load


# --- the LQR special case (§12.2) ---------------------------------------------------------------------------
@pytest.mark.parametrize("model, payload", [("kinematic", 0.0), ("dynamic", 500.0)])
# N = 20 (~0.2 s of CPU per model) is slow: N = 1 and N = 80 bracket it.
@pytest.mark.parametrize("horizon", [1, pytest.param(20, marks=pytest.mark.slow), 80])
def test_lqr_is_the_unconstrained_special_case(model, payload, horizon):
    """Terminal cost = the DARE P of the same model, no active constraint: the first move is u = -K x for any N.
    At a grid speed and payload of the schedule, on a straight path at constant speed, both are exact."""
    profile = SpeedProfileSettings(cruise_speed=1.2)  # 1.2 m/s is a grid speed of the schedule
    settings = PathMPCSettings(path="straight", model=model, horizon=horizon, speed_profile=profile, **UNCONSTRAINED)
    mpc, lqr = PathMPCTracker(settings), PathLQRTracker(settings.lqr_settings())
    x0, y0, heading = mpc.path.pose_at(3.0)
    worst, moves = 0.0, []
    for e_y, e_theta, steer, integral in [(0.004, 0.002, 0.01, 0.0), (-0.006, 0.01, -0.03, 0.002),
                                          (0.001, -0.02, 0.05, -0.003), (0.0, 0.0, 0.0, 0.0)]:
        for tracker in (mpc, lqr):
            tracker.reset()
            tracker.step(x0, y0, heading, 1.2, 0.0, payload, T)  # sets the projection hint
            state = tracker.get_state()
            tracker.set_state({**state, "integral": integral})
        args = (x0 - e_y * math.sin(heading), y0 + e_y * math.cos(heading), heading + e_theta, 1.2, steer, payload, T)
        a, b = mpc.step(*args), lqr.step(*args)
        assert a.fallback == FALLBACK_NONE and a.gain_speed == b.gain_speed == 1.2
        assert abs(b.steer_ref) < 0.9 * lqr.steer_angle_max  # not saturated: the unconstrained law
        moves.append(b.steer_ref)
        worst = max(worst, abs(a.steer_ref - b.steer_ref))
    # the states are not trivial: the command moves by its rate over one period (the steer axis in the design)
    assert max(abs(m) for m in moves) > 0.01
    assert worst < 1e-6, worst  # measured: ~1e-14 rad


def test_expm_batch_matches_scipy():
    from scipy.linalg import expm
    M = np.random.default_rng(1).normal(size=(6, 7, 7)) * np.array([0.01, 0.1, 1.0, 3.0, 10.0, 0.0])[:, None, None]
    for i, result in enumerate(expm_batch(M)):
        # Norm-wise, as the error of any expm is bounded: an entry far below the matrix's largest (here
        # 5e3 beside 1e7, from cancellation) carries the rounding of the large ones, and its digits
        # depend on the BLAS kernel (a 1e-12 element-wise bound failed on one machine at 1.05e-12).
        reference = expm(M[i])
        np.testing.assert_allclose(result, reference, rtol=0, atol=1e-13 * np.abs(reference).max() + 1e-14)


# --- constraints in closed loop with the plant ---------------------------------------------------------------
def plant_cascade(tracker, duration=30.0, record=None, offset=0.0, heading=0.0):
    """The default cascade in-process (no FMI): tracker at 50 Hz, steer and speed PIDs at 100 Hz (the
    gains of orchestration/systems/forklift.toml), current loops and plant (plant/model.py) at 1 kHz.
    record(out, plant_outputs) is called after each tracker step; offset [m] starts the truck that far
    left of the path, heading [rad] turned that much to the left of it."""
    params = replace(PlantParams(), max_step=5e-4)
    x0, y0, yaw0 = tracker.path.pose_at(0.0)
    x0, y0 = x0 - offset * math.sin(yaw0), y0 + offset * math.cos(yaw0)
    plant = ForkliftPlantModel(replace(params, x0=x0, y0=y0, yaw0=yaw0 + heading))
    steer_pid = PID(kp=200.0, ki=150.0, kd=25.0, u_min=-60.0, u_max=60.0, antiwindup="backcalc", derivative_filter=10.0)
    speed_pid = PID(kp=600.0, ki=400.0, u_min=-300.0, u_max=300.0, antiwindup="backcalc")
    steer_current, drive_current = CurrentLoop.for_steer_motor(params), CurrentLoop.for_drive_motor(params)
    o = {name: i for i, name in enumerate(OUTPUT_NAMES)}
    inputs = dict.fromkeys(INPUT_NAMES, 0.0)
    inputs["steer_friction_scale"] = 1.0
    h = 1e-3
    y = plant.outputs()
    out = None
    for k in range(int(round(duration / h))):
        if k % 20 == 0:
            out = tracker.step(y[o["x"]], y[o["y"]], y[o["yaw"]], y[o["v"]], y[o["steer_angle"]], 0.0, T)
            if record:
                record(out, y)
            if out.done:
                return out
        if k % 10 == 0:
            steer_i = steer_pid.step(out.steer_ref, y[o["steer_angle"]], 0.0, 0.01)
            drive_i = speed_pid.step(out.speed_ref, y[o["v"]], 0.0, 0.01)
        inputs["steer_voltage"] = steer_current.step(steer_i, y[o["steer_current"]], y[o["steer_motor_speed"]],
                                                     y[o["battery_voltage"]], h)
        inputs["drive_voltage"] = drive_current.step(drive_i, y[o["drive_current"]], y[o["drive_motor_speed"]],
                                                     y[o["battery_voltage"]], h)
        plant.step(h, list(inputs.values()))
        y = plant.outputs()
    return out


def test_constraints_hold_at_every_step_with_the_plant():
    """double_lane_change at 2 m/s with a slow command (0.2 rad/s; the deviation from the feedforward reaches
    0.26 rad/s there unbounded): PathMPC keeps the steer box and the rate of the command's deviation from the
    feedforward at every step, and its plan keeps the lateral
    acceleration within the tip limit (1.66 m/s^2 empty; the path needs 0.69 at its profile speed, so this
    bound stays inactive here; test_the_slack_... shows it active). The first 14 s of the 24.5 s run (700 of
    1225 steps): the rate bound is reached at 12 s, 21.3 m along (measured: 0.88 of it by 12 s, all of it by
    14 s), and what follows adds no other constraint; the stop is test_done_at_the_end_of_the_path_solves_nothing's."""
    profile = SpeedProfileSettings(cruise_speed=2.0)
    settings = PathMPCSettings(path="double_lane_change", speed_profile=profile, steer_rate_max=0.2, **REPRODUCIBLE)
    mpc = PathMPCTracker(settings)
    limit_lat = tip_lateral_accel(mpc.plant, 0.0, 0.0, profile.decel_max, profile.tip_safety)
    rate_step = settings.steer_rate_max * T
    rows = []

    def record(out, y):
        plan = mpc.prediction
        accel = plan["speeds"][1:] ** 2 * np.tan(np.abs(plan["steer"])) / mpc.wheelbase
        rows.append((out.steer_ref, out.steer_ref - out.steer_ff, out.fallback, out.max_slack, float(accel.max()),
                     float(np.max(np.abs(plan["steer"]) - plan["steer_bound"])), out.lateral_error))

    plant_cascade(mpc, duration=14.0, record=record)
    # steer: the command's deviation from the feedforward, whose rate the axis' slew bounds
    steer, deviation, fallback, slack, accel, excess, e_y = (np.array(c) for c in zip(*rows))
    solved = fallback == FALLBACK_NONE
    assert solved.mean() > 0.9  # measured 0.95; an iteration-capped step falls back, within the hard constraints too
    assert np.abs(steer).max() <= mpc.steer_angle_max
    assert np.abs(np.diff(deviation)).max() <= rate_step + 1e-9
    assert np.abs(np.diff(deviation)).max() > 0.9 * rate_step  # the rate constraint was reached
    joined = solved & (np.arange(len(e_y)) >= len(e_y) // 3)  # on the path (the join may need the slack)
    assert slack[joined].max() < 1e-6  # feasible: the soft constraint was kept, not relaxed
    assert mpc.lateral_accel_bound == limit_lat
    assert accel[joined].max() <= limit_lat * (1 + 1e-3)
    assert excess[joined].max() <= 1e-3
    assert np.abs(e_y[joined]).max() < 0.1  # measured 6.1 cm (7.3 over the whole run): the slow command costs tracking


def test_done_at_the_end_of_the_path_solves_nothing():
    mpc = PathMPCTracker(PathMPCSettings(path="straight", **REPRODUCIBLE))
    x, y, yaw = mpc.path.pose_at(mpc.path.length)
    out = mpc.step(x, y, yaw, 0.0, 0.0, 0.0, T)
    assert out.done and out.speed_ref == 0.0
    assert out.iterations == 0 and SOLVER_STATUSES[out.solver_status - 1] == "unsolved"


def test_the_slack_keeps_an_infeasible_lateral_limit_solvable():
    """At 2.5 m/s the tip bound is |delta| <= atan(a L / v^2) = 0.41 rad; a measured steer of 0.6 rad cannot
    get inside it within the steer lag and rate: without the slack the QP would be infeasible. With it, the
    QP is solved (no fallback), the slack takes the excess, and the plan brings the steer inside later."""
    settings = PathMPCSettings(path="straight", max_iter=4000, **REPRODUCIBLE)  # a hard QP: ~1000 iterations
    mpc = PathMPCTracker(settings)
    x, y, yaw = mpc.path.pose_at(3.0)
    out = mpc.step(x, y, yaw, 2.5, 0.6, 0.0, T)
    assert out.solver_status == 1 and out.fallback == FALLBACK_NONE
    assert out.max_slack > 0.1
    plan = mpc.prediction
    limit = mpc.lateral_accel_bound
    np.testing.assert_allclose(plan["steer_bound"], np.arctan(limit * L / plan["speeds"][1:] ** 2))
    assert plan["steer_bound"][0] < 0.42  # (the preview slows from 2.5 m/s towards the 1.5 m/s profile)
    assert abs(plan["steer"][0]) > plan["steer_bound"][0]  # the first steps cannot keep it
    assert abs(plan["steer"][-1]) <= plan["steer_bound"][-1] + 1e-3  # the end of the horizon does


def test_tracks_the_s_curve_closer_than_the_lqr():
    """The preview (§12.1: LQR only reacts once the error has grown). Measured: 4.2 mm against 6.9 mm (the
    dynamic design on the kinematic loop; 0.9 against 2.3 mm when both commanded the angle directly).
    The first 11 s of the 18.6 s run: through the first bend and the curvature reversal (8.2-11.2 m), where
    both peaks are (12.5 and 10.4 m); the second bend is the first one mirrored."""
    mpc = PathMPCTracker(PathMPCSettings(path="s_curve", **REPRODUCIBLE))
    lqr = PathLQRTracker(PathLQRSettings(path="s_curve"))
    mpc_log, lqr_log = kinematic_loop(mpc, duration=11.0), kinematic_loop(lqr, duration=11.0)
    assert all(13.0 < log[-1].progress * mpc.path.length < 16.0 for log in (mpc_log, lqr_log))  # past the reversal
    mpc_peak = max(abs(o.lateral_error) for o in mpc_log)
    lqr_peak = max(abs(o.lateral_error) for o in lqr_log)
    assert mpc_peak < 0.7 * lqr_peak


# --- fallback ----------------------------------------------------------------------------------------------
def test_solver_status_values_are_osqps_and_the_fallback_codes_name_their_items():
    """The FMU's Enumerations carry these values: OSQP's own status values, the fallback codes 1..3."""
    for status in osqp.SolverStatus:
        assert SOLVER_STATUSES[int(status) - 1] == status.name.removeprefix("OSQP_").lower()
    assert SOLVER_UNSOLVED == int(osqp.SolverStatus.OSQP_UNSOLVED)
    codes = (FALLBACK_NONE, FALLBACK_SHIFTED, FALLBACK_LQR)
    assert [FALLBACKS[code - 1] for code in codes] == ["none", "shifted", "lqr"]


def test_fallback_shifted_plan_then_lqr_when_the_iterations_are_capped():
    settings = PathMPCSettings(path="s_curve", shift_steps_max=3, **REPRODUCIBLE)
    mpc = PathMPCTracker(settings)
    x, y, yaw = mpc.path.pose_at(2.0)
    args = (x, y + 0.01, yaw, 1.0, 0.0, 0.0, T)
    first = mpc.step(*args)
    assert first.fallback == FALLBACK_NONE and first.solver_status == 1
    plan = mpc.get_state()["plan"]
    mpc.solver.update_settings(max_iter=1, polishing=False)  # the cap: OSQP stops after one iteration
    last = first.steer_ref
    rate_step = settings.steer_rate_max * T
    for age in (1, 2, 3):
        out = mpc.step(*args)
        assert out.solver_status == 7 and out.iterations == 1  # OSQP_MAX_ITER_REACHED
        assert SOLVER_STATUSES[out.solver_status - 1] == "max_iter_reached" and FALLBACKS[out.fallback - 1] == "shifted"
        assert out.fallback == FALLBACK_SHIFTED
        assert out.steer_ref == pytest.approx(max(last - rate_step, min(last + rate_step, plan[age])), abs=1e-12)
        last = out.steer_ref
    out = mpc.step(*args)  # the plan is too old: the LQR move (next test), within the hard constraints
    assert out.fallback == FALLBACK_LQR
    assert abs(out.steer_ref - last) <= rate_step + 1e-12
    mpc.solver.update_settings(max_iter=settings.max_iter, polishing=True)
    assert mpc.step(*args).fallback == FALLBACK_NONE  # and back to the QP


def test_lqr_fallback_is_the_lqr_move_when_there_is_no_plan():
    """Capped from the first step (no plan to shift): the command is PathLQR's on the same state."""
    profile = SpeedProfileSettings(cruise_speed=1.2)
    settings = PathMPCSettings(path="straight", speed_profile=profile, max_iter=1, polishing=False, **REPRODUCIBLE)
    mpc, lqr = PathMPCTracker(settings), PathLQRTracker(settings.lqr_settings())
    x, y, yaw = mpc.path.pose_at(3.0)
    args = (x, y + 0.004, yaw + 0.003, 1.2, 0.01, 0.0, T)
    a, b = mpc.step(*args), lqr.step(*args)
    assert a.fallback == FALLBACK_LQR and a.solver_status == 7
    assert abs(b.steer_ref) < 1.0
    assert a.steer_ref == pytest.approx(b.steer_ref, abs=1e-12)


# --- determinism, state ----------------------------------------------------------------------------------------
def _outputs_without_timing(log):
    return [out._replace(solve_time=0.0) for out in log]


def test_two_runs_are_bit_identical():
    # 2 s from 5 cm left of the path and turned 0.05 rad to its right: every QP steers (the 5 s of the double
    # lane change before started on the path, its first 1.5 s a straight).
    settings = PathMPCSettings(path="s_curve", **REPRODUCIBLE)

    def run():
        mpc = PathMPCTracker(settings)
        x, y, yaw = mpc.path.pose_at(0.0)
        log, _ = kinematic_run(mpc, duration=2.0, pose=(x, y + 0.05, yaw - 0.05))
        return _outputs_without_timing([entry[-1] for entry in log])

    first = run()
    assert max(abs(out.steer_ref) for out in first) > 0.05 and all(out.iterations > 0 for out in first)
    assert first == run()  # NamedTuple equality: every float bit for bit


def test_state_round_trip_reproduces_the_outputs():
    mpc = PathMPCTracker(PathMPCSettings(path="s_curve", **REPRODUCIBLE))
    x, y, yaw = mpc.path.pose_at(1.0)
    for k in range(5):
        mpc.step(x + 0.02 * k, y + 0.01, yaw, 1.0, 0.0, 0.0, T)
    saved = mpc.get_state()
    args = (x + 0.12, y + 0.012, yaw + 0.01, 1.0, 0.02, 0.0, T)
    reference = mpc.step(*args)._replace(solve_time=0.0)
    mpc.step(*args)
    mpc.set_state(saved)
    assert mpc.step(*args)._replace(solve_time=0.0) == reference


# --- parameters -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, value", [
    ("horizon", 0), ("horizon", 2.5), ("horizon", "20"), ("horizon", True), ("horizon", 501),
    ("steer_rate_max", -1.0), ("steer_rate_max", math.nan), ("time_limit", 0.0),
    ("lateral_accel_constraint", 1), ("time_limit", -1.0), ("slack_weight", math.inf), ("slack_scale", -1.0),
    ("eps_abs", 0.0), ("eps_rel", 1.0), ("max_iter", 0), ("shift_steps_max", -1), ("polishing", "yes"),
    ("model", "bicycle"), ("lateral_error_max", 0.0), ("sample_time", -0.02),
])
def test_bad_parameters_name_the_parameter(name, value):
    with pytest.raises(ParameterError) as error:
        PathMPCTracker(PathMPCSettings(**{name: value}))
    assert error.value.name == name
    assert f"'{name}'" in str(error.value) and "allowed" in str(error.value)


def test_defaults_share_the_lqr_limits_and_the_tip_limit():
    settings = PathMPCSettings()
    assert settings.lqr_settings() == PathLQRSettings()
    # The lateral-acceleration bound is the tip limit of the truck as loaded, which the speed profile takes
    # too (its limit is the smaller of that and its comfort limit lateral_accel_max = 0.8 m/s^2).
    profile = SpeedProfileSettings()
    mpc = PathMPCTracker(PathMPCSettings(path="straight", speed_profile=profile, **REPRODUCIBLE))
    x, y, yaw = mpc.path.pose_at(3.0)
    for payload, fork_height in [(0.0, 0.0), (1500.0, 3.0), (1500.0, 0.0)]:
        mpc.step(x, y, yaw, 1.5, 0.0, payload, T, fork_height)
        limit = tip_lateral_accel(mpc.plant, payload, fork_height, profile.decel_max, profile.tip_safety)
        assert mpc.lateral_accel_bound == limit
        assert mpc.path.lateral_accel_limit == pytest.approx(min(limit, profile.lateral_accel_max), rel=3e-2)
        plan = mpc.prediction
        np.testing.assert_allclose(plan["steer_bound"], np.arctan(limit * L / plan["speeds"][1:] ** 2))


def test_dynamic_feedforward_is_pathlqrs_steady_turn():
    """On the arc of aisle_turn_90 at a constant speed the preview's feedforward and heading reference
    are PathLQR's steady turn (SteadyTurn.cornering) at each step."""
    from forklift_cosim.controllers.path_lqr import SteadyTurn
    settings = PathMPCSettings(path="aisle_turn_90", model="dynamic", **REPRODUCIBLE)
    mpc = PathMPCTracker(settings)
    path = mpc.path
    s_arc = float(path.s[np.argmax(np.abs(path.curvature - 0.4) < 1e-4)]) + 0.2
    proj = path.project(*path.pose_at(s_arc)[:2], None)
    v = abs(float(path.speed[proj.index]))
    speeds, ff, _, theta = mpc.model.preview(proj, v, 500.0)
    turn = SteadyTurn(v, replace(mpc.plant, wheelbase=mpc.wheelbase), 500.0)
    kappa = path.curvature_at(proj.s, proj.segment)
    delta, theta0 = turn.cornering(kappa * v)
    assert speeds[0] == v and abs(theta0) > 1e-4
    assert ff[0] == pytest.approx(-math.atan(L * kappa) + delta + L * kappa, abs=1e-12)
    assert theta[0] == pytest.approx(theta0, abs=1e-12)


# --- the FMU ------------------------------------------------------------------------------------------------------
def test_fmu_steps_like_the_law_and_restores_its_state(fmu_dir):
    """PathMPC.fmu through fmpy: its parameters rebuild the settings (horizon, steer rate, no time cap), its
    outputs are the law's in-process to the bit, and an FMU state saved and set again replays the same."""
    from forklift_cosim.orchestration.engine.simulators import FmiSimulator

    sim = FmiSimulator("mpc", fmu_dir / "PathMPC.fmu")
    names = ["steer_ref", "lateral_error", "iterations", "fallback", "solve_time"]
    sim.configure(["x", "y", "yaw", "v", "steer_angle", "payload_mass", "fork_height"], names)
    sim.initialize({"path": "s_curve", "horizon": 15, "steer_rate_max": 1.2, "time_limit": 0.0}, {}, 0.0)
    law = PathMPCTracker(PathMPCSettings(path="s_curve", horizon=15, steer_rate_max=1.2, time_limit=None))
    x, y, yaw = law.path.pose_at(1.0)

    def run(k0, steps):
        rows = []
        for k in range(k0, k0 + steps):
            inputs = [x + 0.02 * k, y + 0.01, yaw, 1.0, 0.01 * math.sin(k), 300.0, 0.5]
            sim.set_inputs(inputs)
            sim.do_step(k * T, T)
            rows.append(sim.get_outputs())
        return rows

    first = run(0, 8)
    for k, row in enumerate(first):
        out = law.step(x + 0.02 * k, y + 0.01, yaw, 1.0, 0.01 * math.sin(k), 300.0, T, 0.5)
        assert row == [out.steer_ref, out.lateral_error, out.iterations, out.fallback, 0.0]
        assert type(row[2]) is int and type(row[3]) is int  # an Integer and an Enumeration
    assert any(row[2] > 0 for row in first)
    fmu = sim._fmu
    state = fmu.getFMUstate()
    again = run(8, 6)
    fmu.setFMUstate(state)
    assert run(8, 6) == again


def test_fmu_diagnostics_are_typed_and_the_trace_records_their_items(fmu_dir, tmp_path):
    """solver_status and fallback are Enumerations with OSQP's and the fallback's item names, iterations an
    Integer: in the modelDescription, through the cascade, and in the trace's schema. Capped at one iteration,
    OSQP never solves: each step reports max_iter_reached and PathLQR's move (no plan to shift)."""
    from fmpy import read_model_description

    from forklift_cosim.orchestration.cli import main
    from forklift_cosim.orchestration.trace.reader import Trace

    description = read_model_description(str(fmu_dir / "PathMPC.fmu"))
    variables = {v.name: v for v in description.modelVariables}
    for name, items in (("solver_status", SOLVER_STATUSES), ("fallback", FALLBACKS)):
        declared = variables[name].declaredType
        assert variables[name].type == "Enumeration"
        assert [(item.name, int(item.value)) for item in declared.items] == [(n, i) for i, n in enumerate(items, 1)]
        assert all(item.description for item in declared.items)
    assert variables["iterations"].type == "Integer" and variables["iterations"].min == "0"
    assert variables["solver_status"].start == str(SOLVER_UNSOLVED) and variables["fallback"].start == "1"

    trace_file = tmp_path / "trace.mcap"
    assert main(["run", "--tracker", "mpc", "--stop-time", "0.1", "--set", "tracker.max_iter=1",
                 "--set", "tracker.polishing=false", "--fmu-dir", str(fmu_dir), "--out", str(trace_file),
                 "--quiet"]) == 0
    trace = Trace(trace_file)
    tracker = trace.signals("tracker")
    assert tracker["solver_status"][0] == SOLVER_UNSOLVED and tracker["fallback"][0] == FALLBACK_NONE  # t = 0
    assert set(tracker["solver_status"][1:]) == {7} and set(tracker["fallback"][1:]) == {FALLBACK_LQR}
    assert set(tracker["iterations"][1:]) == {1}
    properties = trace._signal_properties("tracker")
    assert properties["solver_status"]["fmi_type"] == properties["fallback"]["fmi_type"] == "Enumeration"
    assert properties["iterations"]["fmi_type"] == "Integer"
    assert {properties[n]["type"] for n in ("solver_status", "fallback", "iterations")} == {"integer"}
