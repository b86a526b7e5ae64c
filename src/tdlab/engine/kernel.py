"""How the compiled engine spreads a population over threads.

The kernel itself is assembled per study from compiled parts
(:mod:`tdlab.engine.parts`, :mod:`tdlab.engine.assemble`, the loop in
:mod:`tdlab.engine.loop`); this module keeps what every assembled kernel
shares on the Python side: a kept pool of threads, each running one call of
the ``nogil`` kernel at once.  The calls share one queue of agents (each
claims the next agent when it finishes one: :mod:`tdlab.engine.atomics`), so
agents of unequal cost keep every thread busy.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable

import numpy as np

_POOL: dict[int, ThreadPoolExecutor] = {}


def thread_count(n_agents: int, n_threads: int) -> int:
    """Threads worth starting for ``n_agents`` (no more threads than agents, at least one)."""
    return max(1, min(n_threads, n_agents))


def queue_order(cost: np.ndarray) -> np.ndarray:
    """The order in which the threads claim the agents: the dearest first (by ``cost``, e.g. last chunk's steps).

    With the dearest agents first the last ones claimed are the cheapest, so
    the threads end a chunk close together (the longest-processing-time rule).
    Stable, so equal costs keep the agents' order.  The order never changes a
    result, only which thread runs an agent.
    """
    return np.argsort(-np.asarray(cost), kind="stable").astype(np.int64)


def start(n_threads: int, run: Callable[[int], None]) -> list[Future]:
    """``run(t)`` for ``t`` in ``range(n_threads)``, each on a thread of a kept pool; returns once all have begun.

    ``run`` calls a ``nogil`` kernel, so the calls run in parallel while this
    thread does other work (the records of the last chunk); :func:`join` waits.
    This thread waits (without the GIL) until every call has begun: a thread
    still waiting for the GIL while this one runs Python would start its
    kernel only at Python's next switch of threads (up to 5 ms later).
    """
    pool = _POOL.get(n_threads)
    if pool is None:
        pool = _POOL[n_threads] = ThreadPoolExecutor(n_threads, thread_name_prefix="tdlab-kernel")
    begun = [threading.Event() for _ in range(n_threads)]

    def call(t: int) -> None:
        begun[t].set()
        run(t)

    futures = [pool.submit(call, t) for t in range(n_threads)]
    for event in begun:
        event.wait()
    return futures


def join(futures: list[Future]) -> None:
    """Wait for every call of :func:`start`, then raise the first error any of them raised."""
    for future in futures:
        future.exception()  # wait for every thread before anything is raised
    for future in futures:
        future.result()
