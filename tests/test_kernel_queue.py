"""The threads of a population share one queue of agents: each is claimed once, the dearest first."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from numba import njit

from tdlab.engine.atomics import claim
from tdlab.engine.kernel import join, queue_order, start


@njit(nogil=True)
def _take_all(counter, n, owner, thread):
    """Claim positions until none is left; mark each with the thread that got it."""
    taken = 0
    while True:
        k = claim(counter)
        if k >= n:
            return taken
        owner[k] = thread
        taken += 1


def test_two_threads_claiming_at_once_get_every_position_exactly_once():
    n = 200_000
    counter, owner = np.zeros(1, dtype=np.int64), np.full(n, -1, dtype=np.int64)
    _take_all(np.zeros(1, dtype=np.int64), 0, owner, 0)  # compile before the race
    taken = [0, 0]

    def run(t):
        taken[t] = _take_all(counter, n, owner, t)

    threads = [threading.Thread(target=run, args=(t,)) for t in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert taken[0] + taken[1] == n and (owner >= 0).all()  # none lost, none given twice
    assert counter[0] == n + 2  # each thread's last claim found the queue empty


def test_the_queue_runs_the_dearest_agents_first_and_keeps_the_order_of_equals():
    assert queue_order(np.array([5, 9, 5, 0, 9])).tolist() == [1, 4, 0, 2, 3]
    assert queue_order(np.zeros(3)).tolist() == [0, 1, 2]


def test_start_returns_once_every_thread_has_begun_and_join_raises_after_all_have_ended():
    release, ended = threading.Event(), []

    def run(t):
        release.wait(5)
        ended.append(t)
        if t == 0:
            raise RuntimeError("thread 0 failed")

    futures = start(2, run)
    assert all(f.running() or f.done() for f in futures)
    release.set()
    with pytest.raises(RuntimeError, match="thread 0 failed"):
        join(futures)
    assert sorted(ended) == [0, 1]  # the other thread finished before the error was raised
