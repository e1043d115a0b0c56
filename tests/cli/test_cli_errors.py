"""Bad input gets a clear message naming the file and key, and exit code 2 (CLI in-process)."""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import pytest

from forklift_cosim.orchestration.cli.commands import main
from forklift_cosim.orchestration.forklift.app import load_system

BASE = """
name = "mini"
stop_time = 0.05
connections = [{connections}]

[components.ctrl]
fmu = "PID"
rate_hz = {ctrl_rate}
[components.ctrl.parameters]
kp = {kp}

[components.loop]
fmu = "CurrentLoop"
rate_hz = 10000
"""


def write_system(tmp_path: Path, connections='"ctrl.u -> loop.i_ref"', ctrl_rate=100, kp="1.0",
                 extra="") -> Path:
    path = tmp_path / "system.toml"
    path.write_text(BASE.format(connections=connections, ctrl_rate=ctrl_rate, kp=kp) + textwrap.dedent(extra))
    return path


def run(tmp_path, fmu_dir, path, *extra):
    return main(["run", str(path), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "t.mcap"), "--quiet", *extra])


@pytest.mark.parametrize("connections, message", [
    ('"ctrl.uu -> loop.i_ref"', "ctrl (PID) has no variable 'uu' (did you mean 'u'"),
    ('"ctrlx.u -> loop.i_ref"', "unknown instance 'ctrlx' (did you mean 'ctrl'"),
    ('"loop.i_ref -> ctrl.ref"', "loop.i_ref is an input, not an output"),
    ('"ctrl.u -> loop.voltage"', "loop.voltage is an output, not an input"),
    ('"ctrl.u -> loop.i_ref", "ctrl.u_unsat -> loop.i_ref"', "already has a writer"),
    ('"ctrl.u loop.i_ref"', "is not of the form 'instance.output -> instance.input'"),
])
def test_bad_connections(tmp_path, fmu_dir, capsys, connections, message):
    path = write_system(tmp_path, connections=connections)
    assert run(tmp_path, fmu_dir, path) == 2
    err = capsys.readouterr().err
    assert message in err
    assert str(path) in err and "connections[" in err


def test_parameter_of_the_wrong_type_names_file_and_key(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path, kp='"fast"')
    assert run(tmp_path, fmu_dir, path) == 2
    err = capsys.readouterr().err
    assert "components.ctrl.parameters.kp" in err and "Real" in err


def test_rate_that_is_not_a_multiple_of_the_base_tick(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path, ctrl_rate=30)
    assert run(tmp_path, fmu_dir, path) == 2
    assert "components.ctrl.rate_hz" in capsys.readouterr().err


def test_incommensurate_periods_are_named(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path, ctrl_rate=125)  # 8 ms and 0.1 ms: fine; 7 kHz is not a whole ns period
    assert run(tmp_path, fmu_dir, path) == 0
    path = write_system(tmp_path, ctrl_rate=7000)
    assert run(tmp_path, fmu_dir, path) == 2
    assert "7000 Hz" in capsys.readouterr().err


def test_missing_and_corrupt_fmu(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path, extra='[components.extra]\nfmu = "nothing_here.fmu"\nrate_hz = 100\n')
    assert run(tmp_path, fmu_dir, path) == 2
    assert "nothing_here.fmu: FMU not found" in capsys.readouterr().err
    (tmp_path / "broken.fmu").write_bytes(b"this is not a zip")
    path = write_system(tmp_path, extra='[components.extra]\nfmu = "broken.fmu"\nrate_hz = 100\n')
    assert run(tmp_path, fmu_dir, path) == 2
    assert "broken.fmu: not an FMU" in capsys.readouterr().err
    truncated = tmp_path / "truncated.fmu"
    shutil.copy(fmu_dir / "PID.fmu", truncated)
    truncated.write_bytes(truncated.read_bytes()[:2000])
    path = write_system(tmp_path, extra='[components.extra]\nfmu = "truncated.fmu"\nrate_hz = 100\n')
    assert run(tmp_path, fmu_dir, path) == 2
    assert "truncated.fmu" in capsys.readouterr().err


def test_unknown_key_and_invalid_toml(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path, extra='[components.ctrl2]\nfmu = "PID"\nrat_hz = 100\n')
    assert run(tmp_path, fmu_dir, path) == 2
    assert "components.ctrl2.rat_hz: unknown key (did you mean 'rate_hz'" in capsys.readouterr().err
    path.write_text("name = [unclosed")
    assert run(tmp_path, fmu_dir, path) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_unconnected_input_only_warns(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path)
    assert run(tmp_path, fmu_dir, path) == 0
    assert "input ctrl.meas is not connected" in capsys.readouterr().err


def test_bad_set_and_unknown_event_target(tmp_path, fmu_dir, capsys):
    path = write_system(tmp_path)
    assert run(tmp_path, fmu_dir, path, "--set", "ctrl.kq=2") == 2
    err = capsys.readouterr().err
    assert "--set ctrl.kq=2" in err and "has no variable 'kq' (did you mean 'kp'" in err
    path = write_system(tmp_path, extra='[[events]]\ntime = 0.01\naction = "override"\ntarget = "loop.i_reff"\nvalue = 1\n')
    assert run(tmp_path, fmu_dir, path) == 2
    assert "events[0].target" in capsys.readouterr().err


def test_parameter_below_its_min_is_refused_before_the_fmu_sees_it(tmp_path, fmu_dir, capsys):
    # min/max from modelDescription.xml are enforced on every value a user gives (engine/values.py)
    path = write_system(tmp_path, kp="-1.0")
    assert run(tmp_path, fmu_dir, path) == 2
    err = capsys.readouterr().err
    assert "components.ctrl.parameters.kp" in err and "-1.0 is below the variable's min 0" in err
    assert "Traceback" not in err and "Fatal py exception" not in err


def test_help_is_helpful(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["run", "--help"])
    assert exit_.value.code == 0
    assert "--set INST.VAR=VALUE" in capsys.readouterr().out


def test_builtin_system_loads():
    system = load_system("forklift")
    assert {c.name for c in system.components} == {"plant", "tracker", "steer_pid", "speed_pid", "steer_current",
                                                    "drive_current", "fork"}


def test_an_unexpected_error_is_one_line_and_a_traceback_file(tmp_path, monkeypatch, capsys):
    import forklift_cosim.fmus.builder as builder

    def broken(*args, **kwargs):
        raise RuntimeError("compiling the FMU loader failed")

    monkeypatch.setattr(builder, "build_all", broken)
    assert main(["build", "--out", str(tmp_path / "fmus")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.startswith("error: RuntimeError: compiling the FMU loader failed")
    log = Path(err.split("the traceback is in ")[1].split(";")[0])
    try:
        assert "Traceback (most recent call last)" in log.read_text() and "broken" in log.read_text()
    finally:
        log.unlink()
