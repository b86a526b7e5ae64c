"""Polynomial features (Sutton & Barto §9.5.1).

For a k-dimensional (scaled) state ``s̃`` and order ``n`` there is one feature
per exponent vector ``c_i = (c_i1, …, c_ik) ∈ {0, …, n}^k``::

    x_i(s) = Π_j s̃_j^{c_ij}

``(n + 1)^k`` features, the first (``c_0 = 0``) the constant 1.  The exponent
vectors are listed in lexicographic order (the last dimension's exponent
varying fastest).  On states scaled to [−1, 1] (``normalize: bounds``, the
default) every feature stays in [−1, 1].
"""

from __future__ import annotations

import itertools

import numpy as np
from numba import njit


def exponents(order: int, obs_dim: int) -> np.ndarray:
    """The ``(order+1)^obs_dim × obs_dim`` matrix of exponent vectors ``c_i`` (as floats)."""
    return np.array(list(itertools.product(range(order + 1), repeat=obs_dim)), dtype=np.float64).reshape(-1, obs_dim)


@njit(cache=True)
def compute(s, CT, x):
    """Write ``x_i = Π_j s_j^{c_ij}``; ``CT`` is the exponent matrix transposed (k × features)."""
    obs_dim, n = CT.shape
    for i in range(n):
        x[i] = 1.0
    for j in range(obs_dim):
        s_j = s[j]
        for i in range(n):
            for _ in range(int(CT[j, i])):  # small integer powers: repeated products, exact as written
                x[i] *= s_j


# Engine part (role "encoder", see tdlab.engine.parts): ``encode(s, F, x, learning)`` returns phi, the
# learner's input: ``x`` = the polynomial features of s; ``F`` is the agent's tuple ``(Cᵀ,)``.


# Inlined at numba IR level, as every part that returns an array: the kernel runs without reference
# counting and numba compiles a callee with its caller's choice (and caches it by signature alone), so a
# compiled call shared by the kernel and a counting caller would free or leak the array it returns.
@njit(cache=True, inline="always")
def encode(s, F, x, learning):
    compute(s, F[0], x)
    return x


#: The learner's input is ``x`` itself (the loop swaps the buffers of S and S′).
WRITES_X = True


def make_input(w, F, obs_dim):
    """x(s): one entry per weight of an action."""
    return np.zeros(w.shape[1])
