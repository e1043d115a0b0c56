"""The compiled master loop (engine/compiled.py, fastloop.c) against the Python loop: the same runs
give the same steps, bit for bit and type for type, to observers of every step of every component;
the same failures at the same tick with the same message; and the same calls to the FMUs (the
Numbers test FMU counts the sets of its held Integer and Boolean inputs)."""

from __future__ import annotations

import textwrap
from dataclasses import replace

import pytest

from forklift_cosim.orchestration.engine import compiled
from forklift_cosim.orchestration.engine.errors import BadInput, CosimError
from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.system import NS_PER_S, EventSpec, load_toml_system
from forklift_cosim.orchestration.forklift.app import prepare_system

pytestmark = pytest.mark.skipif(compiled.available() is not None, reason=f"no compiled loop: {compiled.available()}")


class Tap(Observer):
    """Every `every`-th step of every component and every event, as reprs (so True and 1.0 differ)."""

    def __init__(self, every: int = 1):
        self.every = every
        self.steps: list[tuple] = []
        self.events: list[tuple] = []
        self.status = None

    def subscriptions(self, run):
        return {k: self.every for k in range(len(run.components))}

    def on_step(self, component, t_ns, inputs, outputs):
        self.steps.append((component, t_ns, repr(list(inputs)), repr(list(outputs))))

    def on_event(self, t_ns, level, source, message):
        self.events.append((t_ns, level, source, message))

    def finish(self, status):
        self.status = status


def run_both(monkeypatch, make_execution, **run_options):
    """Run the system with each loop; returns {loop: (taps, error text, execution)}."""
    seen = {}
    for loop in ("python", "compiled"):
        monkeypatch.setenv(compiled.MODE_VARIABLE, loop)
        execution = make_execution()
        taps = (Tap(1), Tap(7))
        error = None
        try:
            execution.run(observers=taps, **run_options)
        except CosimError as failure:
            error = f"{type(failure).__name__}: {failure}"
        assert execution.master.loop == loop
        seen[loop] = (taps, error, execution)
    return seen


def assert_same(seen) -> None:
    (python_taps, python_error, _), (compiled_taps, compiled_error, _) = seen["python"], seen["compiled"]
    for python_tap, compiled_tap in zip(python_taps, compiled_taps):
        assert len(compiled_tap.steps) == len(python_tap.steps)
        assert compiled_tap.steps == python_tap.steps
        assert compiled_tap.events == python_tap.events
        assert compiled_tap.status == python_tap.status
    assert compiled_error == python_error


ELECTRICAL = ("plant", "steer_current", "drive_current")


def cascade(events=(), algorithm="gauss-seidel"):
    """The forklift cascade, electrical layer at 2 kHz, with scenario events."""
    system = prepare_system("forklift", stop_time=0.5, assignments=["tracker.path=s_curve"])
    system = replace(system, algorithm=algorithm, components=tuple(
        replace(c, period_ns=500_000) if c.name in ELECTRICAL else c for c in system.components))
    return replace(system, events=tuple(
        EventSpec(int(t * NS_PER_S), action, target.split(".")[0], target.split(".")[1], value,
                  int(duration * NS_PER_S), "test") for t, action, target, value, duration in events))


CASCADE_EVENTS = [
    (0.1, "override", "plant.fork_stuck", True, 0.0),  # a held Boolean input of the plant
    (0.12, "override", "fork.height_ref", 0.5, 0.0),
    (0.2, "bias", "steer_current.i_meas", 3.0, 0.0),
    (0.25, "ramp", "plant.steer_friction_scale", 2.0, 0.1),  # the Python loop steps while it ramps
    (0.3, "override", "plant.fork_stuck", False, 0.0),
    (0.4, "reset", "steer_current.i_meas", None, 0.0),
]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_cascade_with_scenario_events_runs_bit_for_bit_as_in_the_python_loop(monkeypatch, fmu_dir, algorithm):
    seen = run_both(monkeypatch, lambda: Execution(cascade(CASCADE_EVENTS, algorithm), fmu_dir=fmu_dir))
    assert_same(seen)
    taps = seen["compiled"][0]
    assert taps[0].status == "ok" and len(taps[0].events) == len(CASCADE_EVENTS)
    assert len(taps[0].steps) > 3000 and len(taps[1].steps) > 400


def test_a_delayed_component_runs_bit_for_bit_as_in_the_python_loop(monkeypatch, fmu_dir):
    seen = run_both(monkeypatch, lambda: Execution(cascade(), fmu_dir=fmu_dir),
                    delays={"steer_pid": True, "plant": True})
    assert_same(seen)


NUMBERS = """
name = "numbers"
stop_time = {stop_time}
connections = [
    "a.r_out -> b.r_in",
    "a.i_out -> b.i_in",
    "a.e_out -> b.e_in",
    "a.b_out -> b.b_in",
    "b.r_out -> t.r_in",
    "t.i_out -> a.i_in",
]
[components.a]
fmu = "NUMBERS"
period = 0.01
[components.a.inputs]
r_in = 0.25
e_in = "green"
b_in = true

[components.b]
fmu = "NUMBERS"
period = 0.03
[components.b.parameters]
gain = -1.5

[components.t]  # Strings: the Python loop steps it at its own ticks, the compiled loop the others
fmu = "TYPES"
period = {strings_period}
[components.t.inputs]
i_in = 3
{events}
"""

HELD_CHANGES = """
[[events]]
time = 0.2
action = "override"
target = "a.b_in"
value = false
[[events]]
time = 0.3
action = "override"
target = "a.e_in"
value = "blue"
[[events]]
time = 0.45
action = "override"
target = "t.i_in"
value = 7
[[events]]
time = 0.6
action = "override"
target = "b.gain"
value = 4.0
"""


def numbers_system(tmp_path, c_fmus, events: str, algorithm: str = "gauss-seidel", stop_time: float = 1.0,
                   strings_period: float = 0.05):
    path = tmp_path / "numbers.toml"
    text = NUMBERS.format(events=textwrap.dedent(events), stop_time=stop_time, strings_period=strings_period)
    path.write_text(text.replace("NUMBERS", str(c_fmus["Numbers"])).replace("TYPES", str(c_fmus["Types"])))
    return replace(load_toml_system(path), algorithm=algorithm)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_foreign_fmus_of_every_numeric_type_beside_one_with_strings(monkeypatch, tmp_path, c_fmus, algorithm):
    seen = run_both(monkeypatch, lambda: Execution(numbers_system(tmp_path, c_fmus, HELD_CHANGES, algorithm)))
    assert_same(seen)
    taps = seen["compiled"][0]
    outputs = [eval(step[3]) for step in taps[0].steps if step[0] == 0]  # component a
    # a's held inputs: b_in and e_in sent once at the first step and once when they changed,
    # i_in (fed by t, 3 + 1 then 7 + 1) sent when it changed
    names = seen["compiled"][2].simulators["a"].output_names
    sets = {name: outputs[-1][names.index(name)] for name in ("integer_sets", "boolean_sets")}
    assert sets == {"integer_sets": 3, "boolean_sets": 2}
    b_out = [o[names.index("b_out")] for o in outputs]
    assert b_out[0] is False and b_out[-1] is True


@pytest.mark.parametrize("fault", ["error", "fatal", "discard", "nan", "terminate"])
def test_a_failing_fmu_fails_the_run_at_the_same_tick_with_the_same_message(monkeypatch, tmp_path, c_fmus, fault):
    events = f"""
    [[events]]
    time = 0.37
    action = "override"
    target = "b.fault"
    value = "{fault}"
    """
    seen = run_both(monkeypatch, lambda: Execution(numbers_system(tmp_path, c_fmus, events)))
    assert_same(seen)
    taps, error, _ = seen["compiled"]
    if fault == "terminate":
        assert error is None and taps[0].status == "terminated"
    else:
        assert taps[0].status == "failed" and error is not None
        assert {"error": "fmi2DoStep returned error", "fatal": "fmi2DoStep returned fatal",
                "discard": "fmi2DoStep returned discard", "nan": "output 'r_out' = nan"}[fault] in error
    assert max(step[1] for step in taps[0].steps if step[0] == 1) == 390_000_000  # b's step from 0.39 s failed


def test_the_loop_choice_is_checked_and_can_be_forced(monkeypatch):
    monkeypatch.setenv(compiled.MODE_VARIABLE, "fastest")
    with pytest.raises(BadInput, match="FORKLIFT_COSIM_MASTER='fastest': must be one of auto, compiled, python"):
        compiled.mode()
    monkeypatch.setenv(compiled.MODE_VARIABLE, "compiled")
    monkeypatch.setattr(compiled, "available", lambda: "no C compiler (cc, gcc or $CC)")
    with pytest.raises(compiled.CompiledUnavailable, match="cannot be built: no C compiler"):
        compiled.CompiledLoop.for_master(None, [], [])


class SignalAt(Observer):
    """Notes a SIGINT, as the handler does during a run, at the tracker's n-th step (a Python tick)."""

    def __init__(self, step: int):
        self.step = step
        self.count = 0

    def subscriptions(self, run):
        return {next(k for k, c in enumerate(run.components) if c.name == "tracker"): 1}

    def on_step(self, component, t_ns, inputs, outputs):
        self.count += 1
        if self.count == self.step:
            import signal

            from forklift_cosim.orchestration.engine import signals
            signals._handler(signal.SIGINT, None)


def test_a_signal_stops_both_loops_at_the_same_tick(monkeypatch, fmu_dir):
    results = {}
    for loop in ("python", "compiled"):
        monkeypatch.setenv(compiled.MODE_VARIABLE, loop)
        execution = Execution(cascade(), fmu_dir=fmu_dir)
        tap = Tap(1)
        with pytest.raises(CosimError) as stopped:  # delayed, the tracker (a String output) steps in Python ticks
            execution.run(observers=[SignalAt(7), tap], delays={"tracker": True})
        assert execution.master.loop == loop
        results[loop] = (str(stopped.value), tap.steps, tap.status)
    assert results["compiled"] == results["python"]
    assert results["compiled"][0] == "interrupted by SIGINT at t=0.1205 s"  # the tick after the one it came in and results["compiled"][2] == "interrupted"


def test_an_unwritable_cache_falls_back_to_the_next_directory(monkeypatch, tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("")  # a directory cannot be made under a file, whoever runs the test
    fallback = tmp_path / "fallback"
    monkeypatch.setattr(compiled, "_cache_dirs", lambda: [blocked / "cache", fallback])
    compiled._libraries.cache_clear()
    try:
        assert compiled.available() is None
        assert [path.suffix for path in fallback.iterdir()] == [".so"]  # built there, no scratch file left
    finally:
        compiled._libraries.cache_clear()  # the next run loads the usual cache's build again


def test_without_a_compiler_the_reason_is_given(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(compiled, "_cache_dirs", lambda: [tmp_path / "empty"])
    compiled._libraries.cache_clear()
    try:
        assert "no-such-compiler" in compiled.available()
        monkeypatch.setenv(compiled.MODE_VARIABLE, "auto")
        assert compiled.CompiledLoop.for_master(None, [], []) is None  # the Python loop runs
    finally:
        compiled._libraries.cache_clear()


def test_after_a_ramp_has_ended_the_compiled_loop_steps_again(monkeypatch, fmu_dir):
    monkeypatch.setenv(compiled.MODE_VARIABLE, "compiled")
    execution = Execution(cascade([(0.1, "ramp", "plant.steer_friction_scale", 2.0, 0.05)]), fmu_dir=fmu_dir)
    execution.run()
    ticks = 1000  # 0.5 s at the 2 kHz base tick
    ramp, tracker = 100, 25  # ticks in Python: the ramp's 0.05 s, and the tracker's own ticks (50 Hz)
    assert execution.master.compiled_ticks >= ticks - ramp - tracker - 1


class SignalFromPlantObserver(Observer):
    """Sends this process a real SIGINT at the plant's n-th observed step: a step of a component the
    compiled loop steps, so the signal comes while its segment's steps are delivered."""

    def __init__(self, step: int):
        self.step, self.count = step, 0

    def subscriptions(self, run):
        return {next(k for k, c in enumerate(run.components) if c.name == "plant"): 1}

    def on_step(self, component, t_ns, inputs, outputs):
        import os
        import signal

        self.count += 1
        if self.count == self.step:
            os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.parametrize("handled", [True, False], ids=["installed-handler", "python-default-handler"])
def test_a_signal_during_a_segment_ends_the_run_at_its_end_with_every_step_delivered(monkeypatch, fmu_dir, handled):
    import contextlib

    from forklift_cosim.orchestration.engine import signals

    seen = {}
    for loop in ("python", "compiled"):
        monkeypatch.setenv(compiled.MODE_VARIABLE, loop)
        execution = Execution(cascade(), fmu_dir=fmu_dir)
        tap = Tap(1)
        with signals.installed() if handled else contextlib.nullcontext():
            with pytest.raises(CosimError, match="interrupted by SIGINT" if handled else "interrupted"):
                execution.run(observers=[SignalFromPlantObserver(150), tap])
        seen[loop] = tap
    python, compiled_tap = seen["python"], seen["compiled"]
    assert python.status == compiled_tap.status == "interrupted"
    # the compiled loop had stepped on to its segment's end: it delivers those steps too, all as the Python loop's
    assert len(compiled_tap.steps) >= len(python.steps) > 150
    assert compiled_tap.steps[:len(python.steps)] == python.steps
