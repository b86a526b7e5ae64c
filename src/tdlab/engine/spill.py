"""Episode rows on disk as they finish: Parquet part files cut into slices of agents.

The run folder's ``episodes.parquet`` is ordered agent by agent, but the engine
finishes episodes block by block for a whole group of agents.  So the rows go
first to a *spill*: Parquet files (parts) whose row groups each hold the
rows of one *slice* of consecutive log rows (``slice_agents`` agents), in the
order they finished.  Writing ``episodes.parquet`` then reads one slice at a
time (only that slice's row groups), sorts it by agent and episode and
appends it: memory holds at most a slice's rows, never the whole run.

The parts are written in a private temporary folder.  A part is readable
only once closed (its footer written): :meth:`RecordSpill.seal` closes the
current one, and :meth:`RecordSpill.persist` — what a checkpoint does before
it names the parts it keeps (:mod:`tdlab.executors.resume`) — also moves every
closed part into the kept folder, once.  Rows wait in a buffer of at
most ``buffer_rows`` rows before they are written, so the row groups are not
tiny.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
import weakref
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tdlab.engine.spill_sizes import BUFFER_ROWS, SLICE_ROWS  # noqa: F401  (the sizes, light for the estimate)

#: Columns of a spill, before the environment's statistics (float64, one per name).
BASE_FIELDS = [("row", pa.int64()), ("e", pa.int64()), ("return", pa.float64()),
               ("discounted_return", pa.float64()), ("length", pa.int64()), ("epsilon", pa.float64())]


def spill_schema(stat_names: list[str]) -> pa.Schema:
    return pa.schema(BASE_FIELDS + [(name, pa.float64()) for name in stat_names])


def slice_agents_for(rows_per_agent: int, slice_rows: int | None = None) -> int:
    """Agents per slice so that a slice holds at most ``slice_rows`` (default :data:`SLICE_ROWS`) rows; at least one."""
    return max(1, (SLICE_ROWS if slice_rows is None else slice_rows) // max(1, rows_per_agent))


class RecordSpill:
    """Append-only episode rows in part files under ``folder`` (a private temporary folder if None)."""

    def __init__(self, schema: pa.Schema, slice_agents: int, buffer_rows: int | None = None):
        self.schema, self.slice_agents = schema, int(slice_agents)
        self.buffer_rows = BUFFER_ROWS if buffer_rows is None else int(buffer_rows)
        self.folder = Path(tempfile.mkdtemp(prefix="tdlab-records-"))
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self.folder), True)
        self._token = uuid.uuid4().hex[:12]
        self._pending: list[pa.Table] = []
        self._pending_rows = 0
        self._writer: pq.ParquetWriter | None = None
        self._part: str | None = None
        self._groups_in_part = 0
        self._n_parts = 0
        self.sealed: list[str] = []
        #: part name → the folder that holds it (this spill's own, or the kept folder it was moved to).
        self.homes: dict[str, Path] = {}
        #: slice number → [(part name, row group)], in the order written.
        self.index: dict[int, list[tuple[str, int]]] = {}
        self.rows_written = 0

    # ---------------------------------------------------------------- writing
    def append(self, columns: dict[str, np.ndarray]) -> None:
        """Add rows given as equal-length columns (every field of the schema)."""
        table = pa.Table.from_arrays([pa.array(columns[f.name], type=f.type) for f in self.schema],
                                     schema=self.schema)
        if table.num_rows == 0:
            return
        self._pending.append(table)
        self._pending_rows += table.num_rows
        if self._pending_rows >= self.buffer_rows:
            self.flush()

    def append_table(self, table: pa.Table) -> None:
        """Add rows given as an Arrow table of this spill's schema (cast if its columns differ in type)."""
        if table.num_rows:
            self._pending.append(table.select(self.schema.names).cast(self.schema))
            self._pending_rows += table.num_rows
            if self._pending_rows >= self.buffer_rows:
                self.flush()

    def flush(self) -> None:
        """Write the buffered rows: one row group per slice they touch."""
        if not self._pending:
            return
        table = pa.concat_tables(self._pending)
        self._pending, self._pending_rows = [], 0
        slices = table.column("row").to_numpy() // self.slice_agents
        order = np.argsort(slices, kind="stable")
        sorted_slices = slices[order]
        bounds = np.flatnonzero(np.diff(sorted_slices)) + 1
        writer = self._open()
        for piece in np.split(np.arange(order.size), bounds):
            if piece.size == 0:
                continue
            part = table.take(pa.array(order[piece]))
            writer.write_table(part, row_group_size=part.num_rows)
            self.index.setdefault(int(sorted_slices[piece[0]]), []).append((self._part, self._groups_in_part))
            self._groups_in_part += 1
            self.rows_written += part.num_rows

    def _open(self) -> pq.ParquetWriter:
        if self._writer is None:
            self._part = f"part-{self._token}-{self._n_parts:05d}.parquet"
            self._n_parts += 1
            self._writer = pq.ParquetWriter(self.folder / self._part, self.schema)
            self._groups_in_part = 0
        return self._writer

    def seal(self) -> list[str]:
        """Write what is buffered and close the current part; returns the names of every closed part."""
        self.flush()
        if self._writer is not None:
            self._writer.close()
            self.sealed.append(self._part)
            self.homes[self._part] = self.folder
            self._writer, self._part = None, None
        return list(self.sealed)

    def persist(self, folder: str | Path) -> list[str]:
        """Seal, and move every closed part into ``folder`` (once); returns their names."""
        folder = Path(folder)
        names = self.seal()
        for name in names:
            if self.homes[name] != folder:
                folder.mkdir(parents=True, exist_ok=True)
                temporary = folder / f".{name}.moving"
                shutil.copyfile(self.homes[name] / name, temporary)
                temporary.replace(folder / name)
                os.unlink(self.homes[name] / name)
                self.homes[name] = folder
        return names

    def close(self) -> None:
        self.seal()

    def discard(self) -> None:
        """Remove this spill's private folder now (it is removed at exit anyway)."""
        self.close()
        self._cleanup()

    # ---------------------------------------------------------------- reading
    def slices(self) -> list[int]:
        """The slice numbers that hold rows, in order (after :meth:`seal`)."""
        return sorted(self.index)

    def read_slice(self, number: int) -> pa.Table:
        """Every row of slice ``number`` (in the order written; the spill must be sealed)."""
        files: dict[str, pq.ParquetFile] = {}
        tables = []
        for part, group in self.index.get(number, []):
            if part not in files:
                files[part] = pq.ParquetFile(self.homes[part] / part)
            tables.append(files[part].read_row_group(group))
        return pa.concat_tables(tables) if tables else self.schema.empty_table()

    def read_all(self) -> pa.Table:
        """Every row (for a shard's output, whose rows are bounded by its agents)."""
        self.seal()
        return pa.concat_tables([self.read_slice(s) for s in self.slices()] or [self.schema.empty_table()])

    def remove_parts_except(self, folder: str | Path, keep: list[str]) -> None:
        """Delete the parts in ``folder`` that are neither in ``keep`` nor this spill's own (an earlier run's)."""
        mine = set(self.sealed) | ({self._part} if self._part else set())
        for path in Path(folder).glob("part-*.parquet"):
            if path.name not in keep and path.name not in mine:
                try:
                    os.unlink(path)
                except OSError:
                    pass


def read_parts(folder: Path, names: list[str]):
    """Yield the row groups (Arrow tables) of kept part files, one at a time."""
    for name in names:
        handle = pq.ParquetFile(Path(folder) / name)
        for group in range(handle.num_row_groups):
            yield handle.read_row_group(group)
