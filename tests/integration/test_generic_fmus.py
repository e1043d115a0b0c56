"""The orchestrator runs FMI 2.0 co-simulation FMUs it did not build: the project's C test FMUs
(tests/fmus_c), with every FMI type, self-termination, fixed step sizes and faults on demand."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.engine.errors import BadInput
from forklift_cosim.orchestration.engine.run import run_system
from forklift_cosim.orchestration.engine.system import load_toml_system
from forklift_cosim.orchestration.trace.reader import Trace


def system_file(tmp_path: Path, c_fmus, body: str, name: str = "generic") -> Path:
    path = tmp_path / f"{name}.toml"
    text = textwrap.dedent(body).replace("TYPES", str(c_fmus["Types"])).replace("COUNTER", str(c_fmus["Counter"]))
    path.write_text(f'name = "{name}"\n' + text)
    return path


TWO_TYPES = """
stop_time = 0.5
connections = [
    "a.r_out -> b.r_in",
    "a.i_out -> b.i_in",
    "a.e_out -> b.e_in",
    "a.b_out -> b.b_in",
    "a.s_out -> b.s_in",
]
[components.a]
fmu = "TYPES"
period = 0.1
[components.a.parameters]
gain = 3.0
offset = 10
mode = "rotate"
invert = true
prefix = "A:"
[components.a.inputs]
r_in = 1.5
i_in = -4
e_in = "blue"
b_in = true
s_in = "hello"

[components.b]
fmu = "TYPES"
period = 0.1
[components.b.parameters]
prefix = "B:"
{extra}
"""


def run(path: Path, tmp_path: Path, *extra: str) -> int:
    return main(["run", str(path), "--out", str(tmp_path / "trace.mcap"), "--quiet", *extra])


@pytest.mark.parametrize("jacobi", [False, True])
def test_every_type_flows_through_connections_and_into_the_trace(tmp_path, c_fmus, jacobi):
    path = system_file(tmp_path, c_fmus, TWO_TYPES.format(extra=""))
    assert run(path, tmp_path, *(["--jacobi"] if jacobi else [])) == 0
    trace = Trace(tmp_path / "trace.mcap")
    a, b = trace.signals("a"), trace.signals("b")
    assert a["t"][0] == 0.0 and a["t"][-1] == pytest.approx(0.5)   # a t = 0 row, then one per step
    assert list(a["s_out"]) == ["A:hello"] * len(a["t"])
    assert a["i_out"][-1] == 6 and a["e_out"][-1] == 1 and a["b_out"][-1] == 0   # -4 + 10; blue -> red; not(true)
    assert a["r_out"][-1] == 4.5
    assert b["s_out"][-1] == "B:A:hello" and b["i_out"][-1] == 7 and b["e_out"][-1] == 1
    assert b["b_out"][-1] == 0 and b["r_out"][-1] == 9.0
    properties = trace._signal_properties("a")
    assert properties["i_out"]["type"] == "integer" and properties["i_out"]["fmi_type"] == "Integer"
    assert properties["e_in"]["fmi_type"] == "Enumeration"
    assert properties["b_out"]["type"] == "boolean" and properties["s_out"]["type"] == "string"
    assert trace.units("a")["x"] == "m" and trace.units("a")["r_in"] == "m/s"   # through declaredType


def test_override_events_and_set_on_every_type(tmp_path, c_fmus):
    events = """
    [[events]]
    time = 0.2
    action = "override"
    target = "b.s_in"
    value = "late"
    [[events]]
    time = 0.2
    action = "override"
    target = "b.e_in"
    value = "green"
    [[events]]
    time = 0.2
    action = "override"
    target = "b.b_in"
    value = true
    [[events]]
    time = 0.2
    action = "override"
    target = "b.gain"
    value = 1.0
    """
    path = system_file(tmp_path, c_fmus, TWO_TYPES.format(extra=events))
    assert run(path, tmp_path, "--set", "a.s_in=123", "--set", "a.b_in=false", "--set", "b.offset=0") == 0
    b = Trace(tmp_path / "trace.mcap").signals("b")
    assert b["s_out"][-1] == "B:late" and b["e_out"][-1] == 2 and b["b_out"][-1] == 1
    assert b["i_out"][-1] == 6        # a.i_out (6) + offset 0
    a = Trace(tmp_path / "trace.mcap").signals("a")
    assert a["s_out"][-1] == "A:123" and a["b_out"][-1] == 1


@pytest.mark.parametrize("connection, message", [
    ("a.i_out -> b.r_in", "a.i_out is an Integer, b.r_in is a Real"),
    ("a.e_out -> b.fault", "Enumerations with other items"),
    ("a.b_out -> b.i_in", "a.b_out is a Boolean, b.i_in is an Integer"),
])
def test_a_type_mismatch_names_both_ends(tmp_path, c_fmus, capsys, connection, message):
    body = TWO_TYPES.format(extra="").replace('"a.r_out -> b.r_in",', f'"{connection}",')
    body = body.replace('"a.i_out -> b.i_in",', "").replace('"a.b_out -> b.b_in",', "")
    path = system_file(tmp_path, c_fmus, body)
    assert run(path, tmp_path) == 2
    err = capsys.readouterr().err
    assert "connections[0]" in err and message in err


COUNTER = """
stop_time = 20
[components.counter]
fmu = "COUNTER"
period = 0.1
"""


@pytest.mark.parametrize("jacobi", [False, True])
def test_an_fmu_that_terminates_ends_the_run_cleanly(tmp_path, c_fmus, capsys, jacobi):
    path = system_file(tmp_path, c_fmus, COUNTER)
    # the counter refuses any step size that differs from its first in the last bit
    assert run(path, tmp_path, *(["--jacobi"] if jacobi else [])) == 0
    assert "status: terminated" in capsys.readouterr().out
    trace = Trace(tmp_path / "trace.mcap")
    counter = trace.signals("counter")
    assert counter["t"][-1] == pytest.approx(9.0) and counter["count"][-1] == 90
    assert set(counter["step_size"][1:]) == {0.1}
    assert trace.info()["status"] == "terminated"
    assert any("fmi2Terminated" in event["message"] for event in trace.events())


def test_fixed_step_fmu_gets_the_same_double_every_step_at_a_rate_that_varies_for_others(tmp_path, c_fmus):
    # 0.1 s as libcosim's (t+h)/1e9 - t/1e9 takes 8 different doubles over 90 steps: the counter would refuse
    path = system_file(tmp_path, c_fmus, COUNTER.replace("stop_time = 20", "stop_time = 5") + """
[components.other]
fmu = "TYPES"
period = 0.1
""")
    result = run_system(load_toml_system(path), trace_path=tmp_path / "t.mcap")
    assert result.status == "ok", result.error


@pytest.mark.parametrize("fault, status_word", [("error", "error"), ("fatal", "fatal")])
def test_fmi_error_and_fatal_fail_the_run_with_the_fmus_message(tmp_path, c_fmus, capsys, fault, status_word):
    events = f"""
    [[events]]
    time = 0.3
    action = "override"
    target = "b.fault"
    value = "{fault}"
    """
    path = system_file(tmp_path, c_fmus, TWO_TYPES.format(extra=events))
    assert run(path, tmp_path) == 1
    out = capsys.readouterr().out
    assert f"fmi2DoStep returned {status_word}" in out and f"fault = {fault} at t = 0.29999999999999999" in out
    trace = Trace(tmp_path / "trace.mcap")
    assert trace.info()["status"] == "failed"
    assert trace.signals("b")["t"][-1] == pytest.approx(0.3)


@pytest.mark.parametrize("where, value, message", [
    ("inputs", "i_in = 5000", "above the variable's max 1000"),
    ("inputs", "i_in = 4294967296", "does not fit a 32-bit Integer"),
    ("inputs", "e_in = \"purple\"", "not an item of this Enumeration"),
    ("inputs", "e_in = 7", "7 is not an item"),
    ("inputs", "b_in = 1", "expects a value of type Boolean"),
    ("inputs", "s_in = 3", "expects a value of type String"),
    ("inputs", "r_in = nan", "expected a finite number"),
    ("parameters", "gain = -11.0", "below the variable's min -10"),
    ("parameters", "offset = 1.5", "expects a value of type Integer"),
])
def test_start_values_are_checked_against_type_range_and_items(tmp_path, c_fmus, capsys, where, value, message):
    body = f"""
    stop_time = 0.2
    [components.a]
    fmu = "TYPES"
    period = 0.1
    [components.a.{where}]
    {value}
    """
    path = system_file(tmp_path, c_fmus, body)
    assert run(path, tmp_path) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err and f"components.a.{where}.{value.split()[0]}" in err


def test_set_and_events_enforce_the_same_limits(tmp_path, c_fmus, capsys):
    body = "stop_time = 0.2\n[components.a]\nfmu = \"TYPES\"\nperiod = 0.1\n"
    path = system_file(tmp_path, c_fmus, body)
    assert run(path, tmp_path, "--set", "a.gain=50") == 2
    assert "--set a.gain=50" in capsys.readouterr().err
    event = body + '[[events]]\ntime = 0.1\naction = "override"\ntarget = "a.gain"\nvalue = 50.0\n'
    path = system_file(tmp_path, c_fmus, event, name="ev")
    with pytest.raises(BadInput, match=r"events\[0\].value .*above the variable's max 10"):
        run_system(load_toml_system(path), trace_path=None)


def test_a_campaign_of_foreign_fmus_resumes_what_is_missing_and_locks_its_folder(tmp_path, c_fmus):
    system = system_file(tmp_path, c_fmus, 'stop_time = 0.3\n[components.a]\nfmu = "TYPES"\nperiod = 0.1\n')
    campaign = tmp_path / "c.toml"
    campaign.write_text(f'[campaign]\nname = "c"\nsystem = "{system}"\n[[scenarios]]\nname = "s"\n')
    out = tmp_path / "out"
    command = ["campaign", str(campaign), "--out", str(out), "--workers", "1", "--no-plots"]  # it reads no figure
    assert main(command) == 0
    (record,) = (out / "runs").glob("*/metrics.json")
    first = record.stat().st_mtime_ns
    assert main([*command, "--resume"]) == 0 and record.stat().st_mtime_ns == first   # nothing left to run
    (record.parent / "trace.mcap").unlink()
    assert main([*command, "--resume"]) == 0 and record.stat().st_mtime_ns != first   # its trace was lost: rerun
    assert (record.parent / "trace.mcap").exists() and not (out / ".lock").exists()


@pytest.mark.parametrize("jacobi", [False, True])
def test_every_type_survives_an_ssp_round_trip(tmp_path, c_fmus, jacobi):
    from fmpy.ssp.ssd import read_ssd

    from forklift_cosim.orchestration.interop.ssp import load_ssp
    from forklift_cosim.orchestration.interop.ssp_export import export_ssp

    path = system_file(tmp_path, c_fmus, TWO_TYPES.format(extra=""))
    system = load_toml_system(path)
    ssp = export_ssp(system, tmp_path / "types.ssp")
    read_ssd(str(ssp), validate=True)        # valid SSP 1.0, Enumerations and their items included
    imported = load_ssp(ssp)
    assert imported.component("a").parameters == {"gain": 3.0, "offset": 10, "mode": "rotate", "invert": True,
                                                   "prefix": "A:"}
    runs = {}
    for name, spec in (("toml", system), ("ssp", imported)):
        assert run_system(spec, trace_path=tmp_path / f"{name}.mcap", jacobi=jacobi).status == "ok"
        runs[name] = Trace(tmp_path / f"{name}.mcap").all_signals()
    for component in ("a", "b"):
        for variable, values in runs["toml"][component].items():
            assert list(values) == list(runs["ssp"][component][variable]), (component, variable)


def test_every_type_survives_an_integer_enumerations_export(tmp_path, c_fmus):
    # `export --enumerations integers` (libcosim, Ecos) on a foreign FMU with every type: the Enumeration
    # becomes an Integer in the copy, and the run is the TOML system's, every signal, as `trace diff` says
    from forklift_cosim.orchestration.interop.ssp import load_ssp
    from forklift_cosim.orchestration.interop.ssp_export import export_ssp
    from forklift_cosim.orchestration.trace.compare import diff

    system = load_toml_system(system_file(tmp_path, c_fmus, TWO_TYPES.format(extra="")))
    imported = load_ssp(export_ssp(system, tmp_path / "types.ssp", enumerations="integers"))
    assert imported.component("a").parameters["mode"] == 2 and imported.component("a").inputs["e_in"] == 3
    for name, spec in (("toml", system), ("ssp", imported)):
        assert run_system(spec, trace_path=tmp_path / f"{name}.mcap").status == "ok"
    assert Trace(tmp_path / "ssp.mcap").types("a")["e_out"] == "Integer"  # the copy's declaration
    result = diff(tmp_path / "toml.mcap", tmp_path / "ssp.mcap")
    assert result.ok and {d.fmi_type for d in result.signals} == {"Real", "Integer", "Enumeration", "Boolean",
                                                                  "String"}, result.text()


def test_trace_diff_compares_every_type_of_a_foreign_fmu(tmp_path, c_fmus, capsys):
    path = system_file(tmp_path, c_fmus, TWO_TYPES.format(extra=""))
    assert run(path, tmp_path) == 0
    same = tmp_path / "same.mcap"
    same.write_bytes((tmp_path / "trace.mcap").read_bytes())
    assert main(["trace", "diff", str(tmp_path / "trace.mcap"), str(same)]) == 0
    assert "(Boolean, Enumeration, Integer, Real, String)" in capsys.readouterr().out
    # another prefix for b: only b's String output differs, and a tolerance does not excuse a String
    changed = system_file(tmp_path, c_fmus, TWO_TYPES.format(extra="").replace('prefix = "B:"', 'prefix = "C:"'),
                          name="changed")
    assert main(["run", str(changed), "--out", str(tmp_path / "changed.mcap"), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["trace", "diff", str(tmp_path / "trace.mcap"), str(tmp_path / "changed.mcap"), "--tol", "1e9"]) == 1
    out = capsys.readouterr().out
    assert "1 beyond tolerance" in out and "DIFFERS b.s_out (String): 6 of 6 samples differ, first at t = 0 s: " \
        "A 'B:', B 'C:'" in out, out  # at t = 0 b's input is not connected yet


TYPED_OUTPUTS = {"r_out": "Real", "i_out": "Integer", "e_out": "Integer", "b_out": "Boolean", "s_out": "String"}


@pytest.mark.parametrize("form", ["osp", "ssp"])
def test_every_type_of_a_foreign_fmu_runs_in_libcosim_like_our_jacobi(form, c_fmus, tmp_path):
    # The Types FMU (tests/fmus_c): Real, Integer, Boolean, String and an Enumeration (an Integer in the
    # export's copy) set by the export, connected a -> b; every output at every 0.1 s step, both tools
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    from forklift_cosim.orchestration.interop.osp import export_osp
    from forklift_cosim.orchestration.interop.ssp_export import export_ssp

    log_output_level(CosimLogLevel.ERROR)
    system = load_toml_system(system_file(tmp_path, c_fmus, TWO_TYPES.format(extra="")))
    if form == "osp":
        execution = CosimExecution.from_osp_config_file(str(export_osp(system, tmp_path / "osp")))
    else:
        execution = CosimExecution.from_ssp_file(str(export_ssp(system, tmp_path / "t.ssp", enumerations="integers")))
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    getters = {"Real": observer.last_real_values, "Integer": observer.last_integer_values,
               "Boolean": observer.last_boolean_values, "String": observer.last_string_values}
    index = {name: execution.slave_index_from_instance_name(name) for name in ("a", "b")}
    references = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for name, i in index.items()}
    theirs = []
    for _ in range(5):
        assert execution.step(1), get_last_error_message()
        theirs.append({f"{name}.{variable}": getters[kind](i, [references[name][variable]])[0]
                       for name, i in index.items() for variable, kind in TYPED_OUTPUTS.items()})
    assert run_system(system, trace_path=tmp_path / "ours.mcap", jacobi=True).status == "ok"
    trace = Trace(tmp_path / "ours.mcap")
    signals = {name: trace.signals(name) for name in ("a", "b")}
    ours = [{f"{name}.{variable}": signals[name][variable][step] for name in ("a", "b") for variable in TYPED_OUTPUTS}
            for step in range(1, 6)]  # after the t = 0 row
    for row in theirs:
        for key, value in row.items():
            row[key] = value.decode() if isinstance(value, bytes) else float(value)
    assert theirs == ours and ours[-1]["b.s_out"] == "B:A:hello" and ours[-1]["a.i_out"] == 6


def test_an_event_after_the_stop_time_warns(tmp_path, c_fmus, capsys):
    body = 'stop_time = 0.2\n[components.a]\nfmu = "TYPES"\nperiod = 0.1\n' \
           '[[events]]\ntime = 0.5\naction = "override"\ntarget = "a.i_in"\nvalue = 3\n'
    path = system_file(tmp_path, c_fmus, body)
    assert run(path, tmp_path) == 0
    assert "events[0].time: 0.5 s is not before the stop time 0.2 s; the event never fires" in capsys.readouterr().err
