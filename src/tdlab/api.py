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
from tdlab.executors import CHECKPOINT_EVERY, MAX_RETRIES, ExecutorOptions, Status, run_population
from tdlab.experiment.budget import Budget, check_design, estimate
from tdlab.experiment.config import Study
from tdlab.experiment.study import Configuration, apply_overrides, expand, read_study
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


def prepare(study: str | Path | dict | Study, *, engine: Engine = "auto", set: dict[str, Any] | None = None,
            **overrides: Any) -> Prepared:
    """Read, override, validate and expand a study, and build its agents (nothing runs yet).

    Before any agent is built, the run's memory and agent-steps are estimated
    from the configurations (:mod:`tdlab.experiment.budget`); a run that cannot
    fit in this machine's memory is refused with a :class:`UserError`.

    ``overrides`` replace top-level keys (``seeds=3``, ``episodes=100``, ``grid={...}``);
    ``set`` takes dotted keys (``{"learner.alpha": 0.01}``) like the CLI's ``--set``.
    """
    notices: list[str] = []
    changes = {**overrides, **(set or {})}
    raw = apply_overrides(read_study(study), changes, notices)
    check_design(raw)
    validated, configurations = expand(raw, notices)
    spaces = [configuration_spaces(c.study, engine) for c in configurations]
    budget = estimate(configurations, spaces)
    budget.check_memory()
    budget.check_steps()
    agents, compiled = build_agents(configurations, engine, spaces)
    return Prepared(raw, validated, configurations, agents, compiled, notices, budget,
                    json.loads(json.dumps(changes, default=str)))  # as run.json will hold them


def execute(prepared: Prepared, progress: Callable[[int, int], None] | None = None, *,
            executor: ExecutorOptions | None = None, out: str | Path | None = None, resume: bool = False,
            status: Status | None = None) -> Results:
    """Run a prepared study and gather its :class:`Results`.

    ``executor`` says where the agents run (default: this process, see
    :mod:`tdlab.executors`).  With ``out`` (the run folder to be written), the
    finished work is kept in ``out`` as it goes, and ``resume`` continues from
    the work kept there by an interrupted run (see :mod:`tdlab.executors.resume`).
    """
    start = time.perf_counter()
    outcome = run_population(prepared, executor or ExecutorOptions(), progress, status, out, resume)
    log = outcome.log
    seconds = time.perf_counter() - start
    simulation_seconds = max(seconds - log.compile_seconds, 0.0)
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
    from tdlab import __version__, provenance

    run_info = {
        "tdlab": __version__,
        "numba": numba.__version__,
        **provenance.environment(),
        "threads": numba.get_num_threads(),
        "engine": sorted({"compiled" if c else "python" for c in prepared.compiled}),
        "agents": len(prepared.agents),
        "configurations": len(prepared.configurations),
        "agent_steps": int(log.steps),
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
        progress: Callable[[int, int], None] | None = None, executor: str = "local", address: str | None = None,
        shards: int | None = None, cpus_per_shard: int | None = None, max_retries: int = MAX_RETRIES,
        out: str | Path | None = None, resume: bool = False, force: bool = False, plots: bool = True,
        checkpoint_every: float = CHECKPOINT_EVERY, **overrides: Any) -> Results:
    """Run a study (a preset name, a YAML path, a mapping or a :class:`Study`) and return its results.

    ``executor="ray"`` runs the population as ``shards`` Ray tasks of
    ``cpus_per_shard`` CPUs each, on the cluster at ``address`` (``"auto"``,
    ``"ray://host:10001"``) or on a Ray started on this machine; the results are
    the same as ``executor="local"``'s.  With ``out`` the run folder is written
    there at the end (``force`` replaces a non-empty one) and finished work is
    kept in it as the run goes (the local engine every ``checkpoint_every``
    seconds, Ray per finished shard); ``resume=True`` continues the run an
    interrupted call left in ``out``.
    """
    options = ExecutorOptions(executor, address, shards, cpus_per_shard, max_retries, checkpoint_every)
    if out is not None:
        from tdlab.results import rundir

        rundir.check_target(out, force=force, resume=resume)
    elif resume:
        from tdlab.errors import UserError

        raise UserError("resume: needs out, the folder of the interrupted run")
    results = execute(prepare(study, engine=engine, set=set, **overrides), progress, executor=options, out=out,
                      resume=resume)
    if out is not None:
        results.save(out, force=True, plots=plots)
    return results
