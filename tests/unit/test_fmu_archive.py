"""FMU archives: equal entries give equal bytes, and concurrent builds into one folder all succeed."""

from __future__ import annotations

import subprocess
import sys
import zipfile

from forklift_cosim.fmus.archive import write_fmu

WRITER = """
import sys
from pathlib import Path
from forklift_cosim.fmus.archive import write_fmu
for i in range(40):
    write_fmu(Path(sys.argv[1]), {"modelDescription.xml": b"<x/>" * 2000, "resources/a.txt": sys.argv[2].encode()})
"""


def test_equal_entries_give_equal_archives(tmp_path):
    entries = {"b.txt": b"2", "a.txt": b"1"}
    write_fmu(tmp_path / "one.fmu", entries)
    write_fmu(tmp_path / "two.fmu", dict(reversed(entries.items())))
    assert (tmp_path / "one.fmu").read_bytes() == (tmp_path / "two.fmu").read_bytes()


def test_processes_writing_one_fmu_at_once_all_succeed_and_leave_a_whole_archive(tmp_path):
    # One shared temporary name (<Model>.fmu.tmp) made one of several builds fail: 'No such file'.
    fmu = tmp_path / "Model.fmu"
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, str(fmu), str(n)], stderr=subprocess.PIPE, text=True)
               for n in range(4)]
    results = [(w.wait(timeout=300), w.stderr.read()) for w in writers]  # type: ignore[union-attr]
    assert all(code == 0 for code, _ in results), results
    with zipfile.ZipFile(fmu) as archive:
        assert archive.testzip() is None and archive.read("resources/a.txt") in {b"0", b"1", b"2", b"3"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Model.fmu"]  # no temporary left behind
