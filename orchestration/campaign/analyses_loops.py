"""The analyses of the claims on the loops of the cascade and the truck itself (§2, §5, §8, §9,
§10, §15): each a pure function of a claim's runs that returns its Finding with the figure as data
(analysis.py). The claims that compare trackers are in analyses_trackers.py."""

from __future__ import annotations

import math

import numpy as np

from forklift_cosim.orchestration.campaign.analysis import (Finding, Line, Mark, Plot, Row, cases, case_of,
                                                            double_integral, label, max_error, metric,
                                                            metric_table, not_judged, rear_axle_zero, settle_time,
                                                            steer_lag, tracker_bandwidth, tracking_plot,
                                                            verdict_word)
from forklift_cosim.orchestration.campaign.results import RunRecord

FORK_TARGET, FORK_RELEASE = 1.0, 3.0  # m, s: as in c01_antiwindup.toml
FORK_JAMMED = 0.5  # s, as in c01_antiwindup.toml
STEER_STEP_TIME = 1.0  # s, as in c02_derivative_kick.toml
STEADY_WINDOW = 3.0  # s at the end of a run that count as steady state
CROSS_SLOPE_ON = 2.0  # s, as in c05_lqi.toml
NMP_STEP_TIME = 3.0  # s, as in c07_nonminimum_phase.toml


def analyse_antiwindup(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    rows: list[Row] = []
    lines = []
    for run in runs:
        fork = run.signals("plant")
        t, h = fork["t"], fork["fork_height"]
        overshoot = float(h[t >= FORK_RELEASE].max() - FORK_TARGET)
        recovery = settle_time(t, h, FORK_TARGET, 0.02, FORK_RELEASE) - FORK_RELEASE
        name = label(run, "fork.antiwindup")
        rows.append([name, overshoot * 1000.0, recovery])
        lines.append(Line(t, h, name))
    by_name = {row[0]: row for row in rows}
    others = [row[1] for row in rows if row[0] != "none"]
    held = "none" in by_name and bool(others) and by_name["none"][1] > max(others) + 10.0
    verdict = (f"Overshoot after the jam without anti-windup {by_name.get('none', [0, math.nan])[1]:.0f} mm, "
               f"with anti-windup at most {max(others):.0f} mm.")
    plot = Plot("t [s]", "fork height [m]", lines, marks=[Mark("fork jammed", (FORK_JAMMED, FORK_RELEASE))])
    return Finding(held, verdict, ["antiwindup", "overshoot [mm]", "recovery to 2 cm [s]"], rows, plot)


def analyse_derivative_kick(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    rows: list[Row] = []
    lines = []
    for run in runs:
        pid = run.signals("steer_pid")
        t = pid["t"]
        window = (t >= STEER_STEP_TIME) & (t < STEER_STEP_TIME + 0.1)
        rows.append([label(run, "steer_pid.derivative_on"), float(np.abs(pid["u_unsat"][window]).max()),
                     float(np.abs(pid["u"][window]).max())])
        keep = (t > STEER_STEP_TIME - 0.1) & (t < STEER_STEP_TIME + 0.5)
        lines.append(Line(t[keep], pid["u_unsat"][keep], f"derivative on {rows[-1][0]}"))
    peaks = {row[0]: row[1] for row in rows}
    held = peaks.get("error", 0.0) > 1.5 * peaks.get("measurement", math.inf)
    verdict = (f"Peak PID output (before the limits) in the 100 ms after the step: derivative on the error "
               f"{peaks.get('error', math.nan):.0f} A, on the measurement {peaks.get('measurement', math.nan):.0f} A.")
    return Finding(held, verdict, ["derivative on", "peak |u_unsat| [A]", "peak |u| (limited) [A]"], rows,
                   Plot("t [s]", "steer PID output before limits [A]", lines))


def analyse_feedforward(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    rows: list[Row] = []
    lines = []
    for run in runs:
        tracker = run.signals("tracker")
        kappa = np.abs(tracker["curvature"])
        on_arc = kappa >= 0.98 * kappa.max()
        e_y = tracker["lateral_error"]
        rows.append([label(run, "tracker.use_feedforward"), float(np.mean(e_y[on_arc])) * 1000.0,
                     float(np.abs(e_y).max()) * 1000.0, float(1.0 / kappa.max())])
        lines.append(Line(tracker["t"], e_y * 1000.0, f"feedforward {rows[-1][0]}"))
    by = {str(row[0]): row for row in rows}
    with_ff, without = abs(by.get("True", [0, math.nan])[1]), abs(by.get("False", [0, math.nan])[1])
    held = with_ff < 0.3 * without
    verdict = f"Mean e_y on the arc: {with_ff:.1f} mm with the feedforward, {without:.1f} mm without."
    return Finding(held, verdict, ["use_feedforward", "mean e_y on the arc [mm]", "max |e_y| [mm]",
                                   "arc radius [m]"], rows, Plot("t [s]", "e_y [mm]", lines))


def analyse_lqi(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    steady, lines = {}, []
    rows: list[Row] = []
    for run in runs:
        case, _, integral = case_of(run).partition("-tracker.use_integral=")
        tracker = run.signals("tracker")
        t, e_y = tracker["t"], tracker["lateral_error"]
        value = float(np.mean(e_y[t >= t[-1] - STEADY_WINDOW])) * 1000.0
        steady[(case, integral == "True")] = abs(value)
        rows.append([case, "LQI" if integral == "True" else "LQR", value, float(np.abs(e_y).max()) * 1000.0])
        lines.append(Line(t, e_y * 1000.0, f"{case} {'LQI' if integral == 'True' else 'LQR'}"))
    rows.sort()
    if any((c, i) not in steady for c in ("slope", "flat", "slope_loaded") for i in (True, False)):
        return Finding(None, "runs missing", [], rows)

    def effect(case: str) -> bool:  # LQR keeps a standing error (> 0.5 mm, well above noise), LQI removes 80 % of it
        return steady[(case, False)] > 0.5 and steady[(case, True)] < 0.2 * steady[(case, False)]

    control = steady[("flat", False)] < 0.2 and steady[("flat", True)] < 0.2
    held = effect("slope") and control
    survives = effect("slope_loaded")
    verdict = (f"{verdict_word(held)}. Steady e_y (last {STEADY_WINDOW:g} s): 3 % cross slope LQR "
               f"{steady[('slope', False)]:.2f} mm, LQI {steady[('slope', True)]:.2f} mm; flat (control) LQR "
               f"{steady[('flat', False)]:.2f} mm, LQI {steady[('flat', True)]:.2f} mm; 5 % slope with 1500 kg LQR "
               f"{steady[('slope_loaded', False)]:.2f} mm, LQI {steady[('slope_loaded', True)]:.2f} mm: the verdict "
               f"{'survives' if survives else 'does NOT survive'} the perturbation. The standing error is small "
               "because the Bryson weights make the LQR stiff (0.05 m allowance), not zero.")
    plot = Plot("t [s]", "e_y [mm]", lines, marks=[Mark("cross slope on", (CROSS_SLOPE_ON,))])
    return Finding(held, verdict, ["case", "tracker", "steady e_y [mm]", "max |e_y| [mm]"], rows, plot)


def analyse_discretisation(runs: list[RunRecord]) -> Finding:
    names = ("max_lateral_error", "rms_lateral_error", "steer_ref_jitter")

    def name_of(run: RunRecord) -> str:
        return f"{run.settings.get('tracker.gain_design')} @ {run.settings.get('rates.tracker'):g} Hz"

    rows = metric_table(runs, name_of, names)
    error = {(r.settings.get("tracker.gain_design"), float(r.settings.get("rates.tracker", math.nan))): max_error(r)
             for r in runs}
    rates = sorted({rate for _, rate in error})
    if len(rates) < 2 or any(("scheduled", rate) not in error or ("continuous", rate) not in error for rate in rates):
        return Finding(None, "runs missing", ["design @ rate", *names], rows)
    fast, slow = rates[-1], rates[0]
    alike_fast = error[("continuous", fast)] < 1.2 * error[("scheduled", fast)]
    worse_slow = error[("continuous", slow)] > 3.0 * error[("scheduled", slow)]
    held = alike_fast and worse_slow
    verdict = ("Max e_y, DARE vs CARE gains: " + ", ".join(
        f"{rate:g} Hz {error[('scheduled', rate)] * 1000:.0f} / {error[('continuous', rate)] * 1000:.0f} mm"
        for rate in reversed(rates)) + " (inf: the run failed).")
    return Finding(held, verdict, ["design @ rate", *names], rows, tracking_plot(runs, name_of))


def analyse_nonminimum_phase(runs: list[RunRecord]) -> Finding:
    from forklift_cosim.plant.params import PlantParams

    if failed := not_judged(runs):
        return failed
    wheelbase = PlantParams().wheelbase
    rows: list[Row] = []
    lines = []
    for run in runs:
        plant = run.signals("plant")
        after = plant["t"] >= NMP_STEP_TIME
        t = plant["t"][after] - NMP_STEP_TIME
        front = plant["y"][after] - plant["y"][after][0]
        rear = plant["rear_axle_y"][after] - plant["rear_axle_y"][after][0]
        final_sign = math.copysign(1.0, front[-1])
        wrong_way = float(max(0.0, -(final_sign * rear).min()))
        v, delta = plant["v"][after], plant["steer_angle"][after]
        predicted = double_integral(t, -v * v * np.tan(delta) / wheelbase)
        fit_error = float(np.abs(front - predicted).max() / max(np.abs(front).max(), 1e-9))
        zero, _, _ = rear_axle_zero(plant, NMP_STEP_TIME)
        speed = float(np.mean(v))
        case = case_of(run)
        rows.append([case, speed, wrong_way * 1000.0, float(front[-1]) * 1000.0, fit_error * 100.0, zero,
                     speed / wheelbase, abs(zero) / 2.0])
        lines += [Line(t, rear * 1000.0, f"{case}: rear axle"), Line(t, front * 1000.0, f"{case}: front axle", "--"),
                  Line(t, predicted * 1000.0, None, ":", "k")]
    by = {row[0]: row for row in rows}
    forward, reverse, slow = by.get("forward"), by.get("reverse"), by.get("forward_slow")
    if not (forward and reverse and slow):
        return Finding(None, "runs missing", [], rows)
    zero_ok = all(abs(r[5] - r[6]) <= 0.25 * abs(r[6]) for r in (forward, reverse, slow))
    held = bool(forward[2] > 1.0 and slow[2] > 0.5 and reverse[2] < 0.1 * forward[2]
                and max(r[4] for r in rows) < 15.0 and zero_ok and forward[5] > 0 > reverse[5])
    verdict = (f"{verdict_word(held)}. Rear axle's wrong-way excursion: forward 1 m/s {forward[2]:.1f} mm, 0.5 m/s "
               f"{slow[2]:.1f} mm, reverse {reverse[2]:.2f} mm. The zero fitted to the rear-axle response: "
               + ", ".join(f"{r[0]} {r[5]:+.2f} rad/s (v/L {r[6]:+.2f})" for r in rows)
               + f": right half-plane forward, left in reverse, scaling with v. The front axle follows the double "
               f"integral of -v^2 tan(delta)/L within {max(r[4] for r in rows):.1f} % (no zero). The bandwidth bound "
               f"this zero implies for a loop on the rear-axle point, w_c <~ v/2L = {forward[7]:.2f} rad/s at "
               f"{forward[1]:.1f} m/s, is derived from the measured zero, not run in closed loop: the trackers read "
               "the front axle.")
    return Finding(held, verdict, ["case", "v [m/s]", "rear wrong-way [mm]", "front y at end [mm]",
                                   "front vs double integrator [%]", "fitted zero [rad/s]", "v/L [rad/s]",
                                   "bound |z|/2 [rad/s]"], rows,
                   Plot("t after the steer step [s]", "lateral displacement [mm]", lines))


def analyse_reverse(runs: list[RunRecord]) -> Finding:
    names = ("max_lateral_error", "rms_lateral_error", "max_heading_error", "path_done")

    def name_of(run: RunRecord) -> str:
        return label(run, "tracker.gain_design")

    rows = metric_table(runs, name_of, names)
    by = {row[0]: row for row in rows}
    scheduled, fixed = by.get("scheduled"), by.get("fixed_forward")
    if not scheduled or not fixed or not isinstance(scheduled[1], float):
        return Finding(None, "the scheduled run is missing or failed", ["gain_design", *names], rows)
    fixed_bad = not isinstance(fixed[1], float) or fixed[1] > 3.0 * scheduled[1]
    held = scheduled[1] < 0.1 and fixed_bad
    shown = f"{fixed[1] * 1000:.0f} mm" if isinstance(fixed[1], float) else f"the run {fixed[1]}"
    verdict = f"Max e_y: re-solved reverse gains {scheduled[1] * 1000:.0f} mm, forward gains in reverse {shown}."
    return Finding(held, verdict, ["gain_design", *names], rows, tracking_plot(runs, name_of))


MULTIRATE_COLUMNS = ["case", "rate [Hz]", "bandwidth [Hz]", "rms steer current error [A]",
                     "rms drive current error [A]", "current-loop saturation [s]", "electrical energy [kJ]",
                     "max e_y [mm]", "status"]


def _multirate_row(run: RunRecord) -> Row:
    rate = float(run.settings.get("rates.steer_current", 10000))
    bandwidth = float(run.settings.get("steer_current.bandwidth", 0.0)) or min(rate / 10.0, 2000.0)
    energy = metric(run, "electrical_energy_steer_current") + metric(run, "electrical_energy_drive_current")
    status = run.status if run.status == "ok" else \
        f"{run.status}: {(run.error or '').splitlines()[-1][:90] if run.error else ''}"
    return [case_of(run), rate, bandwidth, metric(run, "current_error_rms_steer_current"),
            metric(run, "current_error_rms_drive_current"),
            metric(run, "saturation_time_steer_current") + metric(run, "saturation_time_drive_current"),
            energy / 1000.0, metric(run, "max_lateral_error", 1000.0), status]


def analyse_multirate(runs: list[RunRecord]) -> Finding:
    rows = [_multirate_row(run) for run in runs]
    by = {row[0]: row for row in rows}
    need = ("auto_10000", "auto_2000", "auto_500", "auto_250", "fixed100_1000", "fixed100_400", "fixed100_250",
            "loaded_250")
    if any(n not in by for n in need) or any(by[n][8] != "ok" for n in need if not n.startswith("fixed100_")):
        return Finding(None, "runs missing or failed: " + "; ".join(f"{r[0]} {r[8]}" for r in rows if r[8] != "ok"),
                       MULTIRATE_COLUMNS, rows)
    fast, slow = by["auto_10000"], by["auto_250"]
    degrades = slow[3] > 2.0 * fast[3] and slow[4] > 2.0 * fast[4]
    refused = [n for n in ("fixed100_400", "fixed100_250") if by[n][8] != "ok"]
    held = degrades and bool(refused) and by["fixed100_1000"][8] == "ok"
    survives = by["loaded_250"][4] > 2.0 * fast[4]
    tracking = slow[7] / fast[7]
    verdict = (f"{verdict_word(held)}. RMS current error steer / drive: 10 kHz {fast[3]:.2f} / {fast[4]:.2f} A, 2 kHz "
               f"{by['auto_2000'][3]:.2f} / {by['auto_2000'][4]:.2f} A, 500 Hz {by['auto_500'][3]:.2f} / "
               f"{by['auto_500'][4]:.2f} A, 250 Hz {slow[3]:.2f} / {slow[4]:.2f} A; saturation {fast[5]:.2f} s -> "
               f"{slow[5]:.2f} s; energy {fast[6]:.1f} -> {slow[6]:.1f} kJ. A fixed 100 Hz bandwidth: 1 kHz "
               f"{by['fixed100_1000'][8]}, 400 Hz {by['fixed100_400'][8]}, 250 Hz {by['fixed100_250'][8]}. The path error "
               f"barely sees it: max e_y x{tracking:.2f} from 10 kHz to 250 Hz, so a study judged on e_y alone would "
               f"call the claim contradicted. With 1500 kg at 250 Hz the drive current error is "
               f"{by['loaded_250'][4]:.2f} A (the verdict {'survives' if survives else 'does NOT survive'}).")
    auto = sorted((r for r in rows if r[0].startswith("auto_")), key=lambda r: r[1])
    rates = [r[1] for r in auto]
    plot = Plot("current-loop rate [Hz] (bandwidth f_s/10)", lines=[
        Line(rates, [r[3] for r in auto], "steer current error rms [A]", "o-"),
        Line(rates, [r[4] for r in auto], "drive current error rms [A]", "s-"),
        Line(rates, [max(r[7], 1e-3) for r in auto], "max e_y [mm]", "^--")], xscale="log", yscale="log")
    return Finding(held, verdict, MULTIRATE_COLUMNS, rows, plot)


def analyse_fork_alignment(runs: list[RunRecord]) -> Finding:
    from forklift_cosim.plant.params import PlantParams

    params = PlantParams()
    pivot_to_tip = abs(params.fork_heel_x) + params.fork_length  # m, from the front axle, the point on the path
    rows: list[Row] = []
    lateral = {}  # lateral[(group, degrees)] = fork-tip lateral error [m]
    for run in runs:
        group, shown = run.id.rsplit("-", 1)[-1].removesuffix("deg").split("_")
        degrees = float(shown)
        value = run.metrics.get("fork_tip_lateral_error", math.nan) if run.status == "ok" else math.nan
        lateral[(group, degrees)] = value
        rows.append([group, degrees, value * 1000.0, params.fork_length * math.sin(math.radians(degrees)) * 1000.0,
                     pivot_to_tip * math.sin(math.radians(degrees)) * 1000.0,
                     run.metrics.get("fork_tip_in_pocket", run.status)])
    rows.sort()

    def displacement(group: str) -> dict[float, float]:
        return {d: abs(v - lateral[(group, 0.0)]) for (g, d), v in lateral.items() if g == group and d}

    if any(math.isnan(v) for v in lateral.values()) or ("parked", 0.0) not in lateral or ("loop", 0.0) not in lateral:
        return Finding(None, "runs missing or failed", [], rows)
    parked, loop = displacement("parked"), displacement("loop")
    article = {d: params.fork_length * math.sin(math.radians(d)) for d in parked}
    lever = float(np.mean([parked[d] / math.sin(math.radians(d)) for d in parked]))
    # Judged against the prediction from this truck's geometry: the tip moves pivot_to_tip x sin (within
    # 10 %), linear in sin with one lever. The article's 1.2 m x sin is reported, not judged: it leaves out
    # the front axle to fork heel, so it is (0.35 + 1.2) / 1.2 = 1.29 x low by construction.
    predicted = {d: pivot_to_tip * math.sin(math.radians(d)) for d in parked}
    low = float(np.mean([parked[d] / article[d] - 1.0 for d in parked])) * 100.0  # % the article is low by
    linear = all(abs(parked[d] / math.sin(math.radians(d)) - lever) <= 0.1 * lever for d in parked)
    held = linear and all(abs(parked[d] - predicted[d]) <= 0.10 * predicted[d] for d in parked)
    verdict = (f"{verdict_word(held)}. Parked at the pallet, tip displacement: " + ", ".join(
        f"{d:g} deg {parked[d] * 1000:.0f} mm (geometry {predicted[d] * 1000:.0f} mm, article "
        f"{article[d] * 1000:.0f} mm)" for d in sorted(parked))
        + f": the article's figure is {low:.0f} % low for this geometry (the tip moves {1 + low / 100:.2f} x as far as "
        "1.2 m x sin says). The mechanism holds "
        f"({'linear in sin, one lever' if linear else 'NOT linear in sin'}): the lever is {lever:.2f} m, the front "
        f"axle (the point on the path) to the tip ({pivot_to_tip:.2f} m), not the fork alone (1.2 m). With the loop "
        "closed (perturbation), a yaw-sensor offset moves the tip " + ", ".join(
            f"{loop[d] * 1000:.0f} mm ({d:g} deg)" for d in sorted(loop)) + ". Tip in the pocket: "
        + ", ".join(f"{row[0]} {row[1]:g} deg {row[5]}" for row in rows) + ".")
    lines = []
    for group, style in (("parked", "o-"), ("loop", "^-")):
        data = {0.0: 0.0, **displacement(group)}
        lines.append(Line(sorted(data), [data[d] * 1000 for d in sorted(data)], f"measured, {group}", style))
    degrees_axis = [0.0, 1.0, 2.0]
    lines.append(Line(degrees_axis, [params.fork_length * math.sin(math.radians(d)) * 1000 for d in degrees_axis],
                      "article: 1.2 m x sin", "s--"))
    plot = Plot("heading error (parked) or yaw offset (loop) [deg]", "fork-tip lateral displacement [mm]", lines)
    return Finding(held, verdict, ["case", "heading offset [deg]", "tip lateral error [mm]", "1.2 sin [mm]",
                                   f"{pivot_to_tip:.2f} sin [mm]", "tip in pocket"], rows, plot)


def analyse_layer_separation(runs: list[RunRecord]) -> Finding:
    if failed := not_judged(runs):
        return failed
    need = ("nominal", "current_3", "current_1", "current_0.3", "steer_0.3", "steer_0.1")
    by, missing = cases(runs, need)
    if missing:
        return missing
    lag = {n: steer_lag(by[n]) for n in need}
    steer_bw = {n: 1.0 / (2.0 * math.pi * lag[n]) for n in need}
    f_tracker = tracker_bandwidth(1.5)
    rows: list[Row] = []
    for n in need:
        # the auto bandwidth at the run's rate (controllers/current_loop.auto_bandwidth), as _multirate_row
        rate = float(by[n].settings.get("rates.steer_current", 10000))
        current_hz = float(by[n].settings.get("steer_current.bandwidth", 0.0)) or min(rate / 10.0, 2000.0)
        # the current loop against the steer loop as designed (the nominal run's), the steer loop as it ran
        rows.append([n, current_hz, steer_bw[n], current_hz / steer_bw["nominal"], steer_bw[n] / f_tracker,
                     lag[n] * 1000.0, metric(by[n], "max_lateral_error", 1000.0),
                     metric(by[n], "rms_lateral_error", 1000.0)])
    row = {r[0]: r for r in rows}
    base = row["nominal"]

    def interacts(r: Row) -> bool:  # the inner loop's lag shows in the outer loop's task
        return bool(r[6] > 1.5 * base[6] + 1.0)

    current = [row[n] for n in ("current_3", "current_1", "current_0.3")]
    steer = [row[n] for n in ("steer_0.3", "steer_0.1")]
    onset_current = next((r[3] for r in current if interacts(r)), None)
    onset_steer = next((r[4] for r in steer if interacts(r)), None)
    # held: the current layer is clean at a ratio >= 4 and interacts below it, and the nominal tracker
    # layer is separated (ratio >= 2) with the interaction appearing as the steer loop slows
    clean_fast = all(not interacts(r) for r in current if r[3] >= 4.0)
    held = clean_fast and onset_current is not None and onset_current < 4.0 and base[4] >= 2.0 \
        and onset_steer is not None

    def show(v: float | None) -> str:
        return "none in the sweep" if v is None else f"ratio {v:.1f}"

    verdict = (f"{verdict_word(held)}. Nominal: current loop {base[1]:.0f} Hz, steer loop {base[2]:.2f} Hz "
               f"(lag {base[5]:.0f} ms, "
               f"fitted while driving), tracker {f_tracker:.2f} Hz (two-state DARE at 1.5 m/s): ratios "
               f"{base[3]:.0f} and {base[4]:.1f}, max e_y {base[6]:.1f} mm. Current/steer ratio " + ", ".join(
                   f"{r[3]:.1f}: max e_y {r[6]:.1f} mm (steer lag {r[5]:.0f} ms)" for r in current)
               + f"; interaction from {show(onset_current)}. Steer/tracker ratio " + ", ".join(
                   f"{r[4]:.2f}: max e_y {r[6]:.0f} mm" for r in steer)
               + f"; interaction from {show(onset_steer)}."
               + (f" The tracker layer is not separated from the steer loop (ratio {base[4]:.1f}) and still tracks "
                  f"{base[6]:.1f} mm: its design model includes a 150 ms steer lag, so it need not treat the steer "
                  "loop as ideal; slowing the steer loop makes that model wrong." if base[4] < 2.0 else ""))
    lines = [Line(tracker["t"], tracker["lateral_error"] * 1000.0, n)
             for n, tracker in ((n, by[n].signals("tracker")) for n in need)]
    return Finding(held, verdict, ["case", "current loop [Hz]", "steer loop [Hz]", "current / steer",
                                   "steer / tracker", "steer lag [ms]", "max e_y [mm]", "rms e_y [mm]"], rows,
                   Plot("t [s]", "e_y [mm]", lines, yscale="symlog", linthresh=1.0))
