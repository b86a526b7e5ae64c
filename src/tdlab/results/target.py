"""The output folder of a run, checked before training so that a run never fails at its last step.

A study's ``name`` is the user's text, and so is ``--out``.  The default run
folder ``runs/NAME`` must stay inside ``runs/`` whatever the name says (``/``,
``..``, an absolute path), and a folder that cannot be written (a name too
long for the file system, a parent that is a file or read-only) is refused
before any agent is trained, instead of after.

Nor may ``--out`` name a place whose replacement would destroy the user's
files (:func:`check_location`): the current folder, one of its ancestors, the
home folder (or one above it) or ``/`` — also when spelt ``''``, ``.``, ``..``
or reached through symbolic links — and never a symbolic link itself.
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
#: What the staging folders add to the run folder's name (``.NAME.replaced-XXXXXXXX``, see ``rundir.staged_folder``).
STAGING_EXTRA = len(".") + len(".replaced-") + 8


def folder_name(name: str) -> str:
    """A study's name as one safe folder name: letters, digits, ``.``, ``_`` and ``-``; no leading dot."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", str(name)).strip("-.")
    return safe[:MAX_NAME].rstrip("-.") or "study"


def default_folder(name: str) -> Path:
    """``runs/NAME``, with NAME made a single safe folder name (see :func:`folder_name`)."""
    return Path(RUNS_DIR) / folder_name(name)


def check_location(target: str | Path, flag: str = "--out") -> Path:
    """Refuse an output folder that is, or holds, the current folder, the home folder or ``/``, or is a symbolic link."""
    path = Path(target)
    shown = excerpt(str(target), 80)
    try:
        return _check_location(path, flag, shown)
    except OSError as exc:
        raise UserError(f"{flag} {shown}: cannot be used ({exc.strerror})") from None


def _check_location(path: Path, flag: str, shown: str) -> Path:
    if path.is_symlink():
        raise UserError(f"{flag} {shown}: is a symbolic link; give the folder itself (tdlab never writes or "
                        "deletes through a link)")
    resolved = path.resolve()
    here = Path.cwd().resolve()
    try:
        home: Path | None = Path.home().resolve()
    except (KeyError, RuntimeError):  # no home folder known
        home = None
    what = None
    if resolved == Path(resolved.anchor):
        what = "the root folder /"
    elif resolved == here:
        what = "the current folder"
    elif resolved in here.parents:
        what = "a folder that holds the current folder"
    elif home is not None and resolved == home:
        what = "your home folder"
    elif home is not None and resolved in home.parents:
        what = "a folder that holds your home folder"
    if what is not None:
        raise UserError(f"{flag} {shown}: is {what}; --out names the run's own folder, which tdlab "
                        "replaces whole, so give a new one (such as runs/NAME)")
    return path


def check_writable(target: str | Path) -> Path:
    """Refuse an output folder that cannot be created and written (or is not a safe place), before anything runs."""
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
    check_location(path)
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
