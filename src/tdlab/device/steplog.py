"""The drive's step log: one JSON object per line, flushed as written, then a summary line.

Each step line::

    {"step": 12, "t": 2.413, "raw": {...}, "faults": [null, "stale (640 ms old)", null],
     "whiskers": [false, false], "pose": [x, y, heading], "observation": [...], "state": 517,
     "action": 0, "action_name": "forward", "code": 1, "status": "accepted", "latency_ms": 3.1}

(``t`` in seconds since the drive started; ``observation``, ``state`` and
``action`` are null on a faulty step, whose ``code`` is the hold code.)  The
last line is ``{"summary": {"steps": …, "outcome": …, "exit_status": …,
"faults": …, "mean_period_ms": …, "started_at": <Unix time>, …}}``.  A log file that exists is refused
before the drive starts (:func:`check_new`); nothing is overwritten, and the file is created only when the
drive starts, so a refused start leaves no file behind (a retry with the same name is not refused).
"""

from __future__ import annotations

import json
import os


def check_new(path) -> None:
    """Refuse, before anything starts, a log ``path`` that exists or cannot be created (ValueError naming it).

    Nothing is created here: :class:`StepLog` creates the file (``O_EXCL``) when the drive starts.
    """
    if path is None:
        return
    if os.path.lexists(path):
        raise ValueError("--log {}: the file exists; choose another name".format(path))
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError("--log {}: cannot create it (no folder {})".format(path, folder))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError("--log {}: cannot create it (the folder {} is not writable)".format(path, folder))


class StepLog:
    """Writes JSON lines to a new file (``path`` None: nowhere)."""

    def __init__(self, path=None):
        self.path = path
        self._file = None
        if path is not None:
            try:
                # O_EXCL: never overwrite a user's file, even one created since we looked.
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                raise ValueError("--log {}: the file exists; choose another name".format(path)) from None
            except OSError as exc:
                raise ValueError("--log {}: cannot create it ({})".format(path, exc.strerror or exc)) from None
            self._file = os.fdopen(fd, "w", encoding="utf-8")

    def write(self, record: dict) -> None:
        if self._file is not None:
            self._file.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
