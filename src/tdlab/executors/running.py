"""Run a prepared population on the chosen executor and gather its :class:`Outcome` (see :mod:`tdlab.executors`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from tdlab.engine.agents import EpisodeLog
from tdlab.engine.compiled_runner import Progress, Stopper
from tdlab.errors import UserError
from tdlab.executors.clock import SimulationClock
from tdlab.executors.options import ExecutorOptions

#: Status line callback (``"3/8 shards done"``).
Status = Callable[[str], None]


@dataclass
class Outcome:
    """A finished population: its log, and how it ran (for ``run.json``)."""

    log: EpisodeLog
    provenance: dict[str, Any]
    steps_this_run: int


def run_population(prepared, options: ExecutorOptions, progress: Progress | None = None,
                   status: Status | None = None, out_dir: str | Path | None = None, resume: bool = False,
                   clock: SimulationClock | None = None, stopper: Stopper | None = None) -> Outcome:
    """Run ``prepared``'s agents with ``options``; keep work in ``out_dir`` (if given) and resume from it.

    ``clock`` (started by the caller) is told what not to count as simulation
    (see :mod:`tdlab.executors.clock`): this process's compile seconds, and on
    Ray the seconds before the first shard simulates.  ``stopper`` (the local
    executor only) may end agents early (a tuning's pruning).
    """
    from tdlab.executors.resume import KeptWork, run_identity
    from tdlab.results.rundir import remove_owned

    agents, compiled = prepared.agents, prepared.compiled
    next_episode = np.zeros(len(agents), dtype=np.int64)
    kept = None
    resumed: dict[str, Any] | None = None
    keep_folder = None
    if out_dir is not None:
        kept = KeptWork(out_dir, prepared.raw,
                        run_identity(prepared.study.seeds, prepared.study.seed, compiled))
        if not resume:
            for folder in (kept.folder, kept.records_folder):
                if folder.exists():
                    remove_owned(folder)  # kept work of another run (checked to be tdlab's), discarded with --force
        keep_folder = kept.records_folder
    # The records stream into part files of a temporary folder; a checkpoint moves them beside the kept work.
    log = EpisodeLog.for_agents(agents, compiled, keep_folder)
    if clock is not None:
        clock.not_counting(lambda: log.compile_seconds)
    if out_dir is not None:
        if resume and (kept.exists() or kept.pieces()):  # pieces without a manifest: damaged, refused by check
            kept.check()
            restored = kept.restore(agents, log, next_episode)
            resumed = {"agents": restored.agents, "finished_agents": restored.finished,
                       "episodes": restored.episodes, "agent_steps": restored.steps}
            if progress is not None and restored.episodes:
                progress(restored.episodes, 0)
            if status is not None:
                status(f"resumed {restored.agents} agents, {restored.finished} of them finished")
    kept_steps = int(log.agent_steps.sum())
    start = time.perf_counter()
    left = any(next_episode[k] < agent.n_episodes for k, agent in enumerate(agents))
    if not left and resumed is not None:
        # The kept work holds the whole simulation (a run whose folder failed to be written):
        # nothing to run, so no Ray to start either.
        provenance = {"executor": options.kind, "nothing_left_to_run": True}
    elif options.kind == "ray":
        from tdlab.executors.ray_executor import run_ray

        if stopper is not None:
            raise UserError("pruning stops agents as they run, in this process: it needs --executor local")
        provenance = run_ray(agents, compiled, log, next_episode, options, progress, status, kept, clock)
    else:
        from tdlab.executors.local import run_local

        provenance = run_local(agents, compiled, log, next_episode, options, progress, kept, stopper=stopper)
    provenance["seconds"] = round(time.perf_counter() - start, 3)
    if resumed is not None:
        provenance["resumed"] = resumed
    # Every agent-step is one recorded step of one episode (a diverging episode is not recorded).
    log.steps = int(log.agent_steps.sum())
    return Outcome(log=log, provenance=provenance, steps_this_run=log.steps - kept_steps)
