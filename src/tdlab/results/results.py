"""The :class:`Results` of a study: tables, learned state, and the run folder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import yaml

from tdlab.errors import UserError
from tdlab.excerpt import shorten
from tdlab.reading import STUDY_LIMITS, read_yaml
from tdlab.results import display, rundir
from tdlab.results.episodes_file import EpisodesFile

#: A figure drawer: ``draw(results, plots_folder)`` (:func:`tdlab.plots.plot_results`).
Drawer = Callable[["Results", Path], object]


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

    ``episodes`` is made on first access: from the run's streamed records
    (``rows``, a :class:`~tdlab.results.episodes_file.EpisodeRows`) or from a
    run folder's ``episodes.parquet``.  Callers that need only some columns
    or rows use :meth:`episode_rows`, which never loads the whole table of a
    folder.
    """

    def __init__(self, config: dict, episodes: pd.DataFrame | None = None, agents: pd.DataFrame | None = None,
                 summary: pd.DataFrame | None = None, learned: dict[str, np.ndarray] | None = None,
                 run: dict | None = None, snapshots: dict[str, np.ndarray] | None = None, *,
                 rows=None, episodes_file: str | Path | None = None):
        self.config = config
        self.agents = agents if agents is not None else pd.DataFrame()
        self.summary = summary if summary is not None else pd.DataFrame()
        self.learned = learned if learned is not None else {}
        self.run = run if run is not None else {}
        self.snapshots = snapshots if snapshots is not None else {}
        self._episodes = episodes
        self._rows = rows  # EpisodeRows of a run just made (its spill), until it is written
        self._file = None if episodes_file is None else EpisodesFile(episodes_file)

    # ---------------------------------------------------------------- episodes
    @property
    def episodes(self) -> pd.DataFrame:
        """Every episode row (loaded, or made from the streamed records, on first access)."""
        if self._episodes is None:
            if self._file is not None:
                self._episodes = _read_part(self._file.path, pd.read_parquet, EPISODE_COLUMNS)
            elif self._rows is not None:
                self._episodes = self._rows.to_frame()
            else:
                self._episodes = pd.DataFrame(columns=list(EPISODE_COLUMNS))
        return self._episodes

    @episodes.setter
    def episodes(self, table: pd.DataFrame) -> None:
        self._episodes, self._rows, self._file = table, None, None

    @property
    def episodes_loaded(self) -> bool:
        """Whether the whole episodes table is in memory."""
        return self._episodes is not None

    def episode_columns(self) -> list[str]:
        """The columns of the episodes table (without loading it from a folder)."""
        if self._episodes is None and self._file is not None:
            return self._file.columns
        return list(self.episodes.columns)

    def episode_rows(self, columns: list[str] | None = None, phase: str | None = None,
                     config: int | None = None, phases: list[str] | None = None) -> pd.DataFrame:
        """The episode rows of ``phase`` (or of any of ``phases``; and of configuration ``config``), only ``columns``.

        ``columns`` None: every column; a column the table lacks is left out.
        From a run folder this reads only those columns, and only the rows
        that pass (pyarrow skips the row groups that cannot hold any); from a
        table in memory it selects them.
        """
        filters = [(name, "==", value) for name, value in (("phase", phase), ("config", config)) if value is not None]
        if phases is not None:
            filters.append(("phase", "in", list(phases)))
        if self._episodes is None and self._file is not None:
            try:
                return self._file.read(columns, filters or None)
            except Exception as exc:  # noqa: BLE001 - as _read_part: a damaged file is the user's
                raise UserError(f"{self._file.path}: damaged or not written by tdlab ({type(exc).__name__}: "
                                f"{shorten(str(exc), 100)})") from None
        table = self.episodes
        mask = np.ones(len(table), dtype=bool)
        for name, op, value in filters:
            mask &= (table[name].isin(value) if op == "in" else table[name] == value).to_numpy()
        picked = table[mask] if filters else table
        if columns is not None:
            picked = picked[[c for c in dict.fromkeys(columns) if c in table.columns]]
        return picked

    # ---------------------------------------------------------------- files
    def save(self, directory: str | Path, force: bool = False, plots: bool | Drawer | None = True, *,
             before_figures=None) -> Path:
        """Write the run folder (its data atomically), then its figures.

        ``plots``: ``True`` (the default) draws every figure of the run
        (:func:`tdlab.plots.plot_results`); a function draws with it, called as
        ``plots(results, folder / "plots")``; ``False`` or ``None`` writes the
        data alone.  The results sit below the figures in tdlab's layers
        (``docs/design.md``), so the default drawer is the one tdlab's package
        installs in :mod:`tdlab.results.display`; this layer draws nothing of
        its own.

        The data files are staged and renamed into place first; the figures
        are drawn afterwards, from the folder's own files (as ``tdlab plot``
        draws them).  So a failure while drawing never costs the data: it raises
        :class:`~tdlab.errors.FiguresFailed` with the folder written and no
        ``plots/`` in it, and ``tdlab plot DIR`` draws them again.
        ``before_figures`` (if given) is called once the data is in place.

        Streamed records are written slice by slice into ``episodes.parquet``;
        afterwards ``episodes`` reads that file (lazily) instead of the records.
        """
        from tdlab.stopping import pause_for_test

        with rundir.staged_folder(directory, force) as stage:
            (stage / rundir.CONFIG_FILE).write_text(yaml.safe_dump(self.config, sort_keys=False, allow_unicode=True))
            staged_episodes = stage / rundir.EPISODES_FILE
            if self._episodes is None and self._rows is not None:
                self._rows.write(staged_episodes)
            elif self._episodes is None and self._file is not None:
                shutil.copyfile(self._file.path, staged_episodes)
            else:
                self.episodes.to_parquet(staged_episodes, index=False)
            pause_for_test("final-write")  # TEST ONLY (tests/test_kill_resume.py): a no-op unless asked for
            self.agents.to_csv(stage / rundir.AGENTS_FILE, index=False)
            self.summary.to_csv(stage / rundir.SUMMARY_FILE, index=False)
            np.savez_compressed(stage / rundir.LEARNED_FILE, **self.learned)
            if self.snapshots:
                np.savez_compressed(stage / rundir.SNAPSHOTS_FILE, **self.snapshots)
            signed = {rundir.SIGNATURE_KEY: rundir.SIGNATURE,
                      **{k: v for k, v in self.run.items() if k != rundir.SIGNATURE_KEY}}
            (stage / rundir.RUN_FILE).write_text(json.dumps(signed, indent=2))  # the signature: tdlab wrote it
        folder = Path(directory)
        if not self.episodes_loaded:
            # From now on the table is the folder's file (the figures read it from there).
            self._rows, self._file = None, EpisodesFile(folder / rundir.EPISODES_FILE)
        try:
            if plots:
                if before_figures is not None:
                    before_figures()
                self.draw_figures(folder, display.figure_drawer() if plots is True else plots)
        finally:
            # A small table is read at once (as Results.load does), so these results stay whole
            # if the folder is moved; a large one when asked for.
            if not self.episodes_loaded and self._file.num_rows() <= EAGER_ROWS:
                self.episodes  # noqa: B018 - read now
        return folder

    def draw_figures(self, directory: str | Path, draw: Drawer):
        """Draw the figures into ``directory/plots`` of a written run folder with ``draw`` (as :meth:`save` does).

        Any failure (a plotting library's error, a full disk) removes the
        half-drawn ``plots/`` and raises :class:`~tdlab.errors.FiguresFailed`;
        an interrupt removes it too.  The data files are never touched.
        """
        from tdlab.errors import FiguresFailed

        if not callable(draw):
            raise TypeError(f"plots: the figure drawer, a function such as tdlab.plots.plot_results (got {draw!r})")
        folder = Path(directory) / rundir.PLOTS_DIR
        try:
            return draw(self, folder)
        except BaseException as exc:
            shutil.rmtree(folder, ignore_errors=True)
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            raise FiguresFailed(Path(directory), f"{type(exc).__name__}: {shorten(str(exc), 100)}") from exc

    # ---------------------------------------------------------------- display (Jupyter)
    def _repr_html_(self) -> str:
        """The HTML summary Jupyter shows for a cell ending in these results (:mod:`tdlab.notebook.results_view`).

        The run's title, its size and seconds, the final table and the learning
        curves.  The figure is drawn the first time the summary is shown and
        kept on the object, so showing it again costs nothing.
        """
        return display.html(self)

    def __repr__(self) -> str:
        return display.text(self)

    @classmethod
    def load(cls, directory: str | Path, episodes: str = "auto") -> "Results":
        """Read a run folder written by :meth:`save` (no pickle anywhere).

        ``episodes``: ``"lazy"`` reads ``episodes.parquet`` only when (and as
        far as) it is asked for — the folder must then stay where it is;
        ``"eager"`` reads it now; ``"auto"`` (the default) reads it now when it
        has at most :data:`EAGER_ROWS` rows, lazily otherwise.
        """
        if episodes not in ("auto", "lazy", "eager"):
            raise ValueError(f"episodes: 'auto', 'lazy' or 'eager' (got {episodes!r})")
        path = rundir.require_run_folder(directory)
        config = read_yaml(path / rundir.CONFIG_FILE, STUDY_LIMITS, "study file")  # untrusted: bounded
        if not isinstance(config, dict):
            raise UserError(f"{path / rundir.CONFIG_FILE}: a study must be a YAML mapping of keys")
        episodes_path = path / rundir.EPISODES_FILE
        _read_part(episodes_path, lambda p: pd.DataFrame(columns=EpisodesFile(p).columns), EPISODE_COLUMNS)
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
        results = cls(config=config, agents=agents, summary=summary,
                      learned=_read_part(path / rundir.LEARNED_FILE, rundir.read_arrays, ()), run=run,
                      snapshots=_read_part(path / rundir.SNAPSHOTS_FILE, rundir.read_arrays, ()),
                      episodes_file=episodes_path)
        if episodes == "eager" or (episodes == "auto" and _read_part(
                episodes_path, lambda p: pd.DataFrame({"rows": [EpisodesFile(p).num_rows()]}), ())["rows"][0]
                <= EAGER_ROWS):
            results.episodes  # noqa: B018 - read now
        return results


#: ``Results.load`` reads an ``episodes.parquet`` of at most this many rows at once (``episodes="auto"``).
EAGER_ROWS = 1 << 18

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
