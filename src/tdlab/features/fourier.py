"""The Fourier cosine basis (Sutton & Barto §9.5.2; Konidaris, Osentoski & Thomas 2011).

For a state scaled to [−1, 1]^k (``normalize: bounds``) and ``u = (s̃ + 1) / 2``
in [0, 1]^k, feature i is::

    x_i(s) = cos(π c_iᵀ u)

with one coefficient vector ``c_i`` per feature:

* ``full`` coupling: every ``c_i ∈ {0, …, n}^k``, ``(n + 1)^k`` features
  (lexicographic order, the last dimension varying fastest);
* ``independent`` coupling: ``c_0 = 0`` and, per dimension j and frequency
  ``1 … n``, the vector with only entry j non-zero: ``1 + k·n`` features
  (no interactions between dimensions).

Konidaris et al. recommend a step size per feature, ``α_i = α / ‖c_i‖₂``
(``α_0 = α``): high frequencies take smaller steps
(``step_sizes: inverse_norm``, see :func:`step_size_scales`).
"""

from __future__ import annotations

import itertools

import numpy as np
from numba import njit

from tdlab.features.vector_cos import vector_cos

COUPLINGS = ("full", "independent")


def coefficients(order: int, obs_dim: int, coupling: str) -> np.ndarray:
    """The coefficient matrix (features × k) of the basis, as floats."""
    if coupling == "full":
        rows = list(itertools.product(range(order + 1), repeat=obs_dim))
    elif coupling == "independent":
        rows = [(0,) * obs_dim]
        for j in range(obs_dim):
            for frequency in range(1, order + 1):
                rows.append(tuple(frequency if d == j else 0 for d in range(obs_dim)))
    else:
        raise ValueError(f"coupling: must be one of {', '.join(COUPLINGS)} (got {coupling!r})")
    return np.array(rows, dtype=np.float64).reshape(-1, obs_dim)


def step_size_scales(C: np.ndarray) -> np.ndarray:
    """``α_i / α = 1 / ‖c_i‖₂`` for each row of ``C``, and 1 for ``c_0 = 0``."""
    norms = np.sqrt((np.asarray(C, dtype=np.float64) ** 2).sum(axis=1))
    return np.where(norms > 0.0, 1.0 / np.where(norms > 0.0, norms, 1.0), 1.0)


@njit(cache=True)
def compute(s, CT, x):
    """Write ``x_i = cos(π c_iᵀ u)``, ``u_j = (s_j + 1) / 2``; ``CT`` is ``C`` transposed (k × features)."""
    obs_dim, n = CT.shape
    for i in range(n):
        x[i] = 0.0
    for j in range(obs_dim):
        u_j = (s[j] + 1.0) * 0.5
        for i in range(n):
            x[i] += CT[j, i] * u_j
    for i in range(n):
        x[i] = vector_cos(np.pi * x[i])


# Engine part (role "encoder", see tdlab.engine.parts): ``encode(s, F, x, learning)`` returns phi, the
# learner's input: ``x`` = the Fourier features of s; ``F`` is the agent's tuple ``(Cᵀ,)``.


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
