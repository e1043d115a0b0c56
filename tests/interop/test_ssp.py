"""SSP export and import.

- An exported archive is valid SSP 1.0 (fmpy reads it against the standard's schemas) and says what
  the system says: components, connectors with units, connections, parameter values, input start
  values and the OSP step sizes.
- Exported and read back, the default cascade runs bit for bit like its TOML system.
- A foreign SSP written by hand (tests/interop/data/speed_loop) runs with its own parameter values and
  the FMUs' design rates, and its numbers follow the PID's closed form.
- Bad archives are refused with a message naming what is wrong.
"""

from __future__ import annotations

import argparse
import re
import shutil
import textwrap
import zipfile
from dataclasses import replace
from pathlib import Path

import pytest
from fmpy.ssp.ssd import read_ssd
from lxml import etree

from interop_support import DATA, zip_ssp
from forklift_cosim.orchestration.cli.commands import main
from forklift_cosim.orchestration.engine.execution import Execution
from forklift_cosim.orchestration.engine.observer import Observer
from forklift_cosim.orchestration.forklift.app import prepare_system
from forklift_cosim.orchestration.cli.export import add_export_parser
from forklift_cosim.orchestration.interop.ssp import NS, load_ssp, seconds_text
from forklift_cosim.orchestration.interop.ssp_export import export_ssp
from forklift_cosim.orchestration.engine.system import NS_PER_S, BadInput, EventSpec, load_toml_system

SPEED_LOOP_SSD = (DATA / "speed_loop" / "SystemStructure.ssd").read_text()


class Steps(Observer):
    """Every step of the components asked for (all by default), as name -> value dicts."""

    def __init__(self, every: dict[str, int] | None = None):
        self.every = every

    def subscriptions(self, run):
        self.components = run.components
        self.rows: dict[str, list] = {c.name: [] for c in run.components}
        return {i: (self.every or {}).get(c.name, 1) for i, c in enumerate(run.components)
                if self.every is None or c.name in self.every}

    def on_step(self, k, t_ns, inputs, outputs):
        info = self.components[k]
        self.rows[info.name].append((t_ns, dict(zip(info.input_names, inputs)), dict(zip(info.output_names, outputs))))


def run_steps(system, fmu_dir, every=None, **options) -> dict[str, list]:
    steps = Steps(every)
    Execution(system, fmu_dir=fmu_dir, **options).run(observers=[steps])
    return steps.rows


def speed_loop_with(tmp_path, speed_loop_fmus, old: str, new: str, extra: dict[str, str] | None = None) -> Path:
    """The speed_loop SSP with one edit of its SSD text (and extra archive entries)."""
    assert old in SPEED_LOOP_SSD
    ssp = zip_ssp(tmp_path / "edited.ssp", DATA / "speed_loop", speed_loop_fmus, SPEED_LOOP_SSD.replace(old, new))
    with zipfile.ZipFile(ssp, "a") as archive:
        for name, text in (extra or {}).items():
            archive.writestr(name, text)
    return ssp


def parameter_set(parameters: dict[str, tuple[str, str]]) -> str:
    """An .ssv text: name -> (type, value text)."""
    body = "".join(f'<ssv:Parameter name="{name}"><ssv:{kind} value="{value}"/></ssv:Parameter>'
                   for name, (kind, value) in parameters.items())
    return (f'<ssv:ParameterSet xmlns:ssv="{NS["ssv"]}" version="1.0" name="extra">'
            f'<ssv:Parameters>{body}</ssv:Parameters></ssv:ParameterSet>')


# --- export -----------------------------------------------------------------------------------------


def test_exported_archive_is_valid_ssp_and_says_what_the_system_says(tmp_path, fmu_dir):
    system = prepare_system("forklift", stop_time=2.0)
    ssp = export_ssp(system, tmp_path / "forklift.ssp", fmu_dir=fmu_dir)

    ssd = read_ssd(str(ssp), validate=True)  # fmpy: SystemStructure.ssd and every .ssv against the SSP 1.0 XSDs
    elements = {e.name: e for e in ssd.system.elements}
    assert list(elements) == list(system.names)
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections} == {
        (c.source, c.source_var, c.target, c.target_var) for c in system.connections}
    kinds = {c.name: c.kind for c in elements["plant"].connectors}
    assert kinds["x"] == "output" and kinds["drive_voltage"] == "input" and kinds["wheelbase"] == "parameter"
    assert {u.name: (u.m, u.s) for u in ssd.units}["m/s"] == (1, -1)

    def bound(name):
        (binding,) = elements[name].parameterBindings
        return {p.name: (p.type, p.value) for p in binding.parameterValues[0].parameters}

    steer = bound("steer_pid")
    # antiwindup = "backcalc" is the PID's default: an Enumeration at its start is left out (libcosim ignores them)
    assert steer["kp"] == ("Real", "200.0") and "antiwindup" not in steer
    assert bound("plant")["model"] == ("Enumeration", "dynamic")  # SSP 1.0: the item's name
    assert steer["ff"] == ("Real", "0.0")  # an input start value
    assert bound("tracker") == {"path": ("String", "pallet_approach")}  # the e_y cap is PathLQR's default now
    assert bound("fork") == {"height_ref": ("Real", "0.1")}
    assert not elements["drive_current"].parameterBindings  # nothing to set

    with zipfile.ZipFile(ssp) as archive:
        assert sorted(n for n in archive.namelist() if n.endswith(".fmu")) == [
            "resources/CurrentLoop.fmu", "resources/ForkLoop.fmu", "resources/ForkliftPlant.fmu", "resources/PID.fmu",
            "resources/PathLQR.fmu"]  # one copy per model, however many instances
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    hints = {c.get("name"): c.find("ssd:Annotations/ssc:Annotation/osp:StepSizeHint", NS).get("value")
             for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert hints == {"tracker": "0.02", "steer_pid": "0.01", "speed_pid": "0.01", "steer_current": "0.0001",
                     "drive_current": "0.0001", "fork": "0.01", "plant": "0.0001"}
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert experiment.get("stopTime") == "2.0"
    fixed = experiment.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert fixed.get("baseStepSize") == "0.0001"
    unit = root.find("ssd:System/ssd:Elements/ssd:Component[@name='plant']/ssd:Connectors/"
                     "ssd:Connector[@name='x']/ssc:Real", NS)
    assert unit.get("unit") == "m"


def test_export_warns_about_what_ssp_cannot_carry(tmp_path, fmu_dir):
    system = prepare_system("forklift", stop_time=1.0)
    system = replace(system, events=(EventSpec(NS_PER_S // 2, "override", "fork", "height_ref", 0.5, key="e"),))
    system = system.with_component("steer_pid", delay=True)
    warnings = []
    export_ssp(system, tmp_path / "f.ssp", fmu_dir=fmu_dir, warn=warnings.append)
    assert any("1 scenario event(s)" in w for w in warnings)
    assert any("steer_pid.delay" in w for w in warnings)


@pytest.mark.parametrize("ns", [1, 15, 65_000, 100_000, 130_000, 10_000_000, 15_700_000, 20_000_000, 33_333_333,
                                60 * NS_PER_S])
def test_seconds_text_reads_back_exactly_in_both_readers(ns):
    text = seconds_text(ns)
    assert round(float(text) * NS_PER_S) == ns  # ours
    assert int(float(text) * NS_PER_S) == ns  # libcosim: std::chrono::duration_cast truncates


def test_seconds_text_steps_up_when_the_shortest_text_would_truncate():
    assert int(0.0157 * NS_PER_S) == 15_699_999  # what libcosim would make of "0.0157"
    assert seconds_text(15_700_000) == "0.015700000000000002"


# --- round trip ----------------------------------------------------------------------------------------


def test_export_then_import_runs_bit_for_bit_like_the_toml_system(tmp_path, fmu_dir):
    system = prepare_system("forklift", stop_time=0.3, assignments=["tracker.path=s_curve", "plant.y0=0.3"])
    system = system.with_component("plant", inputs={**system.component("plant").inputs, "payload_mass": 400})
    imported = prepare_system(load_ssp(export_ssp(system, tmp_path / "f.ssp", fmu_dir=fmu_dir)))  # roles resolved
    assert imported.stop_time_ns == system.stop_time_ns
    for original, read in zip(system.components, imported.components, strict=True):
        assert (read.name, read.period_ns, read.parameters, read.inputs) == (
            original.name, original.period_ns, original.parameters, original.inputs)
        assert Path(read.fmu).is_absolute() and Path(read.fmu).is_file()
    assert [str(c) for c in imported.connections] == [str(c) for c in system.connections]
    every = {"plant": 10, "tracker": 1, "steer_pid": 1, "steer_current": 10}
    assert run_steps(imported, fmu_dir, every) == run_steps(system, fmu_dir, every)


def test_integer_enumerations_export_is_valid_ssp_and_fmi_and_runs_bit_for_bit(tmp_path, fmu_dir):
    # `export --enumerations integers` (for libcosim and Ecos): FMU copies declare each Enumeration an Integer
    import fmpy

    system = prepare_system("forklift", stop_time=0.3, assignments=["tracker.path=s_curve", "plant.y0=0.3",
                                                                    "steer_pid.antiwindup=clamp"])
    assert system.component("plant").parameters["model"] == "dynamic"
    ssp = export_ssp(system, tmp_path / "f.ssp", fmu_dir=fmu_dir, enumerations="integers")
    ssd = read_ssd(str(ssp), validate=True)
    bound = {e.name: {p.name: (p.type, p.value) for b in e.parameterBindings for p in b.parameterValues[0].parameters}
             for e in ssd.system.elements}
    assert bound["plant"]["model"] == ("Integer", "2")  # dynamic is item 2
    assert bound["steer_pid"]["antiwindup"][0] == "Integer"
    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"))
    with zipfile.ZipFile(ssp) as archive:
        copy = etree.fromstring(zipfile.ZipFile(archive.open("resources/ForkliftPlant.fmu")).read("modelDescription.xml"))
        untouched = archive.read("resources/CurrentLoop.fmu") == (fmu_dir / "CurrentLoop.fmu").read_bytes()
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    connector = "ssd:System/ssd:Elements/ssd:Component[@name='plant']/ssd:Connectors/ssd:Connector[@name='model']"
    assert root.find(f"{connector}/ssc:Integer", NS) is not None
    assert schema.validate(copy), [f"line {e.line}: {e.message}" for e in schema.error_log]
    assert copy.find("ModelVariables/ScalarVariable/Enumeration") is None
    model = copy.find("ModelVariables/ScalarVariable[@name='model']/Integer")
    assert (model.get("min"), model.get("max")) == ("1", "2")
    assert untouched  # an FMU without Enumerations is copied as built
    # our engine reads the Integer copy too, and the run is the TOML system's
    imported = prepare_system(load_ssp(ssp))
    assert imported.component("plant").parameters["model"] == 2
    every = {"plant": 10, "tracker": 1, "steer_pid": 1, "steer_current": 10}
    assert run_steps(imported, fmu_dir, every) == run_steps(system, fmu_dir, every)


# --- a foreign SSP ----------------------------------------------------------------------------------------


def test_foreign_ssp_runs_with_its_parameter_values_at_the_fmus_design_rates(speed_loop_ssp, fmu_dir, tmp_path):
    system = load_ssp(speed_loop_ssp)
    assert system.name == "speed_loop" and system.stop_time_ns == NS_PER_S // 10
    ctrl, motor = system.component("speed_ctrl"), system.component("motor_current")
    # no OSP annotations: each FMU's DefaultExperiment stepSize, the design rates 100 Hz and 10 kHz
    assert (ctrl.period_ns, motor.period_ns) == (10_000_000, 100_000)
    assert ctrl.parameters == {"kp": 2.0, "ki": 0.5}  # inline ssv in the .ssd
    assert ctrl.inputs == {"ref": 1.0, "meas": 0.25}
    assert motor.parameters == {"resistance": 0.2, "inductance": 1e-3, "motor_constant": 0.1}  # resources/motor.ssv
    assert motor.inputs == {"v_bus": 24.0, "i_meas": 0.5}
    assert Path(ctrl.fmu).name == "0001_speed_ctrl.fmu" and Path(ctrl.fmu).is_absolute()

    rows = run_steps(system, fmu_dir)
    error, h = 1.0 - 0.25, 0.01
    u = [outputs["u"] for _, _, outputs in rows["speed_ctrl"]]
    assert u == pytest.approx([2.0 * error + 0.5 * error * n * h for n in range(1, 11)], abs=1e-12)  # kp e + ki e t
    # Gauss-Seidel with sample-and-hold: the current loop's steps in [m h, (m+1) h) see the PID's step m output
    i_ref = [inputs["i_ref"] for _, inputs, _ in rows["motor_current"]]
    assert len(i_ref) == 1000 and i_ref == [u[k // 100] for k in range(1000)]

    toml = tmp_path / "speed_loop.toml"
    toml.write_text(textwrap.dedent("""
        stop_time = 0.1
        connections = ["speed_ctrl.u -> motor_current.i_ref"]
        [components.speed_ctrl]
        fmu = "PID"
        rate_hz = 100
        parameters = {kp = 2.0, ki = 0.5}
        inputs = {ref = 1.0, meas = 0.25}
        [components.motor_current]
        fmu = "CurrentLoop"
        rate_hz = 10000
        parameters = {resistance = 0.2, inductance = 1e-3, motor_constant = 0.1}
        inputs = {v_bus = 24.0, i_meas = 0.5}
    """))
    assert run_steps(load_toml_system(toml), fmu_dir) == rows


def test_step_option_sets_the_period_of_components_without_a_hint(speed_loop_ssp):
    system = load_ssp(speed_loop_ssp, step=0.001)
    assert [c.period_ns for c in system.components] == [1_000_000, 1_000_000]
    with pytest.raises(BadInput, match="--step: .* whole number of nanoseconds"):
        load_ssp(speed_loop_ssp, step=1.5e-10)


def test_osp_hints_and_base_step_are_read(tmp_path, speed_loop_fmus):
    hint = ('<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
            '<osp:StepSizeHint xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" value="{}"/>'
            '</ssc:Annotation></ssd:Annotations></ssd:Component>\n    </ssd:Elements>')
    base = ('<ssd:DefaultExperiment startTime="0.0" stopTime="0.1"><ssd:Annotations>'
            '<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm '
            'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">'
            '<osp:FixedStepAlgorithm baseStepSize="0.0005"/></osp:Algorithm></ssc:Annotation>'
            '</ssd:Annotations></ssd:DefaultExperiment>')
    text = SPEED_LOOP_SSD.replace("</ssd:Component>\n    </ssd:Elements>", hint.format("0.001")).replace(
        '<ssd:DefaultExperiment startTime="0.0" stopTime="0.1"/>', base)
    ssp = zip_ssp(tmp_path / "osp.ssp", DATA / "speed_loop", speed_loop_fmus, text)
    system = load_ssp(ssp, step=0.01)
    # the hint wins; --step applies where there is none
    assert (system.component("speed_ctrl").period_ns, system.component("motor_current").period_ns) == (
        10_000_000, 1_000_000)
    assert load_ssp(ssp).component("speed_ctrl").period_ns == 500_000  # libcosim's period without a hint
    ssp = zip_ssp(tmp_path / "bad.ssp", DATA / "speed_loop", speed_loop_fmus,
                  SPEED_LOOP_SSD.replace("</ssd:Component>\n    </ssd:Elements>", hint.format("0.00075")).replace(
                      '<ssd:DefaultExperiment startTime="0.0" stopTime="0.1"/>', base))
    with pytest.raises(BadInput, match="'motor_current': period 0.00075 s is not a multiple of .*baseStepSize 0.0005"):
        load_ssp(ssp)


def test_later_parameter_bindings_take_priority(tmp_path, speed_loop_fmus):
    override = parameter_set({"ki": ("Real", "0.75")})
    ssp = speed_loop_with(tmp_path, speed_loop_fmus, "</ssd:ParameterBinding>\n        </ssd:ParameterBindings>",
                          '</ssd:ParameterBinding><ssd:ParameterBinding source="resources/tuning.ssv"/>'
                          "</ssd:ParameterBindings>", {"resources/tuning.ssv": override})
    assert load_ssp(ssp).component("speed_ctrl").parameters == {"kp": 2.0, "ki": 0.75}


@pytest.mark.parametrize("parameter, message", [
    ('name="kq"><ssv:Real value="1"', "speed_ctrl (PID) has no variable 'kq' (did you mean 'kp'"),
    ('name="antiwindup"><ssv:Real value="1"', "speed_ctrl.antiwindup is a Enumeration, the parameter set gives a Real"),
    ('name="u"><ssv:Real value="1"',
     "speed_ctrl.u is a Real output; parameter sets can set parameters and inputs"),
    ('name="kp"><ssv:Real value="fast"', "'fast' is not a valid Real"),
])
def test_bad_parameter_values_name_the_binding(tmp_path, speed_loop_fmus, parameter, message):
    ssp = speed_loop_with(tmp_path, speed_loop_fmus, 'name="kp">\n                    <ssv:Real value="2"', parameter)
    with pytest.raises(BadInput, match=r"ssd:Component\[0\] 'speed_ctrl': ssd:ParameterBinding\[0\]") as error:
        load_ssp(ssp)
    assert message in str(error.value)


def test_a_component_without_any_step_size_is_named_with_the_fix(tmp_path, fmu_dir, speed_loop_fmus):
    no_step = tmp_path / "PID_no_step.fmu"
    with zipfile.ZipFile(fmu_dir / "PID.fmu") as source, zipfile.ZipFile(no_step, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'stepSize="0.01"', b"")
            target.writestr(item, data)
    fmus = {**speed_loop_fmus, "resources/0001_speed_ctrl.fmu": no_step}
    ssp = zip_ssp(tmp_path / "no_step.ssp", DATA / "speed_loop", fmus)
    with pytest.raises(BadInput, match="'speed_ctrl': no step size.*--step SECONDS"):
        load_ssp(ssp)
    assert load_ssp(ssp, step=0.01).component("speed_ctrl").period_ns == 10_000_000


@pytest.mark.parametrize("entry", ["../evil.txt", "resources/../../evil.txt", "/tmp/evil.txt", "C:/evil.txt"])
def test_archive_entries_outside_the_archive_are_refused(tmp_path, speed_loop_ssp, entry):
    ssp = tmp_path / "evil.ssp"
    shutil.copy(speed_loop_ssp, ssp)
    with zipfile.ZipFile(ssp, "a") as archive:
        archive.writestr(zipfile.ZipInfo(entry), "gotcha")
    with pytest.raises(BadInput, match=f"archive entry '{entry}' points outside the archive"):
        load_ssp(ssp)
    assert not (tmp_path.parent / "evil.txt").exists()


@pytest.mark.parametrize("source, message", [
    ("../0001_speed_ctrl.fmu", "points outside the archive"),
    ("/tmp/PID.fmu", "is not a relative reference inside the archive"),
    ("file:///tmp/PID.fmu", "is not a relative reference inside the archive"),
    ("resources/missing.fmu", "is not in the archive"),
])
def test_component_sources_must_be_inside_the_archive(tmp_path, speed_loop_fmus, source, message):
    ssp = speed_loop_with(tmp_path, speed_loop_fmus, 'source="resources/0001_speed_ctrl.fmu"', f'source="{source}"')
    with pytest.raises(BadInput, match=f"'speed_ctrl' source: '{source}' {message}"):
        load_ssp(ssp)


@pytest.mark.parametrize("old, new, message", [
    ('endElement="motor_current" endConnector="i_ref"', 'endElement="motor" endConnector="i_ref"',
     "unknown component 'motor' (did you mean 'motor_current'"),
    ('startElement="speed_ctrl" ', "", "connects a connector of the system itself"),
    ("<ssd:ConnectionGeometry", '<ssc:LinearTransformation factor="2"/><ssd:ConnectionGeometry',
     "transformations on connections are not supported"),
    ('startTime="0.0" stopTime="0.1"', 'startTime="1.0" stopTime="2"', "runs start at 0 s"),
])
def test_what_we_cannot_run_is_refused_by_name(tmp_path, speed_loop_fmus, old, new, message):
    with pytest.raises(BadInput, match=re.escape(message)):
        load_ssp(speed_loop_with(tmp_path, speed_loop_fmus, old, new))


def test_not_an_ssp(tmp_path):
    (tmp_path / "a.ssp").write_text("not a zip")
    with pytest.raises(BadInput, match="not an SSP archive"):
        load_ssp(tmp_path / "a.ssp")
    with zipfile.ZipFile(tmp_path / "b.ssp", "w") as archive:
        archive.writestr("readme.txt", "hello")
    with pytest.raises(BadInput, match="no SystemStructure.ssd"):
        load_ssp(tmp_path / "b.ssp")


# --- command line ------------------------------------------------------------------------------------------


def export_command(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    add_export_parser(parser.add_subparsers())
    args = parser.parse_args(["export", *argv])
    return args.handler(args)


def test_export_command_writes_ssp_and_osp(tmp_path, fmu_dir, capsys):
    ssp = tmp_path / "out" / "forklift.ssp"
    assert export_command("--ssp", str(ssp), "--fmu-dir", str(fmu_dir), "--stop-time", "1.5",
                          "--set", "plant.wheelbase=1.7", "--tracker", "lqr") == 0
    assert f"wrote {ssp}" in capsys.readouterr().out
    system = load_ssp(ssp)
    assert system.stop_time_ns == 1_500_000_000 and system.component("plant").parameters["wheelbase"] == 1.7
    assert export_command("--osp", str(tmp_path / "osp"), "--fmu-dir", str(fmu_dir)) == 0
    assert sorted(p.name for p in (tmp_path / "osp").iterdir()) == [
        "CurrentLoop.fmu", "ForkLoop.fmu", "ForkliftPlant.fmu", "OspSystemStructure.xml", "PID.fmu", "PathLQR.fmu"]
    with pytest.raises(BadInput, match="must end in .ssp"):
        export_command("--ssp", str(tmp_path / "forklift.zip"), "--fmu-dir", str(fmu_dir))
    with pytest.raises(BadInput, match="--enumerations names: OSP has no Enumeration type"):
        export_command("--osp", str(tmp_path / "osp"), "--enumerations", "names", "--fmu-dir", str(fmu_dir))
    assert export_command("--ssp", str(ssp), "--enumerations", "integers", "--fmu-dir", str(fmu_dir)) == 0
    assert load_ssp(ssp).component("plant").parameters["model"] == 2  # dynamic, as an Integer
    with pytest.raises(SystemExit):
        export_command("--ssp", str(ssp), "--osp", str(tmp_path))


def test_run_command_accepts_an_ssp(speed_loop_ssp, fmu_dir, tmp_path):
    # the application's loader (forklift/app.py's load_system) takes .ssp to load_ssp, with `run --step`
    assert main(["run", str(speed_loop_ssp), "--no-trace", "--quiet", "--fmu-dir", str(fmu_dir)]) == 0
    assert main(["run", str(speed_loop_ssp), "--step", "0.001", "--quiet", "--fmu-dir", str(fmu_dir),
                 "--out", str(tmp_path / "t.mcap")]) == 0
    assert (tmp_path / "t.mcap").stat().st_size > 0


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_exported_ssp_keeps_role_order_delays_and_events_and_runs_bit_identically(tmp_path, fmu_dir, algorithm):
    system = prepare_system("forklift", stop_time=0.3, assignments=["tracker.path=s_curve", "plant.y0=0.3"])
    execution = Execution(system, fmu_dir=fmu_dir)
    names = list(execution.simulators)
    events = (EventSpec(NS_PER_S // 10, "override", "plant", "payload_mass", 500.0, key="e0"),
              EventSpec(NS_PER_S // 20, "ramp", "fork", "height_ref", 0.2, NS_PER_S // 10, key="e1"))
    system = replace(system, algorithm=algorithm, order=tuple(names[i] for i in execution.order), events=events,
                     recording={"record_period": 0.02, "scene_rate_hz": 10.0})
    system = system.with_component("steer_pid", delay=True).with_component("plant", record_every=5)
    imported = load_ssp(export_ssp(system, tmp_path / "f.ssp", fmu_dir=fmu_dir))
    assert (imported.algorithm, imported.order, imported.recording) == (algorithm, system.order, system.recording)
    assert [replace(e, key="") for e in imported.events] == [replace(e, key="") for e in events]
    for original, read in zip(system.components, imported.components, strict=True):
        assert (read.role, read.delay, read.record_every) == (original.role, original.delay, original.record_every)
    every = {"plant": 10, "tracker": 1, "steer_pid": 1, "steer_current": 10, "fork": 1}
    assert run_steps(imported, fmu_dir, every) == run_steps(system, fmu_dir, every)
