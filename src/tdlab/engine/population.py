"""Run a list of agents, each from the episode where it stands, into an :class:`EpisodeLog`.

This is the engine's one loop over a population, used by a local run (all
agents), by each Ray shard (a slice of them) and by a resumed run (the
agents not yet finished, each from its kept episode).  Row ``k`` of the log
belongs to ``agents[k]``, whatever the agent's global index, so a shard
fills a log of its own that is merged by global index afterwards.

Agents that run on the compiled kernel are grouped by what the kernel's
arrays need to share (environment, feature kind, array shapes) and by the
episode they start from; each group is one population call.  Agents on the
python path run one after another.
"""

from __future__ import annotations

from collections import defaultdict
from contextlib import AbstractContextManager
from typing import Callable, Protocol

import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.compiled_runner import Progress, Stopper, run_compiled
from tdlab.engine.parts import parts_of
from tdlab.engine.python_runner import run_agent_python
from tdlab.envs.compiled import COMPILED_ENVS


class PopulationCheckpoint(Protocol):
    """Keeps a running population's state (see :mod:`tdlab.executors.resume`)."""

    def due(self) -> bool:
        """Whether to keep the state now."""

    def save(self, next_episode: np.ndarray) -> None:
        """Keep the agents and the log; ``next_episode[k]`` is where ``agents[k]`` stands."""


def episodes_of(agent: Agent) -> int:
    """All the episodes an agent runs (training, evaluation, then test; see ``Agent.n_episodes``)."""
    return agent.n_episodes


def log_width(agents: list[Agent]) -> int:
    """Columns of an :class:`EpisodeLog` that holds these agents."""
    return max(episodes_of(a) for a in agents)


def kernel_signature(agent: Agent) -> tuple:
    """What agents must share to run in one compiled population call: one kernel, one shape of arrays."""
    return (agent.study.env.id, parts_of(agent, agent.study.env.id).key, agent.w.shape, agent.unit_W.shape,
            agent.obs_dim)


class _GroupCheckpoint:
    """A compiled group's view of the population checkpoint: marks the group's agents, then saves."""

    def __init__(self, checkpoint: PopulationCheckpoint, next_episode: np.ndarray, rows: np.ndarray,
                 totals: np.ndarray):
        self.checkpoint, self.next_episode, self.rows, self.totals = checkpoint, next_episode, rows, totals

    def due(self) -> bool:
        return self.checkpoint.due()

    def save(self, next_episode: int) -> None:
        self.next_episode[self.rows] = np.minimum(next_episode, self.totals)
        self.checkpoint.save(self.next_episode)


def run_agents(agents: list[Agent], compiled: list[bool], log: EpisodeLog, start: np.ndarray | None = None,
               progress: Progress | None = None, checkpoint: PopulationCheckpoint | None = None,
               compile_lock: Callable[[], AbstractContextManager] | None = None,
               stopper: Stopper | None = None) -> np.ndarray:
    """Run ``agents[k]`` from episode ``start[k]`` (default 0) to its end, into row ``k`` of ``log``.

    Returns where every agent stands at the end (its number of episodes).  A
    python-path agent cannot stop half-way (its Gymnasium environment's own
    random state is not kept), so it starts from episode 0 or not at all.
    ``stopper`` may end compiled agents early (:data:`~tdlab.engine.compiled_runner.Stopper`);
    python-path agents run to their end.
    """
    n = len(agents)
    totals = np.array([episodes_of(a) for a in agents], dtype=np.int64)
    next_episode = np.zeros(n, dtype=np.int64) if start is None else np.array(start, dtype=np.int64)
    groups: dict[tuple, list[int]] = defaultdict(list)
    for k, (agent, on_kernel) in enumerate(zip(agents, compiled)):
        if on_kernel and next_episode[k] < totals[k]:
            groups[(kernel_signature(agent), int(next_episode[k]))].append(k)
    for (signature, first), rows in groups.items():
        rows_array = np.array(rows, dtype=np.int64)
        group_checkpoint = (None if checkpoint is None
                            else _GroupCheckpoint(checkpoint, next_episode, rows_array, totals[rows_array]))
        run_compiled([agents[k] for k in rows], COMPILED_ENVS[signature[0]], log, rows_array, progress,
                     first_episode=first, checkpoint=group_checkpoint, compile_lock=compile_lock, stopper=stopper)
        next_episode[rows_array] = totals[rows_array]
        if checkpoint is not None and checkpoint.due():
            checkpoint.save(next_episode)
    for k, (agent, on_kernel) in enumerate(zip(agents, compiled)):
        if not on_kernel and next_episode[k] < totals[k]:
            if next_episode[k] != 0:
                raise ValueError(f"agent {agent.index} runs on the python path and cannot start at episode "
                                 f"{next_episode[k]}")
            run_agent_python(agent, log, k, progress)
            next_episode[k] = totals[k]
            if checkpoint is not None and checkpoint.due():
                checkpoint.save(next_episode)
    return next_episode
