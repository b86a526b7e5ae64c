"""The Python API: one call runs a whole study.

>>> import tdlab
>>> results = tdlab.run("lab7-linear-cartpole", seeds=3, episodes=200)
>>> results.summary            # one row per configuration
>>> results.save("runs/lab7")  # config.yaml, episodes.parquet, summary.csv, plots/

>>> tdlab.run("lab7-linear-cartpole", executor="ray", address="auto", out="runs/lab7", resume=True)

The CLI (``tdlab run``) is a thin layer over :func:`prepare` and :func:`execute`.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numba
import numpy as np

from tdlab.engine import Engine, build_agents, configuration_spaces
from tdlab.engine.agents import Agent
from tdlab.executors.clock import SimulationClock
from tdlab.executors.options import CHECKPOINT_EVERY, MAX_RETRIES, ExecutorOptions
from tdlab.executors.running import Status, run_population
from tdlab.experiment.budget import Budget, estimate
from tdlab.experiment.config import Study
from tdlab.experiment.study import Configuration, ResolvedStudy, resolve_study
from tdlab.results.results import Results
from tdlab.results.episodes_file import EpisodeRows
from tdlab.results.tables import agents_table, summary_table


@dataclass
class Prepared:
    """A validated study ready to run: its configurations and every agent."""

    raw: dict
    study: Study
    configurations: list[Configuration]
    agents: list[Agent]
    compiled: list[bool]
    notices: list[str]  # what the overrides changed that the study file does not show (relabelled, merged)
    budget: Budget | None = None  # what the run needs, estimated before the agents were built
    overrides: dict[str, Any] | None = None  # what was changed from the study (seeds=, episodes=, set=): run.json

    @property
    def total_episodes(self) -> int:
        return sum(a.n_episodes for a in self.agents)


def prepare(study: str | Path | dict | Study | ResolvedStudy, *, engine: Engine = "auto",
            set: dict[str, Any] | None = None, **overrides: Any) -> Prepared:
    """Read, override, validate and expand a study, and build its agents (nothing runs yet).

    Before any agent is built, the run's memory and agent-steps are estimated
    from the configurations (:mod:`tdlab.experiment.budget`); a run that cannot
    fit in this machine's memory is refused with a :class:`UserError`.

    ``overrides`` replace top-level keys (``seeds=3``, ``episodes=100``, ``grid={...}``);
    ``set`` takes dotted keys (``{"learner.alpha": 0.01}``) like the CLI's ``--set``.
    A :class:`~tdlab.experiment.study.ResolvedStudy` (what the CLI resolves first,
    cheaply) is taken as it is.
    """
    if isinstance(study, ResolvedStudy):
        if set or overrides:
            raise TypeError("prepare: a ResolvedStudy has its overrides applied already")
        resolved = study
    else:
        resolved = resolve_study(study, {**overrides, **(set or {})})
    configurations = resolved.configurations
    spaces = [configuration_spaces(c.study, engine) for c in configurations]
    budget = estimate(configurations, spaces)
    budget.check_memory()
    budget.check_steps()
    agents, compiled = build_agents(configurations, engine, spaces)
    return Prepared(resolved.raw, resolved.study, configurations, agents, compiled, resolved.notices, budget,
                    json.loads(json.dumps(resolved.overrides, default=str)))  # as run.json will hold them


def execute(prepared: Prepared, progress: Callable[[int, int], None] | None = None, *,
            executor: ExecutorOptions | None = None, out: str | Path | None = None, resume: bool = False,
            status: Status | None = None, clock: SimulationClock | None = None, stopper=None) -> Results:
    """Run a prepared study and gather its :class:`Results`.

    ``executor`` says where the agents run (default: this process, see
    :mod:`tdlab.executors`).  With ``out`` (the run folder to be written), the
    finished work is kept in ``out`` as it goes, and ``resume`` continues from
    the work kept there by an interrupted run (see :mod:`tdlab.executors.resume`).
    The whole finished simulation is kept before anything else is done with it,
    so a failure while gathering the results raises
    :class:`~tdlab.errors.WorkKept` and a resume gathers them without simulating.
    ``clock`` (made by the caller to show the seconds while the run goes, as the
    command line's progress bar does) is started here; its final reading is
    ``run.json``'s ``simulation_seconds`` (see :mod:`tdlab.executors.clock`).
    ``stopper`` may end compiled agents early, between blocks of episodes
    (:data:`tdlab.engine.compiled_runner.Stopper`; ``tdlab tune``'s pruning).
    """
    start = time.perf_counter()
    clock = clock if clock is not None else SimulationClock()
    clock.start(start)
    outcome = run_population(prepared, executor or ExecutorOptions(), progress, status, out, resume, clock, stopper)
    from tdlab.stopping import pause_for_test

    pause_for_test("simulation-end")  # TEST ONLY (tests/test_kill_resume.py): a no-op unless asked for
    try:
        return _gather(prepared, outcome, start, clock)
    except Exception as exc:  # noqa: BLE001 - the simulation is over: whatever fails now, its work is kept
        if out is None:
            raise
        raise work_kept(out, "gathering the results", exc) from exc


def _gather(prepared: Prepared, outcome, start: float, clock: SimulationClock) -> Results:
    """The :class:`Results` of a finished population (its tables, learned arrays and ``run.json``)."""
    log = outcome.log
    now = time.perf_counter()
    seconds = now - start
    simulation_seconds = clock.seconds(now)  # the progress bar's clock: less compile (and Ray's start-up)
    agents = agents_table(prepared.agents, prepared.configurations, log)
    # The episode rows stay in the log's spill until written (Results.save) or asked for (Results.episodes).
    episodes = EpisodeRows(prepared.agents, prepared.configurations, log)
    summary = summary_table(log, agents, {c.index: c.study.episodes for c in prepared.configurations})
    learned: dict[str, np.ndarray] = {}
    snapshots: dict[str, np.ndarray] = {}
    for agent in prepared.agents:
        for label, w in agent.snapshots.items():
            snapshots[f"{agent.index}/{label}"] = w
        learned[f"{agent.index}/w"] = agent.acting_w  # what the agent acts on (double Q-learning: Q1 + Q2)
        if agent.w2.size:
            learned[f"{agent.index}/w1"] = agent.w
            learned[f"{agent.index}/w2"] = agent.w2
        if agent.visits.size:
            learned[f"{agent.index}/visits"] = agent.visits
        if agent.unit_W.size:
            learned[f"{agent.index}/unit_W"] = agent.unit_W
            learned[f"{agent.index}/unit_b"] = agent.unit_b
        if agent.tile_coding is not None:  # tile coding's index hash table is learned state too
            for name in ("iht_keys", "iht_slots", "iht_counts"):
                learned[f"{agent.index}/{name}"] = getattr(agent, name)
    from tdlab import provenance
    from tdlab._version import __version__

    run_info = {
        "tdlab": __version__,
        "numba": numba.__version__,
        **provenance.environment(),
        "threads": numba.get_num_threads(),
        "engine": sorted({"compiled" if c else "python" for c in prepared.compiled}),
        "agents": len(prepared.agents),
        "configurations": len(prepared.configurations),
        "agent_steps": int(log.steps),
        "agent_steps_this_run": int(outcome.steps_this_run),  # a resumed run simulated only these
        "seconds": round(seconds, 3),
        "compile_seconds": round(log.compile_seconds, 6),
        "simulation_seconds": round(simulation_seconds, 6),
        "agent_steps_per_second": (round(outcome.steps_this_run / simulation_seconds, 1)
                                   if simulation_seconds > 0 else None),
        "notices": list(prepared.notices),
        "overrides": dict(prepared.overrides or {}),
        "learner_truncation": sorted({c.study.learner.truncation for c in prepared.configurations}),
        "executor": outcome.provenance,
        "budget": prepared.budget.as_dict() if prepared.budget else None,
        "snapshots": [{"label": label, "episode": episode} for label, episode in prepared.study.snapshot_moments()],
    }
    return Results(config=prepared.raw, rows=episodes, agents=agents, summary=summary, learned=learned,
                   snapshots=snapshots, run=run_info)


def run(study: str | Path | dict | Study, *, engine: Engine = "auto", set: dict[str, Any] | None = None,
        progress: Callable[[int, int], None] | bool | None = None, executor: str = "local", address: str | None = None,
        shards: int | None = None, cpus_per_shard: int | None = None, max_retries: int = MAX_RETRIES,
        out: str | Path | None = None, resume: bool = False, force: bool = False, plots: bool = True,
        checkpoint_every: float = CHECKPOINT_EVERY, **overrides: Any) -> Results:
    """Run a study (a preset name, a YAML path, a mapping or a :class:`Study`) and return its results.

    ``executor="ray"`` runs the population as ``shards`` Ray tasks of
    ``cpus_per_shard`` CPUs each, on the cluster at ``address`` (``"auto"``,
    ``"ray://host:10001"``) or on a Ray started on this machine; the results are
    the same as ``executor="local"``'s.  With ``out`` the run folder is written
    there at the end (``force`` replaces a folder that holds only tdlab's files; one
    holding anything else is refused, as are the current and home folders) and
    only one process may write it at a time; finished work is
    kept in it as the run goes (the local engine every ``checkpoint_every``
    seconds, Ray per finished shard); ``resume=True`` continues the run an
    interrupted call left in ``out``.  If the run folder cannot be written
    after the simulation (a full disk, any failure), :class:`~tdlab.errors.WorkKept`
    is raised and the simulation stays kept in ``out``: the same call with
    ``resume=True`` writes the folder without simulating again.  If only the
    figures fail, the folder is written and :class:`~tdlab.errors.FiguresFailed`
    is raised (``tdlab plot OUT`` draws them).

    ``progress``: ``progress(episodes_done, agent_steps)`` is called as the
    run goes; or ``True`` shows a progress bar (in Jupyter an output of the
    cell, updated in place; elsewhere rich's bar on stderr), ``False`` none;
    ``None`` (the default) shows it in Jupyter only, so a script stays quiet.
    """
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise TypeError(f"progress: a callable, True, False or None (got {type(progress).__name__})")
    options = ExecutorOptions(executor, address, shards, cpus_per_shard, max_retries, checkpoint_every)
    if out is None:
        if resume:
            from tdlab.errors import UserError

            raise UserError("resume: needs out, the folder of the interrupted run")
        return _run_shown(prepare(study, engine=engine, set=set, **overrides), progress, options)
    from tdlab.results import rundir
    from tdlab.results.lock import describe_command

    # One writer per folder (refused at once if another run writes it), from the check to the written folder.
    with rundir.sole_writer(out, command=f"tdlab.run(out={str(out)!r}) in {describe_command()}"):
        rundir.check_target(out, force=force, resume=resume)
        # The folder is written by _run_shown: replaced, as the target was checked above (only tdlab's in it).
        return _run_shown(prepare(study, engine=engine, set=set, **overrides), progress, options, out, resume, plots)


def _run_shown(prepared: Prepared, progress, options: ExecutorOptions, out: str | Path | None = None,
               resume: bool = False, plots: bool = True) -> Results:
    """:func:`execute` (then, with ``out``, :func:`write_run_folder`), under a progress bar if one is wanted.

    ``progress`` as :func:`run` takes it: a callback is called and no bar
    shown; ``True`` a bar; ``False`` none; ``None`` a bar in Jupyter only.
    """
    from contextlib import nullcontext

    bar = None
    clock = SimulationClock()
    if progress is True or progress is None:
        from tdlab.progress_bar import RunProgress, in_jupyter

        if progress is True or in_jupyter():
            from rich.console import Console

            bar = RunProgress(prepared.total_episodes, clock, Console(stderr=True))
    callback = progress if callable(progress) else (bar.progress if bar is not None else None)
    with bar if bar is not None else nullcontext():
        results = execute(prepared, callback, executor=options, out=out, resume=resume,
                          status=bar.status if bar is not None else None, clock=clock)
        if bar is not None:
            bar.finish(results.run["simulation_seconds"], results.run.get("agent_steps_per_second") or 0)
        if out is not None:
            if bar is not None:
                bar.describe("writing the run folder")
            write_run_folder(results, out, plots=plots,
                             before_figures=(lambda: bar.describe("drawing the figures")) if bar is not None else None)
        if bar is not None:
            bar.describe("done")
    return results


def write_run_folder(results: Results, out: str | Path, *, plots: bool = True,
                     before_figures: Callable[[], None] | None = None) -> Path:
    """Write the run folder of a finished simulation whose work is kept in ``out``.

    The target was checked before the run (empty, or holding only this run's
    kept work), so it is replaced.  If writing the data fails — a full disk, a
    failing writer, any exception — the staged files are removed, the kept work
    stays, and :class:`~tdlab.errors.WorkKept` says what failed and how to go
    on (a resume writes the folder without simulating again).  If only the
    figures fail, the folder stays written: :class:`~tdlab.errors.FiguresFailed`.
    """
    from tdlab.errors import FiguresFailed

    drawer = None
    if plots:
        from tdlab.plots import plot_results as drawer
    try:
        return results.save(out, force=True, plots=drawer, before_figures=before_figures)
    except FiguresFailed:
        raise
    except Exception as exc:  # noqa: BLE001 - see the docstring: the message must say what is kept
        raise work_kept(out, "writing the run folder", exc) from exc


def work_kept(out: str | Path, doing: str, exc: BaseException):
    """The :class:`~tdlab.errors.WorkKept` for ``exc`` raised while ``doing`` (naming the kept work, if any)."""
    from tdlab.errors import UserError, WorkKept
    from tdlab.excerpt import shorten
    from tdlab.executors.resume import kept_work_folder

    if isinstance(exc, OSError) and exc.strerror:
        cause = f"{exc.strerror}" + (f": {exc.filename}" if exc.filename else "")
    elif isinstance(exc, UserError):
        cause = str(exc)
    else:
        cause = f"{type(exc).__name__}: {exc}"
    return WorkKept(f"{doing} failed ({shorten(cause, 120)})", kept_work_folder(out),
                    user_error=isinstance(exc, UserError))
