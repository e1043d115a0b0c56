"""Trace tools: reading, streaming, export, plot, diff, and the `trace` commands' exit codes."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

from forklift_cosim.orchestration.engine.observer import ComponentInfo, RunInfo
from forklift_cosim.orchestration.engine.recorder import McapRecorder
from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.trace.plots import plot
from forklift_cosim.orchestration.trace.compare import diff
from forklift_cosim.orchestration.trace.reader import Trace, TraceError, export, info_text

PERIOD_NS = 10_000_000  # 100 Hz, recorded every step


def plant_values(t: float) -> list[float]:
    """plant outputs x, y, v at time t [s]."""
    return [t, 0.2 * t * t, 1.0 + 0.1 * t]


def tracker_values(t: float) -> list[float]:
    """tracker outputs lateral_error, u."""
    return [0.01 * math.sin(t), 2.0 * t]


COMPONENTS = {
    "plant": (("x", "y", "v"), {"x": "m", "y": "m", "v": "m/s"}, plant_values),
    "tracker": (("lateral_error", "u"), {"lateral_error": "m", "u": "rad"}, tracker_values),
}


def write_trace(path, steps=300, period_ns=PERIOD_NS, change=None, components=COMPONENTS, events=(), chunk_size=1 << 20):
    """A 100 Hz run of `components`; `change(name, t, values)` may alter the outputs before recording."""
    infos = tuple(ComponentInfo(name, name.title(), period_ns, ("cmd",), outputs, units)
                  for name, (outputs, units, _) in components.items())
    run = RunInfo("test-system", infos, period_ns, steps * period_ns, metadata={"seed": "1"},
                  attachments={"system.toml": b"x = 1"})
    recorder = McapRecorder(path, record_period_ns=period_ns, chunk_size=chunk_size)
    recorder.subscriptions(run)
    recorder.start(run)
    for step in range(1, steps + 1):
        t_ns = step * period_ns
        for index, (name, (_, _, values_at)) in enumerate(components.items()):
            values = values_at(t_ns / 1e9)
            if change:
                values = change(name, t_ns / 1e9, values)
            recorder.on_step(index, t_ns, [0.5], values)
    for t_ns, level, message in events:
        recorder.on_event(t_ns, level, "scenario", message)
    recorder.finish("ok")
    return path


@pytest.fixture(scope="module")
def trace_path(tmp_path_factory):
    """Written once: the tests only read it (plot() writes its default a.png beside it)."""
    return write_trace(tmp_path_factory.mktemp("trace") / "a.mcap", events=[(1_500_000_000, "warning", "slip")])


# --- reading ---------------------------------------------------------------------------------
def test_info_reports_channels_counts_rates_and_metadata(trace_path):
    info = Trace(trace_path).info()
    assert (info["complete"], info["status"]) == (True, "ok")
    assert (info["start_s"], info["end_s"], info["duration_s"]) == (0.01, 3.0, pytest.approx(2.99))
    channels = {c["topic"]: c for c in info["channels"]}
    assert channels["/signals/plant"]["messages"] == 300 and channels["/signals/tracker"]["messages"] == 300
    assert channels["/signals/plant"]["rate_hz"] == pytest.approx(300 / 2.99)
    assert channels["/signals/plant"]["schema"] == "Plant signals"
    assert channels["/events"]["messages"] == 2 and channels["/events"]["schema"] == "foxglove.Log"
    assert info["metadata"]["run"]["seed"] == "1"
    assert info["attachments"] == {"system.toml": 5}
    text = info_text(trace_path)
    for expected in ("complete, status ok", "system test-system", "/signals/tracker", "system.toml (5 B)",
                     "1.5000 s  warning  scenario: slip"):
        assert expected in text


def test_signals_variables_units(trace_path):
    trace = Trace(trace_path)
    assert trace.components() == ["plant", "tracker"]
    assert trace.variables("tracker") == ["t", "cmd", "lateral_error", "u"]
    assert trace.units("plant") == {"t": "s", "cmd": "", "x": "m", "y": "m", "v": "m/s"}
    signals = trace.signals("plant")
    t = np.arange(1, 301) * PERIOD_NS / 1e9
    np.testing.assert_array_equal(signals["t"], t)
    np.testing.assert_array_equal(signals["y"], [plant_values(s)[1] for s in t])
    with pytest.raises(TraceError, match="no component 'fork'; recorded: plant, tracker"):
        trace.signals("fork")


# ~1.5 CPU-s, all of it pandas' first import: no other test of the default suite imports pandas. The one
# guard of Trace.dataframe, a DataFrame of signals(), which test_signals_variables_units guards.
@pytest.mark.slow
def test_dataframe_holds_the_signals_as_columns(trace_path):
    pandas = pytest.importorskip("pandas")
    frame = Trace(trace_path).dataframe("tracker")
    assert isinstance(frame, pandas.DataFrame)
    assert list(frame.columns) == ["t", "cmd", "lateral_error", "u"] and len(frame) == 300
    np.testing.assert_array_equal(frame["u"], Trace(trace_path).signals("tracker")["u"])


def _streaming_peak(trace: Trace, steps: int, block_rows: int) -> int:
    """Peak bytes allocated while streaming the plant's `steps` rows in blocks (checked: in time order,
    none too long, all of them)."""
    trace.info()  # index outside the measurement
    tracemalloc.start()
    blocks, last_t = 0, 0.0
    for block in trace.iter_signals("plant", chunk_size=block_rows):
        assert len(block["t"]) <= block_rows
        assert block["t"][0] > last_t  # blocks follow each other in time
        last_t = block["t"][-1]
        blocks += 1
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert (blocks, last_t) == (steps // block_rows, steps * PERIOD_NS / 1e9)
    return peak


def test_streaming_read_uses_bounded_memory(tmp_path):
    # 750 and 3000 steps in chunks of 16 KiB (~130 messages): 6 and 24 chunks, and as many blocks of 125
    # rows. The peaks scale with the chunk and the block (measured: 104 and 109 kB here, 418 and 415 kB
    # at four times each size, whose tracemalloc'd reads cost 1.5 CPU-s), so a quarter checks the same.
    peaks, traces = {}, {}
    for steps in (750, 3_000):
        traces[steps] = Trace(write_trace(tmp_path / f"{steps}.mcap", steps=steps,
                                          components={"plant": COMPONENTS["plant"]}, chunk_size=1 << 14))
        peaks[steps] = _streaming_peak(traces[steps], steps, block_rows=125)
    tracemalloc.start()
    traces[3_000].signals("plant")
    _, whole_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # Streaming holds one decompressed chunk and one block, whatever the length of the run ...
    assert peaks[3_000] < 1.3 * peaks[750]
    # ... while a whole read grows with it.
    assert peaks[3_000] < whole_peak / 3


def test_rows_come_back_in_time_order_even_if_written_out_of_order(tmp_path):
    info = ComponentInfo("c", "C", PERIOD_NS, (), ("u",))
    recorder = McapRecorder(tmp_path / "o.mcap")
    run = RunInfo("s", (info,), PERIOD_NS, 1)
    recorder.subscriptions(run)
    recorder.start(run)
    for t_ns, u in ((20_000_000, 2.0), (10_000_000, 1.0), (30_000_000, 3.0)):
        recorder.on_step(0, t_ns, [], [u])
    recorder.finish("ok")
    signals = Trace(tmp_path / "o.mcap").signals("c")
    assert signals["t"].tolist() == [0.01, 0.02, 0.03] and signals["u"].tolist() == [1.0, 2.0, 3.0]


# --- export ----------------------------------------------------------------------------------
def test_export_csv_writes_one_file_per_component_with_its_columns(trace_path, tmp_path):
    files = export(trace_path, tmp_path / "csv", "csv", chunk_size=64)  # several blocks per file
    assert sorted(f.name for f in files) == ["plant.csv", "tracker.csv"]
    with open(tmp_path / "csv" / "tracker.csv", newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["t", "cmd", "lateral_error", "u"]
    assert len(rows) == 301
    t = float(rows[150][0])
    assert [float(value) for value in rows[150][2:]] == tracker_values(t)  # full precision


def test_export_parquet_keeps_units(trace_path, tmp_path):
    parquet = pytest.importorskip("pyarrow.parquet")
    export(trace_path, tmp_path / "pq", "parquet")
    table = parquet.ParquetFile(tmp_path / "pq" / "plant.parquet").read()  # read_table imports pandas, ~1.5 s
    assert table.column_names == ["t", "cmd", "x", "y", "v"] and table.num_rows == 300
    assert table.schema.field("v").metadata == {b"unit": b"m/s"}
    assert table.column("x").to_pylist() == Trace(trace_path).signals("plant")["x"].tolist()  # (to_numpy: pandas)


# --- plot ------------------------------------------------------------------------------------
def test_plot_writes_a_png_of_the_default_and_named_signals(trace_path, tmp_path):
    default = plot(trace_path)
    assert default == trace_path.with_suffix(".png")
    named = plot(trace_path, signals=["tracker.u", "plant.y"], out=tmp_path / "named.png")
    for png in (default, named):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    with pytest.raises(TraceError, match="no variable 'w'"):
        plot(trace_path, signals=["plant.w"], out=tmp_path / "bad.png")
    with pytest.raises(TraceError, match="component.variable"):
        plot(trace_path, signals=["v"], out=tmp_path / "bad.png")


# --- diff ------------------------------------------------------------------------------------
def test_identical_traces_do_not_differ(trace_path, tmp_path):
    copy = write_trace(tmp_path / "b.mcap")
    result = diff(trace_path, copy)
    assert result.ok and len(result.signals) == 7  # cmd, x, y, v; cmd, lateral_error, u
    assert all(d.max_abs == 0.0 for d in result.signals)
    assert main(["trace", "diff", str(trace_path), str(copy)]) == 0


def test_diff_names_the_signal_that_changed(trace_path, tmp_path, capsys):
    def bump(name, t, values):
        return [values[0], values[1] + (0.5 if t >= 2.0 else 0.0)] if name == "tracker" else values

    changed = write_trace(tmp_path / "b.mcap", change=bump)
    result = diff(trace_path, changed, tol=0.1)
    assert [d.signal for d in result.exceeded] == ["tracker.u"]
    worst = result.exceeded[0]
    assert worst.max_abs == pytest.approx(0.5) and worst.t_at_max == pytest.approx(2.0)

    assert main(["trace", "diff", str(trace_path), str(changed), "--tol", "0.1"]) == 1
    out = capsys.readouterr().out
    assert "DIFFERS tracker.u" in out and "plant." not in out
    assert main(["trace", "diff", str(trace_path), str(changed), "--tol", "0.1", "--signal-tol", "tracker.u=0.6"]) == 0
    assert main(["trace", "diff", str(trace_path), str(changed), "--signal-tol", "tracker=1"]) == 0  # whole component
    assert main(["trace", "diff", str(trace_path), str(changed), "--signal", "plant"]) == 0


def test_diff_interpolates_b_onto_a_times(trace_path, tmp_path):
    # B every 3 ms, mostly between A's samples: a linear signal interpolates exactly, a
    # parabola a t^2 within the chord error a h^2 / 4.
    h = 0.003
    finer = write_trace(tmp_path / "fine.mcap", steps=1000, period_ns=round(h * 1e9))
    result = diff(trace_path, finer)
    by_name = {d.signal: d.max_abs for d in result.signals}
    assert by_name["plant.x"] < 1e-12 and by_name["tracker.u"] < 1e-12
    assert 0.5 * 0.2 * h**2 / 4 < by_name["plant.y"] <= 0.2 * h**2 / 4 + 1e-12
    assert diff(trace_path, finer, tol=1e-6).ok


def test_diff_reports_time_range_and_missing_components(trace_path, tmp_path):
    shorter = write_trace(tmp_path / "short.mcap", steps=200)
    result = diff(trace_path, shorter, tol=1.0)
    assert not result.exceeded and not result.ok
    assert any("A spans 0.01 .. 3 s, B spans 0.01 .. 2 s" in problem for problem in result.problems)
    plant_only = write_trace(tmp_path / "plant.mcap", components={"plant": COMPONENTS["plant"]})
    result = diff(trace_path, plant_only)
    assert result.problems == [f"component 'tracker' only in {trace_path}"] and not result.ok


def test_diff_counts_nan_against_a_number_as_a_difference(trace_path, tmp_path):
    def break_y(name, t, values):
        return [values[0], math.nan, values[2]] if name == "plant" and t > 2.5 else values

    broken = write_trace(tmp_path / "nan.mcap", change=break_y)
    result = diff(trace_path, broken, tol=1e9)
    assert [(d.signal, d.max_abs) for d in result.exceeded] == [("plant.y", math.inf)]
    assert diff(broken, broken).ok  # NaN where both are NaN is no difference


# --- command line ----------------------------------------------------------------------------
def test_bad_input_exits_2_naming_the_file(tmp_path, capsys):
    missing = tmp_path / "missing.mcap"
    assert main(["trace", "info", str(missing)]) == 2
    assert f"{missing}: no such trace file" in capsys.readouterr().err
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not an mcap file at all")
    for argv in (["info", str(garbage)], ["diff", str(garbage), str(garbage)], ["export", str(garbage), "--csv", str(tmp_path)]):
        assert main(["trace", *argv]) == 2
        assert str(garbage) in capsys.readouterr().err


def test_commands_run_and_print(trace_path, tmp_path, capsys):
    assert main(["trace", "info", str(trace_path)]) == 0
    assert "/signals/plant" in capsys.readouterr().out
    assert main(["trace", "export", str(trace_path), "--csv", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "plant.csv").is_file()
    assert main(["trace", "plot", str(trace_path), "plant.v", "--out", str(tmp_path / "v.png")]) == 0
    assert (tmp_path / "v.png").is_file()
    assert main(["trace", "plot", str(trace_path), "plant.nothing"]) == 2


@pytest.mark.parametrize("command, expected", [
    ("info", "trace info runs/demo/trace.mcap"),
    ("plot", "plant.v speed_pid.u --out"),
    ("export", "--parquet"),
    ("diff", "--signal-tol plant.x=1e-3"),
])
def test_help_has_examples(command, expected, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["trace", command, "--help"])
    assert exit_info.value.code == 0
    assert expected in capsys.readouterr().out


def test_bad_tolerance_is_an_argument_error(trace_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["trace", "diff", str(trace_path), str(trace_path), "--signal-tol", "plant.x"])
    assert exit_info.value.code == 2


def test_importing_the_trace_commands_loads_no_heavy_library():
    code = ("import sys, forklift_cosim.orchestration.trace.reader, forklift_cosim.orchestration.cli.trace; "
            "print(sorted(m for m in ('numpy', 'matplotlib', 'pandas', 'pyarrow') if m in sys.modules))")
    output = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert output.strip() == "[]"
