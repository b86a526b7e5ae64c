"""``episodes.parquet``: written slice by slice from a run's spill, read back in parts.

Writing (:class:`EpisodeRows`): the spill (:mod:`tdlab.engine.spill`) holds a
run's recorded episodes in the order they finished, cut into slices of
consecutive agents.  Each slice is read alone, each of its agents' rows
sorted by episode and made into the table's rows as before records
streamed (:func:`tdlab.results.tables.agent_frame`), and appended to the file
as row groups of a ``pyarrow.parquet.ParquetWriter``.  The file's schema is
fixed before the first row from every configuration of the study
(:mod:`tdlab.results.episodes_schema`), never inferred from a slice: a slice
whose configurations all leave a key column empty holds nulls of the
column's type.  The file reads back as the one ``DataFrame.to_parquet`` wrote
from the whole table (same columns, values, row order — agent by agent,
episode by episode — and pandas types); memory holds one slice.

Reading (:class:`EpisodesFile`): the figures and :class:`~tdlab.results.results.Results`
ask for the columns and rows they need (``read(columns=…, filters=…)``), so
no caller loads every row unless it asks for the whole table.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from tdlab.engine.records import EpisodeLog
from tdlab.experiment.study import Configuration

if TYPE_CHECKING:  # the agents' module loads numba: reading a run folder never needs it
    from tdlab.engine.agents import Agent
from tdlab.results.episodes_schema import episodes_schema, frame_table, with_pandas_metadata
from tdlab.results.tables import _key_columns, agent_frame, ordered


class EpisodeRows:
    """The episodes table of a finished run, made slice by slice from its log's spill."""

    def __init__(self, agents: list[Agent], configurations: list[Configuration], log: EpisodeLog):
        self.agents, self.configurations, self.log = agents, configurations, log
        self.columns, self.with_case = _key_columns(configurations)
        self.with_eval = any(c.study.evaluation is not None for c in configurations)
        self.stat_names = log.stat_names
        self._layouts: dict[int, tuple] = {}

    def _layout(self, agent: Agent) -> tuple:
        config = agent.configuration.index
        if config not in self._layouts:
            from tdlab.engine.episodes import episode_layout  # numba: only when rows are made

            study = agent.study
            self._layouts[config] = episode_layout(study.episodes, *study.evaluation_schedule, study.engine_episodes)
        return self._layouts[config]

    def _frame(self, agent: Agent, records: dict[str, np.ndarray]) -> pd.DataFrame:
        return agent_frame(agent, self._layout(agent), self.columns, self.with_case, self.with_eval, records,
                           self.stat_names)

    def frames(self) -> Iterator[pd.DataFrame]:
        """The table as consecutive parts, one per slice of agents (every agent in order, rows by episode)."""
        spill = self.log.spill
        spill.seal()
        per_slice = spill.slice_agents
        n = len(self.agents)
        for first in range(0, max(n, 1), per_slice):
            table = spill.read_slice(first // per_slice)
            data = {name: table.column(name).to_numpy() for name in table.column_names}
            order = np.lexsort((data["e"], data["row"]))
            data = {name: values[order] for name, values in data.items()}
            bounds = np.searchsorted(data["row"], np.arange(first, min(first + per_slice, n) + 1))
            frames = []
            for k in range(first, min(first + per_slice, n)):
                a, b = bounds[k - first], bounds[k - first + 1]
                frames.append(self._frame(self.agents[k], {name: values[a:b] for name, values in data.items()}))
            if frames:
                yield ordered(pd.concat(frames, ignore_index=True))

    def to_frame(self) -> pd.DataFrame:
        """The whole table in memory (what ``Results.episodes`` gives a caller who asks for it)."""
        parts = list(self.frames())
        if len(parts) == 1:
            return parts[0]
        return ordered(pd.concat(parts, ignore_index=True))

    def _prototype(self) -> pd.DataFrame:
        """A table with one row per configuration (its first agent's first episode): the columns of the whole table."""
        one = {name: np.zeros(1, dtype=np.int64 if name in ("row", "e", "length") else np.float64)
               for name in ("row", "e", "return", "discounted_return", "length", "epsilon", *self.stat_names)}
        seen: dict[int, pd.DataFrame] = {}
        for agent in self.agents:
            if agent.configuration.index not in seen:
                seen[agent.configuration.index] = self._frame(agent, one)
        return ordered(pd.concat(list(seen.values()), ignore_index=True))

    def schema(self) -> pa.Schema:
        """The file's schema, fixed from every configuration before a row is written (:mod:`~tdlab.results.episodes_schema`).

        Every row group has it, whichever configurations its slice holds.
        """
        schema = episodes_schema(self.configurations, self.stat_names, self.with_eval, self.columns, self.with_case)
        prototype = self._prototype()
        if list(prototype.columns) != schema.names:
            raise AssertionError(f"episodes columns {list(prototype.columns)} differ from the schema's {schema.names}")
        return with_pandas_metadata(schema, prototype)

    def write(self, path: str | Path) -> int:
        """Write ``episodes.parquet``: one or more row groups per slice, all of :meth:`schema`; returns the rows."""
        schema = self.schema()
        rows = 0
        with pq.ParquetWriter(path, schema) as writer:
            for frame in self.frames():  # one slice's frame at a time
                writer.write_table(frame_table(frame, schema))
                rows += len(frame)
        return rows


class EpisodesFile:
    """An ``episodes.parquet`` read in parts: only the columns and rows asked for."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._schema: pa.Schema | None = None

    @property
    def schema(self) -> pa.Schema:
        """The file's schema (its footer alone is read)."""
        if self._schema is None:
            self._schema = pq.read_schema(self.path)
        return self._schema

    @property
    def columns(self) -> list[str]:
        return [name for name in self.schema.names if name != "__index_level_0__"]

    def read(self, columns: Sequence[str] | None = None, filters=None) -> pd.DataFrame:
        """The rows that pass ``filters`` (pyarrow's DNF, e.g. ``[("phase", "==", "train")]``), only ``columns``."""
        if columns is not None:
            columns = [c for c in dict.fromkeys(columns) if c in self.columns]
        return pd.read_parquet(self.path, columns=columns, filters=filters)

    def num_rows(self) -> int:
        return pq.ParquetFile(self.path).metadata.num_rows
