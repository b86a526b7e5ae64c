"""The Ray executor: shards of the population as Ray tasks, merged by global agent index.

The driver (this process) cuts the agents that are left to run into
contiguous shards of about equal estimated cost (:mod:`tdlab.executors.shards`),
submits one task per shard asking for ``cpus_per_shard`` CPUs (the task sets
numba's threads to what it got), and merges each finished shard into the
study's log by global agent index, in whatever order the shards finish; each
finished shard is also kept on disk, so a resumed run does not run it again.

Faults: a shard whose worker process or node dies is retried by Ray, at most
``max_retries`` times; a shard that raises, or dies once more, fails the run
with a :class:`~tdlab.errors.RunFailed` naming the shard and its agents, and
no run folder is written.  The other shards run on to their end first and are
kept, so that after fixing the cause ``--resume`` runs only what failed (a
week-long sweep does not lose its other shards to one bad configuration).  Ctrl-C (KeyboardInterrupt) cancels every task that
has not finished.  Without an address tdlab starts a Ray instance on this
machine (all its CPUs) and shuts it down at the end; with ``auto`` or
``ray://…`` it joins that cluster; a Ray already initialised in this process
(a notebook, the tests) is used as it is.  Whichever it is, a Ray with token
authentication off prints a one-line warning (:mod:`tdlab.executors.ray_auth`).
"""

from __future__ import annotations

import logging
import os
import sys
import time
from contextlib import contextmanager
from typing import Any, Iterator

import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.compiled_runner import Progress
from tdlab.engine.population import episodes_of
from tdlab.errors import RunFailed, UserError
from tdlab.executors.clock import SimulationClock
from tdlab.executors.ray_address import check_reachable
from tdlab.executors.ray_auth import refused_message, warn_if_auth_off
from tdlab.executors.shard_task import ShardInput, ShardOutput, run_shard
from tdlab.executors.shards import Shard, plan_shards

#: Shards per CPU slot when ``--shards`` is not given: the scheduler evens out the cost
#: estimate's misses, and more finished shards are kept along the way.
SHARDS_PER_SLOT = 4
#: Seconds between two looks at the tasks' progress.
POLL_SECONDS = 0.25


def driver_path() -> tuple[str, ...]:
    """The folder the command runs in, then the driver's ``sys.path``: where a worker looks for ``env.import``."""
    try:
        here = [os.getcwd()]
    except OSError:
        here = []
    return tuple(here + [os.path.abspath(p) if p else p for p in sys.path])


@contextmanager
def ray_session(address: str | None) -> Iterator[Any]:
    """Ray, initialised for this run: joined at ``address``, or started here and shut down after."""
    import ray

    if ray.is_initialized():
        warn_if_auth_off()
        yield ray
        return
    quiet = dict(logging_level=logging.ERROR, log_to_driver=False)
    if address:
        check_reachable(address)
    from tdlab.stopping import sigterm_kept

    try:
        with sigterm_kept():  # ray.init installs a SIGTERM handler that would skip the --resume hint
            if address:
                ray.init(address=address, **quiet)
            else:
                ray.init(include_dashboard=False, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"--address {address}" if address else "--executor ray"
        if isinstance(exc, ray.exceptions.AuthenticationError):
            raise UserError(refused_message(where)) from None
        raise UserError(f"{where}: cannot start or join a Ray cluster ({exc})".replace("\n", " ")) from None
    warn_if_auth_off()
    try:
        yield ray
    finally:
        ray.shutdown()


def progress_board_class() -> type:
    """The class of the actor the tasks report progress to.

    It is made here, not imported from a module, so that Ray ships it by value
    and its actor process starts without importing tdlab (seconds saved).
    """

    class ProgressBoard:
        """Each shard's agent-episodes and agent-steps so far (the latest report of its task)."""

        def __init__(self) -> None:
            self.latest: dict[int, tuple[int, int]] = {}

        def report(self, shard: int, episodes: int, steps: int) -> None:
            self.latest[shard] = (episodes, steps)

        def read(self) -> dict[int, tuple[int, int]]:
            return dict(self.latest)

    return ProgressBoard


def cluster_cpus(ray) -> tuple[int, int]:
    """(CPUs of the whole cluster, CPUs of its largest node)."""
    per_node = [int(node["Resources"].get("CPU", 0)) for node in ray.nodes() if node.get("Alive")]
    return max(1, sum(per_node)), max([1, *per_node])


def shard_layout(n_agents: int, total_cpus: int, node_cpus: int, shards: int | None,
                 cpus_per_shard: int | None) -> tuple[int, int]:
    """(number of shards, CPUs per shard) from what was asked and what the cluster has."""
    if cpus_per_shard is not None and cpus_per_shard > node_cpus:
        raise UserError(f"--cpus-per-shard: {cpus_per_shard} is more than the largest node has ({node_cpus}); "
                        "no task could ever be scheduled")
    if shards is None:
        cpus = cpus_per_shard or 1
        shards = SHARDS_PER_SLOT * max(1, total_cpus // cpus)
    else:
        cpus = cpus_per_shard or max(1, min(node_cpus, total_cpus // shards))
    return max(1, min(shards, n_agents)), cpus


def log_rows(log: EpisodeLog, rows: np.ndarray) -> EpisodeLog:
    """A log of its own for some agents: their rows of every per-agent array (copies), no records."""
    shard_log = log.for_rows(rows)
    shard_log.steps = 0
    return shard_log


def _describe(shard: Shard, agents: list[Agent], n_shards: int) -> str:
    first, last = agents[int(shard.rows[0])].configuration, agents[int(shard.rows[-1])].configuration
    if first.index == last.index:
        configurations = f"configuration {first.index} '{first.label}'"
    else:
        configurations = f"configurations {first.index}–{last.index} ('{first.label}' … '{last.label}')"
    return f"shard {shard.number + 1} of {n_shards} ({shard.describe()}: {configurations})"


def _failure_cause(ray, exc: BaseException, max_retries: int) -> str:
    """What went wrong in a task, in one line."""
    if isinstance(exc, ray.exceptions.RayTaskError):
        cause = exc.cause if getattr(exc, "cause", None) is not None else exc
        text = str(cause).strip().splitlines()
        return f"{type(cause).__name__}: {text[-1] if text else ''}".rstrip(": ")
    if isinstance(exc, (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                        ray.exceptions.ObjectLostError, ray.exceptions.OwnerDiedError)):
        return f"its worker died and was retried {max_retries} times ({type(exc).__name__})"
    if isinstance(exc, ray.exceptions.TaskCancelledError):
        return "its task was cancelled"
    return f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"


def run_ray(agents: list[Agent], compiled: list[bool], log: EpisodeLog, next_episode: np.ndarray, options,
            progress: Progress | None = None, status=None, kept=None,
            clock: SimulationClock | None = None) -> dict[str, Any]:
    """Run the agents left to run as Ray tasks; fill ``log`` and the agents; return the provenance.

    ``clock`` is held from here until the first shard simulates (Ray's start,
    the scheduling and the workers' first compile are not simulation): the
    driver learns it from the shard's first report to the progress board, or,
    if the shard finished before the board was read, from its result (its
    arrival less its own simulation seconds).  ``progress(0, 0)`` says so.
    """
    from tdlab._version import __version__
    from tdlab.executors.resume import KeptWork, source_fingerprint

    clock = clock if clock is not None else SimulationClock()
    clock.hold()
    source = source_fingerprint()
    with ray_session(options.address) as ray:
        total_cpus, node_cpus = cluster_cpus(ray)
        left = int(sum(next_episode[k] < episodes_of(a) for k, a in enumerate(agents)))
        n_shards, cpus = shard_layout(max(left, 1), total_cpus, node_cpus, options.shards, options.cpus_per_shard)
        plan = plan_shards(agents, compiled, next_episode, n_shards)
        provenance: dict[str, Any] = {
            "executor": "ray", "ray": ray.__version__, "address": options.address,
            "cluster_cpus": total_cpus, "cpus_per_shard": cpus, "max_retries": options.max_retries,
            "shards": [], "nodes": [],
        }
        if not plan:
            clock.release()
            return provenance
        task = ray.remote(run_shard).options(num_cpus=cpus, max_retries=options.max_retries, retry_exceptions=False)
        board = ray.remote(progress_board_class()).options(num_cpus=0).remote()
        pending: dict[Any, Shard] = {}
        for shard in plan:
            rows = shard.rows
            shard_log = log_rows(log, rows)
            payload = ShardInput(shard.number, [agents[k] for k in rows], [compiled[k] for k in rows], shard_log,
                                 next_episode[rows].copy(), __version__, source, driver_path())
            pending[task.remote(payload, board)] = shard
        shown: dict[int, tuple[int, int]] = {}

        def simulating(at: float | None = None) -> None:
            """A shard simulates (since ``at``, default now): the clock counts from the first one."""
            if clock.held:
                clock.release(at)
                provenance["startup_seconds"] = round(clock.held_seconds(), 3)
                if progress is not None:
                    progress(0, 0)

        def show(number: int, episodes: int, steps: int) -> None:
            old_episodes, old_steps = shown.get(number, (0, 0))
            if progress is not None and (episodes, steps) != (old_episodes, old_steps):
                progress(episodes - old_episodes, steps - old_steps)
            shown[number] = (episodes, steps)

        finished: list[ShardOutput] = []
        failures: list[str] = []
        agents_before = len(agents) - left  # finished before this run (kept work)

        def progress_line() -> str:
            agents_done = agents_before + sum(len(f.state) for f in finished)
            line = f"{len(finished)}/{len(plan)} shards, {agents_done}/{len(agents)} agents done"
            return line + (f", {len(failures)} shard(s) failed" if failures else "")

        reading = board.read.remote()
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_SECONDS)
                # Never wait for the board (it may still be starting): show what it has said when it has.
                if ray.wait([reading], timeout=0)[0]:
                    try:
                        done = {f.number for f in finished}
                        board_says = ray.get(reading)
                        if board_says:
                            simulating()  # a shard reports once its kernels are compiled or loaded
                        for number, (episodes, steps) in board_says.items():
                            if number not in done:
                                show(number, episodes, steps)
                    except ray.exceptions.RayError:
                        pass  # progress is a courtesy; the results do not depend on it
                    reading = board.read.remote()
                for ref in ready:
                    shard = pending.pop(ref)
                    try:
                        output: ShardOutput = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        failures.append(f"{_describe(shard, agents, len(plan))} failed: "
                                        f"{_failure_cause(ray, exc, options.max_retries)}")
                        if status is not None:
                            status(progress_line())
                        continue
                    simulating(time.perf_counter() - max(output.seconds - output.compile_seconds, 0.0))
                    output.state.restore(agents, log, next_episode)
                    if kept is not None:
                        kept.keep(KeptWork.shard_piece_name(output.state), output.state)
                    finished.append(output)
                    show(output.number, output.episodes, output.steps)
                    if status is not None:
                        status(progress_line())
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        finally:
            ray.kill(board)
        if failures:
            kept_note = (f"; the {len(finished)} finished shard(s) are kept in {kept.folder}: fix the cause and run "
                         "again with --resume to run only what failed" if kept is not None and finished else "")
            more = f" (and {len(failures) - 1} more shard(s) failed)" if len(failures) > 1 else ""
            raise RunFailed(f"{failures[0]}{more}{kept_note}")
        nodes: dict[str, dict[str, Any]] = {}
        for output in sorted(finished, key=lambda o: o.number):
            node = output.node
            shard = plan[output.number]
            provenance["shards"].append({"shard": output.number, "agents": [int(shard.agents[0]), int(shard.agents[-1])],
                                         "n_agents": int(shard.agents.size), "estimated_cost": shard.cost,
                                         "host": node.get("host"), "threads": node.get("threads"),
                                         "seconds": round(output.seconds, 3), "agent_steps": output.steps})
            nodes.setdefault(str(node.get("node_id") or node.get("host")),
                             {k: node.get(k) for k in ("host", "ip", "cpu", "cpus", "python")})
        provenance["nodes"] = list(nodes.values())
        return provenance
