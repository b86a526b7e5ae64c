"""Exploration-rate schedules ε_k, indexed by the training episode k (from 0).

| kind          | ε_k                                 |
|---------------|-------------------------------------|
| constant      | value                               |
| exponential   | max(min, init · factor^k)           |
| glie          | b / (b + k)  (GLIE: ε_k → 0, Σ ε_k = ∞) |

A schedule travels into compiled code as ``(kind code, params[3])`` so that a
sweep over schedules costs no extra compilation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

CONSTANT = 0
EXPONENTIAL = 1
GLIE = 2
N_PARAMS = 3


@njit(cache=True)
def epsilon_at(kind, params, k):
    """ε for training episode ``k`` of a schedule given as ``(kind, params)``."""
    if kind == CONSTANT:
        return params[0]
    if kind == EXPONENTIAL:
        return max(params[2], params[0] * params[1] ** k)
    return params[0] / (params[0] + k)


def encode(schedule) -> tuple[int, np.ndarray]:
    """``(kind code, params)`` of a validated schedule model (see experiment.config)."""
    params = np.zeros(N_PARAMS)
    if schedule.kind == "constant":
        params[0] = schedule.value
        return CONSTANT, params
    if schedule.kind == "exponential":
        params[:] = (schedule.init, schedule.factor, schedule.min)
        return EXPONENTIAL, params
    params[0] = schedule.b
    return GLIE, params
