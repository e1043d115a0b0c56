"""The exported default cascade runs in libcosim (libcosimpy 0.0.6, libcosim 0.11), from the OSP file and
from the SSP archive, multi-rate, and its trajectory is our Jacobi stepping's.

The scenario starts the truck 0.3 m off an S-curve, turned 0.1 rad, with 800 kg on the forks (an input
start value), so that within 1.5 s every loop of the cascade works (the steer angle reaches its 1.2 rad
limit). Plant x, y, yaw, v and steer angle are sampled at the tracker's rate (every 20 ms) in both tools.

- Bit for bit: libcosim converts its integer-nanosecond clock to the doubles of fmi2DoStep as t = n/1e9
  and h = (n+d)/1e9 - n/1e9 (cosim/time.hpp); our master passes n*1e-9 and d*1e-9. Given libcosim's
  doubles (LibcosimClock below), our Jacobi run equals libcosim's to the last bit, so the master's
  Jacobi transfers, the initialization and the step sizes are libcosim's.
- As is: with our own doubles the two runs differ by ulps at first, amplified where the steer loop
  saturates to a few 1e-7 m over 1.5 s.

The hand-written foreign SSP (tests/interop/data/speed_loop, no OSP annotations) runs alike in both too.
"""

from __future__ import annotations

import pytest

pytest.importorskip("libcosimpy")

from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy._internal import get_last_error_message  # noqa: E402

from forklift_cosim.orchestration.engine.execution import Execution  # noqa: E402
from forklift_cosim.orchestration.engine.observer import Observer  # noqa: E402
from forklift_cosim.orchestration.interop.osp import export_osp  # noqa: E402
from forklift_cosim.orchestration.forklift.app import prepare_system  # noqa: E402
from forklift_cosim.orchestration.interop.ssp import load_ssp  # noqa: E402
from forklift_cosim.orchestration.interop.ssp_export import export_ssp  # noqa: E402

SAMPLED = ("x", "y", "yaw", "v", "steer_angle")
STOP_S = 1.5
SAMPLE_NS = 20_000_000  # the tracker's period
BASE_NS = 100_000  # the plant's and current loops' period, the gcd

log_output_level(CosimLogLevel.ERROR)  # libcosim's default level logs every FMI call


class PlantSamples(Observer):
    def subscriptions(self, run):
        index = [c.name for c in run.components].index("plant")
        outputs = run.components[index].output_names
        self.columns = [outputs.index(name) for name in SAMPLED]
        self.rows = []
        return {index: SAMPLE_NS // run.components[index].period_ns}

    def on_step(self, component, t_ns, inputs, outputs):
        self.rows.append(tuple(outputs[i] for i in self.columns))


def ours(system, **options) -> list[tuple[float, ...]]:
    samples = PlantSamples()
    Execution(system, jacobi=True, **options).run(observers=[samples])
    return samples.rows


def in_libcosim(execution: CosimExecution) -> list[tuple[float, ...]]:
    plant = execution.slave_index_from_instance_name("plant")
    assert plant is not None, [info.name for info in execution.slave_infos()]
    references = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    rows = []
    for _ in range(round(STOP_S * 1e9) // SAMPLE_NS):
        assert execution.step(SAMPLE_NS // BASE_NS), get_last_error_message()
        rows.append(tuple(observer.last_real_values(plant, [references[name] for name in SAMPLED])))
    assert execution.status().current_time == round(STOP_S * 1e9)
    return rows


def worst(a, b) -> dict[str, float]:
    assert len(a) == len(b) == round(STOP_S * 1e9) // SAMPLE_NS
    return {name: max(abs(ra[i] - rb[i]) for ra, rb in zip(a, b)) for i, name in enumerate(SAMPLED)}


@pytest.fixture(scope="module")
def system():
    # The dynamic plant (the system's model = "dynamic", not the FMU's start): libcosim ignores FMI
    # Enumerations, so the export's FMU copies declare them as Integers, which libcosim sets.
    system = prepare_system("forklift", stop_time=STOP_S,
                            assignments=["tracker.path=s_curve", "plant.y0=0.3", "plant.yaw0=0.1",
                                         "tracker.steer_share_max=0"])  # uncapped
    assert system.component("plant").parameters["model"] == "dynamic"
    # an input start value that changes the run: libcosim must apply it (osp InitialValue, ssv binding)
    return system.with_component("plant", inputs={**system.component("plant").inputs, "payload_mass": 800.0})


@pytest.fixture(scope="module")
def ours_jacobi(system, fmu_dir):
    # the master passes doStep libcosim's t = n/1e9 and h = (n + d)/1e9 - t, so no tolerance is needed
    rows = ours(system, fmu_dir=fmu_dir)
    # the steer swings to (dynamic plant, 330 N m scrub: within 0.5 % of) its 1.2 rad stop: a hard case
    assert max(abs(r[4]) for r in rows) > 0.99 * 1.2
    assert rows[-1][0] > 0.3  # and the truck drives
    # model = "dynamic" matters, so libcosim's equal run had it (an Integer in the export's FMU copy)
    kinematic = system.with_component("plant", parameters={**system.component("plant").parameters, "model": "kinematic"})
    assert max(abs(a[1] - b[1]) for a, b in zip(ours(kinematic, fmu_dir=fmu_dir), rows)) > 1e-3
    return rows


def test_osp_export_runs_in_libcosim_bit_for_bit_like_our_jacobi(system, fmu_dir, tmp_path, ours_jacobi):
    osp = export_osp(system, tmp_path / "osp", fmu_dir=fmu_dir)
    assert in_libcosim(CosimExecution.from_osp_config_file(str(osp))) == ours_jacobi


def test_ssp_export_runs_in_libcosim_bit_for_bit_like_our_jacobi(system, fmu_dir, tmp_path, ours_jacobi):
    ssp = export_ssp(system, tmp_path / "forklift.ssp", fmu_dir=fmu_dir, enumerations="integers")
    # no step size given: libcosim takes the osp:FixedStepAlgorithm and osp:StepSizeHint annotations
    assert in_libcosim(CosimExecution.from_ssp_file(str(ssp))) == ours_jacobi


def test_a_foreign_ssp_without_osp_annotations_runs_alike_in_libcosim_and_here(speed_loop_ssp, fmu_dir):
    # Without osp:FixedStepAlgorithm libcosim needs a step (it segfaults without one): 0.1 ms for all.
    execution = CosimExecution.from_ssp_file(str(speed_loop_ssp), BASE_NS)
    index = {name: execution.slave_index_from_instance_name(name) for name in ("speed_ctrl", "motor_current")}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for name, i in index.items()}
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    theirs = []
    for _ in range(100):
        assert execution.step(10), get_last_error_message()
        theirs.append((observer.last_real_values(index["speed_ctrl"], [refs["speed_ctrl"]["u"]])[0],
                       observer.last_real_values(index["motor_current"], [refs["motor_current"]["voltage"]])[0]))

    class Both(Observer):
        def subscriptions(self, run):
            self.names = [c.name for c in run.components]
            self.columns = [run.components[k].output_names.index(n) for k, n in enumerate(("u", "voltage"))]
            self.rows, self.latest = [], [0.0, 0.0]
            return {0: 10, 1: 10}

        def on_step(self, component, t_ns, inputs, outputs):
            self.latest[component] = outputs[self.columns[component]]
            if component == 1:  # both have stepped to t_ns
                self.rows.append(tuple(self.latest))

    system = load_ssp(speed_loop_ssp, step=BASE_NS / 1e9)
    assert system.names == ("speed_ctrl", "motor_current")
    here = Both()
    Execution(system, fmu_dir=fmu_dir, jacobi=True).run(observers=[here])
    assert here.rows == theirs and len(set(theirs)) > 50  # the parameter bindings reached both tools

