"""Binned (grid) features: a continuous observation → one table index.

Dimension j is cut into ``n_j`` equal bins over ``[low_j, high_j]``; a value
outside the bounds falls into the edge bin (velocities are unbounded, so the
bounds are a choice and values are clipped).  Bin ``k`` is
``[low + k·width, low + (k+1)·width)``.  The table index is the row-major
(C-order) flattening of the per-dimension bin indices.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The thesis' discretisation of the robot's observation (see :func:`thesis_grid`).
THESIS_RAY_LEVELS = 3
THESIS_DISTANCE_LEVELS = (100.0, 200.0, 300.0, 400.0)  # → 5 levels
THESIS_ANGLE_THRESHOLD = 45.0  # degrees → 2 levels


def thesis_grid(n_rays: int, ray_range: float = 300.0) -> dict:
    """``bins``/``low``/``high`` reproducing the thesis state for ``n_rays`` rays.

    Each ray → 3 levels ``[0, 100), [100, 200), [200, 300]`` (thirds of the
    range); the distance to the target point → 5 levels with thresholds 100,
    200, 300, 400 px (equal bins of 100 over [0, 500], larger values clipped
    into the last); the angle → 2 levels, below 45° and from 45° on (two bins
    over [−90°, 180°], whose edge is 45°; values outside are clipped).
    """
    return {
        "bins": [THESIS_RAY_LEVELS] * n_rays + [len(THESIS_DISTANCE_LEVELS) + 1, 2],
        "low": [0.0] * n_rays + [0.0, 2 * THESIS_ANGLE_THRESHOLD - 180.0],
        "high": [float(ray_range)] * n_rays + [500.0, 180.0],
    }


@njit(cache=True)
def bin_index(obs, low, high, count):
    """Row-major table index of ``obs`` on the grid ``(low, high, count)``."""
    index = 0
    for j in range(obs.shape[0]):
        n = count[j]
        # (x − low)·n / (high − low): multiplying first puts values on an edge (e.g. 100 on
        # [0, 300] in 3 bins) exactly on it, so thresholds such as the thesis' hold exactly.
        k = 0
        if obs[j] > low[j]:
            scaled = (obs[j] - low[j]) * n / (high[j] - low[j])
            k = n - 1 if scaled >= n else int(scaled)  # clip before int(): no overflow far outside
        index = index * n + k
    return index


# Engine part (role "encoder", see tdlab.engine.parts): ``encode(s, F, x, learning)`` returns phi, the
# learner's input: the table index of s; ``F`` is the agent's tuple ``(low, high, count)``.


@njit(cache=True)
def encode(s, F, x, learning):
    low, high, count = F
    return bin_index(s, low, high, count)


#: The learner's input is the table index phi; ``x`` is a one-element dummy.
WRITES_X = False


def make_input(w, F, obs_dim):
    return np.zeros(1)
