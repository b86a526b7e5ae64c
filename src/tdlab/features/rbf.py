"""Gaussian radial basis functions on a grid of centres (Sutton & Barto §9.5.5).

For a state scaled to [−1, 1]^k (``normalize: bounds``), feature i is::

    x_i(s) = exp(−Σ_j (s̃_j − c_ij)² / (2 σ_j²))

with centres ``c_i`` on a grid of ``n_j`` equally spaced points over [−1, 1]
in dimension j (the single point 0 when ``n_j = 1``), listed row-major (the
last dimension varying fastest), and a width ``σ_j`` per dimension, by
default the grid's spacing ``2 / (n_j − 1)`` (1 for a single centre), so
neighbouring features overlap at ``e^{−1/2}``.  ``Π_j n_j`` features.
"""

from __future__ import annotations

import itertools

import numpy as np
from numba import njit


def axis_points(n: int) -> np.ndarray:
    """The ``n`` centre coordinates of one dimension: equally spaced over [−1, 1] (0 if ``n = 1``)."""
    return np.zeros(1) if n == 1 else np.linspace(-1.0, 1.0, n)


def centres(counts) -> np.ndarray:
    """The grid of centres (``Π n_j`` × k), row-major."""
    axes = [axis_points(int(n)) for n in counts]
    return np.array(list(itertools.product(*axes)), dtype=np.float64).reshape(-1, len(axes))


def default_widths(counts) -> np.ndarray:
    """σ_j = the spacing ``2 / (n_j − 1)`` of dimension j's centres (1 for a single centre)."""
    return np.array([2.0 / (int(n) - 1) if int(n) > 1 else 1.0 for n in counts], dtype=np.float64)


@njit(cache=True)
def compute(s, CT, widths, x):
    """Write ``x_i = exp(−Σ_j ((s_j − c_ij) / σ_j)² / 2)``; ``CT`` is the centres transposed (k × features)."""
    obs_dim, n = CT.shape
    for i in range(n):
        x[i] = 0.0
    for j in range(obs_dim):
        s_j = s[j]
        inv_sigma = 1.0 / widths[j]
        for i in range(n):
            d = (s_j - CT[j, i]) * inv_sigma
            x[i] += d * d
    for i in range(n):
        x[i] = np.exp(-0.5 * x[i])


# Engine part (role "encoder", see tdlab.engine.parts): ``encode(s, F, x, learning)`` returns phi, the
# learner's input: ``x`` = the radial basis features of s; ``F`` is the agent's tuple ``(Cᵀ, σ)``.


# Inlined at numba IR level, as every part that returns an array: the kernel runs without reference
# counting and numba compiles a callee with its caller's choice (and caches it by signature alone), so a
# compiled call shared by the kernel and a counting caller would free or leak the array it returns.
@njit(cache=True, inline="always")
def encode(s, F, x, learning):
    CT, widths = F
    compute(s, CT, widths, x)
    return x


#: The learner's input is ``x`` itself (the loop swaps the buffers of S and S′).
WRITES_X = True


def make_input(w, F, obs_dim):
    """x(s): one entry per weight of an action."""
    return np.zeros(w.shape[1])
