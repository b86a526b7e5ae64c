"""Drive a group of agents through the compiled kernel, in chunks of episodes.

The kernel runs a chunk of episodes for the whole group and returns to Python,
which updates the progress bar and lets Ctrl-C through; the learned state lives
in arrays, so chunking does not change any result.  For the same reason a group
can start at any chunk boundary from a kept state (``first_episode``: a resumed
run), and a :class:`Checkpoint` can copy the state out between two chunks.
"""

from __future__ import annotations

import time
from concurrent.futures import wait
from contextlib import AbstractContextManager
from typing import Callable, Protocol

import numba
import numpy as np

from tdlab.engine.agents import Agent, EpisodeLog
from tdlab.engine.assemble import kernel_module
from tdlab.engine.episodes import engine_index
from tdlab.engine.kernel import join, queue_order, start, thread_count
from tdlab.engine.parts import gather, parts_of, stack
from tdlab.envs.compiled import CompiledEnv
from tdlab.exploration import schedules

#: Progress callback: (agent-episodes finished, agent-steps taken) since the last call;
#: ``(0, 0)`` once the kernel is compiled and the simulation starts.
Progress = Callable[[int, int], None]


class Checkpoint(Protocol):
    """Asked between two chunks whether to keep the state, and told where the group stands."""

    def due(self) -> bool:
        """Whether the state should be kept now (the copy into the agents and the log costs time)."""

    def save(self, next_episode: int) -> None:
        """Keep the state: every agent has run its episodes before ``next_episode``."""


#: ``stopper(rows, start, stop, returns) -> mask``: after the chunk of engine episodes ``[start, stop)`` of the
#: agents in log rows ``rows`` (``returns[i, j]``: row i's return in episode ``start + j``, NaN where none ran),
#: which of these agents to end now (a pruned trial's: they run no further episode).
Stopper = Callable[[np.ndarray, int, int, np.ndarray], np.ndarray]


def run_compiled(agents: list[Agent], env: CompiledEnv, log: EpisodeLog, rows: np.ndarray,
                 progress: Progress | None = None, chunks: int = 50, first_episode: int = 0,
                 checkpoint: Checkpoint | None = None,
                 compile_lock: Callable[[], AbstractContextManager] | None = None,
                 stopper: Stopper | None = None) -> None:
    """Train and test ``agents`` (one kernel: see :func:`tdlab.engine.population.kernel_signature`) on ``env``.

    The agents start at episode ``first_episode`` from their own ``w`` and
    ``rng`` (a resumed run; 0 for a fresh one).  Each chunk ``[start, stop)``
    runs into a window of records of the chunk's width, handed to the log with
    ``log.add_block(rows, start, …)`` (which streams them to disk), so memory
    does not grow with the number of episodes.  Before the first chunk,
    ``compile_lock`` (if given) is held while the kernel compiles or loads for
    these array types, so that processes sharing a numba cache compile each
    kernel once.  The agents' ``w`` (and visit counts) are the rows of the one
    array the kernel updates (see :func:`tdlab.engine.parts.gather`).

    ``stopper`` (if given) sees each chunk's returns and may end agents early
    (see :data:`Stopper`): an agent it names runs no episode after the chunk,
    and its episodes left are counted as done for ``progress``.
    """
    studies = [a.study for a in agents]
    n = len(agents)
    parts = parts_of(agents[0], studies[0].env.id)
    kernel = kernel_module(parts, len(env.stats), agents[0].w.shape[0], agents[0].obs_dim)
    n_train = np.array([s.episodes for s in studies], dtype=np.int64)
    every = np.array([s.evaluation_schedule[0] for s in studies], dtype=np.int64)
    n_eval = np.array([s.evaluation_schedule[1] for s in studies], dtype=np.int64)
    n_total = np.array([a.n_episodes for a in agents], dtype=np.int64)
    max_steps = np.array([s.env.max_episode_steps or env.default_max_episode_steps for s in studies], dtype=np.int64)
    env_params = stack([env.params(s.env.id, s.env_kwargs()) for s in studies])
    obs_dim = agents[0].obs_dim
    scale_arrays = parts.scale.arrays(agents)
    encoder_arrays = parts.encoder.arrays(agents)
    learner_arrays = parts.learner.arrays(agents)
    rule_arrays = parts.rule.arrays(agents)
    alphas = [schedules.encode(s.learner.alpha, s.episodes) for s in studies]
    alpha_kind = np.array([k for k, _ in alphas], dtype=np.int64)
    alpha_params = stack([p for _, p in alphas])
    gamma = np.array([s.learner.gamma for s in studies])
    truncation_ends = np.array([s.learner.truncation == "terminal" for s in studies], dtype=np.int64)
    encoded = [schedules.encode(s.exploration.epsilon, s.episodes) for s in studies]
    eps_kind = np.array([k for k, _ in encoded], dtype=np.int64)
    eps_params = stack([p for _, p in encoded])
    w = gather(agents, "w")
    rng = gather(agents, "rng")
    eval_rng = gather(agents, "eval_rng")

    total = int(n_total.max())
    diverged_at = log.diverged_at[rows].copy()
    step = max(1, -(-total // chunks))
    n_threads = thread_count(n, numba.get_num_threads())
    # Every agent's learner inputs, and each thread's working arrays (lent by the kernel to the agents the
    # thread claims), made once (numpy).  The threads claim agents from one queue: ``order``, dearest first.
    x_all, x_next_all = kernel.input_arrays(w, encoder_arrays, obs_dim)
    works = [kernel.work_arrays(w, obs_dim, rng) for _ in range(n_threads)]
    queue = {"order": np.arange(n, dtype=np.int64), "next": np.zeros(1, dtype=np.int64)}
    n_stats = len(env.stats)
    stopped = [0]  # episodes of agents the stopper ended, not yet shown to progress

    def launch(start_at: int, stop: int) -> tuple[tuple, list]:
        """Start episodes ``[start_at, stop)`` on the threads; return the chunk's record window and the threads."""
        width = stop - start_at
        window = (np.full((n, width), np.nan), np.full((n, width), np.nan), np.zeros((n, width), dtype=np.int64),
                  np.full((n, width), np.nan), np.full((n, width, n_stats), np.nan))
        ret, disc_ret, length, eps_out, stats_out = window
        order, next_agent = queue["order"], queue["next"]
        next_agent[0] = 0
        threads = start(n_threads, lambda t: kernel.run_population(
            start_at, stop, n_train, every, n_eval, max_steps, env_params, obs_dim,
            scale_arrays, encoder_arrays, learner_arrays, rule_arrays, w,
            gamma, alpha_kind, alpha_params, eps_kind, eps_params, truncation_ends,
            rng, eval_rng, ret, disc_ret, length, eps_out, stats_out, diverged_at, order, next_agent, n_total,
            x_all, x_next_all, *works[t],
        ))  # fmt: skip
        return window, threads

    def finish(threads: list) -> None:
        """Wait for the chunk's threads (also when this thread is interrupted: they write the agents' arrays)."""
        try:
            join(threads)
        except BaseException:
            wait(threads)
            raise

    def record(start_at: int, stop: int, window: tuple) -> int:
        """Hand a finished chunk's window to the log, report progress; return its agent-steps."""
        ret, disc_ret, length, eps_out, stats_out = window
        if stop == start_at:
            return 0
        # An episode that did not run (an agent that ended or diverged) stays NaN in the window.
        log.add_block(rows, start_at, ret, disc_ret, length, eps_out,
                      {name: stats_out[:, :, j] for j, name in enumerate(env.stats)})
        if stopper is not None:
            ending = np.asarray(stopper(rows, start_at, stop, ret), dtype=bool) & (n_total > stop)
            if ending.any():
                stopped[0] += int((n_total[ending] - stop).sum())  # episodes that will not run: counted as done
                n_total[ending] = stop
        chunk_steps = int(length.sum())
        if progress is not None:
            finished = np.clip(np.minimum(stop, n_total) - start_at, 0, None)
            progress(int(finished.sum()) + stopped[0], chunk_steps)
            stopped[0] = 0
        return chunk_steps

    def store() -> None:
        """Record where the group stands (its arrays are the agents' own: nothing to copy)."""
        log.diverged_at[rows] = diverged_at

    # An empty call (no episode runs) compiles the kernel, or loads it from the cache, before any
    # simulation: its time is reported apart, so the throughput is the simulation's own.  With
    # ``compile_lock``, processes sharing a numba cache compile each kernel once.
    started = time.perf_counter()
    if compile_lock is not None:
        with compile_lock():
            finish(launch(first_episode, first_episode)[1])
    else:
        finish(launch(first_episode, first_episode)[1])
    log.compile_seconds += time.perf_counter() - started
    if progress is not None:
        progress(0, 0)
    # Chunk boundaries include every snapshot moment (the engine episode of each training episode
    # due), so a snapshot is taken between chunks.
    due_at = [{engine_index(k, int(n_train[i]), int(every[i]), int(n_eval[i])): k
               for _, k in a.study.snapshot_moments()} for i, a in enumerate(agents)]
    due = {e for moments in due_at for e in moments}
    bounds = sorted({e for e in range(0, total, step) if e > first_episode}
                    | {e for e in due if first_episode < e < total} | {first_episode, total})
    steps = 0
    # Pipelined: while the threads run a chunk, this thread hands the last chunk's records to the log
    # (the log's work would otherwise leave every core but one idle between chunks).  A checkpoint
    # first records the chunk just run, so what it keeps is whole; with a stopper every chunk is
    # recorded (and its agents stopped) before the next starts.
    pending = None
    for start_at, stop in zip(bounds[:-1], bounds[1:]):
        if start_at in due:
            for k, agent in enumerate(agents):
                if start_at in due_at[k]:
                    agent.take_snapshots(due_at[k][start_at], w[k])
        window, threads = launch(start_at, stop)
        try:
            if pending is not None:
                steps += record(*pending)
        finally:
            finish(threads)
        pending = (start_at, stop, window)
        queue["order"] = queue_order(window[2].sum(axis=1))  # the next chunk's dearest agents first
        if stopper is not None:
            # The stopper decides from this chunk's returns which agents run the next one: not pipelined.
            steps += record(*pending)
            pending = None
        if checkpoint is not None and stop < total and checkpoint.due():
            if pending is not None:
                steps += record(*pending)
                pending = None
            store()
            checkpoint.save(stop)
    if pending is not None:
        steps += record(*pending)
    store()
    for agent in agents:
        agent.take_snapshots(agent.study.episodes)  # a study without test episodes: "end" is after the last chunk
    log.steps += steps
