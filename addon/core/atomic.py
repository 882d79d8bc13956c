"""Outputs that are whole or absent: every file the project writes goes through ``replace`` (``replace_all``
for files that belong together).

The data is written to a temporary file beside the target, flushed to the disk, read back by the caller's check,
and only then renamed over the target.  A full disk, a writer that fails without saying so (OpenVDB's and
OpenImageIO's C++ streams can), an exception or a SIGTERM (see ``terminate_cleanly``) leave the previous file as
it was and no temporary behind.  The temporary's name carries the host and process id, so that a later write to
the same output removes the temporaries of a process that was killed outright (SIGKILL, power loss).
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import uuid
from collections.abc import Callable
from pathlib import Path

_UMASK = os.umask(0o022)
os.umask(_UMASK)


class OutputError(OSError):
    """An output could not be written completely; the message names the output, not the temporary file."""


def _host() -> str:
    return socket.gethostname().replace(".", "_") or "host"


def temporary_path(path: Path) -> Path:
    """A hidden temporary beside ``path`` that keeps its suffix (image writers choose the format by it)."""
    token = f"{_host()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    return path.with_name(f".{path.name}.{token}.tmp{path.suffix}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove the temporaries that a killed process of this host left beside ``path``; returns them."""
    removed = []
    prefix = f".{path.name}."
    host = _host()
    if not path.parent.is_dir():
        return removed
    for tmp in path.parent.glob(f".{path.name}.*.tmp*"):
        token = tmp.name[len(prefix):].split(".tmp")[0]
        owner, _, rest = token.rpartition("-")          # host-pid-random
        owner_host, _, pid = owner.rpartition("-")
        if owner_host == host and pid.isdigit() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def _reason(exc: BaseException) -> str:
    text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    return text or type(exc).__name__


def check_writable(path: Path | str) -> Path:
    """Refuse, before any work, an output that is a folder, lies under a file, or whose folder is not writable."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise OutputError(f"cannot write {path}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"cannot write {path}: the folder {folder} is not writable")
    return path


def replace(path: Path | str, write: Callable[[Path], object], check: Callable[[Path], None]) -> Path:
    """Write ``path`` through ``write(temporary)``, verify it with ``check(temporary)`` (which raises if the file
    is not whole), then rename it over ``path``.  Raises OutputError naming ``path`` on any failure."""
    return replace_all([(path, write, check)])[0]


Output = tuple[Path | str, Callable[[Path], object], Callable[[Path], None]]


def replace_all(outputs: list[Output]) -> list[Path]:
    """``replace`` for files that belong together (a bake's levels): every (path, write, check) is written and
    checked before any is renamed, so a failure in one leaves all the previous files as they were."""
    paths = [check_writable(path) for path, _, _ in outputs]
    for path in paths:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: cannot make its folder ({_reason(exc)})") from exc
        remove_stale_temporaries(path)
    done: list[Path] = []
    try:
        for path, (_, write, check) in zip(paths, outputs):
            done.append(_written(path, write, check))
        for tmp, path in zip(done, paths):
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise OutputError(f"cannot write {path}: {_reason(exc)}") from exc
    finally:
        for tmp in done:
            tmp.unlink(missing_ok=True)         # the temporaries of a failure; renamed ones are gone already
    return paths


def _written(path: Path, write: Callable[[Path], object], check: Callable[[Path], None]) -> Path:
    """The temporary for ``path``, written, flushed and checked; removed and an OutputError raised on failure."""
    tmp = temporary_path(path)
    try:
        write(tmp)
        if not tmp.exists() or tmp.stat().st_size == 0:
            raise OutputError(f"cannot write {path}: nothing was written (is the disk full?)")
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        check(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)
    except OutputError:
        tmp.unlink(missing_ok=True)
        raise
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from exc
    return tmp


def terminate_cleanly() -> None:
    """Turn SIGTERM into SystemExit in the main thread, so that a terminated command line removes its temporary
    files and exits with 143 (128 + SIGTERM) instead of dying where it stands."""
    def handler(signum: int, frame: object) -> None:
        sys.exit(128 + signum)
    signal.signal(signal.SIGTERM, handler)
