"""Which phase each of an agent's engine episodes belongs to (training, evaluation, test).

Engine episodes count every episode an agent runs: with evaluation
(``evaluation: {every, episodes}``) blocks of ``every`` training episodes are
each followed by ``n_eval`` greedy ones, then the rest of training, then the
test phase.  Both engines and the tables use these functions, given plain
numbers (the engine reads no study schema).
"""

from __future__ import annotations

import numpy as np
from numba import njit

TRAIN = 0  # an ε-greedy episode that learns
EVAL = 1  # a greedy episode between training blocks (``evaluation``), without learning
TEST = 2  # a greedy episode after training, without learning


@njit(cache=True, forceinline=True)  # in the kernel's loop over episodes, not a call
def episode_slot(e, n_train, every, n_eval):
    """Phase and training index of engine episode ``e``.

    Returns ``(phase, k)``: for a training episode ``k`` is its index among the
    training episodes (its schedules' ``k``); otherwise ``k`` is the number of
    training episodes before it.
    """
    block = every + n_eval
    n_blocks = n_train // every if every > 0 else 0
    if e < n_blocks * block:
        b, r = e // block, e % block
        if r < every:
            return TRAIN, b * every + r
        return EVAL, (b + 1) * every
    k = n_blocks * every + (e - n_blocks * block)
    if k < n_train:
        return TRAIN, k
    return TEST, n_train


def engine_index(k: int, n_train: int, every: int, n_eval: int) -> int:
    """The engine episode of training episode ``k`` (``k = n_train``: the first episode after training)."""
    return k + (n_eval * (min(k, n_train) // every) if every > 0 else 0)


def episode_layout(n_train: int, every: int, n_eval: int, n_episodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per engine episode of an agent (``n_episodes`` of them): its phase (0 train, 1 eval, 2 test), its
    ``episode`` number within that phase, and the training episodes done before it."""
    slots = [episode_slot(e, n_train, every, n_eval) for e in range(n_episodes)]
    phase = np.array([p for p, _ in slots], dtype=np.int64)
    trained = np.array([k for _, k in slots], dtype=np.int64)
    number = np.zeros(phase.size, dtype=np.int64)
    for code in (TRAIN, EVAL, TEST):
        mine = phase == code
        number[mine] = np.arange(mine.sum())
    return phase, number, trained

