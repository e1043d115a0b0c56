"""Traces with every FMI type: read back in their types, exported, and compared by `trace diff`
(Real interpolated, Integer, Enumeration and Boolean held, String held and compared for equality)."""

from __future__ import annotations

import pytest

from forklift_cosim.orchestration.cli import main
from forklift_cosim.orchestration.trace.compare import diff
from forklift_cosim.orchestration.trace.reader import Trace, export
from recorded import TYPES, in_a_dying_child, write_typed  # tests/recorded.py


def test_every_type_reads_back_in_its_type(tmp_path):
    trace = Trace(write_typed(tmp_path / "a.mcap"))
    assert trace.types("switch") == {"t": "Real", "cmd": "Real", **TYPES}
    signals = trace.signals("switch")
    assert signals["label"].dtype == object and signals["label"][-1] == "phase 4"
    assert signals["count"][-1] == 20 and signals["mode"][49] == 2 and signals["on"][0] == 1.0
    assert signals["level"].dtype == float


def test_a_string_of_digits_stays_a_string(tmp_path):
    trace = Trace(write_typed(tmp_path / "a.mcap", change=lambda step, v: [*v[:4], str(step)]))
    assert trace.signals("switch")["label"][0] == "1"  # not 1.0: the schema says String


def test_a_typed_trace_diffed_with_itself_is_clean(tmp_path):
    path = write_typed(tmp_path / "a.mcap")
    result = diff(path, path)
    assert result.ok and {d.fmi_type for d in result.signals} == {"Real", *TYPES.values()}
    assert all(d.max_abs == 0 and d.differing == 0 and d.samples == 200 for d in result.signals)


@pytest.mark.parametrize("column, value, shown", [
    (4, "phase X", "DIFFERS switch.label (String): 1 of 200 samples differ, first at t = 1.2 s: "
                   "A 'phase 2', B 'phase X'"),
    (2, 2, "DIFFERS switch.mode (Enumeration): max |A-B| = 1 at t = 1.2 s, A 1, B 2 (tol 0.5)"),
    (3, False, "DIFFERS switch.on (Boolean): max |A-B| = 1 at t = 1.2 s, A 1, B 0 (tol 0.5)"),
    (1, 99, "DIFFERS switch.count (Integer): max |A-B| = 87 at t = 1.2 s, A 12, B 99 (tol 0.5)"),
])
def test_one_changed_sample_of_any_type_is_caught(tmp_path, capsys, column, value, shown):
    def change(step, values):
        return [*values[:column], value, *values[column + 1:]] if step == 120 else values

    a, b = write_typed(tmp_path / "a.mcap"), write_typed(tmp_path / "b.mcap", change=change)
    result = diff(a, b, tol=0.5)
    assert [d.signal for d in result.exceeded] == [f"switch.{list(TYPES)[column]}"]
    assert main(["trace", "diff", str(a), str(b), "--tol", "0.5"]) == 1
    assert shown in capsys.readouterr().out


def test_a_string_differs_whatever_the_tolerance(tmp_path):
    b = write_typed(tmp_path / "b.mcap", change=lambda step, v: [*v[:4], v[4].upper()])
    result = diff(write_typed(tmp_path / "a.mcap"), b, tol=1e300)
    assert [(d.signal, d.differing) for d in result.exceeded] == [("switch.label", 200)]


def test_discrete_signals_are_held_not_interpolated_between_times(tmp_path):
    # A every 5 ms, B every 10 ms: a Real ramp interpolates exactly; at A's 0.495 s, between B's 0.49 s
    # (mode 1) and 0.5 s (mode 2), B's held sample is A's mode 1, where interpolation would give 1.5
    finer = write_typed(tmp_path / "fine.mcap", steps=400, period_ns=5_000_000)
    result = {d.signal: d for d in diff(finer, write_typed(tmp_path / "a.mcap")).signals}
    assert result["switch.level"].max_abs < 1e-12
    for name in ("count", "mode", "on", "label"):
        assert result[f"switch.{name}"].max_abs == 0, result[f"switch.{name}"].text()


def test_an_unfinished_trace_compares_over_its_time(tmp_path):
    # a process that ends without finish() or any clean-up (os._exit, as after SIGKILL) leaves a .partial
    whole = write_typed(tmp_path / "a.mcap")
    assert in_a_dying_child(lambda: write_typed(tmp_path / "b.mcap", finish=None, alive=[])) == 0
    (unfinished,) = tmp_path.glob("b.mcap.*.partial")
    assert not Trace(unfinished).info()["complete"]
    result = diff(whole, unfinished)
    assert not result.exceeded and len(result.signals) == 6
    assert [p for p in result.problems if "A spans 0.01 .. 2 s, B spans 0.01 .." in p]
    assert diff(unfinished, unfinished).ok


def test_export_writes_each_type_as_its_own(tmp_path):
    parquet = pytest.importorskip("pyarrow.parquet")
    path = write_typed(tmp_path / "a.mcap")
    export(path, tmp_path / "pq", "parquet")
    table = parquet.ParquetFile(tmp_path / "pq" / "switch.parquet").read()  # read_table imports pandas, ~1.5 s
    assert {f.name: str(f.type) for f in table.schema} == {
        "t": "double", "cmd": "double", "level": "double", "count": "int64", "mode": "int64", "on": "bool",
        "label": "string"}
    assert table.column("label").to_pylist()[-1] == "phase 4"
    assert table.column("count").to_pylist() == Trace(path).signals("switch")["count"].tolist()  # (to_numpy: pandas)
    export(path, tmp_path / "csv", "csv")
    assert (tmp_path / "csv" / "switch.csv").read_text().splitlines()[1] == "0.01,0.5,0.01,0,1,True,phase 0"
