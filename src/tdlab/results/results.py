"""The :class:`Results` of a study: tables, learned state, and the run folder."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from tdlab.errors import UserError
from tdlab.excerpt import shorten
from tdlab.reading import STUDY_LIMITS, read_yaml
from tdlab.results import rundir


@dataclass
class Results:
    """What a study produced.

    ``episodes`` has one row per agent and episode, ``agents`` one row per
    agent, ``summary`` one row per configuration; ``config`` is the resolved
    study (a plain mapping, rerunnable); ``learned`` maps ``"<agent>/<name>"``
    to arrays (``w``: weights or Q-table, ``unit_W``/``unit_b``: random features);
    ``snapshots`` maps ``"<agent>/<label>"`` to ``w`` at a snapshot moment
    (``run["snapshots"]`` lists the labels and their episodes); ``run`` records
    how it ran (engine, steps, seconds).  ``w`` is action-major: ``w[a, s]`` is
    Q(s, a) of a tabular learner, ``w[a, i]`` the weight of feature i for action a.
    """

    config: dict
    episodes: pd.DataFrame
    agents: pd.DataFrame
    summary: pd.DataFrame
    learned: dict[str, np.ndarray] = field(default_factory=dict)
    run: dict = field(default_factory=dict)
    snapshots: dict[str, np.ndarray] = field(default_factory=dict)

    def save(self, directory: str | Path, force: bool = False, plots: bool = True) -> Path:
        """Write the run folder (atomically) and, unless ``plots=False``, its figures."""
        with rundir.staged_folder(directory, force) as stage:
            (stage / rundir.CONFIG_FILE).write_text(yaml.safe_dump(self.config, sort_keys=False, allow_unicode=True))
            self.episodes.to_parquet(stage / rundir.EPISODES_FILE, index=False)
            self.agents.to_csv(stage / rundir.AGENTS_FILE, index=False)
            self.summary.to_csv(stage / rundir.SUMMARY_FILE, index=False)
            np.savez_compressed(stage / rundir.LEARNED_FILE, **self.learned)
            if self.snapshots:
                np.savez_compressed(stage / rundir.SNAPSHOTS_FILE, **self.snapshots)
            (stage / rundir.RUN_FILE).write_text(json.dumps(self.run, indent=2))
            if plots:
                from tdlab.plots import plot_results

                plot_results(self, stage / rundir.PLOTS_DIR)
        return Path(directory)

    @classmethod
    def load(cls, directory: str | Path) -> "Results":
        """Read a run folder written by :meth:`save` (no pickle anywhere)."""
        path = rundir.require_run_folder(directory)
        config = read_yaml(path / rundir.CONFIG_FILE, STUDY_LIMITS, "study file")  # untrusted: bounded
        if not isinstance(config, dict):
            raise UserError(f"{path / rundir.CONFIG_FILE}: a study must be a YAML mapping of keys")
        episodes = _read_part(path / rundir.EPISODES_FILE, pd.read_parquet, EPISODE_COLUMNS)
        agents = _read_part(path / rundir.AGENTS_FILE, pd.read_csv, AGENT_COLUMNS)
        try:
            agents["diverged_episode"] = agents["diverged_episode"].astype("Int64")
        except (TypeError, ValueError):
            raise UserError(f"{path / rundir.AGENTS_FILE}: diverged_episode must hold episode numbers") from None
        summary_path = path / rundir.SUMMARY_FILE
        summary = _read_part(summary_path, pd.read_csv, SUMMARY_COLUMNS) if summary_path.is_file() else pd.DataFrame()
        run = _read_part(path / rundir.RUN_FILE, rundir.read_json, ())
        if not isinstance(run, dict):
            raise UserError(f"{path / rundir.RUN_FILE}: expected a JSON object")
        return cls(config=config, episodes=episodes, agents=agents, summary=summary,
                   learned=_read_part(path / rundir.LEARNED_FILE, rundir.read_arrays, ()), run=run,
                   snapshots=_read_part(path / rundir.SNAPSHOTS_FILE, rundir.read_arrays, ()))


#: Columns without which a table of a run folder cannot be used.
EPISODE_COLUMNS = ("agent", "config", "seed", "phase", "episode", "return", "length")
AGENT_COLUMNS = ("agent", "seed", "config", "label", "diverged_episode")
SUMMARY_COLUMNS = ("config", "label", "seeds", "diverged", "final_return_mean", "final_return_ci_low",
                   "final_return_ci_high")


def _read_part(path: Path, read, columns):
    """``read(path)``, with a damaged file reported as a :class:`UserError` naming it.

    A run folder is a user's file too: it may be truncated, edited or not
    written by tdlab at all.  Parquet, CSV, JSON and ``.npz`` readers raise
    many exception types for that, so any of them becomes one short message.
    """
    try:
        table = read(path)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - pyarrow, pandas, zipfile, json: each has its own types
        raise UserError(f"{path}: damaged or not written by tdlab ({type(exc).__name__}: "
                        f"{shorten(str(exc), 100)})") from None
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise UserError(f"{path}: not a tdlab table (no column {', '.join(missing)})")
    return table
