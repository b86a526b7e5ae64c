"""Keeping a long run's finished work as it goes, and resuming from it.

While a run writes into ``OUT``, its finished work is kept in the hidden
folder ``OUT/.tdlab-resume/`` (never in files a run folder has, so ``OUT`` is
not mistaken for a finished run: ``tdlab plot OUT`` refuses it and says so):

- ``.tdlab-kept-work`` (``rundir.KEPT_MARKER``): the marker that says tdlab
  made this folder, so ``--force`` may discard it;
- ``manifest.json``: what the work belongs to: tdlab's version and a hash of
  its source files, the seeds, the root seed, the number of agents, how many
  run on the compiled engine and how many on the python path; ``study.yaml``: the resolved study (after ``--set`` and the other
  overrides);
- one ``.npz`` file per piece of work, each a
  :class:`~tdlab.engine.state.PopulationState`: ``local.npz`` for the local
  engine (the whole population at the end of its last kept block of episodes,
  rewritten at most every ``checkpoint_every`` seconds), and
  ``agents-FIRST-LAST.npz`` for each finished Ray shard (with the shard's
  recorded episodes in it);

and beside it, in ``OUT/.tdlab-resume-records/`` (``rundir.KEPT_RECORDS_DIR``),
the episode rows the local engine has streamed up to its last checkpoint, as
Parquet part files (:mod:`tdlab.engine.spill`) that ``local.npz`` names; a
resumed run copies the rows of the agents it restores into parts of its own,
and its next checkpoint removes the parts no kept state names.  When the last
agent has finished, the local engine keeps its state once more (whatever
``checkpoint_every`` says; a Ray run has kept every shard by then), so the
whole simulation is kept before the run folder is written: if writing it
fails, a resume finds nothing left to run and only writes the folder.

``tdlab run … --resume`` checks that the manifest and the study match the run
asked for (refusing, and naming the first difference, otherwise; a damaged
kept file is refused naming it, see :func:`damaged`), restores
every agent from the most advanced piece that holds it, and runs the rest.  An
agent's future depends only on its kept state, so the resumed run ends with the
same run folder as an uninterrupted one.  The folder is removed with the rest
of ``OUT``'s old content when the run folder is written.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.population import episodes_of
from tdlab.engine.state import PopulationState
from tdlab.errors import UserError
from tdlab.results.rundir import KEPT_DIR, KEPT_RECORDS_DIR, mark_kept_work

MANIFEST_FILE = "manifest.json"
STUDY_FILE = "study.yaml"
LOCAL_PIECE = "local.npz"
FORMAT = 2  # 2: records stream to records/ and the states keep running statistics, not full rows
#: Top-level study keys that change no number of a run (its one-line description, figure hints).
NOT_IN_RESULTS = ("description", "plots")


def kept_work_folder(out_dir: str | Path) -> Path | None:
    """``OUT/.tdlab-resume`` if it holds kept work a resume can start from (its manifest is written), else None."""
    folder = Path(out_dir) / KEPT_DIR
    return folder if (folder / MANIFEST_FILE).is_file() else None


def source_fingerprint() -> str:
    """The hash of tdlab's source files as this process imported them (the numba cache's key too)."""
    from tdlab._compile_cache import SOURCE_FINGERPRINT

    return SOURCE_FINGERPRINT


def engines_of(compiled: list[bool]) -> str:
    """Which engine the agents run on, e.g. ``'6 compiled, 0 python'`` (the two give different numbers)."""
    return f"{sum(compiled)} compiled, {len(compiled) - sum(compiled)} python"


def run_identity(study_seeds: int, root_seed: int, compiled: list[bool]) -> dict[str, Any]:
    """What a run's results depend on besides the study mapping itself."""
    from tdlab._version import __version__

    return {"format": FORMAT, "tdlab": __version__, "source": source_fingerprint(), "seeds": study_seeds,
            "seed": root_seed, "agents": len(compiled), "engine": engines_of(compiled)}


def _normalised(raw: dict) -> dict:
    """The study as it reads back from YAML (tuples become lists, and so on)."""
    return yaml.safe_load(yaml.safe_dump(raw, sort_keys=True, allow_unicode=True)) or {}


def _flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict) and data:
        flat: dict[str, Any] = {}
        for key, value in data.items():
            flat.update(_flatten(value, f"{prefix}{key}."))
        return flat
    return {prefix[:-1]: data}


def first_difference(kept: dict, now: dict) -> str | None:
    """``'learner.alpha (kept 0.01, now 0.02)'`` for the first dotted key whose values differ, else None."""
    a, b = _flatten(kept), _flatten(now)
    for key in sorted(set(a) | set(b)):
        if key in ("seeds", "seed"):
            continue  # compared on their validated values, with their own message
        if key.split(".")[0] in NOT_IN_RESULTS:
            continue
        if a.get(key, "(not set)") != b.get(key, "(not set)"):
            return f"{key} (kept {a.get(key, 'not set')!r}, now {b.get(key, 'not set')!r})"
    return None


@dataclass
class Restored:
    """What a resume took from the kept work."""

    agents: int  # agents restored with some of their episodes
    finished: int  # of which had run all their episodes
    episodes: int  # agent-episodes kept
    steps: int  # agent-steps kept


class KeptWork:
    """The kept work of a run writing into ``out_dir``."""

    def __init__(self, out_dir: str | Path, raw: dict, identity: dict[str, Any]):
        self.folder = Path(out_dir) / KEPT_DIR
        self.study = _normalised(raw)
        self.identity = identity
        self._manifest_written = False

    def exists(self) -> bool:
        return (self.folder / MANIFEST_FILE).is_file()

    @property
    def records_folder(self) -> Path:
        """Where the run's episode rows stream to (part files named by ``local.npz``)."""
        return self.folder.parent / KEPT_RECORDS_DIR

    # ---------------------------------------------------------------- checking
    def check(self) -> None:
        """Refuse (UserError) kept work that belongs to another study, tdlab or seeds."""
        kept = self._read_mapping(MANIFEST_FILE, json.loads)
        kept_study = self._read_mapping(STUDY_FILE, yaml.safe_load)
        now = self.identity
        where = f"--resume: the kept work in {self.folder}"
        if kept.get("format") != FORMAT:
            raise UserError(f"{where} has format {kept.get('format')!r}, this tdlab reads {FORMAT}")
        if kept.get("tdlab") != now["tdlab"]:
            raise UserError(f"{where} was made by tdlab {kept.get('tdlab')}, this is tdlab {now['tdlab']}: "
                            "results would differ; use the same tdlab, or --force to start over")
        if kept.get("source") != now["source"]:
            raise UserError(f"{where} was made by tdlab source {kept.get('source')}, this one is {now['source']} "
                            "(tdlab's files changed): results could differ; use the same tdlab, or --force to start over")
        for key, what in (("seeds", "seeds per configuration"), ("seed", "root seed"),
                          ("agents", "agents"), ("engine", "engine")):
            if kept.get(key) != now[key]:
                raise UserError(f"{where} has {key}={kept.get(key)!r} ({what}), this run asks for "
                                f"{key}={now[key]!r}; run with the same {key}, or --force to start over")
        difference = first_difference(kept_study, self.study)
        if difference:
            raise UserError(f"{where} is of another study: {difference}; run the same study, "
                            "or --force to start over")

    def _read_mapping(self, name: str, parse) -> dict:
        """A kept JSON or YAML mapping; a missing, truncated or garbled one is a :func:`damaged` refusal."""
        path = self.folder / name
        try:
            data = parse(path.read_text())
        except Exception as exc:  # noqa: BLE001 - OSError, UnicodeError, JSON's and YAML's errors
            raise damaged(path, exc) from None
        if not isinstance(data, dict):
            raise damaged(path, ValueError(f"not a mapping but {type(data).__name__}"))
        return data

    # ---------------------------------------------------------------- writing
    def _write_manifest(self) -> None:
        if self._manifest_written:
            return
        mark_kept_work(self.folder)  # the marker that lets --force discard it later
        (self.folder / STUDY_FILE).write_text(yaml.safe_dump(self.study, sort_keys=True, allow_unicode=True))
        manifest = self.folder / MANIFEST_FILE
        temporary = manifest.with_name(f".{manifest.name}.writing")
        temporary.write_text(json.dumps({**self.identity, "written": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                     time.gmtime())}, indent=2))
        temporary.replace(manifest)
        self._manifest_written = True

    def keep(self, name: str, state: PopulationState) -> None:
        """Keep a piece of finished work (atomically)."""
        self._write_manifest()
        state.write(self.folder / name)

    @staticmethod
    def shard_piece_name(state: PopulationState) -> str:
        return f"agents-{int(state.agents[0]):07d}-{int(state.agents[-1]):07d}.npz"

    # ---------------------------------------------------------------- reading
    def pieces(self) -> list[Path]:
        return sorted(p for p in self.folder.glob("*.npz") if not p.name.startswith("."))

    def restore(self, agents: list[Agent], log: EpisodeLog, next_episode: np.ndarray) -> Restored:
        """Put every kept agent back (from its most advanced piece); ``next_episode`` is updated."""
        totals = np.array([episodes_of(a) for a in agents], dtype=np.int64)
        best = np.zeros(len(agents), dtype=np.int64)  # how far the restored state of each agent goes
        source = np.full(len(agents), -1, dtype=np.int64)  # the piece each agent is restored from
        pieces = self.pieces()
        # First only how far each piece goes (np.load reads the named arrays alone), then each agent
        # from its most advanced piece: its records are copied once.
        for number, path in enumerate(pieces):
            try:
                with np.load(path, allow_pickle=False) as data:
                    held = data["agents"].astype(np.int64)
                    diverged, kept_next = data["log/diverged_at"], data["next_episode"].astype(np.int64)
                if not held.shape == diverged.shape == kept_next.shape or held.ndim != 1:
                    raise ValueError("its arrays disagree in length")
            except Exception as exc:  # noqa: BLE001 - zipfile, numpy, EOFError: a truncated or garbled file
                raise damaged(path, exc) from None
            if held.size and (held.min() < 0 or held.max() >= len(agents)):
                raise UserError(f"--resume: kept file {path} holds agents this study does not have")
            reach = np.where(diverged >= 0, totals[held], kept_next)
            better = reach > best[held]
            best[held[better]] = reach[better]
            source[held[better]] = number
        for number, path in enumerate(pieces):
            try:
                state = PopulationState.read(path)
            except Exception as exc:  # noqa: BLE001 - as above
                raise damaged(path, exc) from None
            chosen = source[state.agents] == number
            if chosen.any():
                self._check_parts(state.record_parts)
                try:
                    state.subset(chosen).restore(agents, log, next_episode, parts_folder=self.records_folder)
                except UserError:
                    raise
                except Exception as exc:  # noqa: BLE001 - a kept array of the wrong shape, a garbled row group
                    if state.record_parts:
                        raise damaged(self.records_folder, exc, "the kept records in") from None
                    raise damaged(path, exc) from None
        restored = best > 0
        return Restored(agents=int(restored.sum()), finished=int((best >= totals).sum()),
                        episodes=int(np.minimum(next_episode, totals)[restored].sum()),
                        steps=int(log.agent_steps[restored].sum()))

    def _check_parts(self, names: list[str]) -> None:
        """Refuse (naming it) a record part file a kept state names that is missing or not Parquet."""
        import pyarrow.parquet as pq

        for name in names:
            path = self.records_folder / name
            try:
                pq.ParquetFile(path).close()  # reads the footer: a truncated or garbage file fails here
            except Exception as exc:  # noqa: BLE001 - OSError, ArrowInvalid
                raise damaged(path, exc) from None


def damaged(path: Path, exc: BaseException, what: str = "the kept file") -> UserError:
    """The one-line refusal of a damaged piece of kept work, naming the file and the way out."""
    from tdlab.excerpt import shorten

    return UserError(f"--resume: {what} {path} is damaged ({type(exc).__name__}: {shorten(str(exc), 80)}); "
                     "run again with --force instead of --resume to discard the kept work and start over")


class LocalCheckpoint:
    """Keeps the local engine's whole population, at most every ``every`` seconds (see ``run_agents``)."""

    def __init__(self, kept: KeptWork, agents: list[Agent], log: EpisodeLog, every: float,
                 next_episode: np.ndarray | None = None):
        self.kept, self.agents, self.log, self.every = kept, agents, log, every
        self.last = time.monotonic()
        self.saves = 0
        # Where the kept work stands: where a resumed run starts (all of it is kept), else nowhere.
        self.kept_at = (np.zeros(len(agents), dtype=np.int64) if next_episode is None
                        else np.array(next_episode, dtype=np.int64))

    def due(self) -> bool:
        return time.monotonic() - self.last >= self.every

    def save(self, next_episode: np.ndarray) -> None:
        # Agents at episode 0 are kept as nothing: a fresh build gives them back (a python-path
        # agent that is half-way has changed its weights but must start again from 0).
        started = np.flatnonzero(next_episode > 0)
        state = PopulationState.capture(self.agents, self.log, next_episode, started, inline_records=False)
        self.kept.keep(LOCAL_PIECE, state)
        self.log.spill.remove_parts_except(self.kept.records_folder, state.record_parts)  # an earlier run's, copied
        self.kept_at = np.array(next_episode, dtype=np.int64)
        self.last = time.monotonic()
        self.saves += 1

    def finish(self, next_episode: np.ndarray) -> None:
        """Keep the state the simulation ended with, unless it is kept already.

        Called once the last agent has finished, whatever ``every`` says: from
        then on nothing of the simulation can be lost, even if writing the run
        folder fails (``--resume`` then writes it without simulating again).
        """
        if not np.array_equal(self.kept_at, next_episode):
            self.save(next_episode)
