"""Exploration-rate schedules ε_k, indexed by the training episode k (from 0).

| kind          | ε_k                                 |
|---------------|-------------------------------------|
| constant      | value                               |
| exponential   | max(min, init · factor^k)           |
| glie          | b / (b + k)  (GLIE: ε_k → 0, Σ ε_k = ∞) |
| decreasing    | value · (1 − 1/N)^k  (N: ``n``, default the training episodes) |
| visits (α)    | 1 / N(s, a)^ω, per update (tabular learners)  |

The same schedules drive the step size α (``learner.alpha`` may be a number or
``{kind: decreasing, …}``).  A schedule travels into compiled code as
``(kind code, params[3])`` so that a sweep over schedules costs no extra
compilation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

CONSTANT = 0
EXPONENTIAL = 1
GLIE = 2
DECREASING = 3
VISITS = 4  # α only: 1 / N(s, a)^ω, computed per update from the visit counts (learners.td.visit_step_size)
N_PARAMS = 3


@njit(cache=True, forceinline=True)  # in the kernel's loop over episodes, not a call
def epsilon_at(kind, params, k):
    """The value at training episode ``k`` of a schedule given as ``(kind, params)`` (ε or α)."""
    if kind == CONSTANT:
        return params[0]
    if kind == EXPONENTIAL:
        return max(params[2], params[0] * params[1] ** k)
    if kind == DECREASING:
        return params[0] * (1.0 - 1.0 / params[1]) ** k
    return params[0] / (params[0] + k)


def encode(schedule, n_train: int = 1) -> tuple[int, np.ndarray]:
    """``(kind code, params)`` of a validated schedule model (see experiment.config), or of a number."""
    params = np.zeros(N_PARAMS)
    if isinstance(schedule, (int, float)):
        params[0] = float(schedule)
        return CONSTANT, params
    if schedule.kind == "constant":
        params[0] = schedule.value
        return CONSTANT, params
    if schedule.kind == "decreasing":
        params[0], params[1] = schedule.value, float(schedule.n or n_train)
        return DECREASING, params
    if schedule.kind == "visits":
        params[0] = schedule.power
        return VISITS, params
    if schedule.kind == "exponential":
        params[:] = (schedule.init, schedule.factor, schedule.min)
        return EXPONENTIAL, params
    params[0] = schedule.b
    return GLIE, params
