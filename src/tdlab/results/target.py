"""The output folder of a run, checked before training so that a run never fails at its last step.

A study's ``name`` is the user's text, and so is ``--out``.  The default run
folder ``runs/NAME`` must stay inside ``runs/`` whatever the name says (``/``,
``..``, an absolute path), and a folder that cannot be written (a name too
long for the file system, a parent that is a file or read-only) is refused
before any agent is trained, instead of after.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from tdlab.errors import UserError
from tdlab.excerpt import excerpt

RUNS_DIR = "runs"
#: Longest folder name made from a study's name (the file system allows 255 bytes, the staging name adds ~25).
MAX_NAME = 100
#: What the staging folder adds to the run folder's name (see ``rundir.staged_folder``).
STAGING_EXTRA = len(".") + len(".partial-") + 8


def folder_name(name: str) -> str:
    """A study's name as one safe folder name: letters, digits, ``.``, ``_`` and ``-``; no leading dot."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", str(name)).strip("-.")
    return safe[:MAX_NAME].rstrip("-.") or "study"


def default_folder(name: str) -> Path:
    """``runs/NAME``, with NAME made a single safe folder name (see :func:`folder_name`)."""
    return Path(RUNS_DIR) / folder_name(name)


def check_writable(target: str | Path) -> Path:
    """Refuse an output folder that cannot be created and written, before anything runs."""
    path = Path(target)
    shown = excerpt(str(path), 80)
    try:
        limit = os.pathconf(_existing_parent(path), "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        limit = 255
    for part in path.parts:
        if len(os.fsencode(part)) + (STAGING_EXTRA if part == path.name else 0) > limit:
            raise UserError(f"--out {shown}: the folder name {excerpt(part, 40)} is too long for this file system "
                            f"(at most {limit - STAGING_EXTRA} bytes)")
    try:
        path.exists()
    except OSError as exc:
        raise UserError(f"--out {shown}: cannot be used ({exc.strerror})") from None
    parent = _existing_parent(path)
    if not parent.is_dir():
        raise UserError(f"--out {shown}: {excerpt(str(parent), 60)} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"--out {shown}: {excerpt(str(parent), 60)} is not writable")
    return path


def _existing_parent(path: Path) -> Path:
    """The nearest existing folder above ``path`` (where the run folder will be created)."""
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent
