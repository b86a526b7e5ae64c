"""One writer per output folder: an exclusive OS lock that dies with the process holding it.

A run that writes ``OUT`` holds ``fcntl.flock`` on the hidden file
``.NAME.tdlab-lock`` beside ``OUT`` (in its parent, so the lock file never sits
in the folder the user reads, and it exists before ``OUT`` does).  The lock
belongs to the open file, not to the file's existence: when the process ends
(even by ``SIGKILL``) the kernel releases it, so a killed run never leaves a
stale lock.  A run that ends normally also removes the lock file; a killed one
leaves it empty of meaning (and hidden), and the next run on ``OUT`` reuses it.

The holder writes its pid, start time and command into the file, so a second
run is refused at once with a message naming the running one.  A process may
take the same lock again while it holds it (``tdlab.run`` holds it and
``Results.save`` asks for it once more): only the outermost release unlocks.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from tdlab.errors import UserError
from tdlab.excerpt import excerpt, shorten

LOCK_SUFFIX = ".tdlab-lock"
#: Locks this process holds: lock file path → [file descriptor, depth].
_HELD: dict[str, list[int]] = {}


def lock_file(target: str | Path) -> Path:
    """The lock file of the output folder ``target``: ``.NAME.tdlab-lock`` in its (resolved) parent."""
    resolved = Path(target).resolve()
    return resolved.parent / f".{resolved.name}{LOCK_SUFFIX}"


def describe_command() -> str:
    """This process's command line, as a user would recognise it (``tdlab run study.yaml --out runs/x``)."""
    argv = list(sys.argv)
    if argv and Path(argv[0]).name in ("cli.py", "tdlab", "__main__.py"):
        argv[0] = "tdlab"
    return " ".join(argv)


@contextmanager
def folder_lock(target: str | Path, command: str | None = None) -> Iterator[bool]:
    """Hold the exclusive lock of ``target`` for the block; yields True when this call took it (not re-entered).

    Another process holding it: a :class:`UserError` naming that process, raised at once (no waiting).
    """
    path = lock_file(target)
    key = str(path)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield False
        finally:
            _HELD[key][1] -= 1
        return
    created = _make_parents(path.parent)
    try:
        fd = _acquire(path, target)
    except BaseException:
        _remove_empty(created)
        raise
    _HELD[key] = [fd, 1]
    try:
        _write_holder(fd, command or describe_command())
        yield True
    finally:
        del _HELD[key]
        _release(path, fd)
        _remove_empty(created)


def _acquire(path: Path, target: str | Path) -> int:
    """Open (or create) the lock file and lock it without waiting; refuse if another process holds it."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise UserError(f"--out {excerpt(str(target), 80)}: its lock file {path.name} is a symbolic link; "
                                "remove it (tdlab never follows one)") from None
            raise UserError(f"--out {excerpt(str(target), 80)}: cannot create its lock file {path.name} "
                            f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise UserError(f"--out {excerpt(str(target), 80)}: another tdlab run is writing this folder "
                            f"({holder}); wait for it to end, or choose another folder") from None
        # The holder removes the file when it ends: if it did so between our open and our lock, we
        # locked a file nobody else will see, so start again with the file now at that path.
        try:
            same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def _write_holder(fd: int, command: str) -> None:
    record = {"pid": os.getpid(), "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
              "command": shorten(command, 160)}
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps(record).encode(), 0)


def _read_holder(fd: int) -> str:
    """``'pid 123, started …: tdlab run …'`` from the lock file (what is known of it)."""
    try:
        record = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
    except ValueError:
        record = {}
    if not isinstance(record, dict) or "pid" not in record:
        return "a process that is just starting"
    return f"pid {record.get('pid')}, started {record.get('started', '?')}: {shorten(str(record.get('command', '?')), 100)}"


def _release(path: Path, fd: int) -> None:
    """Remove the lock file (while still holding it, so no one locks the old file after us), then unlock."""
    try:
        if os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino:
            os.unlink(path)
    except OSError:
        pass
    os.close(fd)


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; return the ones made (innermost first), to undo on the way out."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for number, made in enumerate(reversed(missing)):
        try:
            made.mkdir()
        except FileExistsError:
            pass
        except OSError as exc:
            _remove_empty(missing[len(missing) - number:])
            raise UserError(f"--out: cannot create the folder {excerpt(str(made), 80)} ({exc.strerror})") from None
    return missing


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders :func:`_make_parents` made if they are still empty (a refused run leaves nothing)."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return
