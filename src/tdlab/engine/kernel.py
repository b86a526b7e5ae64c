"""How the compiled engine spreads a population over threads.

The kernel itself is assembled per study from compiled parts
(:mod:`tdlab.engine.parts`, :mod:`tdlab.engine.assemble`, the loop in
:mod:`tdlab.engine.loop`); this module keeps what every assembled kernel
shares on the Python side.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np


def thread_blocks(n_agents: int, n_threads: int) -> list[np.ndarray]:
    """Each thread's agents: ``t, t+T, t+2T, …`` for block ``t`` (no agent in two blocks, none left out).

    Interleaved, not contiguous: agents are configuration-major, and
    configurations differ in cost (a learner that balances the pole runs 10×
    longer episodes); a contiguous split would give one thread the cheap
    configurations and another the dear ones.

    The kernel's ``run_population`` runs one block; the caller runs the blocks
    on ``n_threads`` threads at once (:func:`run_blocks`).  Empty blocks (more
    threads than agents) are dropped.
    """
    n_threads = max(1, min(n_threads, n_agents))
    return [np.arange(t, n_agents, n_threads, dtype=np.int64) for t in range(n_threads)]


_POOL: dict[int, ThreadPoolExecutor] = {}


def run_blocks(blocks: list, run: Callable[[object], None]) -> None:
    """``run(block)`` for every block (or block and its working arrays), at once on threads (the last in this one).

    ``run`` calls a ``nogil`` kernel, so the threads run in parallel; the pool
    of threads is made once per size and kept.  An error in any block is raised
    here after every block has ended.
    """
    if len(blocks) == 1:
        run(blocks[0])
        return
    pool = _POOL.get(len(blocks) - 1)
    if pool is None:
        pool = _POOL[len(blocks) - 1] = ThreadPoolExecutor(len(blocks) - 1, thread_name_prefix="tdlab-kernel")
    futures = [pool.submit(run, block) for block in blocks[:-1]]
    try:
        run(blocks[-1])
    finally:
        for future in futures:
            future.exception()  # wait for every block before anything is raised
    for future in futures:
        future.result()
