"""Multi-rate timing of the master with fake simulators: who steps when, and what each input holds."""

from __future__ import annotations


import pytest

from forklift_cosim.orchestration.engine.master import Action, Link, Master, RunFailed
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.engine.system import BadInput
from fakes import FakeSimulator


class Fake(FakeSimulator):
    """The master's fake: n_inputs inputs in0.., outputs [step count, in0 + offset]."""

    def __init__(self, name, log, n_inputs=1, offset=0.0, fail_at=None):
        super().__init__(name, inputs=tuple(f"in{i}" for i in range(n_inputs)), log=log, offset=offset,
                         fail_at=fail_at)


def steps_of(log, name):
    return [(t, inputs) for who, t, inputs in log if who == name]


def cascade(log, jacobi=False, delays=None, ctrl_period=20, plant_period=10, **kw):
    ctrl, plant = Fake("ctrl", log), Fake("plant", log)
    # ctrl.in0 <- plant.count ; plant.in0 <- ctrl.count
    links = [Link(1, 0, 0, 0), Link(0, 0, 1, 0)]
    return Master([ctrl, plant], [ctrl_period, plant_period], links, order=[0, 1], jacobi=jacobi,
                  delays=delays, **kw)


def test_gauss_seidel_outer_first_then_plant_with_fresh_values():
    log = []
    cascade(log).run(60)
    assert [t for t, _ in steps_of(log, "ctrl")] == [0, 20, 40]
    assert [t for t, _ in steps_of(log, "plant")] == [0, 10, 20, 30, 40, 50]
    # ctrl at t reads the plant's output at t (its step count so far)
    assert [inputs[0] for _, inputs in steps_of(log, "ctrl")] == [0.0, 2.0, 4.0]
    # the plant reads the ctrl output just computed at the same tick, held in between
    assert [inputs[0] for _, inputs in steps_of(log, "plant")] == [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    # order within a tick: ctrl before plant
    assert log[0][0] == "ctrl" and log[1][0] == "plant"


def test_jacobi_transfers_at_the_lcm_of_decimation_factors_like_libcosim():
    log = []
    cascade(log, jacobi=True).run(60)
    # ctrl (factor 2) reads plant (factor 1) values transferred when (n+1) % 2 == 0
    assert [inputs[0] for _, inputs in steps_of(log, "ctrl")] == [0.0, 2.0, 4.0]
    # the plant sees a ctrl output only after the ctrl's step has ended: one ctrl period late
    assert [inputs[0] for _, inputs in steps_of(log, "plant")] == [0.0, 0.0, 1.0, 1.0, 2.0, 2.0]


def test_same_rate_jacobi_is_one_step_late_and_gauss_seidel_is_not():
    for jacobi, expected in ((False, [1.0, 2.0, 3.0]), (True, [0.0, 1.0, 2.0])):
        log = []
        cascade(log, jacobi=jacobi, ctrl_period=10, plant_period=10).run(30)
        assert [inputs[0] for _, inputs in steps_of(log, "plant")] == expected


def test_one_sample_computational_delay():
    log = []
    cascade(log, delays=[True, False]).run(60)
    # ctrl outputs computed at t=0 (count 1) reach the plant at the ctrl's next step, t=20
    assert [inputs[0] for _, inputs in steps_of(log, "plant")] == [0.0, 0.0, 1.0, 1.0, 2.0, 2.0]


def test_base_tick_is_the_gcd_and_a_bad_period_is_named():
    assert cascade([], ctrl_period=30, plant_period=20).base_tick == 10
    with pytest.raises(BadInput, match="ctrl.*not an integer multiple"):
        cascade([], ctrl_period=25, plant_period=10, base_tick_ns=10)
    with pytest.raises(BadInput, match="period must be > 0"):
        cascade([], ctrl_period=0)


def test_sample_and_hold_of_a_slow_producer_for_a_fast_consumer():
    log = []
    cascade(log, ctrl_period=40, plant_period=10).run(80)
    held = [inputs[0] for _, inputs in steps_of(log, "plant")]
    assert held == [1.0] * 4 + [2.0] * 4


class Collect(Observer):
    def __init__(self, every):
        self.every, self.steps, self.events, self.status = every, [], [], None

    def subscriptions(self, run):
        return {1: self.every}

    def on_step(self, component, t_ns, inputs, outputs):
        self.steps.append((component, t_ns, list(inputs), list(outputs)))

    def on_event(self, t_ns, level, source, message):
        self.events.append((t_ns, level, source, message))

    def finish(self, status):
        self.status = status


def test_observers_get_decimated_steps_with_end_times():
    observer = Collect(every=2)
    cascade([]).run(60, [observer])
    assert [t for _, t, _, _ in observer.steps] == [20, 40, 60]
    assert observer.status == "ok"


def test_events_apply_at_exact_ticks():
    log = []
    ctrl, plant = Fake("ctrl", log, n_inputs=1), Fake("plant", log, n_inputs=2)
    links = [Link(0, 0, 1, 0)]  # plant.in0 <- ctrl.count; plant.in1 unconnected (start 5)
    master = Master([ctrl, plant], [10, 10], links, input_starts=[[0.0], [0.0, 5.0]])
    actions = [Action(2, "override", 1, input=1, value=7.0), Action(4, "bias", 1, input=0, value=100.0),
               Action(6, "reset", 1, input=0), Action(6, "ramp", 1, input=1, value=17.0, duration_ticks=2),
               Action(3, "override", 0, parameter="kp", value=3.0)]
    master.run(100, actions=actions)
    plant_inputs = [inputs for _, inputs in steps_of(log, "plant")]
    assert [i[1] for i in plant_inputs] == [5.0, 5.0, 7.0, 7.0, 7.0, 7.0, 7.0, 12.0, 17.0, 17.0]
    assert [i[0] for i in plant_inputs] == [1.0, 2.0, 3.0, 4.0, 105.0, 106.0, 7.0, 8.0, 9.0, 10.0]
    assert ctrl.parameters == {"kp": 3.0}


def test_non_finite_output_stops_the_run_naming_instance_variable_and_time():
    log = []
    ctrl, plant = Fake("ctrl", log), Fake("plant", log, fail_at=3)
    observer = Collect(every=1)
    master = Master([ctrl, plant], [10, 10], [Link(1, 0, 0, 0)], names=["ctrl", "plant"])
    with pytest.raises(RunFailed) as failure:
        master.run(100, [observer])
    assert failure.value.error.instance == "plant"
    assert failure.value.error.variable == "echo"
    assert "t=3e-08 s" in str(failure.value)
    assert observer.status == "failed"
    assert observer.events and observer.events[0][1] == "error" and "echo" in observer.events[0][3]


def test_large_finite_outputs_whose_sum_overflows_are_not_an_error():
    class Big(Fake):
        def get_outputs(self):
            return [1e308, 1e308]  # finite; their sum, the master's one-pass check, is inf

    master = Master([Big("big", [])], [10], [], names=["big"])
    assert master.run(50) == 5


def test_a_subscription_every_must_be_an_integer():
    class Fractional(Observer):
        def subscriptions(self, run):
            return {0: 2.5}

    master = Master([Fake("a", [])], [10], [])
    with pytest.raises(BadInput, match=r"Fractional.subscriptions: component 0 every 2.5 must be an integer"):
        master.run(50, [Fractional()])


def test_ctrl_c_finishes_the_observers_as_interrupted():
    from forklift_cosim.orchestration.engine.master import RunInterrupted

    class Interrupting(Fake):
        def do_step(self, time, step):
            super().do_step(time, step)
            if self.count == 5:
                raise KeyboardInterrupt

    log = []
    observer = Collect(every=1)
    master = Master([Fake("ctrl", log), Interrupting("plant", log)], [10, 10], [Link(1, 0, 0, 0)])
    with pytest.raises(RunInterrupted, match="interrupted at t=4e-08 s"):
        master.run(1000, [observer])
    assert observer.status == "interrupted"
    assert observer.events[-1][1] == "warning" and "interrupted" in observer.events[-1][3]


def test_an_observer_that_cannot_finish_fails_the_run_and_the_others_are_still_finished():
    from forklift_cosim.orchestration.engine.errors import ObserverFailed

    class Broken(Observer):
        def finish(self, status):
            raise OSError("disk full")

    log = []
    after = Collect(every=1)
    with pytest.raises(ObserverFailed, match="Broken.finish: disk full"):
        cascade(log).run(100, [Broken(), after])
    assert after.status == "ok"
