"""The state of some agents at an episode boundary, as plain arrays.

A :class:`PopulationState` is what a Ray shard sends back and what a long run
keeps on disk to resume from: for each agent (by global index) the episode
it continues from, its weights or Q-table ``w``, its random stream's state,
its snapshots so far and its rows of the :class:`EpisodeLog`.  An agent's
future depends on nothing else (its features and hyper-parameters are drawn
again, identically, from the study), so restoring a state and running on
gives the same bits as never stopping.

It is written as an ``.npz`` of plain numeric arrays (never pickle) and read
back with ``allow_pickle=False``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog


@dataclass
class PopulationState:
    """Agents ``agents`` (global indices), each at episode ``next_episode`` of its run."""

    agents: np.ndarray  # (n,) int64, global agent indices, increasing
    next_episode: np.ndarray  # (n,) int64; an agent that has run all its episodes (or diverged) is finished
    rng: np.ndarray  # (n, 4) uint64 xoshiro256** states
    w: list[np.ndarray]
    snapshots: list[dict[str, np.ndarray]]
    returns: np.ndarray  # (n, E) as in EpisodeLog
    lengths: np.ndarray
    epsilons: np.ndarray
    diverged_at: np.ndarray
    stats: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.agents.size)

    @property
    def steps(self) -> int:
        """Agent-steps of the episodes these agents have run."""
        return int(self.lengths.sum())

    @classmethod
    def capture(cls, agents: list[Agent], log: EpisodeLog, next_episode: np.ndarray,
                keep: np.ndarray | None = None) -> "PopulationState":
        """The state of ``agents[k]`` (log row ``k``) for every ``k`` in ``keep`` (default: all)."""
        rows = np.arange(len(agents)) if keep is None else np.asarray(keep, dtype=np.int64)
        return cls(
            agents=np.array([agents[k].index for k in rows], dtype=np.int64),
            next_episode=np.asarray(next_episode, dtype=np.int64)[rows].copy(),
            rng=np.array([agents[k].rng for k in rows], dtype=np.uint64).reshape(len(rows), 4),
            w=[agents[k].w.copy() for k in rows],
            snapshots=[{label: w.copy() for label, w in agents[k].snapshots.items()} for k in rows],
            returns=log.returns[rows].copy(),
            lengths=log.lengths[rows].copy(),
            epsilons=log.epsilons[rows].copy(),
            diverged_at=log.diverged_at[rows].copy(),
            stats={name: values[rows].copy() for name, values in log.stats.items()},
        )

    def subset(self, mask: np.ndarray) -> "PopulationState":
        """The state of the agents where ``mask`` is true."""
        picked = np.flatnonzero(mask)
        return PopulationState(
            agents=self.agents[picked], next_episode=self.next_episode[picked], rng=self.rng[picked],
            w=[self.w[j] for j in picked], snapshots=[self.snapshots[j] for j in picked],
            returns=self.returns[picked], lengths=self.lengths[picked], epsilons=self.epsilons[picked],
            diverged_at=self.diverged_at[picked], stats={k: v[picked] for k, v in self.stats.items()},
        )

    def restore(self, agents: list[Agent], log: EpisodeLog, next_episode: np.ndarray, rows: np.ndarray | None = None,
                ) -> None:
        """Put this state back: agent ``self.agents[j]`` is ``agents[rows[j]]`` and row ``rows[j]`` of ``log``.

        ``rows`` defaults to the global indices (``agents`` is the whole population).
        """
        rows = self.agents if rows is None else np.asarray(rows, dtype=np.int64)
        width = self.returns.shape[1]
        for j, row in enumerate(rows):
            agent = agents[row]
            if agent.w.shape != self.w[j].shape:
                raise ValueError(f"agent {agent.index}: kept weights of shape {self.w[j].shape}, "
                                 f"the study builds {agent.w.shape}")
            agent.w[...] = self.w[j]
            agent.rng[...] = self.rng[j]
            agent.snapshots = {label: w.copy() for label, w in self.snapshots[j].items()}
        log.returns[rows, :width] = self.returns
        log.lengths[rows, :width] = self.lengths
        log.epsilons[rows, :width] = self.epsilons
        log.diverged_at[rows] = self.diverged_at
        for name, values in self.stats.items():
            log.stat(name)[rows, :width] = values
        next_episode[rows] = self.next_episode

    # ------------------------------------------------------------------ files
    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {"agents": self.agents, "next_episode": self.next_episode, "rng": self.rng,
                  "returns": self.returns, "lengths": self.lengths, "epsilons": self.epsilons,
                  "diverged_at": self.diverged_at}
        arrays.update({f"stats/{name}": values for name, values in self.stats.items()})
        for j, w in enumerate(self.w):
            arrays[f"w/{j}"] = w
            arrays.update({f"snapshot/{j}/{label}": s for label, s in self.snapshots[j].items()})
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "PopulationState":
        n = int(arrays["agents"].size)
        snapshots: list[dict[str, np.ndarray]] = [{} for _ in range(n)]
        for key, value in arrays.items():
            if key.startswith("snapshot/"):
                _, j, label = key.split("/", 2)
                snapshots[int(j)][label] = value
        return cls(
            agents=arrays["agents"].astype(np.int64), next_episode=arrays["next_episode"].astype(np.int64),
            rng=arrays["rng"].astype(np.uint64), w=[arrays[f"w/{j}"] for j in range(n)], snapshots=snapshots,
            returns=arrays["returns"], lengths=arrays["lengths"], epsilons=arrays["epsilons"],
            diverged_at=arrays["diverged_at"].astype(np.int64),
            stats={k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("stats/")},
        )

    def write(self, path: Path) -> None:
        """Write to ``path`` atomically (a temporary file renamed into place)."""
        temporary = path.with_name(f".{path.name}.writing")
        with open(temporary, "wb") as handle:
            np.savez(handle, **self.to_arrays())
        temporary.replace(path)

    @classmethod
    def read(cls, path: Path) -> "PopulationState":
        with np.load(path, allow_pickle=False) as data:
            return cls.from_arrays({k: data[k] for k in data.files})
