"""The Python API: one call runs a whole study.

>>> import tdlab
>>> results = tdlab.run("lab7-linear-cartpole", seeds=3, episodes=200)
>>> results.summary            # one row per configuration
>>> results.save("runs/lab7")  # config.yaml, episodes.parquet, summary.csv, plots/

The CLI (``tdlab run``) is a thin layer over :func:`prepare` and :func:`execute`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numba
import numpy as np

from tdlab.engine import Engine, build_agents, simulate
from tdlab.engine.agents import Agent
from tdlab.experiment.config import Study
from tdlab.experiment.study import Configuration, apply_overrides, expand, read_study
from tdlab.results.results import Results
from tdlab.results.tables import agents_table, episodes_table, summary_table


@dataclass
class Prepared:
    """A validated study ready to run: its configurations and every agent."""

    raw: dict
    study: Study
    configurations: list[Configuration]
    agents: list[Agent]
    compiled: list[bool]
    notices: list[str]  # what the overrides changed that the study file does not show (relabelled, merged)

    @property
    def total_episodes(self) -> int:
        return sum(a.n_episodes for a in self.agents)


def prepare(study: str | Path | dict | Study, *, engine: Engine = "auto", set: dict[str, Any] | None = None,
            **overrides: Any) -> Prepared:
    """Read, override, validate and expand a study, and build its agents (nothing runs yet).

    ``overrides`` replace top-level keys (``seeds=3``, ``episodes=100``, ``grid={...}``);
    ``set`` takes dotted keys (``{"learner.alpha": 0.01}``) like the CLI's ``--set``.
    """
    notices: list[str] = []
    raw = apply_overrides(read_study(study), {**overrides, **(set or {})}, notices)
    validated, configurations = expand(raw, notices)
    agents, compiled = build_agents(configurations, engine)
    return Prepared(raw, validated, configurations, agents, compiled, notices)


def execute(prepared: Prepared, progress: Callable[[int, int], None] | None = None) -> Results:
    """Run a prepared study and gather its :class:`Results`."""
    start = time.perf_counter()
    log = simulate(prepared.agents, prepared.compiled, progress)
    seconds = time.perf_counter() - start
    simulation_seconds = max(seconds - log.compile_seconds, 0.0)
    agents = agents_table(prepared.agents, prepared.configurations, log)
    episodes = episodes_table(prepared.agents, prepared.configurations, log)
    summary = summary_table(episodes, agents, {c.index: c.study.episodes for c in prepared.configurations})
    learned: dict[str, np.ndarray] = {}
    snapshots: dict[str, np.ndarray] = {}
    for agent in prepared.agents:
        for label, w in agent.snapshots.items():
            snapshots[f"{agent.index}/{label}"] = w
        learned[f"{agent.index}/w"] = agent.w
        if agent.visits.size:
            learned[f"{agent.index}/visits"] = agent.visits
        if agent.unit_W.size:
            learned[f"{agent.index}/unit_W"] = agent.unit_W
            learned[f"{agent.index}/unit_b"] = agent.unit_b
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
        "agent_steps_per_second": round(log.steps / simulation_seconds, 1) if simulation_seconds > 0 else None,
        "notices": list(prepared.notices),
        "snapshots": [{"label": label, "episode": episode} for label, episode in prepared.study.snapshot_moments()],
    }
    return Results(config=prepared.raw, episodes=episodes, agents=agents, summary=summary, learned=learned,
                   snapshots=snapshots, run=run_info)


def run(study: str | Path | dict | Study, *, engine: Engine = "auto", set: dict[str, Any] | None = None,
        progress: Callable[[int, int], None] | None = None, **overrides: Any) -> Results:
    """Run a study (a preset name, a YAML path, a mapping or a :class:`Study`) and return its results."""
    return execute(prepare(study, engine=engine, set=set, **overrides), progress)
