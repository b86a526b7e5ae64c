"""Comparing two run folders: equal files, except for how and how fast the run went (run.json)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

#: Keys of run.json that say how a run went, not what it found.
PROVENANCE_KEYS = {"executor", "seconds", "compile_seconds", "simulation_seconds", "agent_steps_per_second", "threads",
                   "date", "machine", "python",
                   "agent_steps_this_run"}  # how the work was split between runs, not what it computed


def assert_same_run_folder(a: Path, b: Path) -> None:
    """Same files; same bytes for tables, config and plots; same arrays in the .npz; same run.json but provenance."""
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    for name in files_a:
        if name.suffix == ".npz":  # a zip with time stamps: compare what it holds
            with np.load(a / name, allow_pickle=False) as x, np.load(b / name, allow_pickle=False) as y:
                assert sorted(x.files) == sorted(y.files), name
                for key in x.files:
                    np.testing.assert_array_equal(x[key], y[key], err_msg=f"{name}: {key}")
        elif str(name) == "run.json":
            run_a, run_b = json.loads((a / name).read_text()), json.loads((b / name).read_text())
            strip = lambda run: {k: v for k, v in run.items() if k not in PROVENANCE_KEYS}  # noqa: E731
            assert strip(run_a) == strip(run_b)
        elif name.suffix == ".parquet":
            pd.testing.assert_frame_equal(pd.read_parquet(a / name), pd.read_parquet(b / name))
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
        else:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name


def interrupt_after(calls: int):
    """A progress callback that acts as Ctrl-C arriving during the ``calls``-th block of episodes."""
    seen = [0]

    def progress(episodes: int, steps: int) -> None:
        seen[0] += 1
        if seen[0] == calls:
            raise KeyboardInterrupt

    return progress
