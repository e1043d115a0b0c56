"""Output files: checked before a run, written atomically, and locked while a process writes them.

- `output_file(path, flag)`: a path a command will write: not a directory, below a directory
  that exists or can be made; otherwise BadInput naming the flag.
- `atomic_write(path, data)`: writes `<path>.<pid>.partial`, then renames it over `path`, so a
  reader never sees half a file and a failed write leaves the previous file intact.
- `leftover_partials(path)`: the partial files of `path` that a killed process left.
- `OutputLock(path)`: `<path>.lock` holds the writer's pid (created exclusively). A second
  writer gets BadInput "in use by process N"; a lock whose process is gone is taken over.
"""

from __future__ import annotations

import errno
import glob
import os
import re
import tempfile
from pathlib import Path

from forklift_cosim.orchestration.engine.errors import BadInput


def output_file(path: str | Path, flag: str) -> Path:
    """`path` as a file a command may write (its folder created), or BadInput naming `flag`."""
    path = Path(path)
    if path.is_dir():
        raise BadInput(f"{flag} {path}: is a directory; give a file name")
    if path.exists() and not path.is_file():
        raise BadInput(f"{flag} {path}: is not a regular file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise BadInput(f"{flag} {path}: {parent} is a file, not a directory")
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BadInput(f"{flag} {path}: cannot create its folder: {error.strerror or error}") from None
    if not os.access(path.parent, os.W_OK):
        raise BadInput(f"{flag} {path}: its folder {path.parent} is not writable")
    return path


def output_dir(path: str | Path, flag: str) -> Path:
    """`path` as a folder a command may write into (created), or BadInput naming `flag`."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise BadInput(f"{flag} {path}: is a file, not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BadInput(f"{flag} {path}: cannot create it: {error.strerror or error}") from None
    try:  # a folder that exists may still refuse files (read-only, /proc, another user's)
        tempfile.TemporaryFile(dir=path).close()
    except OSError as error:
        raise BadInput(f"{flag} {path}: cannot write into it: {error.strerror or error}") from None
    return path


def partial_path(path: Path) -> Path:
    """Where `path` is written before it is renamed into place."""
    return path.with_name(f"{path.name}.{os.getpid()}.partial")


PARTIAL_NAME = re.compile(r"(?P<target>.+)\.(?P<pid>\d+)\.partial")  # partial_path's names


def leftover_partials(path: str | Path) -> list[Path]:
    """The partial files of `path` (`<path>.<pid>.partial`) whose writing process is gone: killed
    before it could rename or remove them."""
    path = Path(path)
    found = []
    for candidate in sorted(path.parent.glob(f"{glob.escape(path.name)}.*.partial")):
        match = PARTIAL_NAME.fullmatch(candidate.name)
        if match and match["target"] == path.name and not process_alive(int(match["pid"])):
            found.append(candidate)
    return found


def atomic_write(path: str | Path, data: bytes | str, flag: str = "") -> None:
    """Write `data` to `path` through a partial file and a rename; an OSError becomes BadInput."""
    path = Path(path)
    temporary = partial_path(path)
    try:
        with open(temporary, "wb") as stream:
            stream.write(data.encode() if isinstance(data, str) else data)
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        where = f"{flag} {path}" if flag else str(path)
        raise BadInput(f"{where}: cannot write: {error.strerror or error}") from None


def process_alive(pid: int) -> bool:
    """Whether process `pid` exists (on this machine)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputLock:
    """`<path>.lock` while this process writes `path` (a file or a folder)."""

    def __init__(self, path: str | Path, flag: str = ""):
        self.path = Path(path)
        self.lock = self.path.with_name(self.path.name + ".lock") if not self.path.is_dir() \
            else self.path / ".lock"
        self.flag = flag
        self._held = False

    def acquire(self) -> "OutputLock":
        where = f"{self.flag} {self.path}" if self.flag else str(self.path)
        for _ in range(2):
            try:
                descriptor = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    owner = int(self.lock.read_text().strip() or "0")
                except (OSError, ValueError):
                    owner = 0
                if owner and owner != os.getpid() and process_alive(owner):
                    raise BadInput(f"{where}: in use by process {owner} (lock {self.lock})") from None
                self.lock.unlink(missing_ok=True)  # stale: its process is gone
                continue
            except OSError as error:
                if error.errno in (errno.EACCES, errno.EROFS, errno.ENOENT, errno.ENOTDIR):
                    raise BadInput(f"{where}: cannot write there: {error.strerror}") from None
                raise
            with os.fdopen(descriptor, "w") as stream:
                stream.write(str(os.getpid()))
            self._held = True
            return self
        raise BadInput(f"{where}: could not take the lock {self.lock}")

    def release(self) -> None:
        if self._held:
            self._held = False
            self.lock.unlink(missing_ok=True)

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
