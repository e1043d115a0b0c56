"""Every bad input of issue 13 ends in exit 2 with one message naming the file or flag and the key,
and no traceback. One table: each case is a system file (or none), the command's arguments, and the
words the message must hold. The systems use the project's C test FMUs (tests/fmus_c): fast to load."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import pytest

from forklift_cosim.orchestration.cli import main

GOOD = """
name = "good"
stop_time = 0.3
connections = ["a.i_out -> b.i_in"]
[components.a]
fmu = "TYPES"
period = 0.1
[components.b]
fmu = "TYPES"
period = 0.1
"""


def with_lines(*lines: str, base: str = GOOD) -> str:
    return base + "\n".join(lines) + "\n"


def replaced(old: str, new: str) -> str:
    assert old in GOOD
    return GOOD.replace(old, new)


EVENT = '[[events]]\ntime = 0.1\naction = "{action}"\ntarget = "{target}"\nvalue = {value}'
OUT = "--out {tmp}/t.mcap"

# (id, system text or None, arguments (SYS: the system file, {tmp}: the test's folder), words in the message)
CASES = [
    # [recording]
    ("record_period_zero", with_lines("[recording]", "record_period = 0.0"), "run SYS", ["recording.record_period", "> 0"]),
    ("record_period_nan", with_lines("[recording]", "record_period = nan"), "run SYS", ["recording.record_period", "nan"]),
    ("scene_rate_zero", with_lines("[recording]", "scene_rate_hz = 0"), "run SYS", ["recording.scene_rate_hz"]),
    ("recording_unknown_key", with_lines("[recording]", "record_perod = 0.1"), "run SYS",
     ["recording.record_perod", "unknown key", "record_period"]),
    # huge times
    ("stop_time_1e300", replaced("stop_time = 0.3", "stop_time = 1e300"), "run SYS", ["stop_time", "longer"]),
    ("stop_time_flag_1e300", GOOD, "run SYS --stop-time 1e300", ["--stop-time", "longer"]),
    ("export_stop_time_1e300", GOOD, "export SYS --ssp {tmp}/x.ssp --stop-time 1e300", ["--stop-time", "longer"]),
    ("period_1e30", replaced("period = 0.1\n[components.b]", "period = 1e30\n[components.b]"), "run SYS",
     ["components.a.period", "longer"]),
    ("rate_1e-12", replaced("period = 0.1\n[components.b]", "rate_hz = 1e-12\n[components.b]"), "run SYS",
     ["components.a.rate_hz", "longer"]),
    # names
    ("instance_dotdot", replaced("[components.b]", '[components."../PWNED_comp"]').replace("a.i_out -> b.i_in", "")
     .replace('connections = [""]', "connections = []"), "run SYS", ["components.../PWNED_comp", "not valid as an instance name"]),
    ("instance_slash", replaced("[components.b]", '[components."x/y"]').replace('"a.i_out -> b.i_in"', ""), "run SYS",
     ["not valid as an instance name"]),
    ("instance_newline", replaced("[components.b]", '[components."x\\ny"]').replace('"a.i_out -> b.i_in"', ""),
     "run SYS", ["not valid as an instance name"]),
    ("instance_empty", replaced("[components.b]", '[components.""]').replace('"a.i_out -> b.i_in"', ""), "run SYS",
     ["not valid as an instance name"]),
    ("instance_300_chars", replaced("[components.b]", f"[components.{'c' * 300}]").replace('"a.i_out -> b.i_in"', ""),
     "run SYS", ["not valid as an instance name"]),
    ("system_name_escapes", replaced('name = "good"', 'name = "../../../x"'), "run SYS", ["name", "system name"]),
    # integers, min/max, NaN
    ("integer_2_32", with_lines("[components.a.inputs]", "i_in = 4294967296", base=GOOD.replace('"a.i_out -> b.i_in"', "")),
     "run SYS", ["components.a.inputs.i_in", "32-bit"]),
    ("set_integer_2_32", GOOD, "run SYS --set a.offset=4294967296", ["--set a.offset=4294967296", "32-bit"]),
    ("start_above_max", with_lines("[components.a.parameters]", "gain = 11.0"), "run SYS",
     ["components.a.parameters.gain", "above the variable's max 10"]),
    ("set_above_max", GOOD, "run SYS --set a.gain=11", ["--set a.gain=11", "above the variable's max 10"]),
    ("event_above_max", with_lines(EVENT.format(action="override", target="a.gain", value="11.0")), "run SYS",
     ["events[0].value", "above the variable's max 10"]),
    ("start_nan", with_lines("[components.a.inputs]", "r_in = nan"), "run SYS", ["components.a.inputs.r_in", "finite"]),
    ("event_inf", with_lines(EVENT.format(action="override", target="a.r_in", value="inf")), "run SYS",
     ["events[0].value", "finite"]),
    ("set_nan", GOOD, "run SYS --set a.r_in=nan", ["--set a.r_in=nan", "finite"]),
    ("bias_on_an_integer", with_lines(EVENT.format(action="bias", target="b.e_in", value="1")), "run SYS",
     ["events[0].action", "needs a Real input", "Enumeration"]),
    # nits
    ("order_duplicate", replaced("stop_time = 0.3", 'stop_time = 0.3\norder = ["a", "a"]'), "run SYS",
     ["order", "'a' more than once"]),
    ("fmu_suggestion", replaced('fmu = "TYPES"\nperiod = 0.1\n[components.b]', 'fmu = "PIDX"\nperiod = 0.1\n[components.b]')
     .replace('"a.i_out -> b.i_in"', ""), "run SYS --fmu-dir FMUS", ["components.a.fmu", "did you mean 'PID'"]),
    ("ssp_directory", None, "run {tmp}/dir.ssp", ["dir.ssp", "is a directory"]),
    ("ssp_corrupt_fmu", None, "run {tmp}/bad.ssp --step 0.1", ["bad.ssp", "source 'resources/bad.fmu'", "not an FMU"]),
    # output paths
    ("out_is_a_directory", GOOD, "run SYS --out {tmp}", ["--out", "is a directory"]),
    ("out_below_a_file", GOOD, "run SYS --out {tmp}/afile/t.mcap", ["--out", "afile is a file"]),
    ("out_dev_full", GOOD, "run SYS --out /dev/full", ["--out /dev/full", "not a regular file"]),
    ("out_missing_proc", GOOD, "run SYS --out /proc/no_such_dir/t.mcap", ["--out /proc/no_such_dir/t.mcap"]),
    ("metrics_below_a_file", GOOD, "run SYS --metrics {tmp}/afile/m.json " + OUT, ["--metrics", "afile is a file"]),
    ("fmu_dir_is_a_file", GOOD, "run SYS --fmu-dir {tmp}/afile " + OUT, ["--fmu-dir", "is a file"]),
    ("out_locked", GOOD, "run SYS --out {tmp}/locked.mcap", ["--out", "in use by process"]),
    ("campaign_out_is_a_file", GOOD, "campaign CAMPAIGN --out {tmp}/afile", ["--out", "afile: is a file"]),
    ("campaign_out_locked", GOOD, "campaign CAMPAIGN --out {tmp}/busy", ["--out", "in use by process"]),
    ("campaign_too_many_runs", GOOD, "campaign HUGE --list", ["expands to", "more than 100000"]),
    ("campaign_seed_wraps", GOOD, "campaign SEEDS --list", ["seed", "32-bit"]),
    ("export_ssp_directory", GOOD, "export SYS --ssp {tmp}", ["--ssp", "is a directory"]),
    ("export_osp_a_file", GOOD, "export SYS --osp {tmp}/afile", ["--osp", "is a file"]),
    ("trace_plot_txt", None, "trace plot {tmp}/good.mcap --out {tmp}/x.txt", ["--out", "x.txt", ".png"]),
    ("trace_export_no_signals", None, "trace export {tmp}/empty.mcap --csv {tmp}/csv", ["no signals recorded"]),
    # issue 27's small messages
    ("fmu_outside_the_folder", replaced('fmu = "TYPES"\nperiod = 0.1\n[components.b]',
                                        f'fmu = "{"../" * 40}etc/passwd"\nperiod = 0.1\n[components.b]'), "run SYS",
     ["system.toml: components.a.fmu: /etc/passwd", "not an FMU"]),
    ("campaign_fmu_outside_the_folder", replaced('fmu = "TYPES"\nperiod = 0.1\n[components.b]',
                                                 f'fmu = "{"../" * 40}etc/passwd"\nperiod = 0.1\n[components.b]'),
     "campaign CAMPAIGN --list", ["system.toml: components.a.fmu: /etc/passwd", "not an FMU"]),
    ("set_unknown_component", GOOD, "run SYS --set noinst.x=1", ["--set noinst.x=1", "no component 'noinst'"]),
    ("set_overflowing_number", GOOD, "run SYS --set a.r_in=1e400", ["--set a.r_in=1e400:", "finite"]),
    ("stop_time_zero", replaced("stop_time = 0.3", "stop_time = 0"), "run SYS", ["stop_time: must be > 0 s, got 0"]),
    ("stop_time_negative", replaced("stop_time = 0.3", "stop_time = -1"), "run SYS",
     ["stop_time: must be > 0 s, got -1"]),
    ("stop_time_flag_zero", GOOD, "run SYS --stop-time 0", ["--stop-time: must be > 0 s, got 0"]),
    ("stop_time_flag_negative", GOOD, "run SYS --stop-time -1", ["--stop-time: must be > 0 s, got -1"]),
    ("campaign_stop_time_zero", GOOD, "campaign STOP0 --list", ["defaults.stop_time: must be > 0 s, got 0"]),
    ("build_out_unwritable", None, "build --out /proc/forklift --only PID", ["--out /proc/forklift", "cannot create"]),
    ("build_out_read_only", None, "build --out /proc/self --only PID", ["--out /proc/self", "cannot write"]),
    ("trace_unknown_signal_tol", None, "trace diff {tmp}/good.mcap {tmp}/good.mcap --signal-tol a.nope=1",
     ["--signal-tol a.nope", "no signal"]),
]

BAD_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="bad">
  <ssd:System name="bad"><ssd:Elements>
    <ssd:Component name="c" type="application/x-fmu-sharedlibrary" source="resources/bad.fmu"/>
  </ssd:Elements></ssd:System>
</ssd:SystemStructureDescription>
"""

CAMPAIGN = """
[campaign]
name = "c"
system = "SYS"
[[scenarios]]
name = "s"
"""


@pytest.fixture(scope="module")
def traces(tmp_path_factory, c_fmus) -> Path:
    """good.mcap (a short run of GOOD) and empty.mcap (a run that records no signals)."""
    folder = tmp_path_factory.mktemp("traces")
    good = folder / "good.toml"
    good.write_text(GOOD.replace("TYPES", str(c_fmus["Types"])))
    assert main(["run", str(good), "--out", str(folder / "good.mcap"), "--quiet"]) == 0
    empty = folder / "empty.toml"
    empty.write_text(GOOD.replace("TYPES", str(c_fmus["Types"])).replace("period = 0.1\n", "period = 0.1\nrecord_every = 0\n"))
    assert main(["run", str(empty), "--out", str(folder / "empty.mcap"), "--quiet"]) == 0
    return folder


@pytest.mark.parametrize("case", CASES, ids=[case[0] for case in CASES])
def test_bad_input_ends_in_exit_2_with_a_message_naming_the_key(case, tmp_path, c_fmus, fmu_dir, traces, capsys):
    name, text, arguments, words = case
    system = tmp_path / "system.toml"
    if text is not None:
        system.write_text(text.replace("TYPES", str(c_fmus["Types"])))
    (tmp_path / "afile").write_text("a file")
    (tmp_path / "dir.ssp").mkdir()
    with zipfile.ZipFile(tmp_path / "bad.ssp", "w") as archive:
        archive.writestr("SystemStructure.ssd", BAD_SSD)
        archive.writestr("resources/bad.fmu", "not a zip")
    for trace in ("good.mcap", "empty.mcap"):
        (tmp_path / trace).write_bytes((traces / trace).read_bytes())
    campaign = tmp_path / "c.toml"
    campaign.write_text(CAMPAIGN.replace("SYS", str(system)))
    cases = "".join(f'[[scenarios.list]]\nname = "{n}"\n' for n in "xyz")
    (tmp_path / "huge.toml").write_text(CAMPAIGN.replace("SYS", str(system)) + "repeats = 50000\n" + cases)
    (tmp_path / "seeds.toml").write_text(CAMPAIGN.replace("SYS", str(system)) + "repeats = 2\nseed = 2147483647\n")
    (tmp_path / "stop0.toml").write_text(CAMPAIGN.replace("SYS", str(system)) + "[defaults]\nstop_time = 0\n")
    parent = str(os.getppid())  # a live process that is not us holds these locks
    (tmp_path / "locked.mcap.lock").write_text(parent)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / ".lock").write_text(parent)
    argv = (arguments.replace("SYS", str(system)).replace("FMUS", str(fmu_dir))
            .replace("CAMPAIGN", str(campaign)).replace("HUGE", str(tmp_path / "huge.toml"))
            .replace("SEEDS", str(tmp_path / "seeds.toml")).replace("STOP0", str(tmp_path / "stop0.toml"))
            .replace("{tmp}", str(tmp_path)).split())
    if argv[0] == "run" and "--out" not in argv and "--no-trace" not in argv:
        argv += ["--out", str(tmp_path / "default.mcap")]
    if argv[0] == "run":
        argv.append("--quiet")
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert "Traceback" not in out + err and "fcs_" not in err   # no temp path in a message
    message = [line for line in err.splitlines() if "error" in line]
    assert len(message) == 1, err
    assert "=inf" not in err  # a value is named as it was typed
    for word in words:
        assert word in err, (word, err)


def test_a_payload_event_beyond_the_plants_range_is_bad_input(tmp_path, fmu_dir, capsys):
    """1e308 kg used to overflow the plant's axle loads into NaN at run time (exit 1); the input's
    max (15 t, ten times the rated load) refuses it at load."""
    system = tmp_path / "payload.toml"
    system.write_text('name = "payload"\nstop_time = 0.2\n[components.plant]\nfmu = "ForkliftPlant"\n'
                      'rate_hz = 1000\nrole = "plant"\n'
                      + EVENT.format(action="override", target="plant.payload_mass", value="1e308") + "\n")
    code = main(["run", str(system), "--fmu-dir", str(fmu_dir), "--quiet", "--out", str(tmp_path / "t.mcap")])
    assert code == 2
    assert "events[0].value (plant.payload_mass)" in capsys.readouterr().err


@pytest.mark.parametrize("arguments, words", [
    ("run --stop-time abc", ["--stop-time", "invalid float value: 'abc'", "forklift-cosim run --help"]),
    ("campaign", ["campaign", "required: FILE"]),
    ("campaign smoke --workers 0", ["--workers", ">= 1"]),
    ("studies --workers 0", ["studies", "--workers", ">= 1"]),  # it became 1 silently
])
def test_a_usage_error_is_one_line_and_exit_2(arguments, words, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(arguments.split())
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert len(err.strip().splitlines()) == 1, err  # not the 7 lines of usage of issue 27
    for word in words:
        assert word in err, (word, err)


@pytest.mark.parametrize("make, flag", [
    (lambda d: None, "--out"),  # no summary.json: a report of nothing
    (lambda d: (d / "summary.json").write_text('{"runs": ['), "--out"),  # half written
    (lambda d: (d / "summary.json").write_text('{"runs": []}'), "--envelope"),  # a mistyped envelope folder
])
def test_studies_report_of_a_folder_without_a_campaign_is_one_line_exit_2(tmp_path, capsys, make, flag):
    """Both used to pass: a missing summary.json reached the user as an unexpected FileNotFoundError
    (exit 1), and a mistyped --envelope folder showed the claim as "not run" with exit 0."""
    out = tmp_path / "studies"
    out.mkdir()
    make(out)
    arguments = ["studies", "--report-only", "--out", str(out)]
    if flag == "--envelope":
        arguments += ["--envelope", str(tmp_path / "envelop")]
    code = main(arguments)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and "unexpected" not in err
    assert len([line for line in err.splitlines() if "error" in line]) == 1, err
    assert "summary" in err and (flag != "--envelope" or "--envelope" in err), err
