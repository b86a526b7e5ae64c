"""Run folders: writing them atomically and reading them back.

A run folder holds ``config.yaml`` (the resolved study: enough to rerun it),
``episodes.parquet``, ``agents.csv``, ``summary.csv``, ``learned.npz`` (every
agent's weights or Q-table and its random features, as plain arrays: never
pickle), ``snapshots.npz`` (the Q-tables at the study's snapshot moments, if any),
``run.json`` (how and how fast it ran) and ``plots/``.

Everything is written into a hidden sibling folder first and renamed into
place at the end, so an interrupted run never leaves a folder that looks
complete, and an existing non-empty folder is only replaced with ``force``.
"""

from __future__ import annotations

import json
import os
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


def check_target(directory: str | Path, force: bool = False) -> Path:
    """Refuse a target that exists and is not an empty folder, unless ``force``."""
    path = Path(directory)
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UserError(f"--out {path}: the folder is not empty; choose another or pass --force to replace it")
    return path


@contextmanager
def staged_folder(directory: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a staging folder that becomes ``directory`` only if the block completes."""
    target = check_target(directory, force).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    stage.chmod(0o777 & ~umask)  # mkdtemp makes it private; the run folder gets the usual permissions
    try:
        yield stage
        if target.exists():
            shutil.rmtree(target)
        os.replace(stage, target)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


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
    if not is_run_folder(path):
        raise UserError(f"{path}: not a tdlab run folder (needs {CONFIG_FILE}, {EPISODES_FILE}, {AGENTS_FILE}, {RUN_FILE})")
    return path
