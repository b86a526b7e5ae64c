"""What one Ray task does: run one shard of agents with the local engine.

This module is imported by Ray's worker processes (on any node), so it needs
only tdlab and, for the task's own bookkeeping, Ray.  The task

1. refuses to run if the node's tdlab is not the driver's (another version or
   other source files would give other numbers);
2. sets numba's thread count to the CPUs Ray gave the task;
3. holds a per-node file lock while the kernels compile or load, so that the
   tasks starting together on a fresh node compile each kernel once and the
   others load it from numba's cache;
4. runs its agents (each from the episode it stands at) into a log of its
   own (its records stream to a temporary folder on the node), reporting
   progress to the driver's progress board, and sends back their
   :class:`~tdlab.engine.state.PopulationState` with their recorded rows inline.
"""

from __future__ import annotations

import os
import platform
import socket
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.population import run_agents
from tdlab.engine.state import PopulationState, agent_array_names, log_row_names
from tdlab.executors.resume import source_fingerprint


#: Seconds between two progress reports of a task.
REPORT_SECONDS = 0.5


@dataclass
class ShardInput:
    """Everything a task needs: its agents (with their state), their log rows and where each stands."""

    number: int
    agents: list[Agent]
    compiled: list[bool]
    log: EpisodeLog
    start: np.ndarray
    tdlab_version: str
    source: str
    #: The driver's ``sys.path``: folders that exist on the node are appended to the worker's, so
    #: that ``env.import`` finds a user's module there as it does on the driver.
    python_path: tuple[str, ...] = ()


@dataclass
class ShardOutput:
    """A finished shard: its agents' state and where and how it ran."""

    number: int
    state: PopulationState
    episodes: int  # agent-episodes this task ran
    steps: int  # agent-steps this task ran
    seconds: float  # the task's seconds in the engine, compile included
    compile_seconds: float = 0.0  # of which compiling or loading its kernels
    node: dict[str, Any] = field(default_factory=dict)


def cpu_name() -> str:
    """The CPU's model name as the OS tells it (``/proc/cpuinfo`` on Linux)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def node_facts() -> dict[str, Any]:
    """This node as ``run.json`` records it."""
    try:
        import ray

        node_id = ray.get_runtime_context().get_node_id()
        ip = ray.util.get_node_ip_address()
    except Exception:  # not inside Ray (a direct call)
        node_id, ip = None, None
    return {"node_id": node_id, "host": socket.gethostname(), "ip": ip, "cpu": cpu_name(),
            "cpus": os.cpu_count(), "python": platform.python_version()}


@contextmanager
def compile_lock() -> Iterator[None]:
    """A lock beside numba's cache folder (one per node and tdlab source)."""
    import numba
    from filelock import FileLock

    folder = Path(numba.config.CACHE_DIR or Path.home() / ".cache" / "tdlab")
    folder.mkdir(parents=True, exist_ok=True)
    with FileLock(str(folder / "compile.lock")):
        yield


def task_cpus() -> int:
    """CPUs Ray assigned to the running task (1 outside Ray)."""
    try:
        import ray

        return max(1, int(ray.get_runtime_context().get_assigned_resources().get("CPU", 1)))
    except Exception:
        return 1


def make_writable(shard: ShardInput) -> None:
    """Own copies of the arrays that the run changes (Ray hands them over read-only, zero-copy)."""
    for agent in shard.agents:
        for name in agent_array_names(agent):
            setattr(agent, name, np.array(getattr(agent, name)))
        agent.snapshots = {label: np.array(w) for label, w in agent.snapshots.items()}
    log = shard.log
    for name in log_row_names(log):
        setattr(log, name, np.array(getattr(log, name)))


def run_shard(shard: ShardInput, board=None) -> ShardOutput:
    """Run one shard to its end (the body of the Ray task)."""
    import numba

    from tdlab._version import __version__

    here = source_fingerprint()
    if __version__ != shard.tdlab_version or here != shard.source:
        raise RuntimeError(f"node {socket.gethostname()} runs tdlab {__version__} (source {here}), the driver "
                           f"tdlab {shard.tdlab_version} (source {shard.source}): install the same tdlab on every node")
    numba.set_num_threads(min(task_cpus(), numba.config.NUMBA_NUM_THREADS))
    make_writable(shard)
    for folder in shard.python_path:
        if folder and folder not in sys.path and os.path.isdir(folder):
            sys.path.append(folder)
    done = [0, 0]
    last_report: list[float | None] = [None]

    def progress(episodes: int, steps: int) -> None:
        done[0] += episodes
        done[1] += steps
        # The first report at once (the kernels are ready: the driver's clock counts from the first shard's),
        # then at most every REPORT_SECONDS: each report is a message through Ray (the end result carries the totals).
        if board is not None and (last_report[0] is None or time.monotonic() - last_report[0] >= REPORT_SECONDS):
            board.report.remote(shard.number, done[0], done[1])
            last_report[0] = time.monotonic()

    start = time.perf_counter()
    next_episode = run_agents(shard.agents, shard.compiled, shard.log, shard.start, progress, compile_lock=compile_lock)
    seconds = time.perf_counter() - start
    node = {**node_facts(), "threads": numba.get_num_threads()}
    # The shard's records go back inline (its rows: bounded by its agents), then its spill is removed.
    state = PopulationState.capture(shard.agents, shard.log, next_episode)
    shard.log.spill.discard()
    return ShardOutput(shard.number, state, done[0], done[1], seconds, compile_seconds=shard.log.compile_seconds,
                       node=node)
