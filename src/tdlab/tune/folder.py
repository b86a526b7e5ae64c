"""The tuning folder: what ``tdlab tune --out DIR`` writes, and the checks that keep a user's files safe.

    DIR/tune.json      settings, the best trial, provenance; signed "tdlab tune folder"
    DIR/trials.csv     one row per trial: number, state, value, parameters, the summary's columns
    DIR/best.yaml      the best trial's configuration as a study: `tdlab run DIR/best.yaml` reruns it exactly
    DIR/optuna.db      the Optuna storage (SQLite), unless --storage names another
    DIR/plots/         optimisation history, parameter importances, the objective against each parameter

Every file is written whole or not at all (a temporary file renamed into
place), after each batch, so an interrupted tuning leaves a folder that says
what was done and ``--resume`` continues it.  A folder that holds anything
else is refused: tdlab never writes into, or deletes from, a folder it did
not make.
"""

from __future__ import annotations

import json
from pathlib import Path

from tdlab.errors import UserError

TUNE_FILE = "tune.json"
TRIALS_FILE = "trials.csv"
BEST_FILE = "best.yaml"
STORAGE_FILE = "optuna.db"
PLOTS_DIR = "plots"
SIGNATURE = "tdlab tune folder"
#: Every entry tdlab writes into a tuning folder (SQLite may add its journal beside the database).
OWN_ENTRIES = {TUNE_FILE, TRIALS_FILE, BEST_FILE, STORAGE_FILE, PLOTS_DIR, STORAGE_FILE + "-journal",
               STORAGE_FILE + "-wal", STORAGE_FILE + "-shm"}


def is_tune_folder(directory: str | Path) -> bool:
    """Whether ``directory/tune.json`` is a plain file carrying tdlab's tuning signature."""
    path = Path(directory) / TUNE_FILE
    if path.is_symlink() or not path.is_file():
        return False
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("signature") == SIGNATURE
    except (OSError, ValueError, AttributeError):
        return False


def foreign_entries(directory: Path) -> list[str]:
    """Entries of ``directory`` tdlab's tuning does not write (hidden temporary files of its own excepted)."""
    return sorted(p.name for p in directory.iterdir()
                  if p.name not in OWN_ENTRIES and not (p.name.startswith(".") and p.name.endswith(".partial")))


def check_tune_target(directory: str | Path, resume: bool) -> Path:
    """Refuse an ``--out`` that is not empty, unless ``resume`` and it is a tuning folder holding only tdlab's files."""
    from tdlab.excerpt import shorten
    from tdlab.results.target import check_location

    path = check_location(directory)
    shown = shorten(str(path), 80)
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {shown}: exists and is not a folder")
    empty = not path.is_dir() or not any(path.iterdir())
    if resume:
        if empty or not is_tune_folder(path):
            raise UserError(f"--resume: {shown} is not a tdlab tune folder (no {TUNE_FILE} signed by tdlab in it); "
                            "there is nothing to resume")
    elif not empty:
        what = "a tuning folder: pass --resume to continue it" if is_tune_folder(path) else \
            "choose an empty or new folder"
        raise UserError(f"--out {shown}: the folder is not empty ({what}); nothing was changed")
    foreign = foreign_entries(path) if path.is_dir() else []
    if foreign:
        raise UserError(f"--out {shown}: holds files tdlab did not write ({', '.join(foreign[:3])}); move them out "
                        "first; nothing was changed")
    return path
