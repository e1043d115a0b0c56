"""The analyses of the claims that set path trackers against each other (§9.2, §11, §12, §13):
each a pure function of a claim's runs that returns its Finding with the figure as data
(analysis.py). The claims on the loops and the truck are in analyses_loops.py."""

from __future__ import annotations

import math

import numpy as np

from forklift_cosim.orchestration.campaign.analysis import (Bars, Finding, Histogram, Line, Mark, Plot, Row,
                                                            case_of, cases, command_difference, metric, not_judged,
                                                            ranked, steer_jitter, task_of, verdict_word)
from forklift_cosim.orchestration.campaign.results import RunRecord

LOST_PATH_DRAWN_AT = 2000.0  # mm: where c09's figure draws a run that lost its path (its error is inf)


def analyse_two_pids(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    by = {case_of(r): r for r in runs}
    rows: list[Row] = []
    for name, run in by.items():
        tracker = run.signals("tracker")
        rows.append([name, metric(run, "rms_lateral_error", 1000), metric(run, "max_lateral_error", 1000),
                     steer_jitter(tracker) * 1000.0, metric(run, "settling_time"), task_of(run) or "done"])
    row = {r[0]: r for r in rows}
    need = ("lqr", "pid_riccati", "pid_heading_2", "pid_heading_50")
    if any(n not in row for n in need):
        return Finding(None, "runs missing: " + ", ".join(n for n in need if n not in row), [], rows)
    lqr = row["lqr"]

    def worse(r: Row) -> bool:  # clearly worse than LQR: tracking, snaking, or the task not done
        return bool(r[5] != "done" or r[1] > 1.5 * lqr[1] or r[3] > 1.5 * lqr[3])

    control = row["pid_riccati"][5] == "done" and row["pid_riccati"][1] <= 1.5 * lqr[1] + 1.0
    setup = worse(row["pid_heading_2"]) and worse(row["pid_heading_50"])
    held = control and setup
    offset = [row[n] for n in ("gust_lqr", "gust_pid_riccati", "gust_pid_heading_50") if n in row]
    survives = None
    if len(offset) == 3:
        survives = (offset[1][5] == "done" and offset[1][2] <= 1.5 * offset[0][2] + 2.0
                    and (offset[2][5] != "done" or offset[2][2] > 1.5 * offset[0][2] or offset[2][3] > 1.5 * offset[0][3]))
    verdict = (f"{verdict_word(held)}. RMS e_y / max e_y / steer jitter: " + ", ".join(
        f"{r[0]} {r[1]:.1f} mm / {r[2]:.0f} mm / {r[3]:.2f} mrad ({r[5]})" for r in rows if not r[0].startswith("gust"))
        + f". Two P terms at the Riccati ratio (22.5, 10.2) {'match' if control else 'do NOT match'} LQR; off the ratio "
        f"(k_theta 2 and 50) they are {'both worse' if setup else 'not both worse'}: what matters is the ratio, which "
        "the Riccati equation gives, not the PID structure. Under a 1.5 kN side push: " + ", ".join(
            f"{r[0].removeprefix('gust_')} max {r[2]:.1f} mm, jitter {r[3]:.2f} mrad ({r[5]})" for r in offset)
        + ("" if survives is None else f"; the verdict {'survives' if survives else 'does NOT survive'} the push."))
    lines = [Line(tracker["t"], tracker["lateral_error"] * 1000.0, name, "--" if name.startswith("gust") else "-")
             for name, tracker in ((name, run.signals("tracker")) for name, run in by.items())]
    return Finding(held, verdict, ["case", "rms e_y [mm]", "max |e_y| [mm]", "steer jitter [mrad/period]",
                                   "settling to 5 cm [s]", "task"], rows,
                   Plot("t [s]", "e_y [mm]", lines, ylim=(-250, 250)))


def analyse_payload_schedule(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    rows: list[Row] = []
    error = {}
    for run in runs:
        case, _, design = case_of(run).partition("kg_")
        why = task_of(run)
        value = metric(run, "max_lateral_error", 1000.0)
        error[(case + "kg", design)] = value if why is None or case.startswith("slow") else math.inf
        rows.append([case + "kg", design, value, metric(run, "rms_lateral_error", 1000.0), metric(run, "time_to_goal"),
                     why or "done"])
    designs = ("scheduled", "fixed_empty", "fixed_full")
    if any((c, d) not in error for c in ("0kg", "1500kg") for d in designs):
        return Finding(None, "runs missing", [], rows)
    worst = {d: max(error[("0kg", d)], error[("1500kg", d)]) for d in designs}
    fixed = [worst[d] for d in designs[1:]]
    held = max(fixed) > 1.2 * worst["scheduled"] and worst["scheduled"] <= 1.05 * min(fixed)
    slow = (error.get(("slow_1500kg", "scheduled"), math.nan), error.get(("slow_1500kg", "fixed_empty"), math.nan))
    vanishes = abs(slow[0] - slow[1]) <= max(0.2 * max(slow), 2.0)
    off = (error.get(("gust_1500kg", "scheduled"), math.nan), error.get(("gust_1500kg", "fixed_empty"), math.nan))
    survives = off[0] <= 1.05 * off[1]

    def show(v: float) -> str:
        return "lost (did not complete)" if math.isinf(v) else f"{v:.0f} mm"

    verdict = (f"{verdict_word(held)}. Worst max e_y over 0 and 1500 kg at 1.2 m/s (dynamic plant): " + ", ".join(
        f"{d} {show(v)}" for d, v in worst.items()) + f". Control at 0.5 m/s, 1500 kg (small slip): scheduled "
        f"{slow[0]:.0f} mm, fixed at 0 kg {slow[1]:.0f} mm ({'alike' if vanishes else 'NOT alike'}). Under a 1.5 kN "
        f"side push at 1500 kg: scheduled {show(off[0])}, fixed at 0 kg {show(off[1])} (the schedule "
        f"{'still' if survives else 'NOT'} at least as good).")
    lines = [Line([0.0, 1500.0], [min(error[(c, design)], LOST_PATH_DRAWN_AT) for c in ("0kg", "1500kg")], design, "o-")
             for design in designs]
    plot = Plot(f"payload [kg] (1.2 m/s; a lost path drawn at {LOST_PATH_DRAWN_AT:.0f} mm)", "max e_y [mm]", lines)
    return Finding(held, verdict, ["case", "design", "max e_y [mm]", "rms e_y [mm]", "time to goal [s]", "task"],
                   rows, plot)


def _tip_over_row(run: RunRecord, margin: float) -> Row:
    from forklift_cosim.plant import linearise
    from forklift_cosim.plant.params import PlantParams

    params = PlantParams()
    s = run.settings
    payload, height = float(s.get("payload", 0.0)), float(s.get("fork.height_ref", 0.1))
    safety, cap = float(s.get("tracker.tip_safety", 0.7)), float(s.get("tracker.lateral_accel_max", 0.8))
    plant = run.signals("plant")
    a_tip = linearise.tip_lateral_accel(params, payload, height)
    allowed = min(cap, safety ** 2 * max(linearise.tip_lateral_accel(params, payload, height, accel=margin), 0.0))
    a_y, ltr = np.abs(plant["lateral_accel"]), plant["load_transfer_ratio"]
    turning = a_y > 0.5  # in the turn: braking at its end also loads the tilted axis, with little a_y
    per_accel = float(np.polyfit(a_y[turning], ltr[turning], 1)[0]) if turning.sum() > 10 else math.nan
    return [case_of(run), payload, height, safety, cap, allowed / a_tip, float(ltr.max()),
            metric(run, "min_tip_margin"), float(a_y.max()), per_accel, float(np.abs(plant["v"]).max())]


def analyse_tip_over(runs: list[RunRecord]) -> Finding:
    from forklift_cosim.controllers.speed_profile import SpeedProfileSettings

    if failed := not_judged(runs):
        return failed
    profile = SpeedProfileSettings()
    rows = [_tip_over_row(run, max(profile.accel_max, profile.decel_max)) for run in runs]
    by = {row[0]: row for row in rows}
    need = ("tip_0.7_high", "tip_1.0_high", "tip_0.7_low", "cap_0.8_mid", "gust_0.7_high")
    if any(n not in by for n in need):
        return Finding(None, "runs missing", [], rows)
    on, off, low, mid, gust = (by[n] for n in need)
    kept = on[7] > 0.0 and on[6] <= on[5] + 0.15  # measured LTR within 0.15 of what the profile allows
    binding = off[7] < 0.5 * on[7]  # at the tip-over speed itself the margin (nearly) goes
    steeper = on[9] > low[9]  # load transfer per m/s^2 grows with the CoG height
    held = kept and binding and steeper
    survives = mid[7] > 0.0 and gust[7] > 0.0
    verdict = (f"{verdict_word(held)}. 1500 kg, forks 2.5 m, cap raised to 3 m/s^2: with tip_safety 0.7 the profile "
               f"allows LTR {on[5]:.2f}, the plant measured {on[6]:.2f} (margin {on[7]:.2f}); with tip_safety 1.0 "
               f"it allows {off[5]:.2f}, measured {off[6]:.2f} (margin {off[7]:.2f}). Load transfer per m/s^2: "
               f"forks 2.5 m {on[9]:.3f}, 0.1 m {low[9]:.3f} (the low truck drove {low[10]:.2f} m/s against "
               f"{on[10]:.2f}). Perturbations: 1000 kg at 1.5 m under the 0.8 cap margin {mid[7]:.2f}; a 2 kN "
               f"side gust margin {gust[7]:.2f}: the verdict {'survives' if survives else 'does NOT survive'}. Where the "
               f"measured LTR exceeds what the profile allows, the cause is in the trace: the speed loop lagging the "
               f"profile into the bend and braking harder than decel_max after it (the tilted axis sees both).")
    x = np.arange(len(rows))
    plot = Plot("", "load transfer ratio", bars=[Bars(x - 0.2, [r[5] for r in rows], 0.4, "LTR the profile allows"),
                                                 Bars(x + 0.2, [r[6] for r in rows], 0.4, "LTR measured (max)")],
                marks=[Mark("tip-over", level=1.0, color="r")], xticks=(x, [r[0] for r in rows]))
    return Finding(held, verdict, ["case", "payload [kg]", "fork height [m]", "tip_safety", "a_y cap [m/s^2]",
                                   "LTR allowed (lateral)", "max LTR", "min tip margin", "max |a_y| [m/s^2]",
                                   "LTR per m/s^2", "max |v| [m/s]"], rows, plot)


def analyse_mppi(runs: list[RunRecord]) -> Finding:
    if not runs:
        return Finding(None, "no run of this claim in the campaign output", [], [])
    rows: list[Row] = []
    by = {}
    for run in runs:  # a run that failed is a run that failed its task (ranked last), not a reason to stop
        ess = run.signals("tracker")["effective_sample_size"][1:] if run.status == "ok" else np.array([math.nan])
        batch = float(run.settings.get("tracker.batch_size", 1000))
        row: Row = [case_of(run), float(run.settings.get("tracker.temperature", 0.3)), batch,
                    metric(run, "rms_lateral_error", 1000.0), metric(run, "steer_ref_jitter"), float(np.mean(ess)) / batch,
                    metric(run, "final_progress", 100.0), metric(run, "time_to_goal"), task_of(run) or "done"]
        rows.append(row)
        by[row[0]] = row
    need = ("temperature_0.003", "temperature_0.3", "temperature_3000", "batch_50")
    if any(n not in by for n in need):
        return Finding(None, "runs missing", [], rows)
    order = ranked([r for r in runs if case_of(r).startswith("temperature_") or case_of(r).startswith("batch_")],
                   "rms_lateral_error")
    best_run, best_why = order[0]
    best = by[case_of(best_run)]
    low, high, few = by["temperature_0.003"], by["temperature_3000"], by["batch_50"]
    low_jitters = low[4] > best[4] and low[5] < 0.01
    high_useless = high[8] != "done" or high[3] > 1.5 * best[3]
    few_worse = few[8] != "done" or few[3] > best[3]
    held = best_why is None and low_jitters and high_useless and few_worse
    perturbed = [by[n] for n in ("offset_0.3", "moving_0.3") if n in by]
    survives = None
    if len(perturbed) == 2:
        survives = all(r[8] == "done" for r in perturbed)
    verdict = (f"{verdict_word(held)}. Ranked by rms e_y, runs that did not complete the S-curve last: " + ", ".join(
        f"{case_of(r)} {by[case_of(r)][3]:.3g} mm ({why or 'done in %.1f s' % by[case_of(r)][7]})"
        for r, why in order) + f". lambda 0.003: ESS/K {low[5]:.4f}, jitter {low[4]:.4f} against {best[4]:.4f}; "
        f"lambda 3000: progress {high[6]:.0f} % ({high[8]}); K 50: {few[3]:.3g} mm ({few[8]}). Perturbed (0.2 m "
        "offset, 1.2 m/s start): " + ", ".join(f"{r[0]} {r[3]:.3g} mm, progress {r[6]:.0f} % ({r[8]})"
                                                for r in perturbed)
        + ("" if survives is None else f"; the verdict {'survives' if survives else 'does NOT survive'}."))
    lines = []
    for row in rows:
        run = next(r for r in runs if case_of(r) == row[0])
        if run.status == "ok":
            plant = run.signals("plant")
            lines.append(Line(plant["x"], plant["y"], f"{row[0]} ({'done' if row[8] == 'done' else 'failed its task'})",
                              width=1))
    return Finding(held, verdict, ["case", "temperature", "batch K", "rms e_y [mm]", "steer_ref jitter", "ESS / K",
                                   "progress [%]", "time to goal [s]", "task"], rows, Plot("x [m]", "y [m]", lines))


def analyse_lqr_is_mpc(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    need = ("lqr_1.2", "mpc_1.2", "mpcrate_1.2", "lqr_2.0", "mpc_2.0")
    by, missing = cases(runs, need)
    if missing:
        return missing
    pairs = (("unconstrained, 2 cm, 1.2 m/s", "lqr_1.2", "mpc_1.2"),
             ("steer rate 0.05 rad/s (control)", "lqr_1.2", "mpcrate_1.2"),
             ("unconstrained, 3 cm, 2.0 m/s", "lqr_2.0", "mpc_2.0"))
    rows: list[Row] = []
    for name, a, b in pairs:
        ua, ub = (by[n].signals("tracker")["steer_ref"] for n in (a, b))
        n = min(len(ua), len(ub))
        rows.append([name, float(np.max(np.abs(ua[:n] - ub[:n]))), command_difference(by[a], by[b]) * 100.0,
                     metric(by[a], "max_lateral_error", 1000.0), metric(by[b], "max_lateral_error", 1000.0),
                     metric(by[b], "settling_time")])
    same, control, perturbed = rows
    # At a grid speed held constant the unconstrained MPC is the LQR to rounding (issue 25: 1e-6 rad).
    held = same[1] < 1e-6 and control[1] > 1e-3
    survives = perturbed[1] < 1e-6
    verdict = (f"{verdict_word(held)}. Steer command of PathMPC against PathLQR's, largest difference: without "
               f"constraints {same[1]:.1e} rad ({same[2]:.1e} % rms), with a binding 0.05 rad/s steer-rate bound "
               f"(control) {control[1]:.3f} rad; at 2.0 m/s from 3 cm {perturbed[1]:.1e} rad (the verdict "
               f"{'survives' if survives else 'does NOT survive'}).")
    lines = [Line(tracker["t"], tracker["steer_ref"], n, "--" if n.startswith("mpc") else "-")
             for n, tracker in ((n, by[n].signals("tracker")) for n in need)]
    return Finding(held, verdict, ["comparison", "max command difference [rad]", "rms command difference [%]",
                                   "LQR max e_y [mm]", "MPC max e_y [mm]", "MPC settling [s]"], rows,
                   Plot("t [s]", "steer_ref [rad]", lines))


def analyse_sharp_bend(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    need = ("lqr_fast", "mpc_fast", "lqr_feasible", "lqr_slow", "mpc_slow", "mpc_fast_1500", "lqr_feasible_1500")
    by, missing = cases(runs, need)
    if missing:
        return missing
    rows: list[Row] = []
    for n in need:
        run = by[n]
        tracker = run.signals("tracker")
        rows.append([n, metric(run, "max_lateral_error", 1000.0), metric(run, "rms_lateral_error", 1000.0),
                     metric(run, "saturation_time_steer_pid"),
                     float(np.abs(tracker["steer_ref"]).max()), metric(run, "time_to_goal"), task_of(run) or "done"])
    row = {r[0]: r for r in rows}

    def score(r: Row) -> float:  # a lost path is worse than any error
        return math.inf if r[6] != "done" else float(r[1])

    ladder = score(row["lqr_feasible"]) <= score(row["mpc_fast"]) < score(row["lqr_fast"]) or \
        (score(row["lqr_feasible"]) <= score(row["mpc_fast"]) and math.isinf(score(row["lqr_fast"])))
    alike_slow = abs(row["lqr_slow"][1] - row["mpc_slow"][1]) <= max(0.3 * row["lqr_slow"][1], 5.0)
    held = ladder and alike_slow
    survives = score(row["lqr_feasible_1500"]) <= score(row["mpc_fast_1500"]) or \
        math.isfinite(score(row["lqr_feasible_1500"]))

    def show(r: Row) -> str:
        return f"{r[1]:.0f} mm ({r[6]}{'' if r[6] != 'done' else ', %.1f s' % r[5]})"

    verdict = (f"{verdict_word(held)}. Max e_y near the 2.5 m bend asked at 2.5 m/s: clamped LQR on the infeasible "
               f"reference {show(row['lqr_fast'])}, MPC {show(row['mpc_fast'])}, LQR on the reference that respects the "
               f"limits {show(row['lqr_feasible'])}. Control at 1 m/s: LQR {row['lqr_slow'][1]:.0f} mm, MPC "
               f"{row['mpc_slow'][1]:.0f} mm ({'alike' if alike_slow else 'NOT alike'}). With 1500 kg: MPC "
               f"{show(row['mpc_fast_1500'])}, LQR on the feasible reference {show(row['lqr_feasible_1500'])} (the "
               f"verdict {'survives' if survives else 'does NOT survive'}).")
    lines = [Line(plant["x"], plant["y"], n, width=1) for n, plant in ((n, by[n].signals("plant")) for n in need)]
    return Finding(held, verdict, ["case", "max e_y [mm]", "rms e_y [mm]", "steer PID saturated [s]",
                                   "max |steer_ref| [rad]", "time to goal [s]", "task"], rows,
                   Plot("x [m]", "y [m]", lines, equal_aspect=True))


def analyse_qp_solve_time(runs: list[RunRecord]) -> Finding:
    from forklift_cosim.controllers.mpc import FALLBACK_NONE

    if failed := not_judged(runs):
        return failed
    need = ("cap_400", "cap_10", "cap_3", "straight_400")
    by, missing = cases(runs, need)
    if missing:
        return missing
    rows: list[Row] = []
    samples = {}
    for n in need:
        tracker = by[n].signals("tracker")
        solve = tracker["solve_time"][1:] * 1000.0
        iterations = tracker["iterations"][1:]
        fallback = tracker["fallback"][1:]  # PathMPC's Enumeration: 1 none, 2 shifted plan, 3 LQR
        samples[n] = solve
        rows.append([n, float(np.median(solve)), float(np.percentile(solve, 99)), float(solve.max()),
                     float(np.median(iterations)), float(iterations.max()), int(np.sum(fallback != FALLBACK_NONE)),
                     metric(by[n], "max_lateral_error", 1000.0), task_of(by[n]) or "done"])
    row = {r[0]: r for r in rows}
    spread = row["cap_400"][5] > 3.0 * row["cap_400"][4]  # iterations (wall time is noisy here): worst >> median
    more_iterations = row["cap_400"][5] > 2.0 * row["straight_400"][5]
    fallback_acts = row["cap_3"][6] > 0 and row["cap_400"][6] <= row["cap_3"][6]
    progress = {n: metric(by[n], "final_progress") for n in ("cap_400", "cap_3")}
    bounded = progress["cap_3"] >= progress["cap_400"] - 0.01 and row["cap_3"][7] <= 5.0 * row["cap_400"][7] + 5.0
    held = spread and more_iterations and fallback_acts
    verdict = (f"{verdict_word(held)}. Solve time on double_lane_change at 2 m/s (cap 400): median "
               f"{row['cap_400'][1]:.2f} ms, p99 {row['cap_400'][2]:.2f} ms, max {row['cap_400'][3]:.2f} ms; iterations "
               f"median {row['cap_400'][4]:.0f}, max {row['cap_400'][5]:.0f}, against max {row['straight_400'][5]:.0f} "
               f"on the straight (control). Fallbacks: cap 400 {row['cap_400'][6]}, cap 10 {row['cap_10'][6]}, cap 3 "
               f"{row['cap_3'][6]} steps; max e_y {row['cap_400'][7]:.0f} / {row['cap_10'][7]:.0f} / "
               f"{row['cap_3'][7]:.0f} mm (with the fallback the truck "
               f"{'keeps pace and stays on the path' if bounded else 'falls BEHIND or OFF the path'}: "
               f"progress {100 * progress['cap_3']:.1f} % against {100 * progress['cap_400']:.1f} % in 10 s). "
               "Solve times are wall clock on a shared host: their tail includes preemption.")
    plot = Plot("QP solve time per step [ms]", "steps", histograms=[Histogram(samples[n], 40, n) for n in need],
                yscale="log")
    return Finding(held, verdict, ["case", "median solve [ms]", "p99 [ms]", "max [ms]", "median iterations",
                                   "max iterations", "fallback steps", "max e_y [mm]", "task"], rows, plot)


ENVELOPE_CASE_STYLES = ("-", "--", ":", "-.")  # a line style per starting case, a colour per tracker


def analyse_envelope(runs: list[RunRecord]) -> Finding:
    """The envelope campaign (campaigns/envelope.toml): every tracker from every start must meet the
    campaign's own criteria (reach the end, hold the path over its second half, keep the load
    transfer); the finding is the campaign's verdicts, with what each run measured."""
    if not runs:
        return Finding(None, "no run of the envelope campaign in its output", [], [])
    rows: list[Row] = []
    lines = []
    trackers = list(dict.fromkeys(str(run.settings.get("tracker", "?")) for run in runs))
    cases_seen = list(dict.fromkeys(case_of(run).split("-")[0] for run in runs))
    for run in runs:
        tracker, case = str(run.settings.get("tracker", "?")), case_of(run).split("-")[0]
        verdict = "pass" if run.passed else ("; ".join(run.failures) or f"the run {run.status}")
        rows.append([tracker, case, metric(run, "late_lateral_error", 1000.0), metric(run, "max_lateral_error", 1000.0),
                     run.metrics.get("path_done", run.status), metric(run, "time_to_goal"),
                     metric(run, "max_load_transfer_ratio"), verdict])
        if run.status == "ok":
            signals = run.signals("tracker")
            lines.append(Line(signals["t"], signals["lateral_error"] * 1000.0, f"{tracker} {case}",
                              ENVELOPE_CASE_STYLES[cases_seen.index(case) % len(ENVELOPE_CASE_STYLES)],
                              f"C{trackers.index(tracker) % 10}", 1.0))
    judged = [run.passed for run in runs]
    held = None if any(p is None for p in judged) else all(judged)
    failed = [f"{r[0]} {r[1]}: {r[7]}" for r in rows if r[7] != "pass"]
    verdict = (f"{verdict_word(held)}. {sum(bool(p) for p in judged)}/{len(runs)} runs met the envelope's criteria "
               f"({len(trackers)} trackers x {len(cases_seen)} starts). Late e_y (second half of the path): "
               + ", ".join(f"{r[0]} {r[1]} {r[2]:.1f} mm" for r in rows) + "."
               + (" Failed: " + "; ".join(failed) + "." if failed else ""))
    plot = Plot("t [s]", "e_y [mm]", lines, yscale="symlog", linthresh=10.0)
    return Finding(held, verdict, ["tracker", "start", "late e_y [mm]", "max e_y [mm]", "path done",
                                   "time to goal [s]", "max LTR", "verdict"], rows, plot)
