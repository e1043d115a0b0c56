"""What every study analysis shares: the finding it returns, the data of its figure, and the
helpers of the analyses (the runs of a claim by case, their metrics, fits to the traces).

An analysis (analyses_loops.py, analyses_trackers.py) is a function of a claim's runs (results.
RunRecord) that returns a Finding: whether the claim held, the verdict with its numbers, a table,
and the figure as data (Plot). It draws nothing and writes nothing: figures.py draws a Plot,
studies.py writes the page (as python-control keeps timeresp's data apart from timeplot's drawing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from forklift_cosim.orchestration.campaign.judged import rank_runs, task_failure
from forklift_cosim.orchestration.campaign.results import RunRecord

Row = list[Any]  # a table row: the case, then numbers or words
Values = Sequence[float] | np.ndarray


# --- a figure as data ------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Line:
    """A curve: x against y in matplotlib's format string (e.g. "o-", "--", ":")."""

    x: Values
    y: Values
    label: str | None = None
    style: str = "-"
    color: str | None = None
    width: float | None = None


@dataclass(frozen=True, eq=False)
class Bars:
    x: Values
    height: Values
    width: float = 0.8
    label: str | None = None


@dataclass(frozen=True, eq=False)
class Histogram:
    values: Values
    bins: int = 40
    label: str | None = None


@dataclass(frozen=True)
class Mark:
    """A vertical band (at = (start, end)), a vertical line (at = (x,)) or a horizontal line (level)."""

    label: str
    at: tuple[float, ...] = ()
    level: float | None = None
    color: str = "grey"
    style: str = ":"


@dataclass(frozen=True, eq=False)
class Plot:
    """One axis of curves, bars or histograms, with its labels and scales."""

    xlabel: str
    ylabel: str = ""
    lines: Sequence[Line] = ()
    bars: Sequence[Bars] = ()
    histograms: Sequence[Histogram] = ()
    marks: Sequence[Mark] = ()
    xscale: str = "linear"
    yscale: str = "linear"  # "symlog" uses linthresh
    linthresh: float = 1.0
    ylim: tuple[float, float] | None = None
    equal_aspect: bool = False
    xticks: tuple[Values, Sequence[str]] | None = None  # (positions, labels)


@dataclass
class Finding:
    """What a claim's analysis found: whether the claim held, the verdict, a table, the figure's data."""

    held: bool | None  # None: could not be judged (a run failed)
    verdict: str  # what was measured and the verdict (held / contradicted / inconclusive) with its numbers
    columns: list[str]
    rows: list[Row]
    plot: Plot | None = None  # the figure's data (figures.py draws it)


Analysis = Callable[[list[RunRecord]], Finding]


# --- the runs of a claim -----------------------------------------------------------------------------

def label(run: RunRecord, key: str) -> str:
    return str(run.settings.get(key, run.id))


def not_judged(runs: list[RunRecord]) -> Finding | None:
    """The inconclusive finding of a claim with no run or a failed one; None when every run is ok."""
    bad = [r for r in runs if r.status != "ok"]
    if not runs:
        return Finding(None, "no run of this claim in the campaign output", [], [])
    if bad:
        return Finding(None, "not judged: " + "; ".join(f"{r.id} {r.status}: {(r.error or '').partition(chr(10))[0]}"
                                                        for r in bad), [], [])
    return None


def case_of(run: RunRecord) -> str:
    """The list case of a run (its id after the scenario), e.g. 'pid_riccati' or 'slope-tracker.use_integral=True'."""
    return run.id.split("-", 1)[1] if "-" in run.id else run.id


def cases(runs: list[RunRecord], need: Sequence[str]) -> tuple[dict[str, RunRecord], Finding | None]:
    """The runs by their list case, and the inconclusive finding naming the needed cases that are
    missing (None when every one is there)."""
    by = {case_of(r): r for r in runs}
    missing = [n for n in need if n not in by]
    return by, Finding(None, "runs missing: " + ", ".join(missing), [], []) if missing else None


def task_of(run: RunRecord) -> str | None:
    """Why the run failed its task (report.task_failure), None when it did it."""
    return task_failure(run.status, run.metrics)


def ranked(runs: Sequence[RunRecord], metric_name: str) -> list[tuple[RunRecord, str | None]]:
    """The runs best first by a metric, every run that failed its task after those that did (report.rank_runs)."""
    by_id = {r.id: r for r in runs}
    rows = [{"id": r.id, "status": r.status, "metrics": r.metrics} for r in runs]
    return [(by_id[row["id"]], why) for row, why in rank_runs(rows, metric_name)]


def metric(run: RunRecord | None, name: str, scale: float = 1.0) -> float:
    """A run's metric times scale; NaN for a run that failed or lacks it."""
    if run is None or run.status != "ok":
        return math.nan
    value = run.metrics.get(name, math.nan)
    return float(value) * scale if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan


def metric_table(runs: list[RunRecord], name_of: Callable[[RunRecord], str], names: Sequence[str]) -> list[Row]:
    return [[name_of(run), *(run.metrics.get(name, math.nan) if run.status == "ok" else run.status
                             for name in names)] for run in runs]


def max_error(run: RunRecord) -> float:
    """max |e_y| [m] of a run; inf for a run that failed (a diverged loop ends in a NaN or a limit)."""
    value = run.metrics.get("max_lateral_error", math.inf) if run.status == "ok" else math.inf
    return float(value)


def verdict_word(held: bool | None) -> str:
    return {True: "held", False: "contradicted", None: "inconclusive"}[held]


def tracking_plot(runs: list[RunRecord], name_of: Callable[[RunRecord], str]) -> Plot:
    """e_y over time of each run that finished."""
    return Plot("t [s]", "e_y [mm]", [Line(tracker["t"], tracker["lateral_error"] * 1000.0, name)
                                      for name, tracker in ((name_of(r), r.signals("tracker"))
                                                            for r in runs if r.status == "ok")])


# --- numbers from traces -------------------------------------------------------------------------------

def settle_time(t: np.ndarray, value: np.ndarray, target: float, band: float, after: float) -> float:
    """First time >= after [s] from which |value - target| stays within band; inf if never."""
    outside = np.nonzero((t >= after) & (np.abs(value - target) > band))[0]
    if len(outside) == 0:
        return after
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < len(t) else math.inf


def double_integral(t: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """y(t) = integral of integral of rate, both from t[0], trapezoidal."""
    first = np.concatenate([[0.0], np.cumsum(np.diff(t) * (rate[1:] + rate[:-1]) / 2.0)])
    return np.concatenate([[0.0], np.cumsum(np.diff(t) * (first[1:] + first[:-1]) / 2.0)])


def steer_jitter(tracker: dict[str, np.ndarray]) -> float:
    """RMS of the steer command's change per tracker period [rad]: how much it snakes."""
    return float(np.sqrt(np.mean(np.diff(tracker["steer_ref"]) ** 2)))


def rear_axle_zero(plant: dict[str, np.ndarray], after: float) -> tuple[float, float, float]:
    """Fit y_R = a * int(v tan d) + b * int int(-v^2 tan d) to the rear-axle response after the step
    (transfer v (c L s - v)/(L s^2): a = c, b = 1/L); returns (zero [rad/s] = v b / a, a, b)."""
    keep = plant["t"] >= after
    t = plant["t"][keep] - after
    v, tan_d = plant["v"][keep], np.tan(plant["steer_angle"][keep])
    rear = plant["rear_axle_y"][keep] - plant["rear_axle_y"][keep][0]
    first = np.concatenate([[0.0], np.cumsum(np.diff(t) * ((v * tan_d)[1:] + (v * tan_d)[:-1]) / 2.0)])
    second = double_integral(t, -v * v * tan_d)
    (a, b), *_ = np.linalg.lstsq(np.column_stack([first, second]), rear, rcond=None)
    return float(np.mean(v) * b / a), float(a), float(b)


def fit_lag(t_ref: np.ndarray, ref: np.ndarray, t: np.ndarray, y: np.ndarray) -> float:
    """tau [s] minimising |y' - (ref - y)/tau|^2 (ref sampled at t_ref, held between samples)."""
    index = np.clip(np.searchsorted(t_ref, t, side="right") - 1, 0, len(t_ref) - 1)
    error = ref[index] - y
    rate = np.gradient(y, t)
    return float(np.dot(error, error) / max(np.dot(error, rate), 1e-12))


def steer_lag(run: RunRecord) -> float:
    """The first-order lag tau [s] from the tracker's steer_ref to the plant's steer angle, fitted by least
    squares to d(angle)/dt = (ref - angle)/tau over the run (the steer loop as the tracker sees it)."""
    tracker, plant = run.signals("tracker"), run.signals("plant")
    return fit_lag(tracker["t"], tracker["steer_ref"], plant["t"], plant["steer_angle"])


def tracker_bandwidth(speed: float, sample_time: float = 0.02) -> float:
    """Natural frequency [Hz] of the two-state [e_y, e_theta] DARE loop (Bryson 0.05 m, 0.2 rad, 1.2 rad)
    at speed [m/s]: the tracker layer's bandwidth, to set against the steer loop's."""
    from forklift_cosim.controllers.lqr import bryson, dlqr
    from forklift_cosim.plant.params import PlantParams

    wheelbase = PlantParams().wheelbase
    A = np.array([[0.0, speed], [0.0, 0.0]])
    B = np.array([[0.0], [-speed / wheelbase]])
    Ad, Bd = np.eye(2) + A * sample_time, (sample_time * np.eye(2) + sample_time ** 2 * A / 2.0) @ B
    _, _, poles = dlqr(Ad, Bd, bryson([0.05, 0.2]), bryson([1.2]))
    return float(np.max(np.abs(np.log(poles.astype(complex))))) / sample_time / (2.0 * math.pi)


def command_difference(a: RunRecord, b: RunRecord) -> float:
    """RMS of the difference of two runs' steer commands over the RMS of the first's command
    (relative: 0 = the same command)."""
    ta, tb = a.signals("tracker"), b.signals("tracker")
    n = min(len(ta["steer_ref"]), len(tb["steer_ref"]))
    ua, ub = ta["steer_ref"][:n], tb["steer_ref"][:n]
    return float(np.sqrt(np.mean((ua - ub) ** 2)) / max(np.sqrt(np.mean(ua ** 2)), 1e-9))
