"""Cost of one PathMPPITracker.step() (controllers/mppi/), as JSON.

- default: K = 1000 rollouts x T = 56 steps, float32, the inputs of a closed-loop run on s_curve
  (rear-steer kinematics, steer lag 0.15 s, speed lag 0.3 s, 50 Hz) replayed; every call timed,
  in ROUNDS rounds taken in turn with the other configurations; the least disturbed round counts.
- scaling: the same replay with K in (250, 500, 1000, 2000) at T = 56, and T in (28, 56, 112) at K = 1000.
- float64: the default case with the law's arrays in float64 (FLOAT patched in every module of controllers/mppi and controllers/obstacles).
- obstacle: the straight path with a 1 m box on it, the closed loop run live (the truck goes around).
- breakdown: median time of each part of one iteration at the default size.

Figures in milliseconds; load_average is the machine's 1-minute load when the benchmark started
(the machine is shared: a load above the core count inflates every figure).

    .venv/bin/python benchmarks/mppi.py
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import time

import numpy as np

from forklift_cosim.controllers import mppi, obstacles
from forklift_cosim.controllers.mppi import PathMPPISettings, PathMPPITracker, critics, model, optimizer

PERIOD = 0.02  # s, 50 Hz
REPLAY = 200  # calls timed per configuration and round
ROUNDS = 3
WARM_UP = 20
BOX = [[9.0, -0.5], [10.0, -0.5], [10.0, 0.5], [9.0, 0.5]]


def _closed_loop(tracker: PathMPPITracker, duration: float, timings: list | None = None) -> list[tuple]:
    """Tracker inputs along a closed-loop run (timing each step into `timings` if given)."""
    x, y, yaw = tracker.path.pose_at(0.0)
    v = delta = 0.0
    L = tracker.wheelbase
    inputs = []
    for _ in range(int(duration / PERIOD)):
        args = (x, y, yaw, v, delta, 0.0, PERIOD)
        t0 = time.perf_counter_ns()
        out = tracker.step(*args)
        if timings is not None:
            timings.append((time.perf_counter_ns() - t0) / 1e6)
        inputs.append(args)
        if out.done:
            break
        for _ in range(4):
            h = PERIOD / 4
            x += h * v * math.cos(yaw)
            y += h * v * math.sin(yaw)
            yaw -= h * v * math.tan(delta) / L
            delta += h * (out.steer_ref - delta) / 0.15
            v += h * (out.speed_ref - v) / 0.3
    return inputs


def _summary(times_ms: list[float]) -> dict:
    ordered = sorted(times_ms)
    return {"calls": len(ordered), "median_ms": round(statistics.median(ordered), 3),
            "p90_ms": round(ordered[int(0.90 * (len(ordered) - 1))], 3),
            "p99_ms": round(ordered[int(0.99 * (len(ordered) - 1))], 3),
            "max_ms": round(ordered[-1], 3)}


def _replay_all(configs: dict[str, PathMPPISettings], inputs: list[tuple]) -> dict:
    """Per configuration, the timing summary of its least disturbed round (lowest median) of
    ROUNDS replays of the inputs; rounds go round the configurations, so a burst of load from
    elsewhere on the machine spoils one round of one configuration, not a whole figure."""
    trackers = {name: PathMPPITracker(settings) for name, settings in configs.items()}
    rounds: dict[str, list[list[float]]] = {name: [] for name in configs}
    for _ in range(ROUNDS):
        for name, tracker in trackers.items():
            tracker.reset()
            for args in inputs[:WARM_UP]:  # caches, first-step initialisation
                tracker.step(*args)
            times = []
            for args in inputs[WARM_UP:WARM_UP + REPLAY]:
                t0 = time.perf_counter_ns()
                tracker.step(*args)
                times.append((time.perf_counter_ns() - t0) / 1e6)
            rounds[name].append(times)
    return {name: _summary(min(times, key=statistics.median)) for name, times in rounds.items()}


def _median_ms(call, repeats: int = 60) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        call()
        times.append((time.perf_counter_ns() - t0) / 1e6)
    return round(statistics.median(times), 3)


def _breakdown(inputs: list[tuple]) -> dict:
    """Median time of the parts of one iteration, on the state the replay reaches after 200 steps."""
    tracker = PathMPPITracker(PathMPPISettings(path="s_curve"))
    for args in inputs[:200]:
        tracker.step(*args)
    x, y, yaw, v, steer_angle, _, dt = inputs[200]
    st = tracker.settings
    rng = np.random.default_rng(0)
    nominal = tracker.get_state()["sequence"].T[:, :, None].astype(mppi.FLOAT)
    last_speed, last_steer = tracker._sent[-1][1], tracker._sent[-1][3]
    proj = tracker.path.project(x, y, tracker._hint)
    context = tracker._context(tracker.segments[proj.segment], (x, y, yaw), proj)

    def noised():
        controls = rng.standard_normal((st.time_steps, 2, st.batch_size), dtype=mppi.FLOAT)
        controls *= tracker._std
        controls += nominal
        return controls

    controls = noised()
    references = tracker.model.bound(controls, last_speed, last_steer, dt)
    rollouts = tracker.model.rollout((x, y, yaw), v, steer_angle, controls, references, proj.direction)
    parts = {
        "context": _median_ms(lambda: tracker._context(tracker.segments[proj.segment], (x, y, yaw), proj)),
        "noise": _median_ms(noised),
        "bound": _median_ms(lambda: tracker.model.bound(noised(), last_speed, last_steer, dt)) - _median_ms(noised),
        "rollout": _median_ms(lambda: tracker.model.rollout((x, y, yaw), v, steer_angle, controls, references,
                                                            proj.direction)),
    }
    parts["path_match"] = _median_ms(lambda: mppi.CriticContext.path_match(context, rollouts._replace()))
    context.path_match(rollouts)  # cached from here on: the critics' own share
    for critic in tracker.critics:
        parts[f"critic_{critic.name}"] = _median_ms(lambda critic=critic: critic.cost(rollouts, context))
    parts["control_cost"] = _median_ms(
        lambda: (tracker._gamma_over_variance * ((controls - nominal) * nominal).sum(axis=0)).sum(axis=0))
    costs = rng.uniform(0.0, 5.0, st.batch_size)
    parts["softmax_and_average"] = _median_ms(
        lambda: (controls @ mppi.softmax_weights(costs, st.temperature).astype(mppi.FLOAT)).T.astype(float))
    history = tracker._history(v)
    parts["smooth_and_constrain"] = _median_ms(
        lambda: tracker._constrain(mppi.savitzky_golay(tracker._sequence, history), last_speed, last_steer, dt))
    parts["step_total"] = _median_ms(lambda: tracker.step(x, y, yaw, v, steer_angle, 0.0, dt))
    return {name: round(value, 3) for name, value in parts.items()}


def _set_float(dtype: type) -> None:
    """The law's array precision: FLOAT of each module that computes with it."""
    for module in (obstacles, model, critics, optimizer, mppi):
        module.FLOAT = dtype


def main() -> None:
    results = {"python": platform.python_version(), "numpy": np.__version__, "cpus": os.cpu_count(),
               "load_average": round(os.getloadavg()[0], 2), "control_period_s": PERIOD}
    inputs = _closed_loop(PathMPPITracker(PathMPPISettings(path="s_curve")), 25.0)
    configs = {f"K{k}_T56": PathMPPISettings(path="s_curve", batch_size=k) for k in (250, 500, 1000, 2000)}
    configs.update({f"K1000_T{t}": PathMPPISettings(path="s_curve", time_steps=t) for t in (28, 112)})
    replays = _replay_all(configs, inputs)
    _set_float(np.float64)
    try:
        replays["K1000_T56_float64"] = _replay_all({"float64": PathMPPISettings(path="s_curve")}, inputs)["float64"]
    finally:
        _set_float(np.float32)
    results["default_K1000_T56_float32"] = replays["K1000_T56"]
    results["scaling_K_at_T56"] = {k: replays[f"K{k}_T56"] for k in ("250", "500", "1000", "2000")}
    results["scaling_T_at_K1000"] = {t: replays[f"K1000_T{t}"] for t in ("28", "56", "112")}
    results["default_K1000_T56_float64"] = replays["K1000_T56_float64"]
    timings: list[float] = []
    tracker = PathMPPITracker(PathMPPISettings(path="straight", obstacles=json.dumps([BOX])))
    _closed_loop(tracker, 40.0, timings)
    results["obstacle_closed_loop_K1000_T56"] = _summary(timings[20:])
    results["breakdown_K1000_T56_ms"] = _breakdown(inputs)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
