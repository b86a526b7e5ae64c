"""Run folders: writing them atomically, owning only what tdlab wrote, and reading them back.

A run folder holds ``config.yaml`` (the resolved study: enough to rerun it),
``episodes.parquet``, ``agents.csv``, ``summary.csv``, ``learned.npz`` (every
agent's weights or Q-table and its random features, as plain arrays: never
pickle), ``snapshots.npz`` (the Q-tables at the study's snapshot moments, if any),
``run.json`` (how and how fast it ran) and ``plots/``.

Everything is written into a hidden sibling folder first and renamed into
place at the end, so an interrupted run never leaves a folder that looks
complete, and an existing non-empty folder is only replaced with ``force``.
While a run is under way its finished work is kept in ``KEPT_DIR`` inside the
folder, and the episode rows that work covers in ``KEPT_RECORDS_DIR`` beside
it (see :mod:`tdlab.executors.resume`); such a folder is continued with
``resume`` and is not a run folder.

tdlab deletes only what it wrote.  A run folder is tdlab's when its
``run.json`` carries :data:`SIGNATURE` under :data:`SIGNATURE_KEY`; kept work
is tdlab's when ``KEPT_DIR`` holds :data:`KEPT_MARKER` (written by
:func:`mark_kept_work` when the kept work is created).  ``force`` replaces a
folder only when every entry in it is tdlab's (:func:`foreign_entries` names
the others); a symbolic link is never followed and always foreign.  One
process writes a folder at a time (:func:`sole_writer`, an OS lock), and the
staging folders a killed write left beside it are tidied when the next writer
takes the lock (:func:`tidy_interrupted_writes`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from tdlab.errors import UserError

CONFIG_FILE = "config.yaml"
EPISODES_FILE = "episodes.parquet"
AGENTS_FILE = "agents.csv"
SUMMARY_FILE = "summary.csv"
LEARNED_FILE = "learned.npz"
SNAPSHOTS_FILE = "snapshots.npz"
RUN_FILE = "run.json"
PLOTS_DIR = "plots"
#: The hidden folder of an unfinished run's kept work, inside its output folder.
KEPT_DIR = ".tdlab-resume"
#: Beside it, the episode rows the kept work covers (Parquet parts, see :mod:`tdlab.engine.spill`).
KEPT_RECORDS_DIR = ".tdlab-resume-records"
#: ``run.json``'s key and value that say tdlab wrote the folder (``force`` replaces only such a folder).
SIGNATURE_KEY = "signature"
SIGNATURE = "tdlab run folder"
#: Inside ``KEPT_DIR``: the file that says tdlab made this kept work.
KEPT_MARKER = ".tdlab-kept-work"
#: Inside a staging folder: the file that says tdlab made it (removed just before it becomes the run folder).
STAGE_MARKER = ".tdlab-staging"
#: The files of a run folder; ``PLOTS_DIR`` holds only figures (``*.png``) and ``skipped.txt``.
RUN_FOLDER_FILES = (CONFIG_FILE, EPISODES_FILE, AGENTS_FILE, SUMMARY_FILE, LEARNED_FILE, SNAPSHOTS_FILE, RUN_FILE)
#: Names of the files in ``KEPT_RECORDS_DIR`` (:mod:`tdlab.engine.spill`'s parts, and one being moved there).
RECORD_PART = re.compile(r"\.?part-[0-9a-f]+-[0-9]+\.parquet(\.moving)?")
#: Foreign entries a refusal names.
NAMED_ENTRIES = 3


def holds_kept_work(directory: str | Path) -> bool:
    """Whether a folder holds the kept work of an unfinished run."""
    return (Path(directory) / KEPT_DIR).is_dir()


def check_target(directory: str | Path, force: bool = False, resume: bool = False) -> Path:
    """Refuse a target that exists and is not an empty folder, unless ``force`` and every entry is tdlab's.

    With ``resume`` the target may (and should) hold an unfinished run's kept
    work; without it, such a folder is refused (unless ``force``) so that the
    kept work is not thrown away by mistake.  A folder holding anything tdlab
    did not write is refused in every case, naming the first such entries.
    """
    from tdlab.results.target import check_location

    path = check_location(directory)
    shown = _shown(path)
    if force and resume:
        raise UserError("--resume and --force: choose one (continue the kept work, or replace the folder)")
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {shown}: exists and is not a folder")
    if not path.is_dir() or not any(path.iterdir()):
        return path
    foreign = foreign_entries(path)
    if resume:
        if holds_kept_work(path) and not foreign:
            return path
        if holds_kept_work(path):
            raise UserError(f"--resume: {shown} holds files tdlab did not write beside the kept work "
                            f"({name_entries(foreign)}); move them out first (writing the run folder replaces it)")
        if is_run_folder(path):
            raise UserError(f"--resume: {shown} is a finished run folder; there is nothing to resume")
        raise UserError(f"--resume: {shown} holds no kept work of a tdlab run (no {KEPT_DIR}/ in it)")
    if foreign:
        raise UserError(f"--out {shown}: the folder is not empty and holds files tdlab did not write "
                        f"({name_entries(foreign)}); choose another folder (--force replaces only an empty folder "
                        "or a tdlab run folder); nothing was changed")
    if force:
        return path
    if holds_kept_work(path):
        raise UserError(f"--out {shown}: holds the kept work of an unfinished run; pass --resume to continue it, "
                        "or --force to discard it")
    raise UserError(f"--out {shown}: the folder is not empty (a tdlab run folder); choose another or pass --force "
                    "to replace it")


def _shown(path: str | Path) -> str:
    from tdlab.excerpt import shorten

    return shorten(str(path), 80)


# ---------------------------------------------------------------------------- what tdlab owns
def mark_kept_work(folder: str | Path) -> Path:
    """Create the kept-work folder ``folder`` (``OUT/KEPT_DIR``) with the marker that says tdlab made it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    marker = folder / KEPT_MARKER
    if not marker.is_file():
        marker.write_text("The kept work of an unfinished tdlab run: `tdlab run STUDY --out FOLDER --resume` "
                          "continues it.\n")
    return folder


def is_signed_run_folder(directory: str | Path) -> bool:
    """Whether ``directory/run.json`` is a plain file carrying tdlab's signature."""
    run_file = Path(directory) / RUN_FILE
    try:
        if run_file.is_symlink() or not run_file.is_file() or run_file.stat().st_size > 16 * 2**20:
            return False
        record = json.loads(run_file.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(record, dict) and record.get(SIGNATURE_KEY) == SIGNATURE


def holds_own_kept_work(directory: str | Path) -> bool:
    """Whether ``directory/KEPT_DIR`` is a real folder that tdlab made (its marker, or empty: made just now)."""
    folder = Path(directory) / KEPT_DIR
    if folder.is_symlink() or not folder.is_dir():
        return False
    marker = folder / KEPT_MARKER
    return (marker.is_file() and not marker.is_symlink()) or not any(folder.iterdir())


def foreign_entries(directory: str | Path) -> list[str]:
    """The entries of ``directory`` that tdlab did not write (sorted; a folder ends in ``/``, a link in ``@``).

    tdlab's entries are a signed run folder's files and figures, its kept work
    and the records beside it; each must be a plain file or folder all the way
    down: a symbolic link, a device or a socket anywhere makes its entry foreign.
    """
    path = Path(directory)
    signed = is_signed_run_folder(path)
    kept = holds_own_kept_work(path)
    foreign = []
    with os.scandir(path) as entries:
        for entry in sorted(entries, key=lambda e: e.name):
            name = entry.name
            if signed and name in RUN_FOLDER_FILES and entry.is_file(follow_symlinks=False):
                continue
            if signed and name == PLOTS_DIR and _plain_tree(entry.path, _is_figure, nested=False):
                continue
            if kept and name == KEPT_DIR and _plain_tree(entry.path):
                continue
            if name == KEPT_RECORDS_DIR and _plain_tree(entry.path, RECORD_PART.fullmatch, nested=False):
                continue
            foreign.append(name + ("@" if entry.is_symlink() else "/" if entry.is_dir() else ""))
    return foreign


def _is_figure(name: str) -> bool:
    return name.endswith(".png") or name == "skipped.txt"


def _plain_tree(folder: str, allowed=None, nested: bool = True) -> bool:
    """Whether ``folder`` is a real folder holding only regular files (named as ``allowed`` says) and real folders."""
    if os.path.islink(folder) or not os.path.isdir(folder):
        return False
    with os.scandir(folder) as entries:
        for entry in entries:
            if entry.is_symlink():
                return False
            if entry.is_dir(follow_symlinks=False):
                if not nested or not _plain_tree(entry.path, allowed, nested):
                    return False
            elif not entry.is_file(follow_symlinks=False) or (allowed is not None and not allowed(entry.name)):
                return False
    return True


def name_entries(names: list[str]) -> str:
    """``'.git/, notes.txt, data@ and 4 more'``: the first few names, each cut short."""
    from tdlab.excerpt import shorten

    shown = ", ".join(shorten(n, 40) for n in names[:NAMED_ENTRIES])
    return shown + (f" and {len(names) - NAMED_ENTRIES} more" if len(names) > NAMED_ENTRIES else "")


def check_figures_folder(folder: str | Path) -> Path:
    """Refuse a run folder's ``plots/`` that is a link or a file, or holds a link or a non-file that a figure would replace.

    ``tdlab plot`` then writes only regular files named as tdlab's figures:
    a user's own files there (other names) are left alone.
    """
    folder = Path(folder)
    shown = _shown(folder)
    if folder.is_symlink():
        raise UserError(f"{shown}: is a symbolic link; tdlab draws figures only into a folder of the run itself "
                        "(the link and what it points to are left as they are)")
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{shown}: is not a folder; move it away to redraw the figures")
    if folder.is_dir():
        with os.scandir(folder) as entries:
            odd = sorted(e.name + ("@" if e.is_symlink() else "/")
                         for e in entries if e.is_symlink() or not e.is_file(follow_symlinks=False))
        if odd:
            raise UserError(f"{shown}: holds entries tdlab does not replace ({name_entries(odd)}); move them out "
                            "to redraw the figures")
    return folder


def remove_owned(path: str | Path) -> None:
    """Remove a file or folder tdlab wrote, never following a symbolic link (a link is removed, not its target)."""
    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        path.unlink(missing_ok=True)
    else:
        shutil.rmtree(path)  # fd-based on Linux: a link inside is unlinked, never followed


# ---------------------------------------------------------------------------- one writer, and its leftovers
@contextmanager
def sole_writer(directory: str | Path, command: str | None = None) -> Iterator[None]:
    """Be the only process writing ``directory`` for the block (an OS lock, see :mod:`tdlab.results.lock`).

    Refuses (UserError, at once) when another run holds it; on taking it,
    tidies what a killed write left beside the folder.
    """
    from tdlab.results.lock import folder_lock
    from tdlab.results.target import check_location

    check_location(directory)
    with folder_lock(directory, command) as fresh:
        if fresh:
            tidy_interrupted_writes(directory)
        yield


def _staging_pattern(name: str) -> re.Pattern:
    """``.NAME.partial-XXXXXXXX`` and ``.NAME.replaced-XXXXXXXX``, as :func:`staged_folder` names them."""
    return re.compile(re.escape(f".{name}.") + r"(partial|replaced)-[a-z0-9_]{8}")


def tidy_interrupted_writes(directory: str | Path) -> list[str]:
    """Put back or remove the staging folders a killed final write left beside ``directory``; returns what was done.

    Call it holding the folder's lock.  ``.NAME.replaced-*`` is the previous
    folder set aside just before the new one took its place: it goes back if
    the new one never arrived, and is removed otherwise.  ``.NAME.partial-*`` is
    a run folder being written: removed.  Only folders whose name is exactly
    tdlab's pattern and whose content is tdlab's (its staging marker, or only
    run-folder names, all plain files and folders) are touched.
    """
    target = Path(directory).resolve()
    parent = target.parent
    pattern = _staging_pattern(target.name)
    try:
        with os.scandir(parent) as entries:
            found = [e.name for e in entries if pattern.fullmatch(e.name)]
    except OSError:
        return []
    done = []
    for name in sorted(found, key=lambda n: ".replaced-" not in n):  # the previous folder first
        staging = parent / name
        if not _is_own_staging(staging):
            continue
        if ".replaced-" in name and not os.path.lexists(target):
            os.replace(staging, target)
            done.append(f"put back {name}")
        else:
            remove_owned(staging)
            done.append(f"removed {name}")
    return done


def _is_own_staging(folder: Path) -> bool:
    if not _plain_tree(str(folder)):
        return False
    names = {p.name for p in folder.iterdir()}
    known = {*RUN_FOLDER_FILES, PLOTS_DIR, KEPT_DIR, KEPT_RECORDS_DIR, STAGE_MARKER}
    return STAGE_MARKER in names or names <= known


@contextmanager
def staged_folder(directory: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a staging folder that becomes ``directory`` only if the block completes.

    The folder's previous content (checked again at the end: only tdlab's) is
    set aside by a rename, the staging folder renamed into place, and the old
    content removed, so a kill at any moment leaves one of the two whole
    (:func:`tidy_interrupted_writes` finishes the job on the next run).
    """
    path = check_target(directory, force)
    target = path.resolve()
    with sole_writer(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
        try:
            (stage / STAGE_MARKER).write_text("A tdlab run folder being written; the next run on it removes it.\n")
            umask = os.umask(0)
            os.umask(umask)
            stage.chmod(0o777 & ~umask)  # mkdtemp makes it private; the run folder gets the usual permissions
            yield stage
            _replace(path, target, stage)
        finally:
            if stage.exists():
                shutil.rmtree(stage, ignore_errors=True)


def _replace(shown: Path, target: Path, stage: Path) -> None:
    """Rename ``stage`` to ``target``; an existing ``target`` must hold only tdlab's entries, and is removed."""
    (stage / STAGE_MARKER).unlink()
    if not os.path.lexists(target):
        os.replace(stage, target)
        return
    if target.is_symlink() or not target.is_dir():
        raise UserError(f"--out {_shown(shown)}: became a link or a file during the run; it was left as it is "
                        "and no run folder was written")
    foreign = foreign_entries(target)
    if foreign:
        raise UserError(f"--out {_shown(shown)}: files tdlab did not write appeared in it during the run "
                        f"({name_entries(foreign)}); it was left as it is and no run folder was written")
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.replaced-", dir=target.parent))
    os.replace(target, aside)
    try:
        os.replace(stage, target)
    except BaseException:
        os.replace(aside, target)
        raise
    remove_owned(aside)


def read_arrays(path: Path) -> dict:
    """The arrays of an ``.npz`` file (none if it is absent); object arrays are refused."""
    import numpy as np

    if not path.is_file():
        return {}
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def is_run_folder(directory: str | Path) -> bool:
    path = Path(directory)
    return all((path / name).is_file() for name in (CONFIG_FILE, EPISODES_FILE, AGENTS_FILE, RUN_FILE))


def require_run_folder(directory: str | Path) -> Path:
    path = Path(directory)
    if holds_kept_work(path) and not is_run_folder(path):
        raise UserError(f"{path}: an unfinished run (its kept work is in {KEPT_DIR}/); finish it with "
                        f"`tdlab run STUDY --out {path} --resume`")
    if not is_run_folder(path):
        raise UserError(f"{path}: not a tdlab run folder (needs {CONFIG_FILE}, {EPISODES_FILE}, {AGENTS_FILE}, {RUN_FILE})")
    return path
