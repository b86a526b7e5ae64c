"""Binned (grid) features: a continuous observation → one table index.

Dimension j is cut into ``n_j`` equal bins over ``[low_j, high_j]``; a value
outside the bounds falls into the edge bin (velocities are unbounded, so the
bounds are a choice and values are clipped).  Bin ``k`` is
``[low + k·width, low + (k+1)·width)``.  The table index is the row-major
(C-order) flattening of the per-dimension bin indices.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def bin_index(obs, low, high, count):
    """Row-major table index of ``obs`` on the grid ``(low, high, count)``."""
    index = 0
    for j in range(obs.shape[0]):
        n = count[j]
        # (x − low)·n / (high − low): multiplying first puts values on an edge (e.g. 100 on
        # [0, 300] in 3 bins) exactly on it, so thresholds such as the thesis' hold exactly.
        k = int((obs[j] - low[j]) * n / (high[j] - low[j])) if obs[j] > low[j] else 0
        if k >= n:
            k = n - 1
        index = index * n + k
    return index
