"""The local executor: the whole population in this process, on numba's threads.

With kept work enabled it checkpoints the population between blocks of
episodes (at most every ``checkpoint_every`` seconds, and after each kernel
group or python-path agent that finishes), so that an interrupted run loses at
most that much; and once more when the last agent has finished, so that a
failure while the run folder is written loses no simulation at all.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.compiled_runner import Progress, Stopper
from tdlab.engine.population import run_agents


def run_local(agents: list[Agent], compiled: list[bool], log: EpisodeLog, next_episode: np.ndarray, options,
              progress: Progress | None = None, kept=None, stopper: Stopper | None = None) -> dict[str, Any]:
    """Run every agent from ``next_episode`` on; returns the provenance for ``run.json``.

    ``stopper`` may end agents early (a tuning's pruned trials, see :data:`tdlab.engine.compiled_runner.Stopper`).
    """
    from tdlab.executors.resume import LocalCheckpoint

    checkpoint = (None if kept is None
                  else LocalCheckpoint(kept, agents, log, options.checkpoint_every, next_episode))
    next_episode[...] = run_agents(agents, compiled, log, next_episode, progress, checkpoint, stopper=stopper)
    if checkpoint is not None:
        checkpoint.finish(next_episode)  # the finished simulation is kept before anything is written
    provenance: dict[str, Any] = {"executor": "local", "threads": numba.get_num_threads()}
    if checkpoint is not None:
        provenance["checkpoints"] = checkpoint.saves
    return provenance
