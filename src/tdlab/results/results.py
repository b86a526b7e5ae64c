"""The :class:`Results` of a study: tables, learned state, and the run folder."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from tdlab.errors import UserError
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
        episodes = pd.read_parquet(path / rundir.EPISODES_FILE)
        agents = pd.read_csv(path / rundir.AGENTS_FILE)
        agents["diverged_episode"] = agents["diverged_episode"].astype("Int64")
        summary_path = path / rundir.SUMMARY_FILE
        summary = pd.read_csv(summary_path) if summary_path.is_file() else pd.DataFrame()
        run = rundir.read_json(path / rundir.RUN_FILE)
        return cls(config=config, episodes=episodes, agents=agents, summary=summary,
                   learned=rundir.read_arrays(path / rundir.LEARNED_FILE), run=run,
                   snapshots=rundir.read_arrays(path / rundir.SNAPSHOTS_FILE))
