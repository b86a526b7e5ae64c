"""The episode log: a sink that takes blocks of finished episodes and streams them to disk.

Both engines hand their records over in blocks — a group of agents (log
rows) × a run of consecutive engine episodes — with :meth:`EpisodeLog.add_block`.
The log then

1. adds every episode of the block to each agent's running statistics (the
   summary's inputs: :mod:`tdlab.engine.accumulators`), whether it is recorded
   or not;
2. appends the episodes the study records (``record: {every: k}``: every k-th
   training episode, every evaluation and test episode) to a
   :class:`~tdlab.engine.spill.RecordSpill` on disk.

So the log's memory is its per-agent arrays (a few numbers per agent) and a
bounded buffer, whatever the number of episodes.  Its per-agent arrays are
dataclass fields of shape ``(N,)``: :class:`~tdlab.engine.state.PopulationState`
keeps and restores them (a checkpoint, a Ray shard) without knowing them by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tdlab.engine.accumulators import StreamingMean

if TYPE_CHECKING:
    from tdlab.engine.spill import RecordSpill

TRAIN, EVAL, TEST = 0, 1, 2  # the phases of tdlab.engine.kernel


#: Share of the last training episodes that measures final performance.
FINAL_SHARE = 0.10


def final_window(n_train: int) -> int:
    """How many last training episodes measure final performance (10%, at least 1)."""
    return max(1, math.ceil(FINAL_SHARE * n_train))


@dataclass
class RecordPlan:
    """What the log knows of its rows' studies: phases of their episodes, final windows, what to record."""

    config: np.ndarray  # (N,) configuration index of each row
    n_train: np.ndarray  # (N,) training episodes
    window: np.ndarray  # (N,) training episodes of the final window (10%, at least 1)
    first_final: np.ndarray  # (N,) first training episode of the final window
    every: np.ndarray  # (N,) record.every
    n_test: np.ndarray  # (N,) test episodes
    #: configuration → (phase, training index ``k``, number within its phase) of each of its engine episodes.
    layouts: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]
    stat_names: list[str]
    slice_agents: int

    @classmethod
    def for_agents(cls, agents, compiled: list[bool] | None = None) -> "RecordPlan":
        from tdlab.engine.spill import slice_agents_for
        from tdlab.envs.compiled import COMPILED_ENVS
        from tdlab.engine.episodes import episode_layout

        layouts: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        recorded = 1
        for agent in agents:
            c = agent.configuration.index
            if c not in layouts:
                study = agent.study
                phase, number, trained = episode_layout(study.episodes, *study.evaluation_schedule,
                                                        study.engine_episodes)
                layouts[c] = (phase, trained, number)
                every = study.record.every
                recorded = max(recorded, study.engine_episodes - study.episodes + study.episodes // every)
        # Statistic names in the order the engines first meet them: compiled groups, then the python path.
        order = [a for a, on in zip(agents, compiled or [True] * len(agents)) if on]
        order += [a for a, on in zip(agents, compiled or [True] * len(agents)) if not on]
        names: list[str] = []
        for agent in order:
            spec = COMPILED_ENVS.get(agent.study.env.id)
            names += [n for n in (spec.stats if spec else ()) if n not in names]
        return cls(
            config=np.array([a.configuration.index for a in agents], dtype=np.int64),
            n_train=np.array([a.study.episodes for a in agents], dtype=np.int64),
            window=np.array([final_window(a.study.episodes) for a in agents], dtype=np.int64),
            first_final=np.array([a.study.episodes - final_window(a.study.episodes) for a in agents], dtype=np.int64),
            every=np.array([a.study.record.every for a in agents], dtype=np.int64),
            n_test=np.array([a.study.test_episodes for a in agents], dtype=np.int64),
            layouts=layouts, stat_names=names, slice_agents=slice_agents_for(recorded))

    def rows(self, rows: np.ndarray) -> "RecordPlan":
        """The plan of some rows only (renumbered from 0)."""
        return RecordPlan(self.config[rows], self.n_train[rows], self.window[rows], self.first_final[rows], self.every[rows],
                          self.n_test[rows], self.layouts,
                          self.stat_names, self.slice_agents)

    def phases(self, rows: np.ndarray, first_episode: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(phase, k, number within the phase) of the block's cells; phase −1 past an agent's last episode."""
        phase = np.full((rows.size, width), -1, dtype=np.int64)
        k = np.zeros((rows.size, width), dtype=np.int64)
        number = np.zeros((rows.size, width), dtype=np.int64)
        columns = first_episode + np.arange(width)
        configs = self.config[rows]
        for c in np.unique(configs):
            p, t, m = self.layouts[int(c)]
            valid = columns < p.size
            mine = configs == c
            phase[np.ix_(mine, valid)] = p[columns[valid]]
            k[np.ix_(mine, valid)] = t[columns[valid]]
            number[np.ix_(mine, valid)] = m[columns[valid]]
        return phase, k, number


def _zeros(n: int, dtype=np.int64) -> np.ndarray:
    return np.zeros(n, dtype=dtype)


@dataclass
class EpisodeLog:
    """Per-agent running statistics and the stream of recorded episodes of a population.

    Row ``k`` is the ``k``-th agent given to :meth:`for_agents`.  Create it
    with :meth:`for_agents`; feed it with :meth:`add_block`.
    """

    diverged_at: np.ndarray  # (N,) int64, −1 if the agent never diverged
    agent_steps: np.ndarray  # (N,) int64: Σ of the lengths of its episodes
    # The mean return of the final window's training episodes, as it streams (a StreamingMean's arrays).
    final_first: np.ndarray
    final_partial: np.ndarray
    final_running: np.ndarray
    final_stack: np.ndarray
    final_count: np.ndarray
    # The same for the test episodes.
    test_first: np.ndarray
    test_partial: np.ndarray
    test_running: np.ndarray
    test_stack: np.ndarray
    test_count: np.ndarray
    train_count: np.ndarray  # (N,) training episodes that finished
    train_successes: np.ndarray
    first_arrival: np.ndarray  # (N,) training index of the first success, −1 before one
    test_successes: np.ndarray
    plan: RecordPlan | None = None
    steps: int = 0
    #: Seconds spent compiling the kernel (or loading it from numba's cache) before simulating.
    compile_seconds: float = 0.0
    #: Where a checkpoint moves the spill's closed part files (the kept work's records folder), if anywhere.
    keep_folder: Path | None = None
    _spill: "RecordSpill | None" = field(default=None, repr=False)

    @classmethod
    def for_agents(cls, agents, compiled: list[bool] | None = None,
                   keep_folder: str | Path | None = None) -> "EpisodeLog":
        n = len(agents)
        means = {f"{which}_{name}": value for which in ("final", "test")
                 for name, value in vars(StreamingMean.empty(n)).items()}
        return cls(
            diverged_at=np.full(n, -1, dtype=np.int64), agent_steps=_zeros(n), **means,
            train_count=_zeros(n), train_successes=_zeros(n), first_arrival=np.full(n, -1, dtype=np.int64),
            test_successes=_zeros(n), plan=RecordPlan.for_agents(agents, compiled),
            keep_folder=None if keep_folder is None else Path(keep_folder))

    def mean_of(self, which: str) -> StreamingMean:
        """The streaming mean ``final`` or ``test``: views of this log's arrays."""
        return StreamingMean(*(getattr(self, f"{which}_{name}") for name in ("first", "partial", "running", "stack",
                                                                              "count")))

    def for_rows(self, rows: np.ndarray) -> "EpisodeLog":
        """A log of its own for some rows (a Ray shard): their statistics (copies), no records yet."""
        from tdlab.engine.state import log_row_names

        rows = np.asarray(rows, dtype=np.int64)
        arrays = {name: getattr(self, name)[rows].copy() for name in log_row_names(self)}
        return EpisodeLog(**arrays, plan=self.plan.rows(rows))

    @property
    def n_agents(self) -> int:
        return int(self.diverged_at.size)

    @property
    def stat_names(self) -> list[str]:
        return list(self.plan.stat_names)

    # ---------------------------------------------------------------- the sink
    @property
    def spill(self) -> "RecordSpill":
        """The spill, made on first use (so a log travels to a Ray task without an open file)."""
        if self._spill is None:
            from tdlab.engine.spill import RecordSpill, spill_schema

            self._spill = RecordSpill(spill_schema(self.plan.stat_names), self.plan.slice_agents)
        return self._spill

    def add_block(self, rows: np.ndarray, first_episode: int, returns: np.ndarray, discounted: np.ndarray,
                  lengths: np.ndarray, epsilons: np.ndarray, stats: dict[str, np.ndarray]) -> None:
        """Take the finished episodes ``first_episode … first_episode + width − 1`` of log rows ``rows``.

        Every array is ``(len(rows), width)``; ``stats`` maps a statistic's
        name to its block (a missing name is NaN).  An episode that did not
        run (the agent diverged, or has fewer episodes) is NaN in ``returns``.
        The arrays are read, never kept: the caller may reuse them.
        """
        rows = np.asarray(rows, dtype=np.int64)
        returns = np.asarray(returns, dtype=np.float64)
        if rows.size == 0 or returns.shape[1] == 0:
            return
        width = returns.shape[1]
        self.agent_steps[rows] += np.asarray(lengths, dtype=np.int64).sum(axis=1)
        phase, k, number = self.plan.phases(rows, first_episode, width)
        ran = np.isfinite(returns)
        train, test = ran & (phase == TRAIN), ran & (phase == TEST)
        final = train & (k >= self.plan.first_final[rows][:, None])
        self._accumulate(rows, returns, final, k - self.plan.first_final[rows][:, None], self.plan.window[rows],
                         "final")
        self._accumulate(rows, returns, test, number, self.plan.n_test[rows], "test")
        success = stats.get("success")
        hit = np.zeros(returns.shape, dtype=bool) if success is None else np.asarray(success) > 0.5
        self.train_count[rows] += train.sum(axis=1)
        self.train_successes[rows] += (hit & train).sum(axis=1)
        self.test_successes[rows] += (hit & test).sum(axis=1)
        arrived = (hit & train).any(axis=1) & (self.first_arrival[rows] < 0)
        if arrived.any():
            first = np.argmax((hit & train)[arrived], axis=1)
            self.first_arrival[rows[arrived]] = k[arrived][np.arange(first.size), first]
        every = self.plan.every[rows][:, None]
        keep = ran & ((phase != TRAIN) | (k % every == every - 1))
        r, c = np.nonzero(keep)
        columns = {"row": rows[r], "e": first_episode + c, "return": returns[r, c],
                   "discounted_return": np.asarray(discounted, dtype=np.float64)[r, c],
                   "length": np.asarray(lengths, dtype=np.int64)[r, c],
                   "epsilon": np.asarray(epsilons, dtype=np.float64)[r, c]}
        for name in self.plan.stat_names:
            values = stats.get(name)
            columns[name] = np.full(r.size, np.nan) if values is None else np.asarray(values, np.float64)[r, c]
        self.spill.append(columns)

    def _accumulate(self, rows: np.ndarray, returns: np.ndarray, mask: np.ndarray, position: np.ndarray,
                    n: np.ndarray, which: str) -> None:
        """Add the masked returns to the streaming mean ``which``, column by column (positions in order)."""
        mean = self.mean_of(which)
        for j in np.flatnonzero(mask.any(axis=0)):
            cells = mask[:, j]
            # Rows of one configuration share the position of a column; configurations may differ.
            for p in np.unique(position[cells, j]):
                picked = cells & (position[:, j] == p)
                for size in np.unique(n[picked]):
                    same = picked & (n == size)
                    mean.add(rows[same], int(p), int(size), returns[same, j])

    def add_rows(self, table, rows: np.ndarray) -> None:
        """Append kept rows (a spill-schema Arrow table whose ``row`` are positions in ``rows``) as log rows ``rows``.

        For restored work: the statistics come with the state, only the records are appended.
        """
        import pyarrow as pa

        if table.num_rows == 0:
            return
        positions = table.column("row").to_numpy()
        table = table.set_column(table.schema.get_field_index("row"), "row",
                                 pa.array(np.asarray(rows, dtype=np.int64)[positions]))
        self.spill.append_table(table)

    def import_parts(self, folder: Path, names: list[str], agents: np.ndarray, rows: np.ndarray,
                     next_episode: np.ndarray) -> None:
        """Copy the rows of kept part files that belong to ``agents`` (the row numbers they had) into this log.

        ``agents[j]`` becomes row ``rows[j]``; only its episodes before
        ``next_episode[j]`` are taken (the ones its kept state has run).
        """
        import pyarrow as pa

        from tdlab.engine.spill import read_parts

        agents = np.asarray(agents, dtype=np.int64)
        if agents.size == 0:
            return
        order = np.argsort(agents, kind="stable")
        ascending = agents[order]
        for group in read_parts(folder, names):
            row = group.column("row").to_numpy()
            j = order[np.minimum(np.searchsorted(ascending, row), agents.size - 1)]
            mine = (agents[j] == row) & (group.column("e").to_numpy() < np.asarray(next_episode)[j])
            if not mine.any():
                continue
            picked = group.filter(pa.array(mine))
            picked = picked.set_column(0, "row", pa.array(np.asarray(rows, dtype=np.int64)[j[mine]]))
            self.spill.append_table(picked)

    def keep_records(self) -> list[str]:
        """Close the spill's current part and move the closed parts to ``keep_folder``; their names."""
        if self.keep_folder is None:
            raise ValueError("this log has no folder to keep its records in")
        return self.spill.persist(self.keep_folder)

    def records(self):
        """Every recorded row so far, as an Arrow table of the spill's schema (bounded by a shard's rows)."""
        return self.spill.read_all()

    # ---------------------------------------------------------------- reading back
    @property
    def returns(self) -> np.ndarray:
        """The ``(N, E)`` returns of the recorded episodes (NaN elsewhere), read back from the spill.

        A convenience for tests and small runs: it holds every episode, which the log itself never does.
        """
        table = self.records()
        width = max((layout[0].size for layout in self.plan.layouts.values()), default=0)
        out = np.full((self.n_agents, width), np.nan)
        out[table.column("row").to_numpy(), table.column("e").to_numpy()] = table.column("return").to_numpy()
        return out

    def final_means(self) -> np.ndarray:
        """Per row: the mean return of its final window, NaN unless every episode of the window finished."""
        return self.mean_of("final").means(self.plan.window)

    def test_means(self) -> np.ndarray:
        """Per row: the mean test return (NaN unless every test episode finished)."""
        return self.mean_of("test").means(self.plan.n_test)
