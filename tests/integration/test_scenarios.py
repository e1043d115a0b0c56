"""Scenario events on the full cascade through FMI: payload and slope changes, fork steps and faults.

The electrical layer (plant and current loops) runs at 2 kHz instead of 10 kHz: what these tests see is
mechanical and tracker-level, which the current-loop rate does not change (study c11). Measured at 2 against
10 kHz, at a fifth of the steps: slope current +89.3 A both, friction current ratio 3.85 against 3.84,
settled |e_y| 7.5 against 7.6 mm, uncapped swing 0.97 against 0.98 m, fork peak 0.8016 m both."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.simulators import FmiSimulator
from forklift_cosim.orchestration.forklift.reference import InProcessSimulator
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.engine.system import NS_PER_S, EventSpec


class Signals(Observer):
    """The named components' outputs every 10 ms, as numpy arrays."""

    def __init__(self, *names):
        self.names = names

    def subscriptions(self, run):
        self.components = {i: c for i, c in enumerate(run.components) if c.name in self.names}
        self.rows = {c.name: [] for c in self.components.values()}
        return {i: max(1, round(1e7 / c.period_ns)) for i, c in self.components.items()}

    def on_step(self, component, t_ns, inputs, outputs):
        self.rows[self.components[component].name].append([t_ns * 1e-9, *outputs])

    def series(self, component, name):
        info = next(c for c in self.components.values() if c.name == component)
        data = np.array(self.rows[component], dtype=object)  # String outputs too
        return data[:, 0].astype(float), data[:, 1 + info.output_names.index(name)].astype(float)


ELECTRICAL = ("plant", "steer_current", "drive_current")
ELECTRICAL_PERIOD_NS = 500_000  # 2 kHz


def forklift(stop, assignments):
    """The built-in forklift system with the electrical layer at 2 kHz."""
    system = prepare_system("forklift", stop_time=stop, assignments=assignments)
    components = tuple(replace(c, period_ns=ELECTRICAL_PERIOD_NS) if c.name in ELECTRICAL else c
                       for c in system.components)
    assert sum(c.name in ELECTRICAL for c in components) == len(ELECTRICAL)
    return replace(system, components=components)


def run_with(events, stop=6.0, path="straight"):
    system = forklift(stop, [f"tracker.path={path}"])
    system = replace(system, events=tuple(EventSpec(int(t * NS_PER_S), action, target.split(".")[0],
                                                    target.split(".")[1], value, int(duration * NS_PER_S), "test")
                                          for t, action, target, value, duration in events))
    signals = Signals("plant", "fork", "steer_pid")
    return system, signals


def execute(system, signals, fmu_dir):
    Execution(system, fmu_dir=fmu_dir).run(observers=[signals])
    return signals


def test_payload_slope_and_fork_steps_reach_the_plant_at_their_times(fmu_dir):
    base = [(1.0, "override", "plant.payload_mass", 1500.0, 0.0), (0.5, "override", "fork.height_ref", 0.6, 0.0)]
    flat = execute(*run_with(base), fmu_dir)
    slope = execute(*run_with(base + [(1.5, "override", "plant.slope", 0.03, 0.0)]), fmu_dir)
    t, payload = slope.series("plant", "payload_measured")
    assert payload[t < 0.99].max() == 0.0 and payload[t > 1.01].min() == 1500.0
    t, height = slope.series("plant", "fork_height")
    assert abs(height[t < 0.5][-1] - 0.1) < 0.01 and abs(height[-1] - 0.6) < 0.01
    t, on_slope = slope.series("plant", "drive_current")
    _, on_flat = flat.series("plant", "drive_current")
    assert np.array_equal(on_slope[t < 1.5], on_flat[t < 1.5])  # identical until the slope event
    # climbing 3 % with 3.5 t takes m g sin(a) r / (k_t G) = 3500*9.81*0.03*0.25/(0.15*20) = 86 A more
    extra = on_slope[t > 5.0].mean() - on_flat[t > 5.0].mean()
    assert 75.0 < extra < 95.0


def test_stuck_fork_winds_the_loop_up_and_it_recovers_after_release(fmu_dir):
    system, signals = run_with([
        (0.2, "override", "plant.fork_stuck", True, 0.0),
        (0.3, "override", "fork.height_ref", 0.8, 0.0),
        (2.0, "override", "plant.fork_stuck", False, 0.0),
    ], stop=4.0)  # released at 2 s, the fork is at 0.8 m by 3.5 s and past its overshoot (measured: 0.8016 m)
    execute(system, signals, fmu_dir)
    t, height = signals.series("plant", "fork_height")
    assert np.ptp(height[(t > 0.2) & (t < 2.0)]) < 1e-3  # jammed: the mast does not move
    t, valve = signals.series("fork", "valve_cmd")
    assert valve[(t > 1.0) & (t < 2.0)].min() > 0.99  # the loop is saturated while jammed
    t, height = signals.series("plant", "fork_height")
    assert abs(height[-1] - 0.8) < 0.01  # released, it gets there
    assert height.max() < 0.8 + 0.03  # and anti-windup keeps the overshoot small


def test_steer_friction_ramp_needs_more_steer_current(fmu_dir):
    results = []
    for scale in (1.0, 4.0):  # the s_curve's first bend starts at about 2.5 s (measured ratio over 2-4 s: 3.8)
        system, signals = run_with([(0.5, "ramp", "plant.steer_friction_scale", scale, 1.0)], stop=4.0,
                                   path="s_curve")
        execute(system, signals, fmu_dir)
        t, current = signals.series("plant", "steer_current")
        results.append(np.abs(current[t > 2.0]).mean())
    assert results[1] > 1.5 * results[0]


def in_process_tracker(name, path):
    """Execution's simulator_factory: the tracker's Python class in this interpreter (the class its Python FMU
    wraps; test_cosim's monolithic reference holds them equal), the other components through FMI."""
    return InProcessSimulator.factory(name, path) if name == "tracker" else FmiSimulator(name, path)


def test_starting_off_the_path_converges_and_without_the_e_y_cap_the_steer_sticks_at_lock(fmu_dir):
    """0.3 m off (issue 25), the default PathLQR (dynamic design, the steer axis in it) converges, also with a
    command rate ten times the axis' slew; without the cap on e_y's share the steer sits at full lock and
    the error stays (measured 6.7 mm, 2.8 mm; 0.19 m with the steer at 1.2 rad in every 2 s window)."""
    settled = {}
    for name, settings in (("default", []), ("uncapped", ["tracker.steer_share_max=0"]),
                           ("too_fast", ["tracker.steer_rate_max=30"])):
        system = forklift(8.0, ["tracker.path=straight", "plant.y0=0.3", *settings])
        signals = Signals("tracker")
        # The native PathLQR's schedules are designed at build time for the default rate: the Python law designs
        # for any. In-process, not its Python FMU: the same outputs (measured), 0.3 s of CPU instead of 1.5-2.7.
        factory = in_process_tracker if name == "too_fast" else FmiSimulator
        Execution(system, fmu_dir=fmu_dir, simulator_factory=factory).run(observers=[signals])
        t, e_y = signals.series("tracker", "lateral_error")
        settled[name] = np.abs(e_y[t > 6.0]).max()
    assert settled["default"] < 0.02, settled
    assert settled["too_fast"] < 0.02, settled
    assert settled["uncapped"] > 0.1, settled
